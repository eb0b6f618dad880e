"""Per-node bag parts and their merge into one rosbag2 bag.

In-process recording: each node (plant, controller, trajectory) writes what it publishes into
its own *part*, a plain rosbag2 bag folder ``<run>/<node>`` written by :class:`PartWriter`
(uncompressed chunks: no compression inside a 1 kHz step).  At the end of a run
:func:`merge_parts` merges the parts into one bag (MCAP, zstd, metadata.yaml v9) that looks
like a bag one recorder wrote; ``epw-bag merge OUT PART...`` does the same from a shell.

A part cut off by SIGKILL (no footer, no metadata.yaml) is read with the reader's tolerant
mode: its complete messages are merged and the part is reported incomplete.  With
uncompressed chunks foxglove-sdk's writer streams the chunk into the file as it goes, so a
kill loses only the last few kB written (here: 76 of 5,000 ``/clock`` messages).

Example::

    with PartWriter(run_dir, "epw_plant", [CLOCK, WHEEL_STATES]) as part:
        part.write(CLOCK, codec.clock(t), t)
    report = merge_parts([run_dir / "epw_plant", run_dir / "epw_controller"], run_dir / "bag")
"""

from __future__ import annotations

import heapq
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType, TracebackType

from epw_bag.errors import BagError
from epw_bag.opener import open_bag
from epw_bag.reader import Bag, TopicInfo
from epw_bag.writer import METADATA_FILE, ROS_DISTRO, Rosbag2Writer
from epw_msgs_py.contract import topic as contract_topic
from epw_msgs_py.errors import ContractError

__all__ = ["PartWriter", "merge_parts", "MergeReport", "MergeError", "copy_attachments"]


class MergeError(BagError):
    """Bag parts cannot be merged (no part, a part unreadable, a topic with two types, an
    output folder in the way)."""


class PartWriter:
    """One node's bag part: a :class:`Rosbag2Writer` bag at ``folder / node`` with
    uncompressed chunks, declaring the contract ``topics`` (data or auxiliary topics, with
    the contract's types and QoS).

    :meth:`write` is the writer's own bound ``write`` (no wrapper call): 0.74 µs of CPU a
    message of 44 bytes (Vector3Stamped), 0.81 µs of 12 (Clock) (foxglove-sdk backend;
    ``timeit`` with ``time.process_time``, 200,000 calls, best of 5, on the loaded 2-core
    VM); a wrapping method would add 0.05 to 0.1 µs.  ``chunk_size`` (bytes) bounds the
    chunks; uncompressed, it does not bound what a kill loses (see the module doc).

    A ``with`` block closes the part even when left by an exception: what the node wrote up
    to then is kept for the merge.  Not thread-safe.
    """

    def __init__(self, folder: str | os.PathLike[str], node: str, topics: Iterable[str], *,
                 chunk_size: int = 768 * 1024, backend: str | None = None) -> None:
        if not isinstance(node, str) or not node or node in (".", "..") or "/" in node \
                or os.sep in node:
            raise BagError(f"node={node!r}: must be a non-empty name without '/' (it names "
                           "the part's folder)")
        try:  # (all checked before the folder is created: a bad topic leaves nothing)
            specs = [contract_topic(name) for name in topics]
        except ContractError as err:
            raise BagError(f"part {node!r}: {err}") from err
        self.node = node
        self.path = Path(folder) / node
        self._w = Rosbag2Writer(self.path, compression="none", chunk_size=chunk_size,
                                backend=backend)
        try:
            for spec in specs:
                self._w.add_topic(spec.name, spec.type_name, spec.qos)
        except BaseException:
            self._w.abort()
            raise
        self.write = self._w.write  # type: ignore[method-assign]  # (one call a message)

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Append serialized (CDR) ``data`` on ``topic`` at ``log_time_ns`` (ns); see
        :meth:`Rosbag2Writer.write` (this method is replaced by it on each instance)."""
        self._w.write(topic, data, log_time_ns)  # pragma: no cover - shadowed

    def write_received(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Append an input as it arrived, whatever its bytes (not checked against the type's
        size: a node logs what it was sent, malformed or not)."""
        self._w.write(topic, data, log_time_ns, strict=False)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """An MCAP metadata record (str -> str), carried over by the merge."""
        self._w.add_metadata(name, data)

    @property
    def topics(self) -> dict[str, str]:
        """Declared topics: name -> type."""
        return self._w.topics

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._w.message_count

    def close(self) -> Path:
        """Finish the part (MCAP summary and metadata.yaml); returns its folder."""
        return self._w.close()

    def abort(self) -> None:
        """Discard the part: delete everything it wrote."""
        self._w.abort()

    def __enter__(self) -> PartWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


