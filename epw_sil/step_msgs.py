"""Core objects of one sample ↔ the contract's messages, as rclpy message objects.

The translation between the physics core (``PlantOutput``, ``AppliedVoltage``, ``Command``,
wheel references in rad) and the topics, written with the validating converters of
:mod:`epw_msgs_py.convert`. The nodes and ``scripts/simulate.py`` send the same content as
zero-padded CDR bytes from :mod:`epw_msgs_py.wire` (fast, reproducible bytes);
``tests/test_nodes_wire.py`` holds those encoders to these functions field by field.
"""

from __future__ import annotations

import math
from typing import Any

from epw_controller.smc import Command, Measurement
from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv
from epw_plant.plant import AppliedVoltage, PlantOutput

Ref = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
Messages = list[tuple[str, Any]]


def plant_messages(out: PlantOutput, stamp_ns: int) -> Messages:
    """What the plant publishes for sample ``stamp_ns`` (clock first)."""
    grade = out.grade
    return [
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
        (c.RIGHT_MOTOR_CMD_VOLTAGE,
         cv.vector3_stamped(stamp_ns, cmd.v_d[0], cmd.v_q[0], 0.0, c.RIGHT_MOTOR)),
        (c.LEFT_MOTOR_CMD_VOLTAGE,
         cv.vector3_stamped(stamp_ns, cmd.v_d[1], cmd.v_q[1], 0.0, c.LEFT_MOTOR)),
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
    return [
        (c.WHEEL_REFERENCE, cv.wheel_reference(stamp_ns, dt_ns, *ref0, *ref1)),
        (c.STEERING_STATE, cv.vector3_stamped(stamp_ns, delta_cmd, delta, delta_rate)),
    ]


def measurement_from(wheel_states: Any, current_r: Any, current_l: Any) -> tuple[int, Measurement]:
    """``(stamp_ns, Measurement)`` from the plant's messages of one sample.

    Raises ``ContractError`` if the three stamps differ or a field breaks the contract.
    """
    stamp, alpha, omega, _ = cv.from_wheel_states(wheel_states)
    s_r, i_dr, i_qr, _ = cv.from_vector3_stamped(current_r)
    s_l, i_dl, i_ql, _ = cv.from_vector3_stamped(current_l)
    if not stamp == s_r == s_l:
        raise cv.ContractError(
            "header.stamp", (stamp, s_r, s_l), "wheel states and currents must share a stamp"
        )
    return stamp, Measurement(alpha, omega, (i_dr, i_dl), (i_qr, i_ql))


def reference_from(msg: Any) -> tuple[int, int, Ref, Ref]:
    """``(stamp_ns, dt_ns, ref0, ref1)`` of a ``/epw/wheel_reference`` message."""
    stamp, dt, p0, v0, a0, p1, v1, a1 = cv.from_wheel_reference(msg)
    return stamp, dt, (p0, v0, a0), (p1, v1, a1)


def command_from(cmd_r: Any, cmd_l: Any) -> tuple[int, tuple[float, float], tuple[float, float]]:
    """``(stamp_ns, (v_d_r, v_d_l), (v_q_r, v_q_l))`` of the two cmd_voltage messages."""
    s_r, v_dr, v_qr, _ = cv.from_vector3_stamped(cmd_r)
    s_l, v_dl, v_ql, _ = cv.from_vector3_stamped(cmd_l)
    if s_r != s_l:
        raise cv.ContractError("header.stamp", (s_r, s_l), "both commands must share a stamp")
    return s_r, (v_dr, v_dl), (v_qr, v_ql)
