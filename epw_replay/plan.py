"""How a bag's topics are replayed: names, types, QoS (``TopicPlan``), ``--remap`` rules."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from rclpy.qos import QoSProfile

from epw_core.errors import EpwError
from epw_msgs_py import contract as c

__all__ = ["ReplayError", "parse_remap", "TopicPlan", "qos_for"]


class ReplayError(EpwError):
    """Replay options that cannot be used with this bag (names what to change)."""


def parse_remap(items: Iterable[str]) -> dict[str, str]:
    """``["OLD:=NEW", ...]`` -> ``{OLD: NEW}``; both must be absolute topic names."""
    out: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(":=")
        old, new = old.strip(), new.strip()
        if not sep or not old or not new:
            raise ReplayError(f"remap {item!r}: write it as OLD:=NEW, e.g. "
                              "/epw/wheel_reference:=/replay/wheel_reference")
        for name in (old, new):
            if not name.startswith("/") or " " in name:
                raise ReplayError(f"remap {item!r}: {name!r} must be an absolute topic name "
                                  "(starting with '/', no spaces)")
        if old in out and out[old] != new:
            raise ReplayError(f"remap {item!r}: {old} is already remapped to {out[old]}")
        out[old] = new
    return out


@dataclass(frozen=True)
class TopicPlan:
    """How one recorded topic is replayed."""

    recorded: str
    published: str
    type: str
    qos: QoSProfile
    qos_source: str
    """'contract', 'bag' or 'default'."""
    messages: int


def qos_for(name: str, info: Any) -> tuple[QoSProfile, str]:
    spec = c.TOPICS.get(name)
    if spec is not None:
        return spec.qos, "contract"
    profiles = getattr(info, "offered_qos_profiles", ()) or ()
    if profiles:
        try:
            return c.qos_from_profile(profiles[0]), "bag"
        except (ValueError, KeyError, TypeError):
            pass
    return QoSProfile(depth=10), "default"
