"""``epw-live``: the live bridge, a Foxglove WebSocket server and the browser dashboard.

    python -m epw_live [--host 127.0.0.1] [--port 8765] [--http-port 8080]
        [--no-foxglove] [--no-dashboard] [--read-only] [--allow-network] [--token-file F]
        [--allow-origin ORIGIN ...] [--wheel-radius M] [--key-file F] [--domain-id N]

Attaches to whatever runs on ``ROS_DOMAIN_ID`` (a SIL, ``epw-replay``), localhost discovery
unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise.  Serves every contract topic, the
plant's stats, ``/diagnostics`` and the 3D scene (:mod:`.registry`) over the Foxglove WebSocket
protocol (foxglove-sdk: schema ``ros2msg``, message encoding ``cdr``: the subscriptions' raw bytes,
log time = the message's header stamp, simulated time) on ``ws://HOST:PORT``; and the page on
``http://HOST:HTTP_PORT`` (:mod:`.web`), its frames built at 30 Hz (:mod:`.decimate`,
:mod:`.frame`).  The page's steering goes to ``/epw/steering_angle`` (contract QoS), its stop
to the plant's ``/epw/plant/safe_stop`` (std_srvs/Trigger).

Operating from Foxglove: the server offers client publishing on ``/epw/steering_angle``
(std_msgs/Float64, or the contract's JointState) and ``/epw/cmd_vel`` (geometry_msgs/Twist,
as Foxglove's Teleop panel sends it, or TwistStamped; free-drive mode) and the service
``/epw/plant/safe_stop`` (std_srvs/srv/Trigger).  Every front-end's input goes through the
same check (:mod:`.inputs`) and the same method of :class:`LiveBridge` (``steer``,
``drive``, ``safe_stop``), which publishes the contract's messages signed with the run's key
(``epw_msgs_py.auth``; ``--key-file F`` or ``EPW_COMMAND_KEY``, which ``epw-sil --live``
gives it) and stamped with the bridge's wall clock; without a key they go out untagged (a
SIL with a key refuses them).  The server then listens on a loopback port of its own behind
:mod:`.gate` on ``HOST:PORT``, which refuses other origins and, with a token, clients
without it; ``--read-only``: no inputs, no gate.  A host other than loopback needs
``--allow-network`` and a token (``EPW_LIVE_TOKEN`` or ``--token-file``), which the
dashboard then asks for too; the bridge prints what it exposes.

Off the critical path: the bridge publishes nothing on its own (a run with it records the
same bag); it subscribes best effort and volatile, so no writer waits for its
acknowledgements or keeps history for it; it subscribes to a topic only while someone
watches it (a Foxglove client subscribed to its channel, or a page connected): an idle bridge
costs the SIL nothing but discovery; callbacks only store the bytes (or hand them to the
Foxglove server, in Rust).  The per-sample topics besides the drive protocol's
(``contract.CONTROL_TOPICS``: ``/clock``, ``/epw/drive/state``, ``/epw/drive/cmd_voltage``,
the reference) are views: their node sends them only while something subscribes, looked up
every 100 samples (``epw_nodekit.views``), so the page's wheel states, currents and
voltages start flowing up to 0.1 s of simulated time after it connects, and a watched view
costs its node one DDS write a sample.  With ``--idle-priority`` (what ``epw-sil --live`` gives in
lockstep) every thread runs at SCHED_IDLE.  Prints ``live: ...`` lines with the URLs once it
serves; exit 0 on SIGINT/SIGTERM, 2 on a bad option or a port in use.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

from epw_live.decimate import RATE_HZ, Backlog, Latest, RtfMeter
from epw_live.frame import FrameBuilder
from epw_live.inputs import ClientInputs, Command
from epw_live.registry import LiveError, LiveTopic, registry
from epw_live.web import DashboardServer, Hub
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, CommandAuth, SenderClock, auth_from
from epw_msgs_py.errors import ContractError

if TYPE_CHECKING:
    from foxglove.websocket import ServerListener

NODE_NAME = "epw_live"
DASHBOARD_TOPICS = (c.CLOCK, c.WHEEL_STATES, c.WHEEL_REFERENCE, c.RIGHT_MOTOR_VOLTAGE,
                    c.LEFT_MOTOR_VOLTAGE, c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT, c.ODOM,
                    c.STEERING_STATE, c.GRADE, c.PLANT_STATS, c.DIAGNOSTICS)
"""What the page shows (a subset of the served topics)."""
RING = 128  # recent references and wheel states kept (the reference runs `lead` = 25 ahead)


def served() -> dict[str, LiveTopic]:
    """Every contract topic, the plant's stats, ``/diagnostics`` and the 3D scene's markers,
    with their schemas."""
    names = [*c.TOPICS, c.PLANT_STATS, c.DIAGNOSTICS, *c.SCENE_TOPICS]
    return registry((n, c.topic(n).type_name) for n in names)


def watch_qos(name: str) -> Any:
    """A watcher's QoS: best effort, volatile, the contract's depth (compatible with every
    contract writer; a writer neither waits for nor resends to this reader)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    q = c.topic(name).qos
    q.reliability = ReliabilityPolicy.BEST_EFFORT
    q.durability = DurabilityPolicy.VOLATILE
    return q