@dataclass(frozen=True)
class MergeReport:
    """Outcome of :func:`merge_parts`."""

    out: Path
    messages: Mapping[str, int]
    """Messages per topic of the merged bag (0 for a topic declared without messages)."""
    total: int
    parts: tuple[str, ...]
    """The parts' folder names, in merge order."""
    incomplete: tuple[tuple[str, str], ...] = ()
    """``(part name, reason)`` of each part cut off, damaged or not closed by its writer."""
    attachments: int = 0
    metadata: int = 0
    """Metadata records carried over (each part's ``rosbag2`` record is not: the merged bag
    has its own)."""
    notes: tuple[str, ...] = field(default=())
    """Where the parts disagree on something that is not an error (QoS, type hash, custom
    data, ROS distro): the first part's is kept."""

    def summary(self) -> str:
        """Human-readable lines: totals, incomplete parts, notes, messages per topic."""
        lines = [f"merged {self.total} messages on {len(self.messages)} topics from "
                 f"{len(self.parts)} parts ({len(self.incomplete)} incomplete) into {self.out}"]
        lines += [f"incomplete part {name!r}: {why}" for name, why in self.incomplete]
        lines += [f"note: {n}" for n in self.notes]
        extra = [f"{k} {what}" for k, what in ((self.attachments, "attachment(s)"),
                                               (self.metadata, "metadata record(s)")) if k]
        if extra:
            lines.append("carried over " + ", ".join(extra))
        lines += [f"  {name}: {count}" for name, count in self.messages.items()]
        return "\n".join(lines)


@dataclass
class _Topic:
    """A topic of the merged bag and the part that declared it first."""

    info: TopicInfo
    part: int
    definition: tuple[str, str] | None
    channel_metadata: dict[str, str]


def _check_out(out: Path) -> None:
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise MergeError(f"out={str(out)!r}: already exists and is not an empty folder "
                         "(choose a new folder for the merged bag, or remove that one)")


def _open_parts(parts: Sequence[Path], stack: ExitStack) -> list[Bag]:
    if not parts:
        raise MergeError("parts=[]: no bag part to merge (give at least one part folder)")
    seen: dict[Path, int] = {}
    bags: list[Bag] = []
    for i, p in enumerate(parts):
        key = p.resolve()
        if key in seen:  # (its messages would be in the bag twice)
            raise MergeError(f"parts[{i}]={str(p)!r}: the same part as parts[{seen[key]}]")
        seen[key] = i
        try:
            bags.append(stack.enter_context(open_bag(p, tolerant=True)))
        except BagError as err:
            raise MergeError(f"parts[{i}]={str(p)!r}: cannot be read as a bag part "
                             f"({err})") from err
    return bags


def _incompleteness(bag: Bag) -> str:
    """Why a part is incomplete, or "" if it is complete."""
    why = list(bag.problems)
    if bag.path.is_dir() and not (bag.path / METADATA_FILE).is_file():
        why.append(f"no {METADATA_FILE} (not closed by its writer)")
    return "; ".join(why + bag.notes)


def _merged_topics(parts: Sequence[Path], bags: Sequence[Bag], notes: list[str]
                   ) -> dict[str, _Topic]:
    """The topics of all parts, in first-seen order; MergeError on a topic with two types."""
    topics: dict[str, _Topic] = {}
    for i, bag in enumerate(bags):
        defs = bag.definitions()
        channel_meta = {c.topic: c.metadata for m in reversed(bag._mcaps)
                        for c in m.info.channels.values()}  # (the first file's wins)
        for t in bag.topics.values():
            old = topics.get(t.name)
            if old is None:  # (the writer sets the channel's QoS and hash keys anew)
                topics[t.name] = _Topic(t, i, defs.get(t.type), channel_meta.get(t.name, {}))
                continue
            first = old.info
            if first.type != t.type:
                raise MergeError(
                    f"topic {t.name!r}: type={t.type!r} in parts[{i}]={str(parts[i])!r} but "
                    f"type={first.type!r} in parts[{old.part}]={str(parts[old.part])!r} (a "
                    "topic has one type in a bag: rename one topic or leave a part out)")
            for what, a, b in (("offered_qos_profiles", first.offered_qos_profiles,
                                t.offered_qos_profiles),
                               ("type_description_hash", first.type_description_hash,
                                t.type_description_hash)):
                if a != b:
                    notes.append(f"topic {t.name!r}: {what} differs in parts[{i}] from "
                                 f"parts[{old.part}]; parts[{old.part}]'s kept")
    return topics


