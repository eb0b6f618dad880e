"""Plain values <-> contract messages, validated at the edge.

Encoders take floats (SI units, see :mod:`epw_msgs_py.contract`) and a simulation time
``stamp_ns`` in integer nanoseconds (``sec = stamp_ns // 10**9``, ``nanosec = stamp_ns %
10**9``) and return a message; decoders return plain tuples, right before left, ordered by
joint *name*.  A value that breaks the contract raises :class:`ContractError` naming the field,
the value and the rule.

Message objects are the reference form (tests, tools); the nodes' per-sample path encodes
CDR bytes directly (:mod:`epw_msgs_py.codec`, checked against these), which also serializes
these objects (:func:`epw_msgs_py.codec.serialize`).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from functools import cache
from typing import Any

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseWithCovariance,
    Quaternion,
    Twist,
    TwistStamped,
    TwistWithCovariance,
    Vector3,
    Vector3Stamped,
)
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from epw_core.validate import is_integer, is_number, is_real
from epw_msgs_py.contract import BASE_FRAME, MOTOR_JOINTS, ODOM_FRAME, STEERING_JOINT, WHEEL_JOINTS
from epw_msgs_py.errors import ContractError, DefinitionError
from epw_msgs_py.msgdefs import split_type_name

__all__ = [
    "clock", "joint_state", "wheel_states", "motor_states", "vector3_stamped",
    "wheel_reference", "float64", "steering", "odometry", "twist_stamped",
    "from_clock", "from_joint_state", "from_wheel_states", "from_motor_states",
    "from_vector3_stamped", "from_wheel_reference", "from_float64", "from_steering",
    "from_odometry", "from_twist_stamped", "stamp_ns_of", "deserialize", "message_class",
]

NS_PER_S = 1_000_000_000
MAX_STAMP_NS = (2**31 - 1) * NS_PER_S + NS_PER_S - 1
"""Largest stamp a builtin_interfaces/Time (int32 sec) holds."""

Pair = tuple[float, float]

# --- validation -------------------------------------------------------------------------


def _stamp(stamp_ns: int, field: str = "stamp_ns") -> tuple[int, int]:
    if type(stamp_ns) is int and 0 <= stamp_ns <= MAX_STAMP_NS:
        return divmod(stamp_ns, NS_PER_S)
    if not is_integer(stamp_ns):
        raise ContractError(field, stamp_ns, "must be an integer number of nanoseconds")
    ns = int(stamp_ns)
    if not 0 <= ns <= MAX_STAMP_NS:
        raise ContractError(field, stamp_ns, f"must be in [0, {MAX_STAMP_NS}] ns")
    return divmod(ns, NS_PER_S)


def _float(value: float, field: str) -> float:
    if type(value) is float and value - value == 0.0:
        return value
    if is_number(value):
        return float(value)
    if not is_real(value):
        raise ContractError(field, value, "must be a real number")
    raise ContractError(field, value, "must be finite (no NaN or inf)")


def _pair_in(values: Pair, field: str) -> list[float]:
    try:
        a, b = values
    except (TypeError, ValueError) as err:
        raise ContractError(field, values, "must be a (right, left) pair of 2 floats") from err
    if type(a) is not float or type(b) is not float or a - a + (b - b) != 0.0:
        a, b = _float(a, f"{field}[0]"), _float(b, f"{field}[1]")
    return [a, b]


def _floats(values: Sequence[float], n: int, field: str) -> list[float]:
    try:
        k = len(values)
    except TypeError as err:
        raise ContractError(field, values, f"must be a sequence of {n} floats") from err
    if k != n:
        raise ContractError(field, values, f"must have exactly {n} values, has {k}")
    if not all(map(is_real, values)):
        raise ContractError(field, values, "must contain real numbers")
    out = [float(v) for v in values]
    s = sum(out)
    if s - s != 0.0:  # some value is NaN or inf (or the sum overflowed)
        for i, v in enumerate(out):
            if v - v != 0.0:
                raise ContractError(f"{field}[{i}]", v, "must be finite (no NaN or inf)")
    return out


def _names(names: Sequence[str], field: str) -> list[str]:
    if isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise ContractError(field, names, "must be a sequence of joint-name strings")
    out = list(names)
    if len(set(out)) != len(out):
        raise ContractError(field, names, "joint names must be unique")
    return out


# --- encoders ---------------------------------------------------------------------------


def _header(sec: int, nanosec: int, frame_id: str) -> Header:
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def _twist(v: float, yaw_rate: float) -> Twist:
    return Twist(linear=Vector3(x=v), angular=Vector3(z=yaw_rate))


def clock(stamp_ns: int) -> Clock:
    """rosgraph_msgs/Clock at simulation time ``stamp_ns`` (ns)."""
    sec, nsec = _stamp(stamp_ns)
    return Clock(clock=Time(sec=sec, nanosec=nsec))


def joint_state(
    stamp_ns: int,
    names: Sequence[str],
    position: Sequence[float],
    velocity: Sequence[float],
    effort: Sequence[float],
    frame_id: str = "",
) -> JointState:
    """sensor_msgs/JointState; every array has one value per name (rad, rad/s, N*m)."""
    sec, nsec = _stamp(stamp_ns)
    nm = _names(names, "name")
    n = len(nm)
    return JointState(
        header=_header(sec, nsec, frame_id), name=nm,
        position=_floats(position, n, "position"),
        velocity=_floats(velocity, n, "velocity"),
        effort=_floats(effort, n, "effort"),
    )


def _pair_state(
    stamp_ns: int, joints: tuple[str, str], position: Pair, velocity: Pair, effort: Pair
) -> JointState:
    sec, nsec = _stamp(stamp_ns)
    return JointState(
        header=_header(sec, nsec, ""), name=list(joints),
        position=_pair_in(position, "position"), velocity=_pair_in(velocity, "velocity"),
        effort=_pair_in(effort, "effort"),
    )


def wheel_states(stamp_ns: int, position: Pair, velocity: Pair, effort: Pair) -> JointState:
    """``/epw/wheel_states``: (right, left) wheel angle (rad), rate (rad/s), torque (N*m)."""
    return _pair_state(stamp_ns, WHEEL_JOINTS, position, velocity, effort)


def motor_states(stamp_ns: int, position: Pair, velocity: Pair, effort: Pair) -> JointState:
    """``/epw/motor_states``: (right, left) rotor angle (rad), Omega (rad/s), Cem (N*m)."""
    return _pair_state(stamp_ns, MOTOR_JOINTS, position, velocity, effort)


def vector3_stamped(
    stamp_ns: int, x: float, y: float, z: float = 0.0, frame_id: str = ""
) -> Vector3Stamped:
    """geometry_msgs/Vector3Stamped (currents in A, voltages in V, sigma in m/s^2)."""
    sec, nsec = _stamp(stamp_ns)
    return Vector3Stamped(
        header=_header(sec, nsec, str(frame_id)),
        vector=Vector3(x=_float(x, "x"), y=_float(y, "y"), z=_float(z, "z")),
    )


def wheel_reference(
    stamp_ns: int, dt_ns: int, p0: Pair, v0: Pair, a0: Pair, p1: Pair, v1: Pair, a1: Pair
) -> JointTrajectory:
    """``/epw/wheel_reference``: the (right, left) reference at ``stamp_ns`` (point 0,
    time_from_start 0) and one sample period ``dt_ns`` later (point 1); positions (rad),
    velocities (rad/s), accelerations (rad/s^2)."""
    sec, nsec = _stamp(stamp_ns)
    dsec, dnsec = _stamp(dt_ns, "dt_ns")
    if dsec == 0 and dnsec == 0:
        raise ContractError("dt_ns", dt_ns, "must be a positive number of nanoseconds")
    return JointTrajectory(
        header=_header(sec, nsec, ""),
        joint_names=list(WHEEL_JOINTS),
        points=[
            JointTrajectoryPoint(
                positions=_pair_in(p0, "p0"), velocities=_pair_in(v0, "v0"),
                accelerations=_pair_in(a0, "a0"), time_from_start=Duration(sec=0, nanosec=0),
            ),
            JointTrajectoryPoint(
                positions=_pair_in(p1, "p1"), velocities=_pair_in(v1, "v1"),
                accelerations=_pair_in(a1, "a1"),
                time_from_start=Duration(sec=dsec, nanosec=dnsec),
            ),
        ],
    )


def float64(value: float) -> Float64:
    """std_msgs/Float64 (a grade tan(psi) or a steering angle in rad of older bags)."""
    return Float64(data=_float(value, "data"))


def steering(stamp_ns: int, delta: float, tag: float = 0.0) -> JointState:
    """``/epw/steering_angle``: JointState ``steering``, position [delta (rad)], effort
    [tag]."""
    sec, nsec = _stamp(stamp_ns)
    return JointState(header=_header(sec, nsec, ""), name=[STEERING_JOINT],
                      position=[_float(delta, "steering_angle")], effort=[_float(tag, "tag")])


def odometry(
    stamp_ns: int, x: float, y: float, yaw: float, v: float, yaw_rate: float
) -> Odometry:
    """nav_msgs/Odometry odom -> base_link: position x, y (m), yaw (rad) as a quaternion
    about z, twist linear.x = v (m/s), angular.z = yaw rate (rad/s); covariances zero."""
    sec, nsec = _stamp(stamp_ns)
    half = 0.5 * _float(yaw, "yaw")
    pose = Pose(position=Point(x=_float(x, "x"), y=_float(y, "y"), z=0.0),
                orientation=Quaternion(z=math.sin(half), w=math.cos(half)))
    return Odometry(
        header=_header(sec, nsec, ODOM_FRAME), child_frame_id=BASE_FRAME,
        pose=PoseWithCovariance(pose=pose),
        twist=TwistWithCovariance(twist=_twist(_float(v, "v"), _float(yaw_rate, "yaw_rate"))),
    )


def twist_stamped(stamp_ns: int, v: float, yaw_rate: float) -> TwistStamped:
    """geometry_msgs/TwistStamped in base_link: linear.x = v (m/s), angular.z (rad/s)."""
    sec, nsec = _stamp(stamp_ns)
    return TwistStamped(
        header=_header(sec, nsec, BASE_FRAME),
        twist=_twist(_float(v, "linear.x"), _float(yaw_rate, "angular.z")),
    )


# --- decoders ---------------------------------------------------------------------------


def _time_ns(t: Any) -> int:
    return t.sec * NS_PER_S + t.nanosec


def stamp_ns_of(msg: Any) -> int:
    """Stamp (ns) of a message with a ``header``, or the time of a rosgraph_msgs/Clock."""
    if isinstance(msg, Clock):
        return _time_ns(msg.clock)
    try:
        return _time_ns(msg.header.stamp)
    except AttributeError:
        raise ContractError("header", type(msg).__name__, "message has no header stamp") from None


def from_clock(msg: Clock) -> int:
    """Simulation time (ns) of a /clock message."""
    return _time_ns(msg.clock)


def _order(names: Sequence[str], expected: tuple[str, str], field: str) -> tuple[int, int]:
    if len(names) == 2:
        if names[0] == expected[0] and names[1] == expected[1]:
            return 0, 1
        if names[0] == expected[1] and names[1] == expected[0]:
            return 1, 0
    raise ContractError(field, list(names), f"joint names must be {list(expected)} (any order)")


def _pair(values: Sequence[float], order: tuple[int, int], field: str) -> Pair:
    if len(values) != 2:
        raise ContractError(field, list(values), f"must have 2 values, has {len(values)}")
    a, b = float(values[order[0]]), float(values[order[1]])
    if a - a != 0.0 or b - b != 0.0:
        raise ContractError(field, [a, b], "must be finite (no NaN or inf)")
    return a, b


def from_joint_state(
    msg: JointState, joints: tuple[str, str] = WHEEL_JOINTS
) -> tuple[int, Pair, Pair, Pair]:
    """``(stamp_ns, position, velocity, effort)``, each ``(right, left)`` by joint name."""
    order = _order(msg.name, joints, "name")
    return (
        stamp_ns_of(msg),
        _pair(msg.position, order, "position"),
        _pair(msg.velocity, order, "velocity"),
        _pair(msg.effort, order, "effort"),
    )


def from_named_arrays(msg: JointState, names: Sequence[str]) -> tuple[float, ...]:
    """A JointState's arrays in the order of ``names`` (any order on the wire): positions,
    then velocities, then efforts; not checked for finiteness (the caller decides)."""
    if sorted(msg.name) != sorted(names):
        raise ContractError("name", list(msg.name), f"joint names must be {list(names)} "
                            "(any order)")
    n = len(names)
    index = [list(msg.name).index(x) for x in names]
    out: list[float] = []
    for field in ("position", "velocity", "effort"):
        values = getattr(msg, field)
        if len(values) != n:
            raise ContractError(field, list(values), f"must have {n} values, has "
                                f"{len(values)}")
        out += [float(values[i]) for i in index]
    return tuple(out)


def from_wheel_states(msg: JointState) -> tuple[int, Pair, Pair, Pair]:
    """``/epw/wheel_states`` -> ``(stamp_ns, (alpha_r, alpha_l), (w_r, w_l), (T_r, T_l))``."""
    return from_joint_state(msg, WHEEL_JOINTS)


def from_motor_states(msg: JointState) -> tuple[int, Pair, Pair, Pair]:
    """``/epw/motor_states`` -> ``(stamp_ns, rotor angles, Omegas, Cems)`` (right, left)."""
    return from_joint_state(msg, MOTOR_JOINTS)


def from_vector3_stamped(msg: Vector3Stamped) -> tuple[int, float, float, float]:
    """``(stamp_ns, x, y, z)``."""
    v = msg.vector
    return stamp_ns_of(msg), _float(v.x, "vector.x"), _float(v.y, "vector.y"), _float(
        v.z, "vector.z"
    )


def from_wheel_reference(
    msg: JointTrajectory,
) -> tuple[int, int, Pair, Pair, Pair, Pair, Pair, Pair]:
    """``/epw/wheel_reference`` -> ``(stamp_ns, dt_ns, p0, v0, a0, p1, v1, a1)``, pairs
    (right, left); ``dt_ns`` = time_from_start of point 1 minus that of point 0."""
    order = _order(msg.joint_names, WHEEL_JOINTS, "joint_names")
    pts = msg.points
    if len(pts) != 2:
        raise ContractError("points", len(pts), "must hold exactly 2 points (now, now + Ts)")
    t0, t1 = _time_ns(pts[0].time_from_start), _time_ns(pts[1].time_from_start)
    if t1 <= t0:
        raise ContractError(
            "points[1].time_from_start", t1, f"must be later than point 0 ({t0} ns)"
        )
    out: list[Pair] = []
    for i, pt in enumerate(pts):
        out.append(_pair(pt.positions, order, f"points[{i}].positions"))
        out.append(_pair(pt.velocities, order, f"points[{i}].velocities"))
        out.append(_pair(pt.accelerations, order, f"points[{i}].accelerations"))
    return (stamp_ns_of(msg), t1 - t0, *out)  # type: ignore[return-value]


def from_float64(msg: Float64, field: str = "data") -> float:
    """The finite value of a std_msgs/Float64."""
    return _float(msg.data, field)


def from_steering(msg: JointState) -> tuple[int, float]:
    """``/epw/steering_angle`` -> ``(stamp_ns, delta (rad))``, positive left."""
    if list(msg.name) != [STEERING_JOINT] or len(msg.position) != 1:
        raise ContractError("name", list(msg.name), f"must be [{STEERING_JOINT!r}] with one "
                            "position")
    return stamp_ns_of(msg), _float(msg.position[0], "steering_angle")


def from_twist_stamped(msg: TwistStamped) -> tuple[int, float, float]:
    """``/epw/cmd_vel`` -> ``(stamp_ns, v (m/s), yaw_rate (rad/s))``."""
    tw = msg.twist
    return (
        stamp_ns_of(msg),
        _float(tw.linear.x, "twist.linear.x"),
        _float(tw.angular.z, "twist.angular.z"),
    )


def from_odometry(msg: Odometry) -> tuple[int, float, float, float, float, float]:
    """``/epw/odom`` -> ``(stamp_ns, x, y, yaw, v, yaw_rate)`` (m, m, rad, m/s, rad/s)."""
    p = msg.pose.pose
    q = p.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    tw = msg.twist.twist
    return stamp_ns_of(msg), p.position.x, p.position.y, yaw, tw.linear.x, tw.angular.z


# --- serialization ----------------------------------------------------------------------


def deserialize(data: bytes, type_name: str) -> Any:
    """The message of ROS type ``type_name`` (``"pkg/msg/Type"``) encoded in ``data``."""
    return deserialize_message(data, message_class(type_name))


@cache
def message_class(type_name: str) -> type:
    """The Python class of ``"pkg/msg/Type"`` (imports ``pkg.msg``)."""
    pkg, ns, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{pkg}.{ns}"), name)
    except (ImportError, AttributeError) as err:
        raise DefinitionError(f"no Python message class for {type_name!r} ({err})") from err
