"""Input authentication: which commands come from the plant's commander, which drive states
from the plant, which references from the reference node, which operator inputs from an
operator front-end of the run and which progress from its recorder.

ROS 2 Jazzy from PyPI cannot tell a subscriber who sent a message: rclpy 7.1's message info
has no publisher GID (source and receive times, sequence numbers only; checked), the
EventsExecutor does not even deliver it, and SROS2 needs Fast DDS security plugins that the
wheels lack.  So the drive uses the *black channel* principle of IEC 61784-3 safety
protocols instead: the commander tags each command with a keyed MAC of (side, stamp, v_d,
v_q), carried in the command's ``effort`` (one per motor; a 48-bit integer, exact in a
float64), and the plant accepts only commands whose tags verify under the same key.

The key (32 hex digits) comes from the environment variable ``EPW_COMMAND_KEY``
(``scripts/run_sil.sh`` makes a fresh one per run) of the processes that tag or verify: the
plant, the reference node, the controller, the recorder and the live bridge; an operator
front-end started by hand (``epw-teleop``, ``epw-live``) reads it from ``--key-file F``
(:func:`load_key`: the file ``epw-sil`` writes with mode 0600 and prints the path of) or from
the environment.  Environment variables and private files, unlike ROS parameters, cannot be
read over the ROS graph.

The same key tags every input a node acts on, each kind of message under its own domain byte
(a tag of one kind never verifies as another):

- the plant's drive state (``/epw/drive/state``: :data:`STATE`, over the stamp and the 10
  values before the tag, in the message's order; the tag in the right motor current's
  effort), which the controller takes and the reference node takes its time from;
- the reference (``/epw/wheel_reference``: :data:`REFERENCE`, over the stamp, the sample
  period and the 12 values; the tag is point 0's effort);
- the operator inputs, which the reference node acts on: the steering angle
  (``/epw/steering_angle``, sensor_msgs/JointState ``steering``: :data:`STEERING`, over the
  stamp and δ; the tag is the effort) and the free-driving command (``/epw/cmd_vel``,
  TwistStamped: :data:`CMD_VEL`, over the stamp, linear.x and angular.z; the tag in
  angular.x, which a chair on the ground has no use for); the front-ends stamp them with
  their wall clock (:class:`SenderClock`);
- the recorder's progress (``/epw/recorder/progress``, Vector3Stamped: :data:`PROGRESS`, over
  the stamp, the latest clock written; the tag in x), which a lockstep plant paces on.

Replay protection: the stamp is signed and a node takes each input once and in order (the
controller's stamp window, the reference node's clock never going back, and for the operator
inputs and the progress a :class:`Freshness` window: only stamps strictly newer than the
last one taken), and the key is new every run.

What it protects: a command, drive state, reference, operator input or progress from any
other node (a stray teleop, a test publisher, a replayed bag, a flood of forged messages) is
refused and counted, and cannot take a sample's slot or steer the chair; a recorded input
cannot be replayed later in the run (the stamp is signed).  What it does not: traffic is not
encrypted (anyone on the network sees the inputs), a process that can read a keyed node's
environment or the key file has the key, a signed operator input withheld and sent before
any newer one is still taken, and a flood still costs the nodes CPU.

Cost (``timeit``, keyed BLAKE2b, best of 5 repeats of 200,000, 2-core AMD EPYC, Python
3.11): a command tag 0.86 µs; tagging a drive state adds 1.2 µs to its encoding, verifying
it 1.4 µs to its decoding; a reference 1.25 µs and 1.3 µs; a steering angle, a velocity
command or a progress about 1 µs either way, the replay window 0.1 µs.  Per sample, over the
three nodes, about 10 µs, of which about 6 µs on the plant -> controller -> plant path (the
state's tag and check, both commands' tags and checks; the reference goes out 25 samples
ahead); the operator inputs (a front-end sends a few tens a second) and the progress (one
per 20 samples) add under 0.1 µs a sample.  A lockstep run of the paper scenario
(``benchmarks/bench_sil.py --repeat 1``, 3 runs) makes 2,756-2,860 steps/s, and 2,795-2,808
with the reference node taking its time from ``/clock`` instead of the drive state: the
state's second reader costs nothing measurable.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import struct
import time
from collections.abc import Callable, Mapping

from epw_msgs_py.errors import ContractError

KEY_ENV = "EPW_COMMAND_KEY"
_MSG = struct.Struct("<Bqdd")
STATE, REFERENCE = 2, 3
"""Domain bytes of the drive state's and the reference's tags (0 and 1: the commands' sides)."""
_STATE = struct.Struct("<Bq10d")
_REFERENCE = struct.Struct("<Bqq12d")
STEERING, CMD_VEL, PROGRESS = 4, 5, 6
"""Domain bytes of the operator inputs' tags (steering angle, velocity command) and of the
recorder's progress."""
_STEERING = struct.Struct("<Bqd")
_CMD_VEL = struct.Struct("<Bqdd")
_PROGRESS = struct.Struct("<Bq")


class AuthError(ContractError):
    """A message whose tag does not verify under the run's key (forged, or from another run)."""


def new_key() -> str:
    """A fresh random key (32 hex digits = 128 bits)."""
    return secrets.token_hex(16)


class CommandAuth:
    """Tags and verifies commands under one key."""

    def __init__(self, key_hex: str) -> None:
        try:
            key = bytes.fromhex(key_hex)
        except ValueError:
            key = b""
        if not 16 <= len(key) <= 64:
            raise ContractError(KEY_ENV, "<hidden>", "must be 32 to 128 hex digits")
        # the keyed state once: a copy per tag skips hashing the key block again (0.73 ->
        # 0.49 us a tag, timeit)
        self._keyed = hashlib.blake2b(key=key, digest_size=6)

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None) -> CommandAuth | None:
        """The key of ``EPW_COMMAND_KEY`` (``os.environ`` by default), None if unset."""
        key = (os.environ if env is None else env).get(KEY_ENV, "")
        return cls(key) if key else None

    def tag(self, side: int, stamp_ns: int, v_d: float, v_q: float) -> float:
        """The tag of the (right = 0, left = 1) command for ``stamp_ns`` (an integer < 2^48,
        as a float64)."""
        return self._mac(_MSG.pack(side, stamp_ns, v_d, v_q))

    def verify(self, side: int, stamp_ns: int, v_d: float, v_q: float, tag: float) -> bool:
        """True if ``tag`` is the commander's tag of this command."""
        return tag == self.tag(side, stamp_ns, v_d, v_q)

    def _mac(self, data: bytes) -> float:
        h = self._keyed.copy()
        h.update(data)
        return float(int.from_bytes(h.digest(), "little"))

    def state_tag(self, stamp_ns: int, values: tuple[float, ...]) -> float:
        """The plant's tag of a drive state: ``values`` = the 10 values before the tag in the
        message's order (positions of the 4 joints, their velocities, the 2 wheel torques)."""
        return self._mac(_STATE.pack(STATE, stamp_ns, *values))

    def reference_tag(self, stamp_ns: int, dt_ns: int, values: tuple[float, ...]) -> float:
        """The reference node's tag of a reference: ``values`` = point 0's positions,
        velocities, accelerations, then point 1's (right, left each)."""
        return self._mac(_REFERENCE.pack(REFERENCE, stamp_ns, dt_ns, *values))

    def steering_tag(self, stamp_ns: int, delta: float) -> float:
        """An operator front-end's tag of a steering angle ``delta`` (rad) stamped
        ``stamp_ns``."""
        return self._mac(_STEERING.pack(STEERING, stamp_ns, delta))

    def cmd_vel_tag(self, stamp_ns: int, v: float, yaw_rate: float) -> float:
        """An operator front-end's tag of a velocity command (linear.x m/s, angular.z
        rad/s) stamped ``stamp_ns``."""
        return self._mac(_CMD_VEL.pack(CMD_VEL, stamp_ns, v, yaw_rate))

    def progress_tag(self, stamp_ns: int) -> float:
        """The recorder's tag of its progress (the latest ``/clock`` it wrote, ns)."""
        return self._mac(_PROGRESS.pack(PROGRESS, stamp_ns))