def _merged_custom_data(bags: Sequence[Bag], given: Mapping[str, str] | None,
                        notes: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for i, bag in enumerate(bags):
        custom = (bag.metadata or {}).get("custom_data")
        for k, v in (custom.items() if isinstance(custom, dict) else ()):
            k, v = str(k), str(v)
            if k not in out:
                out[k] = v
            elif out[k] != v and (given is None or k not in given):
                notes.append(f"custom_data {k!r}: {v!r} in parts[{i}] differs from "
                             f"{out[k]!r}; the first kept")
    return out | dict(given or {})


def _keyed(bag: Bag, index: int) -> Iterator[tuple[int, int, int, str, int, bytes]]:
    """A part's messages as ``(log_time, part index, sequence, topic, publish_time, data)``:
    tuples that sort by the merge order (the first three are unique together)."""
    n = 0
    for topic, lt, pt, data in bag.records():
        yield lt, index, n, topic, pt, data
        n += 1


def copy_attachments(bag: Bag, w: Rosbag2Writer, notes: list[str]) -> int:
    """Copy every attachment of ``bag``'s MCAP files into ``w``; an unreadable one is skipped
    with a note.  Returns how many were copied."""
    n = 0
    for mf in bag._mcaps:  # (the Bag does not list attachments: its files do)
        for ref in mf.info.attachments:
            try:
                blob = mf.attachment_data(ref)
            except BagError as err:
                notes.append(f"skipped attachment: {err}")
                continue
            w.write_attachment(ref.name, ref.media_type, blob, ref.log_time, ref.create_time)
            n += 1
    return n


def merge_parts(
    parts: Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str],
    *,
    compression: str = "zstd",
    custom_data: Mapping[str, str] | None = None,
    backend: str | None = None,
) -> MergeReport:
    """Merge the bag ``parts`` (folders of :class:`PartWriter` or any MCAP rosbag2 bags;
    each read tolerantly) into the new bag ``out`` (must not exist, or be empty).

    Messages go in the order (log time, part index in ``parts``, sequence in the part):
    deterministic.  Topics keep the parts' types, QoS, type hashes and stored definitions
    (a topic in several parts: one type, the first part's details); every part's metadata
    records (but ``rosbag2``) and attachments are carried over.  Publish times are kept
    where they differ from the log times only if the ``backend`` can (``"mcap"``; the
    default foxglove-sdk writer raises then).  ``custom_data``: set over the parts' combined
    ``custom_data``.  ``ros_distro``: the first part's that names one.

    Speed: 160,000 messages (12 to 44 bytes) of 3 uncompressed parts into a zstd bag in
    0.47 s of CPU at best, 0.47 to 0.67 s over two runs of 3 (about 340,000 messages/s; wall
    240,000 to 340,000; ``time.process_time`` and ``perf_counter`` on the loaded 2-core VM);
    about half of it reading and ordering the parts (0.27 s), half the zstd writer.  On any
    error nothing is left at ``out`` (an empty folder given stays).
    """
    if isinstance(parts, str | os.PathLike):  # (a lone path would be split into letters)
        raise MergeError(f"parts={str(parts)!r}: must be a sequence of part folders")
    part_paths = [Path(p) for p in parts]
    dst = Path(out)
    _check_out(dst)
    notes: list[str] = []
    with ExitStack() as stack:
        bags = _open_parts(part_paths, stack)
        incomplete = tuple((p.name, why) for p, b in zip(part_paths, bags, strict=True)
                           if (why := _incompleteness(b)))
        topics = _merged_topics(part_paths, bags, notes)
        distros = [b.ros_distro for b in bags if b.ros_distro]
        if len(set(distros)) > 1:
            notes.append(f"ros_distro differs between parts ({sorted(set(distros))}); "
                         f"{distros[0]!r} kept")
        n_att = n_meta = 0
        with Rosbag2Writer(dst, compression=compression, discard_on_error=True,
                           custom_data=_merged_custom_data(bags, custom_data, notes),
                           ros_distro=distros[0] if distros else ROS_DISTRO,
                           backend=backend) as w:
            for t in topics.values():
                info = t.info
                try:
                    w.add_topic(
                        info.name, info.type, [dict(q) for q in info.offered_qos_profiles],
                        serialization_format=info.serialization_format,
                        definition=t.definition or (("", b"") if not info.type else None),
                        type_hash=info.type_description_hash,
                        channel_metadata=t.channel_metadata,
                    )
                except BagError as err:
                    raise MergeError(f"parts[{t.part}]={str(part_paths[t.part])!r}: "
                                     f"{err}") from err
            counts = dict.fromkeys(w.topics, 0)
            write = w.write
            for lt, _i, _n, topic, pt, data in heapq.merge(
                    *(_keyed(b, i) for i, b in enumerate(bags))):
                if pt == lt:
                    write(topic, data, lt, strict=False)  # (as the part holds it)
                else:
                    write(topic, data, lt, pt, strict=False)
                counts[topic] += 1
            for bag in bags:
                for name, meta in bag.metadata_records():
                    if name != "rosbag2":  # (the writer writes the merged bag's own)
                        w.add_metadata(name, meta)
                        n_meta += 1
                n_att += copy_attachments(bag, w, notes)
    return MergeReport(
        out=dst,
        messages=MappingProxyType(counts),
        total=sum(counts.values()),
        parts=tuple(p.name for p in part_paths),
        incomplete=incomplete,
        attachments=n_att,
        metadata=n_meta,
        notes=tuple(notes),
    )
