"""Tests of epw-teleop (scripts/teleop.py): the pure key logic, and the script in a pty."""

from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
import termios
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from epw_teleop import node as teleop

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "teleop.py"

DEG = math.pi / 180
L, R, C, Q = teleop.LEFT, teleop.RIGHT, teleop.CENTRE, teleop.QUIT


# --- pure logic ----------------------------------------------------------------------------
def test_steps_clamp_and_recentre() -> None:
    s = teleop.TeleopState(step=1 * DEG, max_angle=2.5 * DEG)
    assert s.delta == 0.0
    assert [s.handle(L) for _ in range(4)] == [True, True, True, False]  # clamped at max
    assert s.delta == pytest.approx(2.5 * DEG, abs=1e-15)
    assert s.handle(R) and s.delta == pytest.approx(2 * DEG, abs=1e-15)
    for _ in range(10):
        s.handle(R)
    assert s.delta == pytest.approx(-2.5 * DEG, abs=1e-15)
    assert s.handle(C) and s.delta == 0.0
    assert not s.handle(C)  # already centred: no change, nothing to publish
    assert not s.handle("up") and not s.quit
    assert not s.handle(Q) and s.quit


def test_steps_are_exact_and_reversible() -> None:
    s = teleop.TeleopState()  # defaults: 0.5 deg steps, max = steering delta_max (0.6 rad)
    assert s.step == pytest.approx(math.radians(0.5))
    for _ in range(7):
        s.handle(L)
    assert s.delta == 7 * s.step  # a whole number of steps, no accumulated rounding
    for _ in range(7):
        s.handle(R)
    assert s.delta == 0.0
    for _ in range(1000):
        s.handle(L)
    assert s.delta == pytest.approx(0.6)
    assert "+34.38 deg" in s.status()


