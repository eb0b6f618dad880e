"""Real-time timing counters (late / missed commands ...) of a bag's statistics topics.

A statistics topic is any topic whose name contains ``stats`` or ``timing`` (the plant's
``/epw/plant/stats``), whatever its type: every numeric field named like a counter of
:data:`REALTIME_KEYS` is kept at its last value (its largest for a ``max`` field).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from epw_analysis.topics import PROJECT_TOPICS
from epw_bag.reader import Bag
from epw_msgs_py.convert import deserialize

REALTIME_KEYS = ("late", "missed", "miss", "overrun", "deadline", "dropped", "skipped")
"""Field names (substrings) counted as real-time timing counters in a stats topic."""


def stats_topics(bag: Bag) -> list[str]:
    """Topics that look like a node's timing statistics (name contains 'stats' or
    'timing'), whatever their type."""
    return [
        n for n in bag.topics
        if n not in PROJECT_TOPICS and ("stats" in n.lower() or "timing" in n.lower())
    ]


def numeric_fields(msg: Any, prefix: str = "") -> Iterable[tuple[str, float]]:
    """(dotted name, value) of every int/float field of a message, recursively.  Named
    values are also found where a message pairs names with numbers: a string list with
    numeric arrays of the same length (``name`` + ``position`` of a JointState gives
    ``position.<name>``), or a list of key/value items (diagnostic_msgs KeyValue)."""
    fields = getattr(msg, "get_fields_and_field_types", None)
    if fields is None:
        return
    values = {name: getattr(msg, name) for name in fields()}
    labels = next((v for v in values.values() if isinstance(v, list) and v
                   and all(isinstance(x, str) for x in v)), None)
    for name, v in values.items():
        full = f"{prefix}{name}"
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            yield full, float(v)
        elif hasattr(v, "get_fields_and_field_types"):
            yield from numeric_fields(v, full + ".")
        elif isinstance(v, str):
            continue
        elif labels is not None and len(v) == len(labels) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            for label, x in zip(labels, v):
                yield f"{full}.{label}", float(x)
        elif isinstance(v, (list, tuple)):
            for k, item in enumerate(v):
                if hasattr(item, "key") and hasattr(item, "value"):
                    try:
                        yield f"{full}.{item.key}", float(item.value)
                    except (TypeError, ValueError):
                        pass
                elif hasattr(item, "get_fields_and_field_types"):
                    sub = getattr(item, "name", "") or str(k)
                    yield from numeric_fields(item, f"{full}[{sub}].")


class TimingLog:
    """The counters of the statistics ``topics`` of one bag, fed message by message."""

    def __init__(self, topics: list[str]) -> None:
        self.topics = topics
        self.seen: dict[str, dict[str, float]] = {}
        self.messages: dict[str, int] = {}

    def feed(self, topic: str, data: bytes, type_name: str, errors: dict[str, int],
             first_error: dict[str, str]) -> None:
        """One serialized message of ``topic``; an undecodable one is counted in ``errors``
        (the first error text kept in ``first_error``)."""
        try:
            msg = deserialize(data, type_name)
        except Exception as err:  # any type the installed packages cannot decode
            errors[topic] = errors.get(topic, 0) + 1
            first_error.setdefault(topic, f"cannot deserialize {type_name}: {err}")
            return
        self.messages[topic] = self.messages.get(topic, 0) + 1
        cur = self.seen.setdefault(topic, {})
        for name, value in numeric_fields(msg):
            low = name.lower()
            if any(k in low for k in REALTIME_KEYS):
                cur[name] = max(cur.get(name, value), value) if "max" in low else value

    def result(self, bag_topics: dict[str, tuple[str, int]],
               warnings: list[str]) -> dict[str, Any] | None:
        """``{"topics": {topic: {type, messages, counters}}}``, None without a statistics
        topic; a topic with messages but no counter gets a warning in ``warnings``."""
        if not self.topics:
            return None
        out: dict[str, Any] = {"topics": {}}
        for topic in self.topics:
            out["topics"][topic] = {
                "type": bag_topics[topic][0],
                "messages": self.messages.get(topic, 0),
                "counters": self.seen.get(topic, {}),
            }
            if self.messages.get(topic) and not self.seen.get(topic):
                warnings.append(f"{topic}: no field named like a late/missed counter "
                                f"({', '.join(REALTIME_KEYS)})")
        return out