def finite(x: Any) -> Any:
    """``x`` with every NaN or infinity replaced by None (JSON has neither)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    return x


class Watchers:
    """Who watches which topic, from other threads (the Foxglove server's, the page's)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.foxglove: dict[str, int] = {}  # topic -> subscribed clients

    def subscribed(self, topic: str, delta: int) -> None:
        with self.lock:
            n = self.foxglove.get(topic, 0) + delta
            if n > 0:
                self.foxglove[topic] = n
            else:
                self.foxglove.pop(topic, None)

    def foxglove_topics(self) -> set[str]:
        with self.lock:
            return set(self.foxglove)


class _FoxgloveListener:
    """foxglove-sdk's ServerListener: counts the subscriptions per topic; with ``inputs``,
    takes the operator inputs clients publish (checked there) and hands them to ``act``."""

    def __init__(self, watchers: Watchers, inputs: ClientInputs | None = None,
                 act: Any = None, log: Any = None) -> None:
        self.watchers = watchers
        self.inputs = inputs
        self.act = act
        self.log = log

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.watchers.subscribed(channel.topic, +1)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.watchers.subscribed(channel.topic, -1)

    def _refused(self, text: str) -> None:
        if self.log is not None:
            self.log.warning(f"foxglove input refused: {text}", throttle_duration_sec=2.0)

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        if self.inputs is None:
            return
        why = self.inputs.advertise(client.id, channel.id, channel.topic, channel.encoding,
                                    channel.schema_name)
        if why is not None:
            self._refused(why)
        elif self.log is not None and not channel.topic.startswith("/_epw_gate/"):
            self.log.info(f"foxglove client {client.id} publishes {channel.topic} "
                          f"({channel.schema_name})")

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        if self.inputs is not None:
            self.inputs.unadvertise(client.id, client_channel_id)

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        if self.inputs is None or self.act is None:
            return
        got = self.inputs.message(client.id, client_channel_id, bytes(data))
        if isinstance(got, str):
            self._refused(got)
        else:
            self.act(got)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="epw-live", description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--host", default="127.0.0.1",
                    help="address to listen on (default loopback; another one, such as "
                         "0.0.0.0, needs --allow-network and a token: see docs/live.md)")
    ap.add_argument("--allow-network", action="store_true",
                    help="allow a --host other than loopback (with a token)")
    ap.add_argument("--token-file", type=argparse.FileType("r"), metavar="FILE",
                    help="the token clients must give (default: $EPW_LIVE_TOKEN; none on "
                         "loopback): Foxglove ws://HOST:PORT/?token=..., the dashboard "
                         "http://HOST:HTTP_PORT/?token=...")
    ap.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                    help="also let in browser pages of ORIGIN (scheme://host[:port]; the "
                         "Foxglove web app's is always allowed)")
    ap.add_argument("--read-only", action="store_true",
                    help="no operator inputs from Foxglove (no client publishing, no "
                         "services, no gate)")
    ap.add_argument("--port", type=int, default=8765, help="Foxglove WebSocket port (0: any)")
    ap.add_argument("--http-port", type=int, default=8080, help="dashboard port (0: any)")
    ap.add_argument("--no-foxglove", action="store_true", help="no Foxglove server")
    ap.add_argument("--no-dashboard", action="store_true", help="no dashboard")
    ap.add_argument("--wheel-radius", type=float, metavar="M",
                    help="wheel radius for the errors in mm (default: measured from the "
                         "odometry and wheel speeds)")
    ap.add_argument("--key-file", metavar="F", help="the run's key to sign the operator "
                    "inputs with (the file epw-sil prints; default: $EPW_COMMAND_KEY)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: the environment's)")
    ap.add_argument("--idle-priority", action="store_true",
                    help="run every thread at SCHED_IDLE (on CPU the SIL leaves)")
    ap.add_argument("--cpu-affinity", default="", metavar="CPUS",
                    help="comma-separated CPUs for every thread")
    args = ap.parse_args(argv)
    for name in ("port", "http_port"):
        v = getattr(args, name)
        if not 0 <= v <= 65535:
            ap.error(f"--{name.replace('_', '-')} {v}: must be 0 to 65535")
    if args.wheel_radius is not None and not (math.isfinite(args.wheel_radius)
                                              and args.wheel_radius > 0):
        ap.error(f"--wheel-radius {args.wheel_radius}: must be a finite number > 0 (m)")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        ap.error(f"--domain-id {args.domain_id}: must be 0 to 232")
    if args.no_foxglove and args.no_dashboard:
        ap.error("--no-foxglove and --no-dashboard: nothing left to serve")
    token = os.environ.get("EPW_LIVE_TOKEN") or None
    if args.token_file is not None:
        token = args.token_file.read().strip() or None
        args.token_file.close()
        if token is None:
            ap.error("--token-file: the file is empty")
    if token is not None and len(token) < 16:
        ap.error(f"the token has {len(token)} characters: must have at least 16 "
                 "(e.g. python -c 'import secrets; print(secrets.token_urlsafe())')")
    args.token = token
    try:
        args.auth = auth_from(args.key_file)
    except ContractError as err:
        ap.error(f"--key-file/{KEY_ENV}: {err}")
    if not is_loopback(args.host) and not (args.allow_network and token):
        ap.error(f"--host {args.host}: not a loopback address; opening the bridge to a network "
                 "needs --allow-network and a token (EPW_LIVE_TOKEN or --token-file)")
    return args


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) is a loopback address only."""
    import ipaddress
    import socket

    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


class LiveBridge:
    """The node, its subscriptions (made and dropped as watchers come and go), the Foxglove
    channels, the 30 Hz tick and the page's commands.  Everything ROS runs in the executor
    thread; the servers' threads only set :class:`Watchers` and queue commands."""

    def __init__(self, node: Any, topics: dict[str, LiveTopic], *, foxglove: bool,
                 hub: Hub | None, wheel_radius: float | None,
                 auth: CommandAuth | None = None) -> None:
        from std_srvs.srv import Trigger

        self.node = node
        self.topics = topics
        self.hub = hub
        self.watchers = Watchers()
        self.channels: dict[str, Any] = {}
        if foxglove:
            import foxglove as fg

            for t in topics.values():
                schema = fg.Schema(name=t.schema_name, encoding=t.schema_encoding,
                                   data=t.schema_text.encode())
                self.channels[t.name] = fg.Channel(t.name, schema=schema,
                                                   message_encoding="cdr")
        self.subs: dict[str, Any] = {}
        self.latest = Latest()
        self.references: deque[bytes] = deque(maxlen=RING)
        self.states: deque[bytes] = deque(maxlen=RING)
        self.diagnostics = Backlog()
        self.frames = FrameBuilder(wheel_radius)
        self.rtf = RtfMeter()
        self.commands: queue.SimpleQueue[Command] = queue.SimpleQueue()
        self.stop_status: dict[str, Any] | None = None
        self.steer_sent: float | None = None
        self.now_ns = 0  # newest stamp seen: the log time of unstamped messages
        self.auth = auth  # the run's key: the operator inputs go out signed
        self._stamp = SenderClock()
        spec = c.TOPICS[c.STEERING_ANGLE]
        self._steer = node.create_publisher(spec.msg_class, spec.name, spec.qos)
        spec = c.TOPICS[c.CMD_VEL]
        self._cmd_vel = node.create_publisher(spec.msg_class, spec.name, spec.qos)
        self._stop = node.create_client(Trigger, c.SAFE_STOP)
        self._trigger = Trigger
        node.create_timer(1.0 / RATE_HZ, self.tick)

    # --- subscriptions -------------------------------------------------------------------------
    def wanted(self) -> set[str]:
        out = self.watchers.foxglove_topics() & set(self.topics)
        if self.hub is not None and self.hub.clients:
            out |= set(DASHBOARD_TOPICS)
        return out

    def reconcile(self) -> None:
        want = self.wanted()
        if want == set(self.subs):
            return
        for name in list(self.subs):
            if name not in want:
                self.node.destroy_subscription(self.subs.pop(name))
        for name in sorted(want - set(self.subs)):
            spec = c.topic(name)
            self.subs[name] = self.node.create_subscription(
                spec.msg_class, name, self._callback(name), watch_qos(name), raw=True)
        self.node.get_logger().info(
            f"watching {len(self.subs)} topics: {', '.join(sorted(self.subs)) or 'none'}")

    def _callback(self, name: str) -> Any:
        """The per-message path: store, and hand the bytes to Foxglove when watched."""
        channel = self.channels.get(name)
        log = channel.log if channel is not None else None
        dashboard = name in DASHBOARD_TOPICS
        put = self.latest.put
        refs = self.references.append
        states = self.states.append
        diag = self.diagnostics.put
        stamped = name not in (c.STEERING_ANGLE, c.CMD_VEL)  # (a sender's clock)
        is_ref, is_diag = name == c.WHEEL_REFERENCE, name == c.DIAGNOSTICS
        is_ws = name == c.WHEEL_STATES

        def on_message(data: bytes) -> None:
            t = self.now_ns
            if stamped:
                try:
                    t = codec.stamp_ns(data)
                except codec.CdrError:
                    pass
                else:
                    if t > self.now_ns and not is_diag:
                        self.now_ns = t
            if log is not None and channel is not None and channel.has_sinks():
                log(data, log_time=max(t, 0))
            if dashboard:
                if is_ref:
                    refs(data)
                elif is_ws:
                    states(data)
                elif is_diag:
                    diag(data)
                put(name, data)
        return on_message

    # --- the 30 Hz tick ------------------------------------------------------------------------
    def tick(self) -> None:
        """Subscriptions, commands, one frame; an error is logged, never ends the bridge."""
        try:
            self._tick()
        except Exception as err:  # (a frame must not take the bridge down with it)
            self.node.get_logger().warning(f"tick: {type(err).__name__}: {err}",
                                           throttle_duration_sec=5.0)

    def _tick(self) -> None:
        self.reconcile()
        while True:
            try:
                kind, value, source = self.commands.get_nowait()
            except queue.Empty:
                break
            self._act(kind, value, source)
        if self.hub is None or not self.hub.clients:
            return
        changed = self.latest.take()
        changed.pop(c.DIAGNOSTICS, None)
        frame = self.frames.update(changed, self.references, self.diagnostics.drain(),
                                   self.states)
        if frame["t"] is not None:
            frame["rtf"] = self.rtf.feed(time.monotonic(), frame["t"])
        frame["wall"] = time.time()
        frame["stop"] = self.stop_status
        frame["steer_sent"] = self.steer_sent
        self.hub.publish(json.dumps(finite(frame), allow_nan=False, default=str))

    def _act(self, kind: str, value: Any, source: str) -> None:
        if kind == "steer":
            self.steer(value, source)
        elif kind == "drive":
            self.drive(value[0], value[1], source)
        elif kind == "stop":
            self.safe_stop(value, source)

    # --- the operator inputs: one method each, whatever the front-end ---------------------
    def steer(self, delta: float, source: str = "") -> None:
        """Publish a checked steering angle (rad) on ``/epw/steering_angle``, signed."""
        self._steer.publish(codec.steering(self._stamp(), float(delta), self.auth))
        if self.steer_sent is None or abs(delta - self.steer_sent) > 1e-9:
            self.node.get_logger().info(f"steering from {source or 'an operator'}: "
                                        f"{delta:+.3f} rad", throttle_duration_sec=1.0)
        self.steer_sent = delta

    def drive(self, v: float, w: float, source: str = "") -> None:
        """Publish a checked velocity command on ``/epw/cmd_vel``: signed (stamped with the
        bridge's wall clock), or without a key stamped 0 ("now")."""
        stamp = 0 if self.auth is None else self._stamp()
        self._cmd_vel.publish(codec.cmd_vel(stamp, v, w, self.auth))
        self.node.get_logger().info(f"cmd_vel from {source or 'an operator'}: v={v:+.3f} m/s, "
                                    f"w={w:+.3f} rad/s", throttle_duration_sec=1.0)

    def safe_stop(self, done: Any = None, source: str = "") -> None:
        """Call the plant's safe stop; ``done(answer)`` (if given) gets the answer dict that
        the page shows too (``state`` unavailable / answered / failed)."""
        self.node.get_logger().warning(f"safe stop requested from {source or 'an operator'}")

        def answer(status: dict[str, Any]) -> None:
            self.stop_status = status
            if done is not None:
                done(status)
        if not self._stop.service_is_ready():
            answer({"state": "unavailable",
                    "message": f"{c.SAFE_STOP} is not offered (no plant?)"})
            return
        self.stop_status = {"state": "requested", "message": ""}
        future = self._stop.call_async(self._trigger.Request())

        def finished(f: Any) -> None:
            try:
                r = f.result()
                answer({"state": "answered", "success": bool(r.success), "message": r.message})
            except Exception as err:  # (the plant went away before answering)
                answer({"state": "failed", "message": str(err)})
        future.add_done_callback(finished)