class Freshness:
    """The replay window of one input: a stamp is taken only if it is strictly newer than
    the last one taken (a recorded input sent again later in the run is refused)."""

    def __init__(self) -> None:
        self.last: int | None = None

    def take(self, stamp_ns: int) -> bool:
        """True (and ``stamp_ns`` is the last taken) if it is newer than the last taken."""
        if self.last is not None and stamp_ns <= self.last:
            return False
        self.last = stamp_ns
        return True


class SenderClock:
    """A sender's stamps for signed inputs: its wall clock (UTC, ns), strictly increasing
    (two inputs within one tick of the clock, or a clock stepped back, still go out in
    order)."""

    def __init__(self, clock: Callable[[], int] = time.time_ns) -> None:
        self._clock = clock
        self._last = 0

    def __call__(self) -> int:
        """The next stamp (ns)."""
        t = self._last = max(self._clock(), self._last + 1)
        return t


def load_key(path: str | os.PathLike[str]) -> str:
    """The key in file ``path`` (written by :func:`write_key`); ContractError if the file
    cannot be read or is readable by others than its owner."""
    try:
        st = os.stat(path)
        if st.st_mode & 0o077:
            raise ContractError("key file", str(path), "must be readable by its owner only "
                                "(mode 0600)")
        with open(path, encoding="ascii") as f:
            key = f.read().strip()
    except (OSError, UnicodeDecodeError) as err:
        raise ContractError("key file", str(path), f"cannot be read ({err})") from err
    CommandAuth(key)  # (checks its form)
    return key


def write_key(path: str | os.PathLike[str], key: str) -> None:
    """Write ``key`` to ``path``, created with mode 0600 (owner only) before the key goes in."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, (key + "\n").encode("ascii"))
    finally:
        os.close(fd)


def auth_from(key_file: str | None, env: Mapping[str, str] | None = None
              ) -> CommandAuth | None:
    """An operator front-end's key: the file ``key_file`` if given, else ``EPW_COMMAND_KEY``;
    None if neither (ContractError if the key is unreadable or malformed)."""
    if key_file:
        return CommandAuth(load_key(key_file))
    return CommandAuth.from_env(env)
