"""Core objects of one sample ↔ the contract's messages, as rclpy message objects.

The translation between the physics core (``PlantOutput``, ``AppliedVoltage``, ``Command``,
wheel references in rad) and the topics, written with the validating converters of
:mod:`epw_msgs_py.convert`. The nodes and ``scripts/simulate.py`` send the same content as
zero-padded CDR bytes from :mod:`epw_msgs_py.codec` (fast, reproducible bytes);
``tests/test_nodes_wire.py`` holds those encoders to these functions field by field.
"""

from __future__ import annotations

import math
from typing import Any

from epw_controller.smc import Command
from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv
from epw_plant.plant import AppliedVoltage, PlantOutput

Ref = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
Messages = list[tuple[str, Any]]


def plant_messages(out: PlantOutput, stamp_ns: int) -> Messages:
    """What the plant publishes for sample ``stamp_ns`` (the controller's state first)."""
    grade = out.grade
    wa, ws, wt = out.wheel_angle, out.wheel_speed, out.wheel_torque
    return [
        (c.DRIVE_STATE, cv.joint_state(
            stamp_ns, c.STATE_JOINTS, (wa[0], wa[1], out.i_d[0], out.i_d[1]),
            (ws[0], ws[1], out.i_q[0], out.i_q[1]), (wt[0], wt[1], 0.0, 0.0),
            c.PROTOCOL)),  # (effort[2]: the plant's tag, 0 without a key)
        (c.CLOCK, cv.clock(stamp_ns)),
        (c.WHEEL_STATES, cv.wheel_states(stamp_ns, out.wheel_angle, out.wheel_speed,
                                         out.wheel_torque)),
        (c.MOTOR_STATES, cv.motor_states(stamp_ns, out.rotor_angle, out.rotor_speed, out.cem)),
        (c.RIGHT_MOTOR_CURRENT,
         cv.vector3_stamped(stamp_ns, out.i_d[0], out.i_q[0], 0.0, c.RIGHT_MOTOR)),
        (c.LEFT_MOTOR_CURRENT,
         cv.vector3_stamped(stamp_ns, out.i_d[1], out.i_q[1], 0.0, c.LEFT_MOTOR)),
        (c.ODOM, cv.odometry(stamp_ns, out.pose[0], out.pose[1], out.pose[2], out.speed,
                             out.yaw_rate)),
        (c.GRADE, cv.vector3_stamped(stamp_ns, grade, math.atan(grade), 0.0)),
    ]


def voltage_messages(applied: AppliedVoltage, stamp_ns: int) -> Messages:
    """The voltages the plant applied over the period starting at ``stamp_ns``."""
    return [
        (c.RIGHT_MOTOR_VOLTAGE, cv.vector3_stamped(
            stamp_ns, applied.v_d[0], applied.v_q[0], applied.magnitude[0], c.RIGHT_MOTOR)),
        (c.LEFT_MOTOR_VOLTAGE, cv.vector3_stamped(
            stamp_ns, applied.v_d[1], applied.v_q[1], applied.magnitude[1], c.LEFT_MOTOR)),
    ]


def command_messages(cmd: Command, stamp_ns: int) -> Messages:
    """The controller's output for sample ``stamp_ns``."""
    return [
        (c.DRIVE_COMMAND, cv.joint_state(stamp_ns, c.MOTOR_JOINTS, cmd.v_d, cmd.v_q,
                                         (0.0, 0.0), c.PROTOCOL)),
        (c.SLIDING_SURFACE, cv.vector3_stamped(stamp_ns, cmd.sigma[0], cmd.sigma[1], 0.0)),
    ]


def reference_messages(
    ref0: Ref,
    ref1: Ref,
    stamp_ns: int,
    dt_ns: int,
    delta_cmd: float,
    delta: float,
    delta_rate: float,
) -> Messages:
    """The trajectory node's output: references at t_k and t_k + Ts, and its steering state
    (x = command taken, y = shaped δ applied, z = δ' (rad, rad, rad/s))."""
    ref = cv.wheel_reference(stamp_ns, dt_ns, *ref0, *ref1)
    ref.points[0].effort = [0.0]  # the reference node's tag (0 without a key)
    return [
        (c.WHEEL_REFERENCE, ref),
        (c.STEERING_STATE, cv.vector3_stamped(stamp_ns, delta_cmd, delta, delta_rate)),
    ]