def main(argv: Sequence[str] | None = None) -> int:
    """``epw-live``: serve until SIGINT/SIGTERM/SIGHUP; 0, or 2 on bad options / busy port."""
    args = parse_args(argv)
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from rclpy.node import Node
    from rclpy.task import Future

    from epw_nodekit.nodebase import (
        idle_priority,
        install_signal_handlers,
        make_executor,
        pin_cpus,
        stop_requested,
    )
    from epw_nodekit.params import StartupError

    install_signal_handlers()
    hub = None if args.no_dashboard else Hub()
    web: DashboardServer | None = None
    server: Any = None
    gate: Any = None
    rclpy.init(args=["epw-live"], signal_handler_options=_no_signals())
    node = Node(NODE_NAME)
    try:
        try:
            pin_cpus(args.cpu_affinity)
        except StartupError as err:
            print(f"epw-live: error: --cpu-affinity: {err}", file=sys.stderr)
            return 2
        if args.idle_priority:
            idle_priority(node.get_logger())
        bridge = LiveBridge(node, served(), foxglove=not args.no_foxglove, hub=hub,
                            wheel_radius=args.wheel_radius, auth=args.auth)
        if args.auth is None and not args.read_only:
            _say(f"no --key-file, no {KEY_ENV}: operator inputs go out untagged")
        try:
            if not args.no_foxglove and args.read_only:
                server = _start_foxglove(args.host, args.port, _FoxgloveListener(
                    bridge.watchers))
                _say(f"foxglove ws://{args.host}:{server.port} "
                     f"({len(bridge.topics)} topics, ros2msg + cdr; read-only)")
            elif not args.no_foxglove:
                server, gate = _start_operated(args, bridge)
                _say(f"foxglove ws://{args.host}:{gate.port} "
                     f"({len(bridge.topics)} topics, ros2msg + cdr; inputs "
                     f"{c.STEERING_ANGLE}, {c.CMD_VEL}; service {c.SAFE_STOP})")
            if hub is not None:
                web = DashboardServer(args.host, args.http_port, bridge.commands.put, hub,
                                      token=args.token)
                web.start()
                _say(f"dashboard {web.url}")
            _say_exposed(args)
        except LiveError as err:
            print(f"epw-live: error: {err}", file=sys.stderr)
            return 2
        _say(f"serving ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}; Ctrl-C ends")
        executor = make_executor()
        executor.add_node(node)
        while not stop_requested():
            executor.spin_until_future_complete(Future(), timeout_sec=0.1)
        executor.remove_node(node)
        executor.shutdown()
        return 0
    finally:
        if web is not None:
            web.close()
        if gate is not None:
            gate.close()
        if server is not None:
            server.stop()
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def _no_signals() -> Any:
    from rclpy.signals import SignalHandlerOptions

    return SignalHandlerOptions.NO


