"""Reading rosbag2 MCAP bags: a bag folder (any metadata version, split files) or a lone
``.mcap`` file, from this package's writer or any other (opened by
:func:`epw_bag.opener.open_bag`, which also reads the other storages).

``open_bag(path)`` is strict: a missing, empty, truncated or corrupt file raises
:class:`BagError`.  ``open_bag(path, tolerant=True)`` reads what is readable instead (complete
messages up to the point a file was cut off) and lists what it skipped in ``Bag.problems``.
Messages stream in log-time order across files with memory bounded by a few chunks.
"""

from __future__ import annotations

import heapq
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from rclpy.serialization import deserialize_message

from epw_bag.errors import BagError
from epw_bag.mcap_reader import McapFile
from epw_bag.writer import METADATA_FILE
from epw_msgs_py.contract import normalize_profile
from epw_msgs_py.convert import message_class
from epw_msgs_py.errors import DefinitionError

__all__ = [
    "Bag", "TopicInfo", "open_mcap_bag", "open_mcap_files", "read_metadata",
    "topics_from_mcaps", "ros_distro_of", "metadata_topics",
    "metadata_files", "open_mcaps_with_metadata",
]


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    type: str
    message_count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[Mapping[str, Any], ...] = ()
    type_description_hash: str = ""


def natural_key(p: Path) -> tuple[Any, ...]:
    return tuple(int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.name))


def _parse_qos(value: Any, where: str) -> tuple[Mapping[str, Any], ...]:
    """QoS from metadata (v9 list of maps, or the YAML string of v4..v8) or MCAP channel
    metadata (YAML string)."""
    if isinstance(value, str):
        if not value.strip():
            return ()
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as err:
            raise BagError(f"{where}: offered_qos_profiles is not YAML ({err})") from err
    if not value:
        return ()
    if not isinstance(value, list) or not all(isinstance(q, dict) for q in value):
        raise BagError(f"{where}: offered_qos_profiles must be a list of maps, got {value!r}")
    return tuple(normalize_profile(q) for q in value)


