"""The operator's inputs to the bridge, from any front-end (pure: no rclpy, no sockets).

Three inputs, one check each, the same for the dashboard and Foxglove:

- steering: δ (rad) of a ``std_msgs/Float64`` or of the contract's JointState ``steering``,
  finite, |δ| <= :data:`MAX_DELTA` (the trajectory node limits it further,
  ``steering.delta_max``) -> ``/epw/steering_angle``;
- drive: v (m/s) and ω (rad/s) of a ``geometry_msgs/Twist`` (Foxglove's Teleop panel) or
  TwistStamped, finite, |v| <= :data:`MAX_SPEED`, |ω| <= :data:`MAX_YAW_RATE` (the free-drive
  limits ``freedrive.*`` apply after) -> ``/epw/cmd_vel``;
- stop: the plant's ``/epw/plant/safe_stop``.

Each becomes a :data:`Command` the bridge acts on in its executor thread, through one method
per input (``LiveBridge.steer``, ``drive``, ``safe_stop``), which publishes it signed with
the run's key (the client's own stamp and tag, if any, are not used).

:class:`ClientInputs` keeps the channels Foxglove clients advertised (client publishing) and
decides, per message, whether it is an operator input and which: a channel is accepted only
on an input topic with a schema the bridge reads and encoding ``cdr``, and only from a client
the gate in front of the server let in (:mod:`epw_live.gate`: the origin and token checked
there, the client marked by a secret channel it advertises first) when a gate is required.
Refusals are counted per reason.
"""

from __future__ import annotations

import hmac
import math
import struct
import threading
from collections import Counter
from dataclasses import dataclass
from typing import Any

from epw_live.registry import LiveError
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.errors import ContractError

MAX_DELTA = 1.0  # rad: the slider's range; the trajectory node limits δ further (delta_max)
MAX_SPEED = 5.0  # m/s: |linear.x| accepted; the free-drive limits (v_max) apply after
MAX_YAW_RATE = 5.0  # rad/s: |angular.z| accepted; freedrive.omega_max applies after
Command = tuple[str, Any, str]
"""``("steer", δ, source)``, ``("drive", (v, ω), source)``, ``("stop", done, source)``
(done: None or a callback taking the answer dict; source: who sent it, for the log)."""

GATE_TOPIC = "/_epw_gate/"
"""Prefix of the channel the gate advertises for a client it let in (+ the secret)."""
TWIST = "geometry_msgs/msg/Twist"
FLOAT64 = "std_msgs/msg/Float64"
INPUT_SCHEMAS = {
    c.STEERING_ANGLE: (FLOAT64, c.TOPICS[c.STEERING_ANGLE].type_name),
    c.CMD_VEL: (TWIST, "geometry_msgs/msg/TwistStamped"),
}
"""Topic a client may publish on -> the schemas the bridge reads there."""
_TWIST_LE, _TWIST_BE = struct.Struct("<6d"), struct.Struct(">6d")


def check_steer(delta: Any) -> float:
    """δ (rad) finite and within ±MAX_DELTA; LiveError otherwise."""
    if isinstance(delta, bool) or not isinstance(delta, (int, float)) \
            or not math.isfinite(delta) or abs(delta) > MAX_DELTA:
        raise LiveError(f"steer: delta={delta!r}: must be a finite number in "
                        f"[-{MAX_DELTA}, {MAX_DELTA}] rad")
    return float(delta)


def check_drive(v: Any, w: Any) -> tuple[float, float]:
    """(v m/s, ω rad/s) finite and within ±MAX_SPEED, ±MAX_YAW_RATE; LiveError otherwise."""
    for name, x, lim, unit in (("linear.x", v, MAX_SPEED, "m/s"),
                               ("angular.z", w, MAX_YAW_RATE, "rad/s")):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) \
                or abs(x) > lim:
            raise LiveError(f"drive: {name}={x!r}: must be a finite number in [-{lim:g}, "
                            f"{lim:g}] {unit}")
    return float(v), float(w)


def decode_twist(data: bytes) -> tuple[float, float]:
    """CDR geometry_msgs/Twist -> (linear.x, angular.z); LiveError if it is not one."""
    if len(data) < 52 or data[0] != 0 or data[1] not in (0, 1):
        raise LiveError(f"drive: {len(data)} bytes are not a CDR geometry_msgs/Twist "
                        "(a 4-byte header and 6 float64)")
    vals = (_TWIST_LE if data[1] == 1 else _TWIST_BE).unpack_from(data, 4)
    return vals[0], vals[5]


