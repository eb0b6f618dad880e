"""The encoders the nodes and ``epw-simulate`` publish with (``clock``, ``plant_payloads``
...): the contract's messages in the layouts of :mod:`.cdr`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache
from typing import Any

from epw_msgs_py import contract as c
from epw_msgs_py.auth import CommandAuth
from epw_msgs_py.codec.cdr import (
    _LE_TIME,
    _U32,
    ENCAPSULATION,
    NS,
    Layout,
    Pair,
    Ref,
    _Builder,
    _pad,
)


def _joint_state(names: Sequence[str], frame: str = "") -> Layout:
    n = len(names)
    return _Builder().header(frame).strings(names).doubles(n).doubles(n).doubles(n).build()


def _vector3_stamped(frame: str) -> Layout:
    return _Builder().header(frame).value("d", "d", "d").build()


@cache
def _trajectory(dt_ns: int) -> Layout:
    b = _Builder().header("").strings(c.WHEEL_JOINTS).u32(2)
    for i, (sec, nsec) in enumerate(((0, 0), divmod(dt_ns, NS))):
        b.doubles(2).doubles(2).doubles(2)  # positions, velocities, accelerations
        b.doubles(1) if i == 0 else b.u32(0)  # effort: point 0's is the tag (auth)
        b.u32(sec).u32(nsec)  # time_from_start
    return b.build()


def _odometry() -> Layout:
    b = _Builder().header(c.ODOM_FRAME).string(c.BASE_FRAME)
    b.value("d", "d").zeros(1)  # position x, y, z = 0
    b.zeros(2).value("d", "d")  # orientation x = y = 0, z, w
    b.zeros(36)  # pose covariance
    b.value("d").zeros(2)  # linear x, y = z = 0
    b.zeros(2).value("d")  # angular x = y = 0, z
    b.zeros(36)  # twist covariance
    return b.build()


_CLOCK = _Builder().value("i", "I").build()
_WHEELS = _joint_state(c.WHEEL_JOINTS)
_MOTORS = _joint_state(c.MOTOR_JOINTS)
_STATE = _joint_state(c.STATE_JOINTS, c.PROTOCOL)
_COMMAND = _joint_state(c.MOTOR_JOINTS, c.PROTOCOL)
_V3_SIDE = (_vector3_stamped(c.RIGHT_MOTOR), _vector3_stamped(c.LEFT_MOTOR))
_V3 = _vector3_stamped("")
_ODOM = _odometry()
_STATS = _Builder().header("").strings(c.PLANT_STATS_NAMES).doubles(4).u32(0).u32(0).build()
_F64 = _Builder().value("d").build()
# linear.x, (linear.y, linear.z = 0), angular.x = the tag, (angular.y = 0), angular.z
_TWIST = _Builder().header(c.BASE_FRAME).value("d").zeros(2).value("d").zeros(1).value("d").build()
# name [steering], position [delta], velocity [], effort [tag]
_STEER = _Builder().header("").strings((c.STEERING_JOINT,)).doubles(1).u32(0).doubles(1).build()


# --- encoders (content as step_msgs) -----------------------------------------------
def clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``stamp_ns``."""
    return _CLOCK.pack(*divmod(stamp_ns, NS))


PLANT_PAYLOAD_TOPICS = (
    c.DRIVE_STATE, c.CLOCK, c.WHEEL_STATES, c.MOTOR_STATES, c.RIGHT_MOTOR_CURRENT,
    c.LEFT_MOTOR_CURRENT, c.ODOM, c.GRADE,
)
"""The topics of :func:`plant_payloads`, in its order."""
VOLTAGE_PAYLOAD_TOPICS = (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE)
COMMAND_PAYLOAD_TOPICS = (c.DRIVE_COMMAND, c.SLIDING_SURFACE)
REFERENCE_PAYLOAD_TOPICS = (c.WHEEL_REFERENCE, c.STEERING_STATE)
_V3_RIGHT, _V3_LEFT = _V3_SIDE


def drive_state_payload(out: Any, stamp_ns: int, auth: CommandAuth | None = None) -> bytes:
    """The first of :func:`plant_payloads` (``/epw/drive/state``): what the plant sends
    before anything else of a sample; tagged under ``auth`` (tag 0 without)."""
    wa, ws, wt, i_d, i_q = out.wheel_angle, out.wheel_speed, out.wheel_torque, out.i_d, out.i_q
    return drive_state(stamp_ns, wa, ws, i_d, i_q, wt, auth)