@dataclass
class Bag:
    """An open bag.  Use as a context manager or call :meth:`close`."""

    path: Path
    files: list[Path]
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int | None
    end_ns: int | None
    storage_identifier: str = "mcap"
    ros_distro: str = ""
    version: int | None = None
    """metadata.yaml version, None for a lone .mcap or a folder without metadata."""
    metadata: dict[str, Any] | None = None
    """The ``rosbag2_bagfile_information`` mapping, if the bag has one."""
    tolerant: bool = False
    problems: list[str] = field(default_factory=list)
    """What could not be read (tolerant mode only; strict mode raises instead)."""
    notes: list[str] = field(default_factory=list)
    """Where metadata.yaml disagrees with the files (the files are taken as the truth)."""
    _mcaps: list[McapFile] = field(default_factory=list, repr=False)

    @property
    def duration_ns(self) -> int:
        """Last minus first log time (ns); 0 for a bag without messages."""
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns

    @property
    def size(self) -> int:
        """Bytes of the bag's storage files."""
        return sum(f.stat().st_size for f in self.files if f.exists())

    @property
    def complete(self) -> bool:
        """False when a file was truncated, corrupt or missing (tolerant mode only)."""
        return not self.problems

    def messages(
        self,
        topics: Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, bytes]]:
        """``(topic, log_time_ns, cdr_bytes)`` in log-time order across all files, optionally
        only ``topics`` and log times in ``[start_ns, end_ns]``."""
        for topic, lt, _pt, data in self.records(topics, start_ns=start_ns, end_ns=end_ns):
            yield topic, lt, data

    def records(
        self,
        topics: Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, int, bytes]]:
        """Like :meth:`messages`, as ``(topic, log_time_ns, publish_time_ns, cdr_bytes)``."""
        wanted = None if topics is None else set(topics)
        if wanted is not None:
            unknown = wanted - set(self.topics)
            if unknown and not self.tolerant:
                raise BagError(
                    f"{self.path}: no topic {sorted(unknown)} in bag "
                    f"(has {sorted(self.topics)})"
                )
        streams = []
        for i, mf in enumerate(self._mcaps):
            names = {c.id: c.topic for c in mf.info.channels.values()}
            if wanted is None:
                streams.append(_stream(mf, i, None, names, start_ns, end_ns))
                continue
            ids = {c for c, t in names.items() if t in wanted}
            if ids:
                streams.append(_stream(mf, i, ids, names, start_ns, end_ns))
        if not streams:
            return
        merged = streams[0] if len(streams) == 1 else heapq.merge(*streams)
        for _lt, _fi, _o, topic, lt, pt, data in merged:
            yield topic, lt, pt, data

    def decoded(
        self,
        topics: Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, Any]]:
        """Like :meth:`messages` with each message deserialized by rclpy."""
        classes: dict[str, type] = {}
        for topic, lt, data in self.messages(topics, start_ns=start_ns, end_ns=end_ns):
            cls = classes.get(topic)
            if cls is None:
                type_name = self.topics[topic].type if topic in self.topics else "?"
                try:
                    cls = classes[topic] = message_class(type_name)
                except DefinitionError as err:
                    raise BagError(f"{self.path}: topic {topic!r}: {err}") from err
            yield topic, lt, deserialize_message(data, cls)

    def definitions(self) -> dict[str, tuple[str, str]]:
        """Stored message definitions: type name -> ``(encoding, text)``."""
        out: dict[str, tuple[str, str]] = {}
        for mf in self._mcaps:
            for s in mf.info.schemas.values():
                out.setdefault(s.name, (s.encoding, s.data.decode("utf-8", "replace")))
        return out

    def metadata_records(self) -> list[tuple[str, dict[str, str]]]:
        """The MCAP metadata records ``(name, key/values)`` of every file, in file order."""
        return [rec for mf in self._mcaps for rec in mf.info.metadata]

    def close(self) -> None:
        for mf in self._mcaps:
            mf.close()
        self._mcaps.clear()

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _stream(
    mf: McapFile, file_index: int, ids: set[int] | None, names: dict[int, str],
    start_ns: int | None, end_ns: int | None,
) -> Iterator[tuple[int, int, int, str, int, int, bytes]]:
    for lt, order, cid, pt, data in mf.iter_messages(ids, start_ns, end_ns):
        topic = names.get(cid)
        if topic is not None:  # (a message on an undeclared channel cannot be named: skip)
            yield lt, file_index, order, topic, lt, pt, data


def open_mcap_bag(p: Path, *, tolerant: bool = False) -> Bag | None:
    """Open rosbag2 folder ``p`` of MCAP storage (``metadata.yaml`` v1..v9 plus ``.mcap``
    files, or only ``.mcap`` files) or a lone ``.mcap`` file; ``None`` for a bag this reader
    does not read itself (sqlite3 storage, zstd compression: :func:`epw_bag.opener.open_bag`
    gives those to :mod:`~epw_bag.rosbags_source`)."""
    if p.is_dir():
        meta_path = p / METADATA_FILE
        if meta_path.is_file():
            info = read_metadata(meta_path)
            if str(info.get("storage_identifier", "")) != "mcap" or info.get("compression_mode"):
                return None
            return open_mcaps_with_metadata(p, info, metadata_files(p, info), tolerant)
        files = sorted(p.glob("*.mcap"), key=natural_key)
        if not files:
            return None
        return open_mcap_files(p, files, tolerant)
    if p.suffix != ".mcap":
        return None
    return open_mcap_files(p, [p], tolerant, lone=True)


def file_present(f: Path, tolerant: bool, problems: list[str]) -> bool:
    """Whether a file the bag lists exists; if not, BagError, or (``tolerant``) a line in
    ``problems`` and False."""
    if f.is_file():
        return True
    msg = f"{f}: listed in the bag but missing"
    if not tolerant:
        raise BagError(msg)
    problems.append(msg)
    return False


