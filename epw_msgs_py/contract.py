"""The topic contract: the single source of truth for every topic of the EPW SIL suite.

Each topic has one frozen :class:`TopicSpec` (name, ROS type, message class, QoS, meaning).
Nodes, the offline simulation, the bag writer and the recorder all take names, types and QoS
from here.  Units are SI; angles in rad; REP-103 axes (x forward, y left, z up, positive yaw
turns left); REP-105 frames ``odom`` -> ``base_link``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from epw_core.validate import is_integer
from epw_msgs_py import msgdefs
from epw_msgs_py.errors import ContractError

# --- joint names and frames -------------------------------------------------------------
RIGHT_WHEEL = "right_wheel"
LEFT_WHEEL = "left_wheel"
RIGHT_MOTOR = "right_motor"
LEFT_MOTOR = "left_motor"
WHEEL_JOINTS: tuple[str, str] = (RIGHT_WHEEL, LEFT_WHEEL)
MOTOR_JOINTS: tuple[str, str] = (RIGHT_MOTOR, LEFT_MOTOR)
RIGHT_CURRENT = "right_motor_current"
LEFT_CURRENT = "left_motor_current"
STATE_JOINTS: tuple[str, str, str, str] = (RIGHT_WHEEL, LEFT_WHEEL, RIGHT_CURRENT, LEFT_CURRENT)
"""Entries of ``/epw/drive/state``: the two wheels, then the two motors' d-q currents."""
STEERING_JOINT = "steering"
"""The one entry of ``/epw/steering_angle``."""
ODOM_FRAME = "odom"
BASE_FRAME = "base_link"

# --- topic names ------------------------------------------------------------------------
CLOCK = "/clock"
WHEEL_STATES = "/epw/wheel_states"
MOTOR_STATES = "/epw/motor_states"
RIGHT_MOTOR_CURRENT = "/epw/right_motor/current"
LEFT_MOTOR_CURRENT = "/epw/left_motor/current"
RIGHT_MOTOR_VOLTAGE = "/epw/right_motor/voltage"
LEFT_MOTOR_VOLTAGE = "/epw/left_motor/voltage"
DRIVE_STATE = "/epw/drive/state"
DRIVE_COMMAND = "/epw/drive/cmd_voltage"
WHEEL_REFERENCE = "/epw/wheel_reference"
STEERING_ANGLE = "/epw/steering_angle"
STEERING_STATE = "/epw/steering_state"
ODOM = "/epw/odom"
CMD_VEL = "/epw/cmd_vel"
SLIDING_SURFACE = "/epw/sliding_surface"
GRADE = "/epw/grade"

COMMAND_TOPICS = frozenset({DRIVE_COMMAND})

PROTOCOL = "epw_drive/3"
"""Version of the drive protocol (``/epw/drive/state`` in, ``/epw/drive/cmd_voltage`` out),
carried in the ``header.frame_id`` of both messages (JointState has no frame of its own); a
plant refuses commands of another version, a controller states of another version.  In
version 3 the state carries the plant's tag (``epw_msgs_py.auth``) in its effort, beside the
wheels' torques; the motors' Cem are on ``/epw/motor_states``."""
CONTROL_TOPICS = frozenset({CLOCK, DRIVE_STATE, DRIVE_COMMAND, WHEEL_REFERENCE})
"""Per-sample topics published every sample: those the SIL's nodes act on, and ``/clock`` for
tools under ``use_sim_time`` (no SIL node acts on it: it cannot carry a tag; the reference
node takes its time from the drive state).  The other per-sample topics are views for people
and tools: a node records every sample of them in its bag part and publishes them only while
something subscribes (``epw_nodekit.views``)."""
SIL_NODES = frozenset({"epw_plant", "epw_trajectory", "epw_controller"})
"""The SIL's own node names: the only peers a start-up handshake waits for."""
COMMANDER = "epw_controller"
"""Node name the plant obeys by default (its parameter ``commander``)."""

