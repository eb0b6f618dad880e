"""The bags :mod:`~epw_bag.reader` does not read itself: sqlite3 storage
(``.db3``, rosbag2's default before Iron; metadata v1..v9, v4..v9 tested; db schema 1..4) and
rosbag2's zstd compression, FILE (``.mcap.zstd`` / ``.db3.zstd``) or MESSAGE (each payload a
zstd frame).

- **sqlite3** is read by rosbags (``rosbags.rosbag2.storage_sqlite3.Sqlite3Reader``, one per
  file); :class:`RosbagsBag` only merges the files in log-time order and gives the
  :class:`~epw_bag.reader.Bag` interface.  The topics, QoS and hashes come from
  ``metadata.yaml`` (parsed as for MCAP bags), the message counts and time range from the
  files (the truth, as for MCAP; where the metadata disagrees it is a note).
- **FILE-compressed MCAP** is decompressed into a temporary folder and read by the project's
  MCAP reader (chunk indexes, tolerant mode, metadata records all kept).  A temporary file,
  not a stream or memory: the MCAP reader seeks (summary, chunk indexes), and a bag can be
  larger than RAM.  The copy costs 1.4 s of CPU a GB (437 MB decompressed in 0.59 s CPU,
  2 s wall on a loaded 2-core machine) and is removed on :meth:`close`.
- **MESSAGE compression** (either storage): every payload is decompressed as it is read, as
  rosbags' own ``DirectoryReader`` does.

rosbags' ``DirectoryReader`` is not used whole: it would read split files one after another
(not merged by log time), fail on a missing file even in tolerant mode, and its metadata
parsing would be a second one beside the project's.
"""

from __future__ import annotations

import heapq
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml
import zstandard

from epw_bag.errors import BagError
from epw_bag.reader import (
    Bag,
    TopicInfo,
    file_present,
    metadata_files,
    metadata_topics,
    natural_key,
    open_mcap_files,
    open_mcaps_with_metadata,
)
from epw_bag.writer import METADATA_FILE
from epw_msgs_py.contract import normalize_profile

__all__ = ["RosbagsBag", "open_other_storage", "open_other_files", "STORAGES"]

STORAGES = ("mcap", "sqlite3")
"""Storage identifiers a bag may name."""
_MODES = ("file", "message")


def _compression(info: Mapping[str, Any], where: str) -> str:
    """``''``, ``'file'`` or ``'message'``; a clear error for anything else."""
    mode = str(info.get("compression_mode") or "").strip().lower()
    if mode in ("", "none"):
        return ""
    fmt = str(info.get("compression_format") or "").strip().lower()
    if mode not in _MODES:
        raise BagError(f"{where}: compression_mode {info.get('compression_mode')!r} is not "
                       f"supported (rosbag2 writes '', 'FILE' or 'MESSAGE')")
    if fmt != "zstd":
        raise BagError(f"{where}: compression_format {info.get('compression_format')!r} "
                       f"({mode} compression) is not supported (only 'zstd')")
    return mode


def _decompress_file(src: Path, dst: Path, problems: list[str] | None) -> None:
    """``src`` (one or more zstd frames) -> ``dst``, in bounded memory.  A stream cut off
    inside a frame raises BagError, or with ``problems`` (tolerant) keeps what it held."""
    dctx = zstandard.ZstdDecompressor()
    try:
        with open(src, "rb") as fin, open(dst, "wb") as fout:
            dobj, pending = dctx.decompressobj(), False
            while block := fin.read(1 << 20):
                while block:
                    fout.write(dobj.decompress(block))
                    pending = not dobj.eof
                    block = b""
                    if dobj.eof:  # next frame, if any
                        block, dobj = dobj.unused_data, dctx.decompressobj()
    except OSError as err:
        raise BagError(f"{src}: cannot decompress ({err.strerror or err})") from err
    except zstandard.ZstdError as err:
        raise BagError(f"{src}: not a zstd-compressed file ({err})") from err
    if pending:
        msg = f"{src}: zstd stream cut off inside a frame (the file is truncated)"
        if problems is None:
            raise BagError(msg)
        problems.append(msg + "; reading what it held")


def _decompress_files(
    files: list[Path], tmp: Path, tolerant: bool, problems: list[str]
) -> dict[Path, Path]:
    """Decompress each file into ``tmp`` (named without its ``.zstd``): original -> copy.
    In tolerant mode a missing or undecodable file is listed in ``problems`` and left out."""
    out: dict[Path, Path] = {}
    for f in files:
        if not file_present(f, tolerant, problems):
            continue
        name = f.name[: -len(".zstd")] if f.name.endswith(".zstd") else f.name
        dst = tmp / f"{len(out)}_{name}"
        try:
            _decompress_file(f, dst, problems if tolerant else None)
        except BagError as err:
            if not tolerant:
                raise
            problems.append(str(err))
            continue
        out[f] = dst
    return out