def _say(text: str) -> None:
    print(f"live: {text}", file=sys.stderr, flush=True)


def _start_foxglove(host: str, port: int, listener: _FoxgloveListener,
                   **operated: Any) -> Any:
    import foxglove as fg

    try:
        return fg.start_server(name="epw-sil", host=host, port=port,
                               server_listener=cast("ServerListener", listener),  # (Protocol)
                               supported_encodings=["cdr"], **operated)
    except Exception as err:  # (the SDK raises its own error type for a busy port)
        raise LiveError(f"foxglove: cannot listen on ws://{host}:{port} ({err}); choose "
                        "another port (epw-live --port, epw-sil --live-port)") from None


STOP_ANSWER_S = 5.0  # s a Foxglove safe-stop call waits for the plant's answer


def _start_operated(args: argparse.Namespace, bridge: LiveBridge) -> tuple[Any, Any]:
    """The Foxglove server with client publishing and the safe-stop service, on a loopback
    port of its own, and the gate on ``--host:--port`` in front of it."""
    import secrets

    import foxglove as fg
    from foxglove.websocket import Capability
    from rclpy.serialization import serialize_message
    from std_srvs.srv import Trigger

    from epw_live.gate import FOXGLOVE_ORIGINS, Gate

    secret = secrets.token_urlsafe(24)
    inputs = ClientInputs(secret)
    log = bridge.node.get_logger()
    listener = _FoxgloveListener(bridge.watchers, inputs, bridge.commands.put, log)

    def on_stop(request: Any) -> bytes:
        """A Foxglove safe-stop call: through the bridge's one stop; the plant's answer."""
        if not inputs.allowed(request.client_id):
            raise RuntimeError("refused: this client was not let in by the gate")
        got: dict[str, Any] = {}
        answered = threading.Event()

        def done(status: dict[str, Any]) -> None:
            got.update(status)
            answered.set()
        bridge.commands.put(("stop", done, f"Foxglove client {request.client_id}"))
        if not answered.wait(STOP_ANSWER_S):
            raise RuntimeError(f"{c.SAFE_STOP}: no answer within {STOP_ANSWER_S:g} s")
        if got.get("state") != "answered":
            raise RuntimeError(f"{c.SAFE_STOP}: {got.get('state')}: {got.get('message')}")
        return bytes(serialize_message(Trigger.Response(success=bool(got["success"]),
                                                        message=str(got["message"]))))

    def part(name: str, text: str) -> Any:
        return fg.MessageSchema(encoding="cdr", schema=fg.Schema(
            name=name, encoding="ros2msg", data=text.encode()))

    service = fg.Service(c.SAFE_STOP, schema=fg.ServiceSchema(
        "std_srvs/srv/Trigger", request=part("std_srvs/srv/Trigger_Request", ""),
        response=part("std_srvs/srv/Trigger_Response", "bool success\nstring message\n")),
        handler=on_stop)
    server = _start_foxglove("127.0.0.1", 0, listener,
                             capabilities=[Capability.ClientPublish, Capability.Services],
                             services=[service])
    try:
        gate = Gate(args.host, args.port, server.port, token=args.token,
                    origins=[*FOXGLOVE_ORIGINS, *args.allow_origin], secret=secret)
    except LiveError:
        server.stop()
        raise
    return server, gate


def _say_exposed(args: argparse.Namespace) -> None:
    """What the bridge gives to whoever reaches its ports."""
    where = "this machine only (loopback)" if is_loopback(args.host) else \
        f"the network on {args.host}, to clients with the token"
    _say(f"exposed to {where}: every served topic, read-only" + (
        "" if args.no_foxglove or args.read_only else
        f"; from Foxglove: {c.STEERING_ANGLE}, {c.CMD_VEL} (Twist) and {c.SAFE_STOP}") + (
        "" if args.no_dashboard else
        f"; from the dashboard: {c.STEERING_ANGLE} and {c.SAFE_STOP}"))
    if args.token:
        _say("clients must give the token (ws://HOST:PORT/?token=..., "
             "http://HOST:HTTP_PORT/?token=...); other origins are refused")