def _open_mcaps(
    files: list[Path], tolerant: bool, problems: list[str], lone: bool = False
) -> list[McapFile]:
    """Open each file; in tolerant mode a file that cannot be opened at all is listed in
    ``problems`` and skipped, unless it is a ``lone`` file given by the caller."""
    out: list[McapFile] = []
    try:
        for f in files:
            if not file_present(f, tolerant, problems):
                continue
            try:
                mf = McapFile(f, tolerant=tolerant)
            except BagError as err:
                if lone and tolerant:
                    raise
                if not tolerant:
                    raise BagError(
                        f"{err} -- read it with tolerant=True (bag_tool.py info --tolerant) "
                        "or salvage it with 'bag_tool.py recover'"
                    ) from err
                problems.append(str(err))
                continue
            if mf.info.profile and mf.info.profile != "ros2":
                problems.append(f"{f}: MCAP profile {mf.info.profile!r}, not 'ros2'")
            if not mf.info.complete:
                problems.append(f"{f}: {mf.info.problem}")
            out.append(mf)
    except BaseException:
        for mf in out:
            mf.close()
        raise
    return out


def ros_distro_of(mcaps: list[McapFile]) -> str:
    """ROS distro named by the files' ``rosbag2`` metadata records (the last one wins)."""
    distro = ""
    for mf in mcaps:
        for name, meta in mf.info.metadata:
            if name != "rosbag2":
                continue
            if meta.get("ROS_DISTRO"):
                distro = meta["ROS_DISTRO"]
            try:
                inner = yaml.safe_load(meta.get("serialized_metadata", "") or "{}")
            except yaml.YAMLError:
                continue
            if isinstance(inner, dict) and inner.get("ros_distro"):
                distro = str(inner["ros_distro"])
    return distro


def topics_from_mcaps(mcaps: list[McapFile]) -> dict[str, TopicInfo]:
    """Topic list built from the files' channels, schemas and statistics (as rosbag2's
    storage plugin reports it)."""
    topics: dict[str, TopicInfo] = {}
    for mf in mcaps:
        info = mf.info
        for c in info.channels.values():
            schema = info.schemas.get(c.schema_id)
            where = f"{mf.path} channel {c.topic!r}"
            count = info.channel_counts.get(c.id, 0)
            old = topics.get(c.topic)
            if old is not None:
                topics[c.topic] = TopicInfo(
                    old.name, old.type, old.message_count + count, old.serialization_format,
                    old.offered_qos_profiles, old.type_description_hash,
                )
                continue
            topics[c.topic] = TopicInfo(
                name=c.topic,
                type=schema.name if schema else "",
                message_count=count,
                serialization_format=c.message_encoding,
                offered_qos_profiles=_parse_qos(c.metadata.get("offered_qos_profiles", ""),
                                                where),
                type_description_hash=c.metadata.get("topic_type_hash", ""),
            )
    return topics


def open_mcap_files(p: Path, files: list[Path], tolerant: bool, lone: bool = False) -> Bag:
    """A bag of MCAP ``files`` without ``metadata.yaml`` (``lone``: one file given itself)."""
    problems: list[str] = []
    mcaps = _open_mcaps(files, tolerant, problems, lone)
    try:
        topics = topics_from_mcaps(mcaps)
    except BagError:
        for mf in mcaps:
            mf.close()
        raise
    starts = [m.info.start_time for m in mcaps if m.info.start_time is not None]
    ends = [m.info.end_time for m in mcaps if m.info.end_time is not None]
    return Bag(
        path=p,
        files=[m.path for m in mcaps],
        topics=topics,
        message_count=sum(m.info.message_count for m in mcaps),
        start_ns=min(starts) if starts else None,
        end_ns=max(ends) if ends else None,
        ros_distro=ros_distro_of(mcaps),
        tolerant=tolerant,
        problems=problems,
        _mcaps=mcaps,
    )


def _ns(node: Any, key: str, where: str) -> int:
    try:
        return int(node[key])
    except (KeyError, TypeError, ValueError) as err:
        raise BagError(f"{where}: missing or invalid {key!r}") from err