def _rename(text: str, copies: Mapping[Path, Path]) -> str:
    """``text`` naming each decompressed copy by its original file instead."""
    for orig, copy in copies.items():
        text = text.replace(str(copy), f"{orig} (decompressed)")
    return text


@contextmanager
def _named_as(copies: Mapping[Path, Path]) -> Iterator[None]:
    """BagErrors raised inside name the original files, not the temporary copies."""
    try:
        yield
    except BagError as err:
        raise BagError(_rename(str(err), copies)) from err


@dataclass
class _Compressed(Bag):
    """An MCAP :class:`Bag` read from decompressed copies and/or with zstd payloads."""

    message_zstd: bool = False
    tmp: Any = field(default=None, repr=False)

    def records(
        self, topics: Iterable[str] | None = None, *, start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, int, bytes]]:
        inner = super().records(topics, start_ns=start_ns, end_ns=end_ns)
        if not self.message_zstd:
            yield from inner
            return
        dec = _MessageDecompressor(self)
        for topic, lt, pt, data in inner:
            raw = dec(topic, data)
            if raw is not None:
                yield topic, lt, pt, raw

    def close(self) -> None:
        super().close()
        if self.tmp is not None:
            self.tmp.cleanup()
            self.tmp = None


class _MessageDecompressor:
    """One message payload of a MESSAGE-compressed bag -> its CDR bytes, or None for one
    that is not a zstd frame (tolerant: counted in ``problems``; strict: BagError)."""

    def __init__(self, bag: Bag) -> None:
        self.bag = bag
        self.dctx = zstandard.ZstdDecompressor()
        self.bad: dict[str, int] = {}

    def __call__(self, topic: str, data: bytes) -> bytes | None:
        try:
            # decompressobj: a frame need not state its content size
            return self.dctx.decompressobj().decompress(data)
        except zstandard.ZstdError as err:
            msg = (f"{self.bag.path}: a message on {topic} is not a zstd frame ({err}; the "
                   "bag says MESSAGE compression)")
            if not self.bag.tolerant:
                raise BagError(msg) from err
            if topic not in self.bad:
                self.bag.problems.append(msg + " -- such messages are skipped")
            self.bad[topic] = self.bad.get(topic, 0) + 1
            return None


def _wrap(bag: Bag, **extra: Any) -> _Compressed:
    return _Compressed(**{f.name: getattr(bag, f.name) for f in fields(Bag)}, **extra)


def open_other_storage(p: Path, info: dict[str, Any], tolerant: bool) -> Bag:
    """Bag folder ``p`` whose ``metadata.yaml`` (the mapping ``info``) names sqlite3
    storage or zstd compression."""
    where = str(p / METADATA_FILE)
    storage = str(info.get("storage_identifier", ""))
    if storage not in STORAGES:
        raise BagError(f"{where}: storage {storage!r} is not supported "
                       f"(one of {', '.join(STORAGES)})")
    mode = _compression(info, where)
    files = metadata_files(p, info)
    if storage == "mcap":
        if mode != "file":
            return _wrap(open_mcaps_with_metadata(p, info, files, tolerant),
                         message_zstd=mode == "message")
        tmp = tempfile.TemporaryDirectory(prefix="epw_bag_")
        try:
            problems: list[str] = []
            copies = _decompress_files(files, Path(tmp.name), tolerant, problems)
            if not copies:
                raise BagError(f"{p}: no readable file ({'; '.join(problems)})")
            with _named_as(copies):
                bag = open_mcaps_with_metadata(p, info, list(copies.values()), tolerant)
            bag.files = list(copies)  # the bag's own files (name and size), not the copies
            bag.problems = problems + [_rename(s, copies) for s in bag.problems]
            return _wrap(bag, tmp=tmp)
        except BaseException:
            tmp.cleanup()
            raise
    # metadata v1..v3 listed the files under the bag folder's name ("bag/bag_0.db3")
    files = [f if f.exists() or not (p / f.name).exists() else p / f.name for f in files]
    topics = metadata_topics(info, where)
    return RosbagsBag.open(p, files, tolerant, mode, topics=topics, info=info)


