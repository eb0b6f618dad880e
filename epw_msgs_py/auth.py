"""Command authentication: which drive commands come from the plant's commander.

ROS 2 Jazzy from PyPI cannot tell a subscriber who sent a message: rclpy 7.1's message info
has no publisher GID (source and receive times, sequence numbers only; checked), the
EventsExecutor does not even deliver it, and SROS2 needs Fast DDS security plugins that the
wheels lack.  So the drive uses the *black channel* principle of IEC 61784-3 safety
protocols instead: the commander tags each command with a keyed MAC of (side, stamp, v_d,
v_q), carried in the command's ``effort`` (one per motor; a 48-bit integer, exact in a
float64), and the plant accepts only commands whose tags verify under the same key.

The key (32 hex digits) comes from the environment variable ``EPW_COMMAND_KEY`` of the plant
and the controller only (``scripts/run_sil.sh`` makes a fresh one per run); environment
variables, unlike ROS parameters, cannot be read over the ROS graph.

What it protects: a command from any other node (a stray teleop, a test publisher, a replayed
bag, a flood of forged messages) is refused and counted, and cannot take a sample's slot; a
recorded command cannot be replayed into a later sample (the stamp is signed).  What it does
not: traffic is not encrypted (anyone on the network sees the commands), a process that can
read the plant's or controller's environment has the key, and a flood still costs the plant
CPU.  Cost: 1.1 µs per tag (keyed BLAKE2b, ``timeit`` here), against about 330 µs per lockstep step.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import struct
from collections.abc import Mapping

from epw_msgs_py.errors import ContractError

KEY_ENV = "EPW_COMMAND_KEY"
_MSG = struct.Struct("<Bqdd")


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
        self._key = key

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None) -> CommandAuth | None:
        """The key of ``EPW_COMMAND_KEY`` (``os.environ`` by default), None if unset."""
        key = (os.environ if env is None else env).get(KEY_ENV, "")
        return cls(key) if key else None

    def tag(self, side: int, stamp_ns: int, v_d: float, v_q: float) -> float:
        """The tag of the (right = 0, left = 1) command for ``stamp_ns`` (an integer < 2^48,
        as a float64)."""
        mac = hashlib.blake2b(_MSG.pack(side, stamp_ns, v_d, v_q), key=self._key,
                              digest_size=6).digest()
        return float(int.from_bytes(mac, "little"))

    def verify(self, side: int, stamp_ns: int, v_d: float, v_q: float, tag: float) -> bool:
        """True if ``tag`` is the commander's tag of this command."""
        return tag == self.tag(side, stamp_ns, v_d, v_q)