def read_metadata(meta_path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a ``metadata.yaml`` (version checked)."""
    where = str(meta_path)
    try:
        doc = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise BagError(f"{where}: cannot read ({err})") from err
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{where}: no 'rosbag2_bagfile_information' mapping")
    _ns(info, "version", where)
    return info


def metadata_files(p: Path, info: Mapping[str, Any]) -> list[Path]:
    """The storage files ``relative_file_paths`` of metadata ``info`` lists, in bag ``p``."""
    rel = info.get("relative_file_paths") or []
    if not isinstance(rel, list) or not rel:
        raise BagError(f"{p / METADATA_FILE}: no relative_file_paths")
    return [p / str(r) for r in rel]


def metadata_topics(info: Mapping[str, Any], where: str) -> dict[str, TopicInfo]:
    """The topics of metadata ``info`` (``topics_with_message_count``, any version)."""
    topics: dict[str, TopicInfo] = {}
    for entry in info.get("topics_with_message_count") or []:
        try:
            tm = entry["topic_metadata"]
            name = str(tm["name"])
            topics[name] = TopicInfo(
                name=name,
                type=str(tm["type"]),
                message_count=int(entry.get("message_count", 0)),
                serialization_format=str(tm.get("serialization_format", "cdr")),
                offered_qos_profiles=_parse_qos(tm.get("offered_qos_profiles", ""),
                                                f"{where} topic {name!r}"),
                type_description_hash=str(tm.get("type_description_hash", "") or ""),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise BagError(f"{where}: malformed topics_with_message_count entry ({err})") from err
    return topics


def open_mcaps_with_metadata(
    p: Path, info: dict[str, Any], files: list[Path], tolerant: bool
) -> Bag:
    """The bag ``p`` whose metadata is ``info``, read from the plain MCAP ``files``."""
    where = str(p / METADATA_FILE)
    version = _ns(info, "version", where)
    storage = str(info.get("storage_identifier", ""))
    topics = metadata_topics(info, where)
    meta_count = _ns(info, "message_count", where)
    meta_start = _ns(info.get("starting_time"), "nanoseconds_since_epoch", where)
    meta_duration = _ns(info.get("duration"), "nanoseconds", where)
    problems: list[str] = []
    mcaps = _open_mcaps(files, tolerant, problems)
    # The files are the truth (as after a reindex); metadata.yaml adds topics without
    # messages, QoS and hashes, and is reported where it disagrees.
    try:
        readable = topics_from_mcaps(mcaps)
    except BagError:
        for mf in mcaps:
            mf.close()
        raise
    topics = {
        n: TopicInfo(t.name, t.type, readable[n].message_count if n in readable else 0,
                     t.serialization_format, t.offered_qos_profiles, t.type_description_hash)
        for n, t in topics.items()
    } | {n: t for n, t in readable.items() if n not in topics}
    count = sum(m.info.message_count for m in mcaps)
    starts = [m.info.start_time for m in mcaps if m.info.start_time is not None]
    ends = [m.info.end_time for m in mcaps if m.info.end_time is not None]
    start, end = (min(starts), max(ends)) if starts else (None, None)
    notes: list[str] = []
    if meta_count != count:
        notes.append(f"{METADATA_FILE} says {meta_count} messages, the files hold {count}")
    if count and (meta_start, meta_duration) != (start, (end or 0) - (start or 0)):
        notes.append(
            f"{METADATA_FILE} says start {meta_start} ns, duration {meta_duration} ns; "
            f"the files span {start}..{end} ns"
        )
    return Bag(
        path=p,
        files=files,
        topics=topics,
        message_count=count,
        start_ns=start,
        end_ns=end,
        storage_identifier=storage,
        ros_distro=str(info.get("ros_distro", "") or "") or ros_distro_of(mcaps),
        version=version,
        metadata=info,
        tolerant=tolerant,
        problems=problems,
        notes=notes,
        _mcaps=mcaps,
    )