def open_other_files(p: Path, tolerant: bool) -> Bag:
    """A lone ``.db3``, ``.db3.zstd`` or ``.mcap.zstd`` file, or a folder of ``.db3`` files
    without ``metadata.yaml``."""
    if p.is_dir():
        return RosbagsBag.open(p, sorted(p.glob("*.db3"), key=natural_key), tolerant, "")
    name = p.name
    if name.endswith(".db3"):
        return RosbagsBag.open(p, [p], tolerant, "")
    if name.endswith(".db3.zstd"):
        return RosbagsBag.open(p, [p], tolerant, "file")
    if name.endswith(".mcap.zstd"):
        tmp = tempfile.TemporaryDirectory(prefix="epw_bag_")
        try:
            problems: list[str] = []
            copies = _decompress_files([p], Path(tmp.name), tolerant, problems)
            if not copies:
                raise BagError("; ".join(problems))
            with _named_as(copies):
                bag = open_mcap_files(copies[p], [copies[p]], tolerant, lone=True)
            bag.path, bag.files = p, [p]
            bag.problems = problems + [_rename(s, copies) for s in bag.problems]
            return _wrap(bag, tmp=tmp)
        except BaseException:
            tmp.cleanup()
            raise
    raise BagError(f"{p}: not a bag (expected a folder, or a .mcap, .db3, .mcap.zstd or "
                   ".db3.zstd file)")


def _qos_of(conn: Any) -> tuple[Mapping[str, Any], ...]:
    """A rosbags connection's QoS as v9 profile maps (for a file without metadata.yaml)."""
    from rosbags.rosbag2.metadata import dump_qos_v9

    profiles = list(getattr(conn.ext, "offered_qos_profiles", None) or [])
    if not profiles:
        return ()
    dumped = dump_qos_v9(profiles)
    if isinstance(dumped, str):
        dumped = yaml.safe_load(dumped) or []
    return tuple(normalize_profile(q) for q in dumped)