@pytest.mark.parametrize(("kw", "msg"), [
    ({"step": 0.0}, "step=0.0"),
    ({"max_angle": math.nan}, "max_angle=nan"),
    ({"max_angle": 2.0}, "< pi/2"),
])
def test_state_validation(kw: dict, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        teleop.TeleopState(**kw)


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        teleop._parse(["--step-deg", "-1"])
    assert exc.value.code == 2 and "step" in capsys.readouterr().err


def test_key_file_must_be_private_and_well_formed(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from epw_msgs_py.auth import new_key, write_key

    f = tmp_path / "k"
    write_key(f, new_key())
    assert oct(f.stat().st_mode & 0o777) == "0o600"
    assert teleop._parse(["--key-file", str(f)]).auth is not None
    f.chmod(0o644)  # readable by others: refused
    with pytest.raises(SystemExit) as exc:
        teleop._parse(["--key-file", str(f)])
    assert exc.value.code == 2 and "0600" in capsys.readouterr().err
    f.write_text("not hex\n")
    f.chmod(0o600)
    with pytest.raises(SystemExit):
        teleop._parse(["--key-file", str(f)])
    with pytest.raises(SystemExit):
        teleop._parse(["--key-file", str(tmp_path / "missing")])


def test_key_decoder() -> None:
    d = teleop.KeyDecoder()
    assert d.feed(b"aD q") == [L, R, C, Q]
    assert d.feed(b"\x1b[D\x1b[C\x1bOD\x1bOC") == [L, R, L, R]  # CSI and SS3 arrows
    assert d.feed(b"\x1b[1;5D\x1b[1;2C") == [L, R]  # with modifiers
    assert d.feed(b"\x1b[A\x1b[B\x1bOA\x1b[3~xyz") == []  # up/down, delete, others: ignored
    assert d.feed(b"\x1ba\x1b\x1b[C") == [L, R]  # ESC then a key in one read: the key counts
    assert d.feed(b"\x03") == [Q] and d.feed(b"Q") == [Q]
    # a sequence split over reads
    assert d.feed(b"\x1b") == [] and d.pending
    assert d.feed(b"[") == [] and d.pending
    assert d.feed(b"Da") == [L, L] and not d.pending
    # a lone ESC is dropped after the timeout, the next key is read normally
    assert d.feed(b"\x1b") == [] and d.pending
    d.flush()
    assert d.feed(b"d") == [R]
    assert d.feed("é".encode()) == []  # non-ASCII ignored


def test_terminal_restored_after_exception() -> None:
    master, slave = os.openpty()
    try:
        before = termios.tcgetattr(slave)
        with pytest.raises(RuntimeError), teleop.cbreak_terminal(slave):
            lflag = termios.tcgetattr(slave)[3]
            assert not lflag & termios.ECHO and not lflag & termios.ICANON
            assert lflag & termios.ISIG  # Ctrl-C still raises SIGINT
            raise RuntimeError("boom")
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


# --- the script in a pseudo-terminal, with a ROS subscriber ----------------------------------
class Pty:
    """teleop.py running on a pseudo-terminal."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.master, self.slave = os.openpty()
        self.attrs = termios.tcgetattr(self.slave)
        self.proc = subprocess.Popen(
            [sys.executable, str(SCRIPT), *args],
            stdin=self.slave, stdout=self.slave, stderr=self.slave,
            env=env, cwd=ROOT, start_new_session=True,
        )
        self.output = b""

    def drain(self) -> None:
        while select.select([self.master], [], [], 0)[0]:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:  # EIO: the child closed the terminal
                return
            if not chunk:
                return
            self.output += chunk

    def send(self, data: bytes) -> None:
        os.write(self.master, data)

    def wait(self, timeout: float) -> int:
        """The exit code, reading the terminal meanwhile as a real one does (a child blocked
        writing to a full pty, e.g. DDS warnings on stderr, could not finish otherwise)."""
        deadline = time.monotonic() + timeout
        while self.proc.poll() is None:
            if time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(self.proc.args, timeout)
            select.select([self.master], [], [], 0.05)
            self.drain()
        return self.proc.returncode

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture()
def ros(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple]:
    """(subscriber node's values, spin_until, child env) on a private localhost domain."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from epw_msgs_py import codec
    from epw_msgs_py.auth import KEY_ENV, CommandAuth, new_key

    domain = 100 + os.getpid() % 100
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("test_teleop_listener", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    values: list[float] = []
    key = new_key()
    auth = CommandAuth(key)
    stamps: list[int] = []

    def on_steering(data: bytes) -> None:  # signed with the run's key, stamps increasing
        stamp, delta = codec.decode_steering(data, auth)
        assert not stamps or stamp > stamps[-1]
        stamps.append(stamp)
        values.append(delta)
    node.create_subscription(JointState, teleop.DEFAULT_TOPIC, on_steering,
                             teleop._qos(teleop.DEFAULT_TOPIC), raw=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env[KEY_ENV] = key

    def spin_until(cond: Callable[[], bool], term: Pty, timeout: float = 8.0) -> None:
        deadline = time.monotonic() + timeout
        while not cond():
            term.drain()
            if term.proc.poll() is not None:
                pytest.fail(f"teleop exited {term.proc.returncode}: {term.output.decode()!r}")
            if time.monotonic() > deadline:
                pytest.fail(f"timeout; received {values[-5:]}, output {term.output.decode()!r}")
            executor.spin_once(timeout_sec=0.05)

    try:
        yield values, spin_until, env
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_teleop_in_a_pty(ros: tuple, tmp_path: Path) -> None:
    from epw_msgs_py.auth import KEY_ENV, write_key

    values, spin_until, env = ros
    key_file = tmp_path / "command.key"  # the key from a file, as epw-sil writes it
    write_key(key_file, env.pop(KEY_ENV))
    term = Pty(["--step-deg", "1", "--max-deg", "2.5", "--key-file", str(key_file),
                "--ros-args", "-r", "__node:=tp"], env)
    try:
        spin_until(lambda: bool(values), term)  # discovery + periodic publish of 0
        assert values[-1] == 0.0

        def key(data: bytes, expect_deg: float) -> None:
            term.send(data)
            spin_until(lambda: abs(values[-1] - expect_deg * DEG) < 1e-12, term)

        key(b"a", 1.0)
        key(b"\x1b[D", 2.0)  # left arrow
        key(b"\x1bOD", 2.5)  # left arrow (application mode), clamped at --max-deg
        key(b"\x1b[C", 2.0)  # right arrow
        key(b"ddddd", -2.5)  # several keys in one read, clamped
        key(b" ", 0.0)  # recentre
        assert max(abs(v) for v in values) <= 2.5 * DEG + 1e-12
        term.send(b"q")
        assert term.wait(10) == 0
        term.drain()
        assert termios.tcgetattr(term.slave) == term.attrs  # terminal restored
        text = term.output.decode()
        assert "-2.50 deg" in text and "/epw/steering_angle" in text
    finally:
        term.close()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_teleop_stop_signals_restore_terminal(ros: tuple, sig: int) -> None:
    values, spin_until, env = ros
    term = Pty([], env)
    try:
        spin_until(lambda: bool(values), term)
        assert not termios.tcgetattr(term.slave)[3] & termios.ECHO  # cbreak while running
        term.proc.send_signal(sig)
        assert term.wait(10) == 128 + sig
        assert termios.tcgetattr(term.slave) == term.attrs
    finally:
        term.close()
