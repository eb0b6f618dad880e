"""Keyboard steering: publish the steering angle delta (rad) from a terminal.

Keys: left arrow / ``a`` steer left (δ += step, REP-103 positive = left), right arrow / ``d``
steer right, space recentres (δ = 0), ``q`` quits (exit 0; Ctrl-C exits 130). δ is clamped to
±``--max-deg``. The value is published on every change and re-published at ``--rate`` Hz
(wall clock) so a node that starts later still gets it. Works in tmux: the terminal is put in
cbreak mode (no echo, no line buffering, signals kept) and restored on every exit path.

    epw-teleop [--step-deg 0.5] [--max-deg 34.4] [--topic /epw/steering_angle]
               [--rate 10] [--key-file F] [--ros-args ...]

Each message is the contract's steering input (sensor_msgs/JointState ``steering``, position
[δ]), stamped with this terminal's wall clock (strictly increasing) and tagged with the run's
key (``epw_msgs_py.auth``): from ``--key-file F`` (the file ``epw-sil`` prints, mode 0600) or
``EPW_COMMAND_KEY``; a SIL with a key refuses untagged steering.  Without either it sends
untagged inputs, with a warning.  QoS comes from ``epw_msgs_py.contract`` for the contract
topics (reliable, volatile, depth 1000), else reliable depth 10.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import select
import signal
import sys
import termios
import time
import tty
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

from epw_core.errors import EpwError
from epw_core.scenario_file import paper_default
from epw_core.validate import is_number
from epw_msgs_py import contract as c

DEFAULT_TOPIC = c.STEERING_ANGLE
DEFAULT_STEP_DEG = 0.5
# the paper scenario's steering limit: the trajectory node's shaper clamps there too
DEFAULT_MAX_DEG = math.degrees(paper_default("steering", "delta_max"))
ESC_TIMEOUT = 0.05  # s to wait for the rest of an escape sequence before taking a lone ESC

LEFT, RIGHT, CENTRE, QUIT = "left", "right", "centre", "quit"
_CHAR_KEYS = {"a": LEFT, "d": RIGHT, " ": CENTRE, "q": QUIT, "\x03": QUIT, "\x04": QUIT}
_CSI_FINAL = {"D": LEFT, "C": RIGHT}  # ESC [ D, ESC [ 1;5 D, ESC O D ...


# --- pure key logic (no terminal, no ROS) -------------------------------------------------
class KeyDecoder:
    """Bytes typed on a terminal -> key names (``left``, ``right``, ``centre``, ``quit``).

    Understands CSI (``ESC [ … final``) and SS3 (``ESC O x``) arrow sequences, also split over
    several reads; other keys and sequences are dropped. Letters are case-insensitive.
    """

    def __init__(self) -> None:
        self._buf = ""

    @property
    def pending(self) -> bool:
        """True while an incomplete escape sequence is buffered."""
        return bool(self._buf)

    def feed(self, data: bytes) -> list[str]:
        """Decode newly read bytes; keeps an unfinished escape sequence for the next call."""
        self._buf += data.decode("ascii", errors="ignore")
        keys: list[str] = []
        buf = self._buf
        i = 0
        while i < len(buf):
            ch = buf[i]
            if ch != "\x1b":
                key = _CHAR_KEYS.get(ch.lower())
                if key:
                    keys.append(key)
                i += 1
                continue
            end = self._sequence_end(buf, i)
            if end is None:  # incomplete: wait for more bytes
                break
            key = _CSI_FINAL.get(buf[end - 1]) if end - i > 2 else None
            if key:
                keys.append(key)
            i = end
        self._buf = buf[i:]
        return keys

    @staticmethod
    def _sequence_end(buf: str, i: int) -> int | None:
        """Index after the escape sequence starting at buf[i] (ESC), None if incomplete."""
        if i + 1 >= len(buf):
            return None
        intro = buf[i + 1]
        if intro == "O":  # SS3: one final character
            return i + 3 if i + 2 < len(buf) else None
        if intro != "[":  # a lone ESC (or Alt-key): drop the ESC, read the key normally
            return i + 1
        j = i + 2
        while j < len(buf):
            if "\x40" <= buf[j] <= "\x7e":  # CSI final byte
                return j + 1
            j += 1
        return None

    def flush(self) -> list[str]:
        """Give up on a buffered incomplete sequence (a lone ESC): drop it."""
        self._buf = ""
        return []


@dataclass
class TeleopState:
    """The steering angle as a whole number of steps, clamped to ±max_angle (rad)."""

    step: float = math.radians(DEFAULT_STEP_DEG)  # rad per key press
    max_angle: float = math.radians(DEFAULT_MAX_DEG)  # rad
    index: int = 0
    quit: bool = False

    def __post_init__(self) -> None:
        for name in ("step", "max_angle"):
            val = getattr(self, name)
            if not (is_number(val) and val > 0):
                raise EpwError(f"teleop {name}={val!r} rad: must be finite and > 0")
        if self.max_angle >= math.pi / 2:
            raise EpwError(f"teleop max_angle={self.max_angle!r} rad: must be < pi/2")

    @property
    def n_max(self) -> int:
        """Number of steps to full lock (the last one may be partial)."""
        return max(1, math.ceil(self.max_angle / self.step - 1e-9))

    @property
    def delta(self) -> float:
        """Steering angle (rad), REP-103 positive = left."""
        mag = min(abs(self.index) * self.step, self.max_angle)
        return math.copysign(mag, self.index) if self.index else 0.0

    def handle(self, key: str) -> bool:
        """Apply one key name; True if δ changed (``quit`` sets :attr:`quit`, returns False)."""
        old = self.index
        if key == LEFT:
            self.index = min(self.index + 1, self.n_max)
        elif key == RIGHT:
            self.index = max(self.index - 1, -self.n_max)
        elif key == CENTRE:
            self.index = 0
        elif key == QUIT:
            self.quit = True
        return self.index != old

    def status(self) -> str:
        """One ASCII status line."""
        d = self.delta
        return f"delta = {math.degrees(d):+6.2f} deg ({d:+.5f} rad)"


# --- terminal ----------------------------------------------------------------------------
@contextlib.contextmanager
def cbreak_terminal(fd: int) -> Iterator[None]:
    """Put tty ``fd`` in cbreak mode (no echo, byte-wise input, ISIG kept); always restore."""
    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd, termios.TCSANOW)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


_stop = {"signal": 0}


def _on_stop(signum: int, _frame: Any) -> None:
    # a flag, not an exception: an exception raised inside rclpy's publish (its handle's
    # context manager) can leave the handle in use, and destroy_node would wait for it
    _stop["signal"] = signum


def _show(out: TextIO, text: str) -> None:
    out.write("\r\x1b[K" + text)
    out.flush()


def _qos(topic_name: str) -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    if topic_name in c.TOPICS:
        return c.topic(topic_name).qos
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="epw-teleop", description=__doc__.split("\n\n")[0])
    ap.add_argument("--topic", default=DEFAULT_TOPIC, help="steering topic (the contract's "
                    "sensor_msgs/JointState steering input)")
    ap.add_argument("--key-file", default=None, help="the run's key (mode 0600; else "
                    "EPW_COMMAND_KEY)")
    ap.add_argument("--step-deg", type=float, default=DEFAULT_STEP_DEG, help="deg per key")
    ap.add_argument("--max-deg", type=float, default=DEFAULT_MAX_DEG, help="|delta| limit, deg")
    ap.add_argument("--rate", type=float, default=10.0, help="re-publish rate, Hz (wall clock)")
    args = ap.parse_args(list(argv))
    if not (is_number(args.rate) and args.rate > 0):
        ap.error(f"--rate={args.rate!r}: must be finite and > 0")
    from epw_msgs_py.auth import auth_from
    from epw_msgs_py.errors import ContractError

    try:
        args.auth = auth_from(args.key_file)
    except ContractError as exc:
        ap.error(str(exc))
    try:
        args.state = TeleopState(math.radians(args.step_deg), math.radians(args.max_deg))
    except ValueError as exc:
        ap.error(str(exc))
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """``epw-teleop [options] [--ros-args ...]``: run until ``q``; the exit code (130 for
    Ctrl-C)."""
    try:
        return _run([sys.argv[0], *(sys.argv[1:] if argv is None else argv)])
    except KeyboardInterrupt:  # before the terminal was touched
        return 130


def _run(argv: list[str]) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args
    from sensor_msgs.msg import JointState

    from epw_msgs_py import codec
    from epw_msgs_py.auth import KEY_ENV, SenderClock

    args = _parse(remove_ros_args(argv)[1:])
    fd = sys.stdin.fileno()
    if not os.isatty(fd):
        print("teleop: stdin is not a terminal", file=sys.stderr)
        return 2
    state: TeleopState = args.state
    out = sys.stdout
    # own SIGINT, SIGTERM and SIGHUP (pane closed): each sets a flag the loop checks, so the
    # terminal is restored by the finally clauses; rclpy must not install its handlers
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_stop)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("epw_teleop")
    try:
        pub = node.create_publisher(JointState, args.topic, _qos(args.topic))
        stamp = SenderClock()
        auth = args.auth
        if auth is None:
            print(f"teleop: no --key-file and {KEY_ENV} is not set: the steering goes out "
                  "untagged (a SIL with a key refuses it)", file=sys.stderr)

        def publish() -> None:
            pub.publish(codec.steering(stamp(), state.delta, auth))

        decoder = KeyDecoder()
        period = 1.0 / args.rate
        with cbreak_terminal(fd):
            out.write(f"teleop -> {args.topic}: <-/a left, ->/d right, space centre, q quit\n")
            _show(out, state.status())
            publish()
            next_pub = time.monotonic() + period
            try:
                while not state.quit and not _stop["signal"]:
                    now = time.monotonic()
                    if now >= next_pub:
                        publish()
                        next_pub = max(next_pub + period, now)
                    wait = next_pub - now
                    if decoder.pending:
                        wait = min(wait, ESC_TIMEOUT)
                    ready, _, _ = select.select([fd], [], [], max(wait, 0.0))
                    if not ready:
                        if decoder.pending:
                            decoder.flush()
                        continue
                    data = os.read(fd, 256)
                    if not data:  # terminal closed
                        break
                    changed = False
                    for key in decoder.feed(data):
                        changed |= state.handle(key)
                        if state.quit:
                            break
                    if changed:
                        publish()
                        _show(out, state.status())
            finally:
                out.write("\n")
                out.flush()
        return 128 + _stop["signal"] if _stop["signal"] else 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