@dataclass
class RosbagsBag(Bag):
    """A sqlite3 bag (any schema rosbag2 wrote) read through rosbags, as a :class:`Bag`;
    ``messages`` merge the files in log-time order.  No publish times are stored in sqlite3:
    :meth:`records` gives the log time for both."""

    message_zstd: bool = False
    tmp: Any = field(default=None, repr=False)
    _readers: list[Any] = field(default_factory=list, repr=False)

    @classmethod
    def open(
        cls, p: Path, files: list[Path], tolerant: bool, mode: str, *,
        topics: dict[str, TopicInfo] | None = None, info: dict[str, Any] | None = None,
    ) -> RosbagsBag:
        """Open the sqlite3 ``files`` of bag ``p`` (``mode``: '', 'file' or 'message';
        ``topics``/``info``: its parsed metadata, if it has one)."""
        if not files:
            raise BagError(f"{p}: not a bag (no storage files)")
        problems: list[str] = []
        tmp = tempfile.TemporaryDirectory(prefix="epw_bag_") if mode == "file" else None
        readers: list[Any] = []
        try:
            paths = files
            if tmp is not None:
                copies = _decompress_files(files, Path(tmp.name), tolerant, problems)
                paths = list(copies.values())
                files = list(copies)
            kept: list[Path] = []
            for f, path in zip(files, paths):
                try:
                    readers.append(_open_sqlite(f, path))
                    kept.append(f)
                except BagError as err:
                    if not tolerant:
                        raise
                    problems.append(str(err))
            if not readers:  # (tolerant or not: nothing at all can be read)
                raise BagError("; ".join(problems) or f"{p}: no readable file")
            bag = cls(path=p, files=kept, topics={}, message_count=0, start_ns=None,
                      end_ns=None, storage_identifier="sqlite3", tolerant=tolerant,
                      problems=problems, message_zstd=mode == "message", tmp=tmp,
                      _readers=readers)
            bag._summarize(topics, info)
            return bag
        except BaseException:
            for r in readers:
                r.close()
            if tmp is not None:
                tmp.cleanup()
            raise

    def _summarize(self, meta: dict[str, TopicInfo] | None, info: dict[str, Any] | None
                   ) -> None:
        counts: dict[str, int] = {}
        found: dict[str, TopicInfo] = {}
        starts, ends, total = [], [], 0
        for r in self._readers:
            md = r.metadata
            total += md.message_count
            if md.message_count:
                starts.append(md.start_time)
                ends.append(md.end_time - 1)  # rosbags: one past the last log time
            for conn in r.connections:
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
                found.setdefault(conn.topic, TopicInfo(
                    conn.topic, conn.msgtype, 0, conn.ext.serialization_format,
                    _qos_of(conn), conn.digest or ""))
        base = meta if meta is not None else found
        merged = {n: t for n, t in base.items()} | {
            n: t for n, t in found.items() if n not in base}
        self.topics = {
            n: TopicInfo(t.name, t.type, counts.get(n, 0), t.serialization_format,
                         t.offered_qos_profiles,
                         t.type_description_hash or found.get(n, t).type_description_hash)
            for n, t in merged.items()
        }
        self.message_count = total
        self.start_ns = min(starts) if starts else None
        self.end_ns = max(ends) if ends else None
        if info is None:
            return
        self.metadata = info
        self.version = int(info.get("version", 0)) or None
        self.ros_distro = str(info.get("ros_distro", "") or "")
        where = METADATA_FILE
        try:
            meta_count = int(info["message_count"])
            meta_start = int(info["starting_time"]["nanoseconds_since_epoch"])
            meta_duration = int(info["duration"]["nanoseconds"])
        except (KeyError, TypeError, ValueError) as err:
            raise BagError(f"{self.path / where}: missing or invalid {err}") from err
        if meta_count != total:
            self.notes.append(f"{where} says {meta_count} messages, the files hold {total}")
        if total and (meta_start, meta_duration) != (
                self.start_ns, (self.end_ns or 0) - (self.start_ns or 0)):
            self.notes.append(f"{where} says start {meta_start} ns, duration {meta_duration} "
                              f"ns; the files span {self.start_ns}..{self.end_ns} ns")

    def records(
        self, topics: Iterable[str] | None = None, *, start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, int, bytes]]:
        wanted = None if topics is None else set(topics)
        if wanted is not None and not self.tolerant and (unknown := wanted - set(self.topics)):
            raise BagError(f"{self.path}: no topic {sorted(unknown)} in bag "
                           f"(has {sorted(self.topics)})")
        stop = None if end_ns is None else end_ns + 1  # rosbags: stop is exclusive
        streams = []
        for i, r in enumerate(self._readers):
            conns = [c for c in r.connections if wanted is None or c.topic in wanted]
            if conns:
                streams.append(self._stream(i, r, conns, start_ns, stop))
        merged = streams[0] if len(streams) == 1 else heapq.merge(*streams)
        if self.message_zstd:
            dec = _MessageDecompressor(self)
            for lt, _i, _n, topic, data in merged:
                raw = dec(topic, data)
                if raw is not None:
                    yield topic, lt, lt, raw
        else:
            for lt, _i, _n, topic, data in merged:
                yield topic, lt, lt, data

    def _stream(self, i: int, reader: Any, conns: list[Any], start: int | None,
                stop: int | None) -> Iterator[tuple[int, int, int, str, bytes]]:
        import apsw

        n = 0
        try:
            for conn, lt, data in reader.messages(conns, start, stop):
                yield lt, i, n, conn.topic, data
                n += 1
        except apsw.Error as err:
            msg = f"{self.files[i]}: cannot read message {n} ({err})"
            if not self.tolerant:
                raise BagError(msg) from err
            self.problems.append(msg)

    def definitions(self) -> dict[str, tuple[str, str]]:
        from rosbags.interfaces import MessageDefinitionFormat as F

        out: dict[str, tuple[str, str]] = {}
        for r in self._readers:
            for conn in r.connections:
                d = conn.msgdef
                if d.format != F.NONE and d.data:
                    out.setdefault(conn.msgtype, ("ros2msg" if d.format == F.MSG
                                                  else "ros2idl", d.data))
        return out

    def metadata_records(self) -> list[tuple[str, dict[str, str]]]:
        return []  # sqlite3 has no MCAP metadata records

    def close(self) -> None:
        for r in self._readers:
            r.close()
        self._readers.clear()
        if self.tmp is not None:
            self.tmp.cleanup()
            self.tmp = None


def _open_sqlite(f: Path, path: Path) -> Any:
    """rosbags' reader of the sqlite3 file ``path`` (the bag's file ``f``, or its
    decompressed copy), opened; BagError with one clear line if it is not one."""
    import apsw
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    if not path.is_file():
        raise BagError(f"{f}: listed in the bag but missing")
    if path.stat().st_size == 0:
        raise BagError(f"{f}: empty file (not a rosbag2 sqlite3 database)")
    reader = Sqlite3Reader(path)
    try:
        reader.open()
    except (ReaderError, apsw.Error) as err:
        why = str(err).replace(str(path), str(f))
        raise BagError(f"{f}: not a rosbag2 sqlite3 database ({why})") from err
    except (KeyError, TypeError, ValueError) as err:  # e.g. an unknown definition encoding
        raise BagError(f"{f}: unreadable rosbag2 sqlite3 database ({err!r})") from err
    return reader