def plant_rest_payloads(out: Any, stamp_ns: int) -> tuple[bytes, ...]:
    """The rest of :func:`plant_payloads`, after the drive state: (clock, wheel_states,
    motor_states, right current, left current, odom, grade)."""
    sec, nsec = divmod(stamp_ns, NS)
    wa, ws, wt = out.wheel_angle, out.wheel_speed, out.wheel_torque
    ra, rs, cem = out.rotor_angle, out.rotor_speed, out.cem
    i_d, i_q = out.i_d, out.i_q
    px, py, yaw = out.pose
    half = 0.5 * yaw
    grade = out.grade
    return (
        _CLOCK.pack(sec, nsec),
        _WHEELS.pack(sec, nsec, wa[0], wa[1], ws[0], ws[1], wt[0], wt[1]),
        _MOTORS.pack(sec, nsec, ra[0], ra[1], rs[0], rs[1], cem[0], cem[1]),
        _V3_RIGHT.pack(sec, nsec, i_d[0], i_q[0], 0.0),
        _V3_LEFT.pack(sec, nsec, i_d[1], i_q[1], 0.0),
        _ODOM.pack(sec, nsec, px, py, math.sin(half), math.cos(half), out.speed, out.yaw_rate),
        _V3.pack(sec, nsec, grade, math.atan(grade), 0.0),
    )


def plant_payloads(out: Any, stamp_ns: int, auth: CommandAuth | None = None
                   ) -> tuple[bytes, ...]:
    """``step_msgs.plant_messages`` as bytes: (drive state, clock, wheel_states,
    motor_states, right current, left current, odom, grade)."""
    return (drive_state_payload(out, stamp_ns, auth), *plant_rest_payloads(out, stamp_ns))


def voltage_payloads(applied: Any, stamp_ns: int) -> tuple[bytes, bytes]:
    """``step_msgs.voltage_messages`` as bytes: (right, left) applied voltage."""
    sec, nsec = divmod(stamp_ns, NS)
    vd, vq, mag = applied.v_d, applied.v_q, applied.magnitude
    return (
        _V3_RIGHT.pack(sec, nsec, vd[0], vq[0], mag[0]),
        _V3_LEFT.pack(sec, nsec, vd[1], vq[1], mag[1]),
    )


def command_payloads(cmd: Any, stamp_ns: int, tags: tuple[float, float] = (0.0, 0.0)
                     ) -> tuple[bytes, bytes]:
    """``step_msgs.command_messages`` as bytes: (drive command, sliding surface); the command
    carries ``tags`` (right, left) in ``effort`` (:mod:`epw_msgs_py.auth`)."""
    sec, nsec = divmod(stamp_ns, NS)
    vd, vq, sg = cmd.v_d, cmd.v_q, cmd.sigma
    return (
        _COMMAND.pack(sec, nsec, vd[0], vd[1], vq[0], vq[1], tags[0], tags[1]),
        _V3.pack(sec, nsec, sg[0], sg[1], 0.0),
    )


def reference_payloads(
    ref0: Ref, ref1: Ref, stamp_ns: int, dt_ns: int, delta_cmd: float, delta: float,
    delta_rate: float, auth: CommandAuth | None = None,
) -> tuple[bytes, bytes]:
    """``step_msgs.reference_messages`` as bytes: (wheel_reference, steering_state); the
    reference tagged under ``auth`` (point 0's effort; 0 without)."""
    sec, nsec = divmod(stamp_ns, NS)
    (p0, v0, a0), (p1, v1, a1) = ref0, ref1
    values = (p0[0], p0[1], v0[0], v0[1], a0[0], a0[1], p1[0], p1[1], v1[0], v1[1], a1[0], a1[1])
    tag = 0.0 if auth is None else auth.reference_tag(stamp_ns, dt_ns, values)
    return (
        _trajectory(dt_ns).pack(sec, nsec, *values[:6], tag, *values[6:]),
        _V3.pack(sec, nsec, delta_cmd, delta, delta_rate),
    )


def drive_command(stamp_ns: int, v_d: Pair, v_q: Pair, tags: Pair = (0.0, 0.0)) -> bytes:
    """One ``/epw/drive/cmd_voltage``: (right, left) v_d and v_q (V), the commander's tags."""
    sec, nsec = divmod(stamp_ns, NS)
    return _COMMAND.pack(sec, nsec, v_d[0], v_d[1], v_q[0], v_q[1], tags[0], tags[1])


