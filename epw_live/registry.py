"""Which topics the live bridge serves, with the schema Foxglove decodes them by.

Pure (no rclpy): the caller gives ``(name, type_name)`` pairs (the contract's topics and
``/diagnostics``); each gets the full ``ros2msg`` definition with its dependencies, the text
rosbag2 stores in a bag's schema record (:func:`epw_msgs_py.msgdefs.full_definition`), and
message encoding ``cdr``: the subscriptions' raw bytes go to Foxglove as they are.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from epw_core.errors import EpwError
from epw_msgs_py import msgdefs

MESSAGE_ENCODING = "cdr"


class LiveError(EpwError):
    """A live bridge that cannot start as asked (a bad option, a port in use)."""


@dataclass(frozen=True)
class LiveTopic:
    """One served topic: its name, ROS type (``pkg/msg/Type``), schema encoding and text."""

    name: str
    type_name: str
    schema_encoding: str
    schema_text: str

    @property
    def schema_name(self) -> str:
        """The schema name Foxglove expects for ROS 2 (``pkg/msg/Type``)."""
        return self.type_name


def registry(pairs: Iterable[tuple[str, str]]) -> dict[str, LiveTopic]:
    """``{name: LiveTopic}`` for ``(name, type_name)`` pairs, in their order; a topic given
    twice is an error (two channels of one name would confuse a client)."""
    out: dict[str, LiveTopic] = {}
    for name, type_name in pairs:
        if name in out:
            raise LiveError(f"topic {name!r} given twice")
        encoding, text = msgdefs.full_definition(type_name)
        out[name] = LiveTopic(name, type_name, encoding, text)
    return out