# --- services of the plant (std_srvs/srv/Trigger) ---------------------------------------
RELEASE_BRAKE = "/epw/plant/release_brake"
"""Release the parking brake and resume after a safe stop (refused until the chair is held
and its commander is back)."""
SAFE_STOP = "/epw/plant/safe_stop"
"""Stop the chair now: active short circuit, then the parking brake (an operator stop)."""

DATA_DEPTH = 1000
"""KEEP_LAST depth of every topic: 1 s of samples at 1 kHz, so a recorder loses nothing."""

# rmw's RMW_DURATION_INFINITE as rosbag2 stores it ({sec, nsec} of INT64_MAX ns).
INFINITE_NS = 2**63 - 1
_INFINITE = {"sec": INFINITE_NS // 10**9, "nsec": INFINITE_NS % 10**9}


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract.

    ``qos`` builds a fresh :class:`rclpy.qos.QoSProfile` on every access (profiles are
    mutable, the spec is not).
    """

    name: str
    type_name: str
    msg_class: type
    meaning: str
    depth: int = DATA_DEPTH
    reliability: str = "reliable"
    # Transient local: a reader matched only after a sample was written still gets it.  DDS
    # matches a writer and a reader from each side separately; a volatile reader that learns
    # of the writer after the first sample went out never gets that sample, and in lockstep
    # one lost sample 0 stalls the run (or a recorder misses it).  Operator inputs
    # (steering, cmd_vel) stay volatile: a node that comes up late must not act on old
    # commands.
    durability: str = "transient_local"

    @property
    def qos(self) -> QoSProfile:
        """The publishers' and subscribers' QoS profile."""
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy[self.reliability.upper()],
            durability=DurabilityPolicy[self.durability.upper()],
        )

    @property
    def offered_qos_profiles(self) -> list[dict[str, Any]]:
        """The QoS in rosbag2's ``offered_qos_profiles`` form (see :func:`offered_qos_profiles`)."""
        return offered_qos_profiles(self.qos)

    @property
    def type_hash(self) -> str:
        """RIHS01 hash of the message type from the installed type description."""
        return msgdefs.type_hash(self.type_name)


def _spec(name: str, type_name: str, msg_class: type, meaning: str, **qos: Any) -> TopicSpec:
    return TopicSpec(name=name, type_name=type_name, msg_class=msg_class, meaning=meaning,
                     **qos)


_V3S = "geometry_msgs/msg/Vector3Stamped"
TOPICS: dict[str, TopicSpec] = {
    s.name: s
    for s in (
        _spec(CLOCK, "rosgraph_msgs/msg/Clock", Clock, "simulation time, published by the plant"),
        _spec(
            WHEEL_STATES, "sensor_msgs/msg/JointState", JointState,
            "names right_wheel, left_wheel; position = wheel angle alpha (rad), "
            "velocity (rad/s), effort = torque on the wheel (N*m)",
        ),
        _spec(
            MOTOR_STATES, "sensor_msgs/msg/JointState", JointState,
            "names right_motor, left_motor; position = rotor angle (rad), "
            "velocity = Omega (rad/s), effort = Cem (N*m)",
        ),
        _spec(RIGHT_MOTOR_CURRENT, _V3S, Vector3Stamped, "right motor x = Id, y = Iq (A)"),
        _spec(LEFT_MOTOR_CURRENT, _V3S, Vector3Stamped, "left motor x = Id, y = Iq (A)"),
        _spec(
            RIGHT_MOTOR_VOLTAGE, _V3S, Vector3Stamped,
            "right motor applied x = Vd, y = Vq, z = |V| (V)",
        ),
        _spec(
            LEFT_MOTOR_VOLTAGE, _V3S, Vector3Stamped,
            "left motor applied x = Vd, y = Vq, z = |V| (V)",
        ),
        _spec(
            DRIVE_STATE, "sensor_msgs/msg/JointState", JointState,
            "the controller's one input from the plant per sample, header.frame_id = "
            "PROTOCOL; names right_wheel, left_wheel, right_motor_current, "
            "left_motor_current; wheels: position = wheel angle alpha (rad), velocity "
            "(rad/s), effort = torque on the wheel (N*m); currents: position = i_d (A), "
            "velocity = i_q (A), effort = the plant's tag (right; epw_msgs_py.auth, 0 when "
            "inputs are not authenticated) and 0 (left)",
        ),
        _spec(
            DRIVE_COMMAND, "sensor_msgs/msg/JointState", JointState,
            "the commander's one output per sample, header.frame_id = PROTOCOL, stamped "
            "like the state it answers; names right_motor, left_motor; position = v_d (V), "
            "velocity = v_q (V), effort = the commander's tag of each motor "
            "(epw_msgs_py.auth; 0 when commands are not authenticated)",
        ),
        _spec(
            WHEEL_REFERENCE, "trajectory_msgs/msg/JointTrajectory", JointTrajectory,
            "joints right_wheel, left_wheel; point 0 (time_from_start 0): positions (rad), "
            "velocities (rad/s), accelerations (rad/s^2) of the reference at the header stamp; "
            "point 1 (time_from_start = Ts): the same one sample period ahead; point 0's "
            "effort = [the reference node's tag] (epw_msgs_py.auth; 0 when inputs are not "
            "authenticated)",
        ),
        _spec(
            STEERING_ANGLE, "sensor_msgs/msg/JointState", JointState,
            "operator steering input: name [steering]; position = [steering angle delta "
            "(rad), positive turns left (REP-103)]; effort = [the front-end's tag] "
            "(epw_msgs_py.auth; 0 or empty when inputs are not authenticated); header.stamp "
            "= the sender's clock (UTC), signed, strictly increasing (older bags: "
            "std_msgs/Float64, the angle alone)",
            durability="volatile",
        ),
        _spec(
            STEERING_STATE, _V3S, Vector3Stamped,
            "trajectory node's steering state: x = delta command taken (rad), y = shaped "
            "delta applied (rad), z = delta rate (rad/s)",
        ),
        _spec(
            ODOM, "nav_msgs/msg/Odometry", Odometry,
            "odom -> base_link; pose x, y (m), yaw (quaternion); twist linear.x = v (m/s), "
            "angular.z = yaw rate (rad/s)",
        ),
        _spec(
            CMD_VEL, "geometry_msgs/msg/TwistStamped", TwistStamped,
            "free-driving command: linear.x (m/s), angular.z (rad/s); angular.x = the "
            "front-end's tag (epw_msgs_py.auth; 0 when inputs are not authenticated); "
            "header.stamp: signed, the sender's clock (UTC) and strictly increasing, else "
            "simulated time or 0 for now",
            durability="volatile",
        ),
        _spec(
            SLIDING_SURFACE, _V3S, Vector3Stamped,
            "x = sigma right, y = sigma left (m/s^2), z = unused 0",
        ),
        _spec(
            GRADE, _V3S, Vector3Stamped,
            "road grade published by the plant: x = tan(psi) (dimensionless, 0.1 = 10 %), "
            "y = psi (rad), z = unused 0; stamped so a recorder logs it at its sample",
        ),
    )
}


PLANT_STATS = "/epw/plant/stats"
PLANT_STATS_NAMES = ("late_commands", "missed_commands", "overrun_steps", "steps")
RECORDER_PROGRESS = "/epw/recorder/progress"
DIAGNOSTICS = "/diagnostics"
DIAGNOSTICS_DEPTH = 100
AUXILIARY_TOPICS: dict[str, TopicSpec] = {
    s.name: s
    for s in (
        _spec(
            PLANT_STATS, "sensor_msgs/msg/JointState", JointState,
            "plant timing counters: names late_commands, missed_commands, overrun_steps, "
            "steps; position = count since the start (real-time mode; zeros in lockstep)",
        ),
        _spec(
            RECORDER_PROGRESS, _V3S, Vector3Stamped,
            "header.stamp = latest /clock a recorder has written; x = the recorder's tag "
            "(epw_msgs_py.auth; 0 when inputs are not authenticated), y = z = 0; a lockstep "
            "plant stays within its recorder_window of it so no queue overflows",
        ),
        _spec(
            DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", DiagnosticArray,
            "every node's health a few times a second (wall clock): one DiagnosticStatus per "
            "node, level OK/WARN/ERROR, key/value counters (refused, late, missed, clamped "
            "commands; drive state, brake)", depth=DIAGNOSTICS_DEPTH, durability="volatile",
        ),
    )
}
"""Topics beside the data contract: the plant's timing counters and recorder flow control."""

SCENE_CHAIR = "/epw/scene/chair"
SCENE_REFERENCE = "/epw/scene/reference"
SCENE_DEPTH = 100
_MARKERS = "visualization_msgs/msg/MarkerArray"
SCENE_TOPICS: dict[str, TopicSpec] = {
    s.name: s
    for s in (
        _spec(
            SCENE_CHAIR, _MARKERS, MarkerArray,
            "the 3D scene from the plant, ~30 Hz of simulated time, frame odom: ns chair "
            "(0 body, 1 right wheel, 2 left wheel, sized from Table 1) and ns path (the "
            "chair's path, LINE_STRIP); epw_plant.scene", depth=SCENE_DEPTH,
        ),
        _spec(
            SCENE_REFERENCE, _MARKERS, MarkerArray,
            "the 3D scene from the reference node, ~30 Hz of simulated time, frame odom: ns "
            "reference (the reference path, LINE_STRIP); epw_plant.scene", depth=SCENE_DEPTH,
        ),
    )
}
"""Views for 3D viewers (Foxglove's 3D panel, RViz): published while subscribed, always in the
bag; not per sample."""


def topic(name: str) -> TopicSpec:
    """The spec of topic ``name``; ContractError if it is not part of the contract."""
    try:
        if name in TOPICS:
            return TOPICS[name]
        return AUXILIARY_TOPICS[name] if name in AUXILIARY_TOPICS else SCENE_TOPICS[name]
    except KeyError:
        known = sorted(TOPICS)
        raise ContractError("topic", name, f"not a contract topic (known: {known})") from None


# --- QoS in rosbag2's representation ----------------------------------------------------
def _duration(d: Duration | int, infinite_if_zero: bool) -> dict[str, int]:
    ns = d if isinstance(d, int) else d.nanoseconds
    if ns == 0 and infinite_if_zero or ns >= INFINITE_NS:
        return dict(_INFINITE)
    return {"sec": ns // 10**9, "nsec": ns % 10**9}


def _policy_name(policy: object, default: str) -> str:
    name = getattr(policy, "name", None) or str(policy)
    name = name.lower()
    return default if name == "system_default" else name


def offered_qos_profiles(
    qos: QoSProfile | Iterable[QoSProfile] | Sequence[Mapping[str, Any]],
) -> list[dict[str, Any]]:
    """``offered_qos_profiles`` as rosbag2 Jazzy writes it (metadata v9): a list of maps with
    ``history, depth, reliability, durability, deadline{sec,nsec}, lifespan,
    liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions``; policies as
    lower-case names (``keep_last``, ``reliable``, ``volatile``, ``automatic``).

    Policies and durations left at their defaults are written the way rmw reports an offered
    profile to the recorder: durations 0 ("default") as infinite ({9223372036, 854775807}),
    liveliness ``automatic``.  Maps (already in bag form) are validated and passed through.
    """
    if isinstance(qos, QoSProfile):
        items: list[Any] = [qos]
    else:
        items = list(qos)
    out: list[dict[str, Any]] = []
    for q in items:
        if isinstance(q, Mapping):
            out.append(_validated_profile(q))
            continue
        if not isinstance(q, QoSProfile):
            raise ContractError("qos_profiles", q, "must be QoSProfile or rosbag2 profile maps")
        out.append({
            "history": _policy_name(q.history, "keep_last"),
            "depth": int(q.depth),
            "reliability": _policy_name(q.reliability, "reliable"),
            "durability": _policy_name(q.durability, "volatile"),
            "deadline": _duration(q.deadline, True),
            "lifespan": _duration(q.lifespan, True),
            "liveliness": _policy_name(q.liveliness, "automatic"),
            "liveliness_lease_duration": _duration(q.liveliness_lease_duration, True),
            "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
        })
    return out


_PROFILE_KEYS = (
    "history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
    "liveliness_lease_duration", "avoid_ros_namespace_conventions",
)
# Integer policy values of metadata versions < 9 (rmw enum order).
_OLD_ENUMS = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
    "liveliness": (
        "system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
        "best_available",
    ),
}


def _validated_profile(q: Mapping[str, Any]) -> dict[str, Any]:
    missing = [k for k in _PROFILE_KEYS if k not in q]
    if missing:
        raise ContractError("qos_profiles", dict(q), f"profile map lacks keys {missing}")
    return normalize_profile(q)


# rosbag2 Jazzy reads the "infinite" durations rmw reported before RMW_DURATION_INFINITE
# existed (Foxy bags: Cyclone 0x7FFFFFFFFFFFFFFF ns, Fast DDS {0x7FFFFFFF, 0xFFFFFFFF}, Connext
# {0x7FFFFFFF, 0x7FFFFFFF}) as RMW_DURATION_INFINITE {9223372036, 854775807}, comparing total
# nanoseconds saturated at INT64_MAX: ros2/rosbag2 jazzy 64717ee,
# rosbag2_storage/src/rosbag2_storage/qos.cpp convert<rmw_time_t>::decode; ros2/rmw jazzy,
# rmw/include/rmw/time.h and rmw/src/time.c (rmw_time_equal, rmw_time_total_nsec).
_FOXY_INFINITE_NS = frozenset({
    INFINITE_NS, 0x7FFFFFFF * 10**9 + 0xFFFFFFFF, 0x7FFFFFFF * 10**9 + 0x7FFFFFFF,
})


def _jazzy_duration(d: Any) -> Any:
    """``{sec, nsec}`` as rosbag2 Jazzy reads it (a Foxy infinity becomes Jazzy's)."""
    if not isinstance(d, Mapping):
        return d
    sec, nsec = d.get("sec"), d.get("nsec")
    if not (is_integer(sec) and is_integer(nsec)) or sec < 0 or nsec < 0:
        return d
    if sec > INFINITE_NS // 10**9 or nsec > INFINITE_NS - sec * 10**9:
        total = INFINITE_NS  # (rmw_time_total_nsec saturates)
    else:
        total = sec * 10**9 + nsec
    return dict(_INFINITE) if total in _FOXY_INFINITE_NS else d


def normalize_profile(q: Mapping[str, Any]) -> dict[str, Any]:
    """A profile map from any metadata version as rosbag2 Jazzy reads it: policies as v9
    names (ints of v4..v8 mapped by rmw's enum order), Foxy-era infinite durations as
    Jazzy's; unknown keys are kept."""
    out = dict(q)
    for key, names in _OLD_ENUMS.items():
        v = out.get(key)
        if is_integer(v):
            out[key] = names[v] if 0 <= v < len(names) else "unknown"
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        if key in out:
            out[key] = _jazzy_duration(out[key])
    return out


def qos_from_profile(q: Mapping[str, Any]) -> QoSProfile:
    """An rclpy QoSProfile from one rosbag2 profile map (e.g. to replay a recorded topic)."""
    p = normalize_profile(q)

    def dur(key: str) -> Duration:
        d = p.get(key) or {}
        ns = int(d.get("sec", 0)) * 10**9 + int(d.get("nsec", 0))
        return Duration(nanoseconds=0 if ns >= INFINITE_NS else ns)

    def pol(enum: Any, key: str, default: str) -> Any:
        name = str(p.get(key, default)).upper()
        return enum[name] if name in enum.__members__ and name != "UNKNOWN" else enum[default]

    history = pol(HistoryPolicy, "history", "KEEP_LAST")
    depth = int(p.get("depth", 0)) or DATA_DEPTH
    return QoSProfile(
        history=history,
        depth=depth,
        reliability=pol(ReliabilityPolicy, "reliability", "RELIABLE"),
        durability=pol(DurabilityPolicy, "durability", "VOLATILE"),
        deadline=dur("deadline"),
        lifespan=dur("lifespan"),
        liveliness=pol(LivelinessPolicy, "liveliness", "AUTOMATIC"),
        liveliness_lease_duration=dur("liveliness_lease_duration"),
        avoid_ros_namespace_conventions=bool(p.get("avoid_ros_namespace_conventions", False)),
    )