def drive_state(stamp_ns: int, angle: Pair, speed: Pair, i_d: Pair, i_q: Pair,
                torque: Pair = (0.0, 0.0), auth: CommandAuth | None = None) -> bytes:
    """One ``/epw/drive/state`` (the plant's is in :func:`plant_payloads`), tagged under
    ``auth`` (tag 0 without): the right motor current's effort; the left one's is 0."""
    sec, nsec = divmod(stamp_ns, NS)
    values = (angle[0], angle[1], i_d[0], i_d[1], speed[0], speed[1], i_q[0], i_q[1],
              torque[0], torque[1])
    tag = 0.0 if auth is None else auth.state_tag(stamp_ns, values)
    return _STATE.pack(sec, nsec, *values, tag, 0.0)


def vector3_stamped(stamp_ns: int, x: float, y: float, z: float = 0.0) -> bytes:
    """geometry_msgs/Vector3Stamped with an empty frame id."""
    sec, nsec = divmod(stamp_ns, NS)
    return _V3.pack(sec, nsec, x, y, z)


def plant_stats(stamp_ns: int, late: int, missed: int, overruns: int, steps: int) -> bytes:
    """``/epw/plant/stats``: JointState, names ``contract.PLANT_STATS_NAMES``, positions the
    counts."""
    sec, nsec = divmod(stamp_ns, NS)
    return _STATS.pack(sec, nsec, float(late), float(missed), float(overruns), float(steps))


def float64(value: float) -> bytes:
    """std_msgs/Float64."""
    return _F64.pack(value)


def twist_stamped(stamp_ns: int, v: float, yaw_rate: float, tag: float = 0.0) -> bytes:
    """geometry_msgs/TwistStamped in base_link (linear.x, angular.z; angular.x = ``tag``)."""
    sec, nsec = divmod(stamp_ns, NS)
    return _TWIST.pack(sec, nsec, v, tag, yaw_rate)


def cmd_vel(stamp_ns: int, v: float, yaw_rate: float, auth: CommandAuth | None = None) -> bytes:
    """One ``/epw/cmd_vel``, tagged under ``auth`` (angular.x; 0 without)."""
    tag = 0.0 if auth is None else auth.cmd_vel_tag(stamp_ns, v, yaw_rate)
    return twist_stamped(stamp_ns, v, yaw_rate, tag)


def steering(stamp_ns: int, delta: float, auth: CommandAuth | None = None) -> bytes:
    """One ``/epw/steering_angle`` (sensor_msgs/JointState ``steering``: position [delta],
    effort [the tag under ``auth``; 0 without])."""
    sec, nsec = divmod(stamp_ns, NS)
    tag = 0.0 if auth is None else auth.steering_tag(stamp_ns, delta)
    return _STEER.pack(sec, nsec, delta, tag)


def progress(stamp_ns: int, auth: CommandAuth | None = None) -> bytes:
    """One ``/epw/recorder/progress``: stamped the latest clock written, x = the recorder's
    tag under ``auth`` (0 without)."""
    sec, nsec = divmod(stamp_ns, NS)
    return _V3.pack(sec, nsec, 0.0 if auth is None else auth.progress_tag(stamp_ns), 0.0, 0.0)


def _cdr_string(text: str, size: int) -> bytes:
    """A CDR string at buffer offset ``size``: padding to 4, uint32 length with the NUL, the
    bytes and the NUL."""
    data = text.encode() + b"\0"
    return bytes(_pad(size, 4)) + _U32[1].pack(len(data)) + data


def diagnostic_array(stamp_ns: int, level: int, name: str, message: str, hardware_id: str,
                     values: Sequence[tuple[str, str]]) -> bytes:
    """diagnostic_msgs/DiagnosticArray with one status (``level`` 0 OK, 1 WARN, 2 ERROR,
    3 STALE) and its key/value pairs, frame id empty: a node's ``/diagnostics`` as bytes
    (about 10 µs for 25 values against about 250 µs through rclpy's message objects here)."""
    sec, nsec = divmod(stamp_ns, NS)
    parts = [ENCAPSULATION, _LE_TIME.pack(sec, nsec)]
    size = 12  # the empty frame id ends at 17: the status count is padded to 20
    for piece in (_cdr_string("", size), bytes(3) + _U32[1].pack(1), bytes([level])):
        parts.append(piece)
        size += len(piece)
    for text in (name, message, hardware_id):
        piece = _cdr_string(text, size)
        parts.append(piece)
        size += len(piece)
    piece = bytes(_pad(size, 4)) + _U32[1].pack(len(values))
    parts.append(piece)
    size += len(piece)
    for key, value in values:
        for text in (key, value):
            piece = _cdr_string(text, size)
            parts.append(piece)
            size += len(piece)
    return b"".join(parts)