def decode_input(topic: str, schema: str, data: bytes) -> Command:
    """One client message on an input channel -> its checked command; LiveError if refused."""
    source = "Foxglove"
    try:
        if topic == c.STEERING_ANGLE:
            delta = codec.decode_float64(data, "steering_angle") if schema == FLOAT64 \
                else codec.decode_steering(data)[1]
            return ("steer", check_steer(delta), source)
        if schema == TWIST:
            return ("drive", check_drive(*decode_twist(data)), source)
        _stamp, v, w = codec.decode_twist_stamped(data)
        return ("drive", check_drive(v, w), source)
    except ContractError as err:
        raise LiveError(f"{topic}: {err}") from None


@dataclass(frozen=True)
class InputChannel:
    topic: str
    schema: str


class ClientInputs:
    """Foxglove clients' channels and their authority (thread-safe: the server's threads).

    ``secret``: the gate's per-process secret (None: no gate, every client may publish);
    :meth:`advertise` and :meth:`message` return a refusal text or None / the command."""

    def __init__(self, secret: str | None) -> None:
        self.secret = secret
        self.lock = threading.Lock()
        self.channels: dict[tuple[int, int], InputChannel] = {}
        self.admitted: set[int] = set()
        self.gate_channels: set[tuple[int, int]] = set()
        self.refused: Counter[str] = Counter()
        self.accepted: Counter[str] = Counter()

    def _refuse(self, reason: str, text: str) -> str:
        self.refused[reason] += 1
        return text

    def allowed(self, client: int) -> bool:
        """Whether ``client`` may act (the gate let it in, or there is no gate)."""
        with self.lock:
            return self.secret is None or client in self.admitted

    def advertise(self, client: int, channel: int, topic: str, encoding: str,
                  schema: str) -> str | None:
        """A client advertised ``channel``; the refusal text, or None if it is an input."""
        with self.lock:
            if topic.startswith(GATE_TOPIC):
                if self.secret is not None and hmac.compare_digest(
                        topic[len(GATE_TOPIC):].encode(), self.secret.encode()):
                    self.admitted.add(client)
                    self.gate_channels.add((client, channel))
                    return None
                return self._refuse("gate", f"client {client}: a gate channel with a wrong "
                                    "secret")
            if self.secret is not None and client not in self.admitted:
                return self._refuse("not_admitted", f"client {client}: not let in by the "
                                    f"gate: cannot publish {topic}")
            if topic not in INPUT_SCHEMAS:
                return self._refuse("topic", f"client {client}: {topic} is not an operator "
                                    f"input (allowed: {sorted(INPUT_SCHEMAS)})")
            if schema not in INPUT_SCHEMAS[topic] or encoding != "cdr":
                return self._refuse("schema", f"client {client}: {topic} as {schema!r} "
                                    f"({encoding}): must be one of {INPUT_SCHEMAS[topic]} "
                                    "in cdr")
            self.channels[(client, channel)] = InputChannel(topic, schema)
            return None

    def unadvertise(self, client: int, channel: int) -> None:
        """A channel went (a client unadvertised it or left); the gate's: the client goes."""
        if (client, channel) in self.gate_channels:
            self.forget(client)
            return
        with self.lock:
            self.channels.pop((client, channel), None)

    def message(self, client: int, channel: int, data: bytes) -> Command | str:
        """A client's message: the checked command, or the refusal text."""
        with self.lock:
            ch = self.channels.get((client, channel))
            if ch is None:
                return self._refuse("channel", f"client {client}: channel {channel} is not "
                                    "an accepted input channel")
        try:
            cmd = decode_input(ch.topic, ch.schema, data)
        except LiveError as err:
            with self.lock:
                return self._refuse("value", str(err))
        with self.lock:
            self.accepted[cmd[0]] += 1
        return cmd

    def forget(self, client: int) -> None:
        """A client left: its channels and its admission go."""
        with self.lock:
            self.admitted.discard(client)
            self.gate_channels = {k for k in self.gate_channels if k[0] != client}
            for key in [k for k in self.channels if k[0] == client]:
                del self.channels[key]
