"""The contract decoders (``decode_*``): bytes in the encoders' layout are unpacked at once,
any other valid CDR goes through rclpy and :mod:`epw_msgs_py.convert`; ContractError."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rclpy.serialization import deserialize_message

from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv
from epw_msgs_py.auth import KEY_ENV, AuthError, CommandAuth
from epw_msgs_py.codec.cdr import NS, CdrError, Pair, Ref, stamp_parts
from epw_msgs_py.codec.encode import (
    _CLOCK,
    _COMMAND,
    _F64,
    _STATE,
    _STEER,
    _TWIST,
    _V3,
    _WHEELS,
    _trajectory,
)
from epw_msgs_py.codec.read import read_vector3_stamped
from epw_msgs_py.errors import ContractError


# --- contract decoders (ContractError) -----------------------------------------------------
def _finite(vals: Sequence[float], field: str) -> None:
    s = sum(vals)
    if s - s != 0.0:
        for v in vals:
            if v - v != 0.0:
                raise ContractError(field, v, "must be finite (no NaN or inf)")
        raise ContractError(field, list(vals), "values too large (sum overflows)")


def _slow(data: bytes, topic: str) -> Any:
    cls = c.TOPICS[topic].msg_class
    try:
        return deserialize_message(data, cls)
    except Exception as err:  # rclpy raises plain exceptions for bad CDR
        raise ContractError("payload", f"{len(data)} bytes", f"not a valid {cls.__name__} "
                            f"({err})") from err


def _check_stamp(sec: int, nsec: int) -> int:
    if sec < 0 or nsec >= NS:
        raise ContractError("header.stamp", (sec, nsec), "must be sec >= 0, nanosec < 1e9")
    return sec * NS + nsec


def decode_clock(data: bytes) -> int:
    """/clock -> simulation time (ns)."""
    v = _CLOCK.match(data)
    if v is None:
        return cv.from_clock(_slow(data, c.CLOCK))
    return _check_stamp(v[0], v[1])


def decode_wheel_states(data: bytes) -> tuple[int, Pair, Pair]:
    """/epw/wheel_states -> (stamp_ns, (α_r, α_l) rad, (ω_r, ω_l) rad/s)."""
    v = _WHEELS.match(data)
    if v is None:
        stamp, pos, vel, _ = cv.from_wheel_states(_slow(data, c.WHEEL_STATES))
        return stamp, pos, vel
    _finite(v[2:], "wheel_states")
    return _check_stamp(v[0], v[1]), (v[2], v[3]), (v[4], v[5])


def decode_vector3_stamped(data: bytes) -> tuple[int, float, float, float]:
    """Any Vector3Stamped -> (stamp_ns, x, y, z), finite."""
    try:
        v = read_vector3_stamped(data)
    except CdrError:
        return cv.from_vector3_stamped(_slow(data, c.RIGHT_MOTOR_CURRENT))
    _finite(v[1:], "vector")
    _check_stamp(*stamp_parts(data))
    return v


def _protocol_state(msg: Any, names: tuple[str, ...], what: str) -> tuple[Any, ...]:
    """A drive-protocol JointState (another layout than the encoders') checked and flattened
    to the encoders' slot order."""
    if msg.header.frame_id != c.PROTOCOL:
        raise ContractError("header.frame_id", msg.header.frame_id,
                            f"must be the drive protocol version {c.PROTOCOL!r} ({what})")
    st = msg.header.stamp
    vals = cv.from_named_arrays(msg, names)
    return (st.sec, st.nanosec, *vals)


def decode_drive_state(data: bytes, auth: CommandAuth | None = None
                       ) -> tuple[int, Pair, Pair, Pair, Pair]:
    """/epw/drive/state -> (stamp_ns, (α_r, α_l) rad, (ω_r, ω_l) rad/s, (i_d_r, i_d_l) A,
    (i_q_r, i_q_l) A), finite; header.frame_id must be :data:`contract.PROTOCOL`; with
    ``auth`` the plant's tag must verify (:class:`~epw_msgs_py.auth.AuthError`)."""
    v = _STATE.match(data)
    if v is None:
        v = _protocol_state(_slow(data, c.DRIVE_STATE), c.STATE_JOINTS, "state")
    stamp = _check_stamp(v[0], v[1])
    if auth is not None and v[12] != auth.state_tag(stamp, v[2:12]):  # (forged before bad)
        raise AuthError("effort[2] (tag)", v[12], "must be the plant's tag of this drive "
                        f"state under the run's {KEY_ENV}: forged, or from another run")
    _finite(v[2:10], "drive_state")
    return stamp, (v[2], v[3]), (v[6], v[7]), (v[4], v[5]), (v[8], v[9])


def decode_drive_command(data: bytes) -> tuple[int, Pair, Pair, Pair]:
    """/epw/drive/cmd_voltage -> (stamp_ns, (v_d_r, v_d_l), (v_q_r, v_q_l), (tag_r, tag_l)).
    The names must be right_motor, left_motor and the frame id the protocol version; the
    values are *not* checked for finiteness (a NaN from the commander is a controller fault
    for the drive to act on, not a message to drop)."""
    v = _COMMAND.match(data)
    if v is None:
        v = _protocol_state(_slow(data, c.DRIVE_COMMAND), c.MOTOR_JOINTS, "command")
    return _check_stamp(v[0], v[1]), (v[2], v[3]), (v[4], v[5]), (v[6], v[7])


def decode_wheel_reference(data: bytes, dt_ns: int, auth: CommandAuth | None = None
                           ) -> tuple[int, int, Ref, Ref]:
    """/epw/wheel_reference -> (stamp_ns, dt_ns, ref0, ref1) in rad, rad/s, rad/s²; with
    ``auth`` the reference node's tag (point 0's effort) must verify
    (:class:`~epw_msgs_py.auth.AuthError`)."""
    v = _trajectory(dt_ns).match(data)
    if v is None:
        msg = _slow(data, c.WHEEL_REFERENCE)
        stamp, dt, p0, v0, a0, p1, v1, a1 = cv.from_wheel_reference(msg)
        effort = msg.points[0].effort
        tag = float(effort[0]) if len(effort) == 1 else 0.0
        values: tuple[float, ...] = (*p0, *v0, *a0, *p1, *v1, *a1)
    else:
        values = v[2:8] + v[9:15]
        stamp, dt, tag = _check_stamp(v[0], v[1]), dt_ns, v[8]
    if auth is not None and tag != auth.reference_tag(stamp, dt, values):
        raise AuthError("points[0].effort (tag)", tag, "must be the reference node's tag of "
                        f"this reference under the run's {KEY_ENV}: forged, or from another "
                        "run")
    if v is not None:  # (the slow path's conversion checked them)
        _finite(values, "points")
    w = values
    return (stamp, dt, ((w[0], w[1]), (w[2], w[3]), (w[4], w[5])),
            ((w[6], w[7]), (w[8], w[9]), (w[10], w[11])))


def decode_float64(data: bytes, field: str = "data") -> float:
    """std_msgs/Float64 -> its finite value."""
    v = _F64.match(data)
    if v is None:
        from std_msgs.msg import Float64

        try:
            msg = deserialize_message(data, Float64)
        except Exception as err:  # rclpy raises plain exceptions for bad CDR
            raise ContractError("payload", f"{len(data)} bytes", f"not a valid Float64 "
                                f"({err})") from err
        return cv.from_float64(msg, field)
    if v[0] - v[0] != 0.0:
        raise ContractError(field, v[0], "must be finite (no NaN or inf)")
    return v[0]


def _forged(field: str, tag: float, what: str) -> AuthError:
    return AuthError(field, tag, f"must be {what} under the run's {KEY_ENV}: forged, or from "
                     "another run")


def decode_twist_stamped(data: bytes, auth: CommandAuth | None = None
                         ) -> tuple[int, float, float]:
    """/epw/cmd_vel -> (stamp_ns, v m/s, yaw rate rad/s); with ``auth`` the front-end's tag
    (angular.x) must verify (:class:`~epw_msgs_py.auth.AuthError`)."""
    v = _TWIST.match(data)
    if v is None:
        msg = _slow(data, c.CMD_VEL)
        stamp, lin, yaw = cv.from_twist_stamped(msg)
        tag = float(msg.twist.angular.x)
    else:
        _finite((v[2], v[4]), "twist")
        stamp, lin, tag, yaw = _check_stamp(v[0], v[1]), v[2], v[3], v[4]
    if auth is not None and tag != auth.cmd_vel_tag(stamp, lin, yaw):
        raise _forged("twist.angular.x (tag)", tag, "an operator front-end's tag of this "
                      "command")
    return stamp, lin, yaw


def decode_steering(data: bytes, auth: CommandAuth | None = None) -> tuple[int, float]:
    """/epw/steering_angle (JointState ``steering``) -> (stamp_ns, delta rad), finite; with
    ``auth`` the front-end's tag (effort[0]) must verify
    (:class:`~epw_msgs_py.auth.AuthError`)."""
    v = _STEER.match(data)
    if v is None:
        msg = _slow(data, c.STEERING_ANGLE)
        if list(msg.name) != [c.STEERING_JOINT] or len(msg.position) != 1 \
                or len(msg.effort) > 1:
            raise ContractError("name/position/effort", list(msg.name), "must be name "
                                f"[{c.STEERING_JOINT!r}], one position, at most one effort")
        st = msg.header.stamp
        v = (st.sec, st.nanosec, float(msg.position[0]),
             float(msg.effort[0]) if msg.effort else 0.0)
    if v[2] - v[2] != 0.0:
        raise ContractError("steering_angle", v[2], "must be finite (no NaN or inf)")
    stamp = _check_stamp(v[0], v[1])
    if auth is not None and v[3] != auth.steering_tag(stamp, v[2]):
        raise _forged("effort[0] (tag)", v[3], "an operator front-end's tag of this angle")
    return stamp, v[2]


def decode_progress(data: bytes, auth: CommandAuth | None = None) -> int:
    """/epw/recorder/progress -> the latest clock a recorder wrote (ns); with ``auth`` the
    recorder's tag (x) must verify (:class:`~epw_msgs_py.auth.AuthError`)."""
    v = _V3.match(data)
    if v is None:
        stamp, tag, _y, _z = decode_vector3_stamped(data)
    else:
        _finite(v[2:], "vector")
        stamp, tag = _check_stamp(v[0], v[1]), v[2]
    if auth is not None and tag != auth.progress_tag(stamp):
        raise _forged("vector.x (tag)", tag, "the recorder's tag of this progress")
    return stamp
