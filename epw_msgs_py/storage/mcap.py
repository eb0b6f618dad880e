"""Minimal MCAP (v0 format) writer and reader, written for speed and for crash recovery.

The writer produces chunked files (zstd or uncompressed) with message indexes, a summary
section (schemas, channels, statistics, chunk and metadata indexes), summary offsets and CRCs,
so any MCAP reader can seek.  The reader uses the summary when the file has one, otherwise it
scans records from the start; in tolerant mode it stops quietly at the first incomplete record
and still salvages the complete messages of a cut-off chunk.
"""

from __future__ import annotations

import heapq
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import zstandard

from epw_msgs_py.errors import BagError
from epw_msgs_py.validate import integer

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

_U8 = struct.Struct("<B")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<BQHIQQ")  # record header + channel, sequence, log, publish time
_MSG_FIELDS = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_FOOTER = struct.Struct("<BQQQI")  # opcode, length 20, summary_start, offset_start, crc
_MAX_U64 = 2**64 - 1
_LOOSE_BLOCK = 4 << 20  # bytes of un-chunked messages read at a time


def _str(s: str) -> bytes:
    b = s.encode("utf-8")
    return _U32.pack(len(b)) + b


def _bytes(b: bytes) -> bytes:
    return _U32.pack(len(b)) + b


def _str_map(d: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return _U32.pack(len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return _REC.pack(op, len(body)) + body


# ---------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------


class McapWriter:
    """Chunked MCAP writer.  Not thread-safe; call :meth:`close` exactly once.

    ``compression`` is ``"zstd"`` or ``""``; ``chunk_size`` is the uncompressed chunk size
    (bytes) at which a chunk is compressed and written (and the file flushed).
    """

    def __init__(
        self,
        path: Path,
        *,
        profile: str = "ros2",
        library: str = "",
        compression: str = "zstd",
        chunk_size: int = 768 * 1024,
        zstd_level: int = 1,
    ) -> None:
        if compression not in ("zstd", ""):
            raise BagError(f"compression {compression!r}: must be 'zstd' or '' (none)")
        integer("chunk_size", chunk_size, lo=1024, error=BagError)
        self.path = path
        self._f: BinaryIO = open(path, "xb", buffering=1 << 20)
        self._pos = 0
        self._crc = 0
        self._compression = compression
        self._cctx = zstandard.ZstdCompressor(level=zstd_level) if compression else None
        self._chunk_size = chunk_size
        self._schemas: list[bytes] = []  # schema record bodies (summary)
        self._channels: list[bytes] = []  # channel record bodies (summary)
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self.channel_counts: dict[int, int] = {}
        self._buf = bytearray()
        self._index: list[list[int]] = [[]]  # per channel id: flat [log_time, offset, ...]
        self._chunk_has_messages = False
        self._cend = 0
        self._unsorted = False
        self.message_count = 0
        self.start_time: int | None = None
        self.end_time: int | None = None
        self.closed = False
        self._out(MAGIC)
        self._out(_record(OP_HEADER, _str(profile) + _str(library)))

    # -- low level
    def _out(self, data: bytes | bytearray) -> None:
        self._f.write(data)
        self._pos += len(data)
        self._crc = zlib.crc32(data, self._crc)

    @property
    def total_messages(self) -> int:
        """Messages written, including those still in the open chunk."""
        return self.message_count + sum(len(i) for i in self._index) // 2

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; returns its id (1, 2, ...)."""
        sid = len(self._schemas) + 1
        body = _U16.pack(sid) + _str(name) + _str(encoding) + _bytes(data)
        self._schemas.append(body)
        self._put(_record(OP_SCHEMA, body))
        return sid

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        """Register a channel; returns its id (1, 2, ...)."""
        cid = len(self._channels) + 1
        body = (
            _U16.pack(cid) + _U16.pack(schema_id) + _str(topic) + _str(message_encoding)
            + _str_map(metadata)
        )
        self._channels.append(body)
        self._index.append([])
        self.channel_counts[cid] = 0
        self._put(_record(OP_CHANNEL, body))
        return cid

    def _put(self, record: bytes) -> None:
        """A non-message record: into the open chunk if it has messages, else the file."""
        if self._chunk_has_messages:
            self._buf += record
        else:
            self._out(record)

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """Write a Metadata record (outside chunks) and index it in the summary."""
        self.flush_chunk()
        offset = self._pos
        rec = _record(OP_METADATA, _str(name) + _str_map(metadata))
        self._out(rec)
        self._metadata_indexes.append(_U64.pack(offset) + _U64.pack(len(rec)) + _str(name))

    def write_message(
        self, channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes
    ) -> None:
        """Append one message (times in ns) to the open chunk."""
        head = _MSG_HEAD.pack(OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time,
                              publish_time)
        idx = self._index[channel_id]
        buf = self._buf
        idx.append(log_time)
        idx.append(len(buf))
        buf += head
        buf += data
        self._chunk_has_messages = True
        if log_time >= self._cend:
            self._cend = log_time
        else:
            self._unsorted = True
        if len(buf) >= self._chunk_size:
            self.flush_chunk()

    def flush_chunk(self) -> None:
        """Compress and write the open chunk and its message indexes; flush the file."""
        if not self._chunk_has_messages:
            return
        raw = bytes(self._buf)
        start, end, n = _MAX_U64, 0, 0
        for cid, idx in enumerate(self._index):
            if not idx:
                continue
            times = idx[0::2]
            if self._unsorted:
                start = min(start, min(times))
                pairs = sorted(zip(times, idx[1::2], strict=True))
                idx[:] = [v for pair in pairs for v in pair]
            else:
                start = min(start, times[0])
            end = max(end, idx[-2])
            k = len(times)
            n += k
            self.channel_counts[cid] += k
        data = self._cctx.compress(raw) if self._cctx is not None else raw
        chunk_start = self._pos
        body_head = _CHUNK_HEAD.pack(start, end, len(raw), zlib.crc32(raw))
        body_head += _str(self._compression) + _U64.pack(len(data))
        self._out(_REC.pack(OP_CHUNK, len(body_head) + len(data)) + body_head)
        self._out(data)
        chunk_length = self._pos - chunk_start
        index_offsets = bytearray()
        index_start = self._pos
        for cid, idx in enumerate(self._index):
            if not idx:
                continue
            index_offsets += _U16.pack(cid) + _U64.pack(self._pos)
            entries = struct.pack(f"<{len(idx)}Q", *idx)
            self._out(_record(OP_MESSAGE_INDEX, _U16.pack(cid) + _bytes(entries)))
            idx.clear()
        self._chunk_indexes.append(
            struct.pack("<QQQQ", start, end, chunk_start, chunk_length)
            + _bytes(bytes(index_offsets))
            + _U64.pack(self._pos - index_start)
            + _str(self._compression)
            + struct.pack("<QQ", len(data), len(raw))
        )
        self.message_count += n
        self.start_time = start if self.start_time is None else min(self.start_time, start)
        self.end_time = end if self.end_time is None else max(self.end_time, end)
        self._buf = bytearray()
        self._chunk_has_messages = False
        self._cend = 0
        self._unsorted = False
        self._f.flush()

    def close(self) -> None:
        """Write the last chunk, the data end, the summary and the footer."""
        if self.closed:
            return
        self.flush_chunk()
        self._out(_record(OP_DATA_END, _U32.pack(self._crc)))
        summary_start = self._pos
        self._crc = 0  # from here on: summary CRC
        groups: list[tuple[int, int, int]] = []

        def group(op: int, bodies: list[bytes]) -> None:
            if not bodies:
                return
            start = self._pos
            for body in bodies:
                self._out(_record(op, body))
            groups.append((op, start, self._pos - start))

        group(OP_SCHEMA, self._schemas)
        group(OP_CHANNEL, self._channels)
        counts = b"".join(_U16.pack(c) + _U64.pack(k) for c, k in self.channel_counts.items())
        stats = (
            _U64.pack(self.message_count)
            + _U16.pack(len(self._schemas))
            + _U32.pack(len(self._channels))
            + _U32.pack(0)
            + _U32.pack(len(self._metadata_indexes))
            + _U32.pack(len(self._chunk_indexes))
            + _U64.pack(self.start_time or 0)
            + _U64.pack(self.end_time or 0)
            + _bytes(counts)
        )
        group(OP_STATISTICS, [stats])
        group(OP_CHUNK_INDEX, self._chunk_indexes)
        group(OP_METADATA_INDEX, self._metadata_indexes)
        offsets_start = self._pos
        for op, start, length in groups:
            self._out(_record(OP_SUMMARY_OFFSET, _U8.pack(op) + _U64.pack(start)
                              + _U64.pack(length)))
        footer_head = _REC.pack(OP_FOOTER, 20) + _U64.pack(summary_start) + _U64.pack(
            offsets_start
        )
        crc = zlib.crc32(footer_head, self._crc)
        self._f.write(footer_head + _U32.pack(crc) + MAGIC)
        self._f.close()
        self.closed = True

    def discard(self) -> None:
        """Close the file without finishing it (the caller deletes it)."""
        if not self.closed:
            self._f.close()
            self.closed = True


# ---------------------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------------------


@dataclass
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class _Block:
    """A chunk, or a run of messages outside chunks, in file order."""

    start: int
    end: int
    offset: int  # of the chunk record, or of the first loose message
    length: int  # bytes of the record(s) present in the file
    chunk: bool
    index: dict[int, int] | None = None  # channel id -> offset of its message index record


@dataclass
class FileInfo:
    """What one MCAP file holds (from its summary or from a scan)."""

    path: Path
    size: int
    profile: str = ""
    library: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    channel_counts: dict[int, int] = field(default_factory=dict)
    message_count: int = 0
    start_time: int | None = None
    end_time: int | None = None
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    has_summary: bool = False
    complete: bool = True  # False: truncated or corrupt; only readable parts are listed
    problem: str = ""
    blocks: list[_Block] = field(default_factory=list)


def _read_str(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[pos:pos + n]).decode("utf-8"), pos + n


def _read_bytes(buf: bytes | memoryview, pos: int) -> tuple[bytes, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("byte array runs past its record")
    return bytes(buf[pos:pos + n]), pos + n


def _read_str_map(buf: bytes | memoryview, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out: dict[str, str] = {}
    while pos < end:
        k, pos = _read_str(buf, pos)
        v, pos = _read_str(buf, pos)
        out[k] = v
    return out, end


def _parse_schema(body: bytes) -> Schema:
    (sid,) = _U16.unpack_from(body, 0)
    name, p = _read_str(body, 2)
    enc, p = _read_str(body, p)
    data, _ = _read_bytes(body, p)
    return Schema(sid, name, enc, data)


def _parse_channel(body: bytes) -> Channel:
    cid, sid = struct.unpack_from("<HH", body, 0)
    topic, p = _read_str(body, 4)
    enc, p = _read_str(body, p)
    meta, _ = _read_str_map(body, p)
    return Channel(cid, sid, topic, enc, meta)


def _parse_metadata(body: bytes) -> tuple[str, dict[str, str]]:
    name, p = _read_str(body, 0)
    meta, _ = _read_str_map(body, p)
    return name, meta


def _decompress(compression: str, data: bytes, size: int, partial: bool) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        if partial:
            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame  # only for bags written with lz4

        if partial:
            return lz4.frame.LZ4FrameDecompressor().decompress(data)
        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression {compression!r}")


class McapFile:
    """Read access to one MCAP file.  ``tolerant=True`` accepts truncated or corrupt files
    and exposes what is readable (``info.complete`` is then False, ``info.problem`` says why).
    """

    def __init__(self, path: Path, *, tolerant: bool = False) -> None:
        self.path = Path(path)
        self.tolerant = tolerant
        try:
            self._f: BinaryIO = open(self.path, "rb")
        except OSError as err:
            raise BagError(f"{self.path}: cannot open ({err.strerror})") from err
        try:
            self.info = self._open()
        except BaseException:
            self._f.close()
            raise

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- opening
    def _fail(self, info: FileInfo, why: str) -> FileInfo:
        if not self.tolerant:
            raise BagError(f"{self.path}: {why}")
        info.complete = False
        info.problem = info.problem or why
        return info

    def _open(self) -> FileInfo:
        f = self._f
        f.seek(0, 2)
        size = f.tell()
        info = FileInfo(path=self.path, size=size)
        if size == 0:
            raise BagError(f"{self.path}: empty file (no MCAP data)")
        f.seek(0)
        head = f.read(8 + 9)
        if len(head) < 8 or head[:8] != MAGIC:
            raise BagError(f"{self.path}: not an MCAP file (bad magic)")
        if len(head) < 17 or head[8] != OP_HEADER:
            return self._fail(info, "truncated before the header record")
        (hlen,) = _U64.unpack_from(head, 9)
        body = f.read(hlen)
        if len(body) < hlen:
            return self._fail(info, "truncated inside the header record")
        try:
            info.profile, p = _read_str(body, 0)
            info.library, _ = _read_str(body, p)
        except (ValueError, struct.error) as err:
            return self._fail(info, f"corrupt header record ({err})")
        self._data_start = 17 + hlen
        footer = self._footer(size)
        if footer is None:
            self._fail(info, "no footer: the file is truncated (not closed by its writer)")
            self._scan(info, size)
            return info
        summary_start, summary_end = footer
        if not summary_start:  # valid file written without a summary
            self._scan(info, summary_end)
            return info
        try:
            self._read_summary(info, summary_start, summary_end)
        except (ValueError, struct.error) as err:
            info = FileInfo(path=self.path, size=size, profile=info.profile,
                            library=info.library)
            self._fail(info, f"corrupt summary section ({err})")
            self._scan(info, summary_start)
            return info
        if info.message_count and not info.blocks:  # messages outside chunks: find them
            self._scan(info, summary_start, keep_counts=False)
        return info

    def _has_end_magic(self, size: int) -> bool:
        if size < 8 + 9 + 8:
            return False
        self._f.seek(size - 8)
        return self._f.read(8) == MAGIC

    def _footer(self, size: int) -> tuple[int, int] | None:
        """(summary_start, summary_end) if the file ends with a valid footer + magic."""
        if size < 8 + 37 or not self._has_end_magic(size):
            return None
        self._f.seek(size - 37)
        raw = self._f.read(29)
        op, length, summary_start, _offsets, _crc = _FOOTER.unpack(raw)
        if op != OP_FOOTER or length != 20:
            return None
        summary_end = size - 37
        if summary_start == 0:
            return (0, summary_end)
        if not self._data_start <= summary_start <= summary_end:
            return None
        return (summary_start, summary_end)

    def _read_summary(self, info: FileInfo, start: int, end: int) -> None:
        self._f.seek(start)
        buf = self._f.read(end - start)
        pos = 0
        chunks: list[_Block] = []
        stats_seen = False
        while pos + 9 <= len(buf):
            op, ln = _REC.unpack_from(buf, pos)
            body = buf[pos + 9:pos + 9 + ln]
            if len(body) < ln:
                raise ValueError("summary record runs past the footer")
            pos += 9 + ln
            if op == OP_SCHEMA:
                s = _parse_schema(body)
                info.schemas[s.id] = s
            elif op == OP_CHANNEL:
                c = _parse_channel(body)
                info.channels[c.id] = c
            elif op == OP_STATISTICS:
                stats_seen = True
                (info.message_count,) = _U64.unpack_from(body, 0)
                t0, t1 = struct.unpack_from("<QQ", body, 8 + 2 + 4 * 4)
                if info.message_count:
                    info.start_time, info.end_time = t0, t1
                counts, _ = _read_bytes(body, 42)
                for i in range(0, len(counts), 10):
                    cid, k = struct.unpack_from("<HQ", counts, i)
                    info.channel_counts[cid] = k
            elif op == OP_CHUNK_INDEX:
                t0, t1, off, length = struct.unpack_from("<QQQQ", body, 0)
                (map_len,) = _U32.unpack_from(body, 32)
                index = {
                    cid: ioff
                    for cid, ioff in struct.iter_unpack("<HQ", body[36:36 + map_len])
                }
                chunks.append(_Block(t0, t1, off, length, True, index or None))
            elif op == OP_METADATA_INDEX:
                off, length = struct.unpack_from("<QQ", body, 0)
                self._f.seek(off)
                rec = self._f.read(length)
                if len(rec) == length and rec[0] == OP_METADATA:
                    info.metadata.append(_parse_metadata(rec[9:]))
            elif op == OP_SUMMARY_OFFSET:
                break
        info.has_summary = True
        chunks.sort(key=lambda b: (b.start, b.offset))
        info.blocks = chunks
        if not stats_seen:
            raise ValueError("summary has no statistics record")

    def _scan(self, info: FileInfo, stop: int, keep_counts: bool = True) -> None:
        """Walk the data section record by record, collecting schemas, channels, metadata,
        message counts and the blocks to read messages from; stops at the first incomplete
        record (an error unless tolerant)."""
        f = self._f
        pos = self._data_start
        counts: dict[int, int] = {}
        blocks: list[_Block] = []
        metadata: list[tuple[str, dict[str, str]]] = []
        loose: _Block | None = None
        total, t_min, t_max = 0, _MAX_U64, -1
        f.seek(pos)
        while pos + 9 <= stop:
            op, ln = _REC.unpack(f.read(9))
            body_end = pos + 9 + ln
            if op in (OP_DATA_END, OP_FOOTER):
                break
            if op == OP_CHUNK:
                if loose is not None:
                    blocks.append(loose)
                    loose = None
                found = self._scan_chunk(info, pos, ln, stop, counts)
                if found is None:
                    break
                blk, n = found
                blocks.append(blk)
                if n:
                    total += n
                    t_min, t_max = min(t_min, blk.start), max(t_max, blk.end)
                if body_end > stop:
                    break
                pos = body_end
                f.seek(pos)
                continue
            if body_end > stop:
                self._fail(info, f"record at byte {pos} is cut off (file truncated)")
                break
            body = f.read(ln)
            try:
                if op == OP_SCHEMA:
                    sch = _parse_schema(body)
                    info.schemas.setdefault(sch.id, sch)
                elif op == OP_CHANNEL:
                    ch = _parse_channel(body)
                    info.channels.setdefault(ch.id, ch)
                elif op == OP_METADATA:
                    metadata.append(_parse_metadata(body))
                elif op == OP_MESSAGE:
                    cid, _seq, lt, _pt = _MSG_FIELDS.unpack_from(body, 0)
                    counts[cid] = counts.get(cid, 0) + 1
                    total += 1
                    t_min, t_max = min(t_min, lt), max(t_max, lt)
                    if loose is None:
                        loose = _Block(lt, lt, pos, 0, False)
                    loose.start, loose.end = min(loose.start, lt), max(loose.end, lt)
                    loose.length = body_end - loose.offset
                    if loose.length >= _LOOSE_BLOCK:
                        blocks.append(loose)
                        loose = None
            except (ValueError, struct.error) as err:
                self._fail(info, f"corrupt record at byte {pos} ({err})")
                break
            pos = body_end
        if loose is not None:
            blocks.append(loose)
        blocks.sort(key=lambda blk: (blk.start, blk.offset))
        info.blocks = blocks
        if not info.metadata:
            info.metadata = metadata
        if keep_counts:
            info.channel_counts = counts
            info.message_count = total
            info.start_time, info.end_time = (t_min, t_max) if total else (None, None)

    def _scan_chunk(
        self, info: FileInfo, pos: int, ln: int, stop: int, counts: dict[int, int]
    ) -> tuple[_Block, int] | None:
        """Read the chunk record at ``pos`` (possibly cut off) and count its messages."""
        avail = min(ln, stop - pos - 9)
        body = self._f.read(avail)
        truncated = avail < ln
        if truncated:
            self._fail(info, f"chunk at byte {pos} is cut off (file truncated)")
        try:
            records, partial = self._chunk_records(body, truncated)
            n, t0, t1 = 0, _MAX_U64, 0
            for op, rec in _iter_records(records, partial):
                if op == OP_MESSAGE:
                    cid, _seq, lt, _pt = _MSG_FIELDS.unpack_from(rec, 0)
                    counts[cid] = counts.get(cid, 0) + 1
                    n += 1
                    t0, t1 = min(t0, lt), max(t1, lt)
                elif op == OP_SCHEMA:
                    sch = _parse_schema(bytes(rec))
                    info.schemas.setdefault(sch.id, sch)
                elif op == OP_CHANNEL:
                    ch = _parse_channel(bytes(rec))
                    info.channels.setdefault(ch.id, ch)
        except (ValueError, struct.error, zstandard.ZstdError) as err:
            self._fail(info, f"chunk at byte {pos} is unreadable ({err})")
            return None
        return _Block(t0 if n else 0, t1, pos, 9 + avail, True), n

    def _chunk_records(self, body: bytes, truncated: bool) -> tuple[bytes, bool]:
        """Decompressed records of a chunk body; ``partial`` if some bytes are missing."""
        t0, t1, usize, crc = _CHUNK_HEAD.unpack_from(body, 0)
        comp, p = _read_str(body, 28)
        (clen,) = _U64.unpack_from(body, p)
        p += 8
        data = body[p:p + clen]
        partial = truncated or len(data) < clen
        try:
            raw = _decompress(comp, data, usize, partial)
        except (zstandard.ZstdError, RuntimeError) as err:
            if not self.tolerant:
                raise ValueError(f"cannot decompress ({err})") from err
            raw = b""
        if not partial and crc and zlib.crc32(raw) != crc and not self.tolerant:
            raise ValueError("chunk CRC mismatch")
        return raw, partial or len(raw) < usize

    # -- messages
    def iter_messages(
        self, channel_ids: set[int] | None = None, start: int | None = None,
        end: int | None = None,
    ) -> Iterator[tuple[int, int, int, int, bytes]]:
        """``(log_time, order, channel_id, publish_time, data)`` in log-time order (file
        order on ties);
        ``start``/``end`` bound log time (inclusive, ns)."""
        blocks = self.info.blocks
        lo = -1 if start is None else start
        hi = _MAX_U64 if end is None else end
        heap: list[tuple[int, int, int, int, bytes]] = []
        order = 0
        for i, blk in enumerate(blocks):
            if blk.end < lo or blk.start > hi:
                continue
            msgs = self._load_block(blk, channel_ids, order)
            order += len(msgs) + 1
            nxt = blocks[i + 1].start if i + 1 < len(blocks) else None
            if not heap and (nxt is None or nxt >= blk.end):
                for m in msgs:
                    if lo <= m[0] <= hi:
                        yield m
                continue
            for m in msgs:
                heapq.heappush(heap, m)
            while heap and (nxt is None or heap[0][0] < nxt):
                m = heapq.heappop(heap)
                if lo <= m[0] <= hi:
                    yield m
        while heap:
            m = heapq.heappop(heap)
            if lo <= m[0] <= hi:
                yield m

    def _load_block(
        self, blk: _Block, channel_ids: set[int] | None, order: int
    ) -> list[tuple[int, int, int, int, bytes]]:
        """Messages of one block (only ``channel_ids`` if given) sorted by log time, ties in
        file order, each ``(log_time, order, channel_id, publish_time, data)``."""
        f = self._f
        f.seek(blk.offset)
        raw = f.read(blk.length)
        if blk.chunk:
            if len(raw) < 9 or raw[0] != OP_CHUNK:
                if self.tolerant:
                    return []
                raise BagError(f"{self.path}: no chunk at byte {blk.offset}")
            (ln,) = _U64.unpack_from(raw, 1)
            try:
                records, partial = self._chunk_records(raw[9:], len(raw) < 9 + ln)
            except (ValueError, struct.error, zstandard.ZstdError) as err:
                if self.tolerant:
                    return []
                raise BagError(f"{self.path}: chunk at byte {blk.offset}: {err}") from err
        else:
            records, partial = raw, False
        offsets = None
        if channel_ids is not None and blk.index is not None and not partial:
            offsets = self._indexed_offsets(blk.index, channel_ids)
        try:
            out = _messages(records, channel_ids, offsets, partial, order)
        except (ValueError, struct.error) as err:
            if self.tolerant:
                return []
            raise BagError(f"{self.path}: block at byte {blk.offset}: {err}") from err
        if not _is_sorted(out):
            out.sort()
        return out

    def _indexed_offsets(self, index: dict[int, int], channel_ids: set[int]) -> list[int] | None:
        """Offsets in the chunk of the wanted channels' messages, from the message indexes
        (None if an index record is unreadable: then the chunk is walked)."""
        f = self._f
        found: list[int] = []
        for cid in channel_ids:
            ioff = index.get(cid)
            if ioff is None:
                continue
            f.seek(ioff)
            head = f.read(9 + 6)
            if len(head) < 15 or head[0] != OP_MESSAGE_INDEX:
                return None
            (nbytes,) = _U32.unpack_from(head, 11)
            body = f.read(nbytes)
            if len(body) < nbytes or nbytes % 16:
                return None
            found.extend(struct.unpack(f"<{nbytes // 8}Q", body)[1::2])
        found.sort()
        return found


def _messages(
    records: bytes, channel_ids: set[int] | None, offsets: list[int] | None, partial: bool,
    order: int,
) -> list[tuple[int, int, int, int, bytes]]:
    """Message records of a chunk's bytes (at ``offsets`` if given, else all of them)."""
    out: list[tuple[int, int, int, int, bytes]] = []
    append = out.append
    head = _MSG_HEAD.unpack_from
    n = len(records)
    if offsets is not None:
        for pos in offsets:
            op, ln, cid, _seq, lt, pt = head(records, pos)
            end = pos + 9 + ln
            if op != OP_MESSAGE or end > n:
                raise ValueError(f"message index points at no message (byte {pos})")
            order += 1
            append((lt, order, cid, pt, records[pos + 31:end]))
        return out
    rec = _REC.unpack_from
    pos = 0
    last = n - 31  # from here on a record may be shorter than a message header
    while pos < n:
        if pos <= last:
            op, ln, cid, _seq, lt, pt = head(records, pos)  # fields valid if op is a message
        elif pos + 9 <= n:
            op, ln = rec(records, pos)
        elif partial:
            break
        else:
            raise ValueError(f"record header cut off at byte {pos}")
        end = pos + 9 + ln
        if end > n:
            if partial:
                break
            raise ValueError(f"record at byte {pos} runs past the chunk")
        if op == OP_MESSAGE and pos <= last and (channel_ids is None or cid in channel_ids):
            order += 1
            append((lt, order, cid, pt, records[pos + 31:end]))
        pos = end
    return out


def _is_sorted(msgs: list[tuple[int, int, int, int, bytes]]) -> bool:
    prev = -1
    for m in msgs:
        if m[0] < prev:
            return False
        prev = m[0]
    return True


def _iter_records(buf: bytes, partial: bool) -> Iterator[tuple[int, memoryview]]:
    """Records of a chunk's (or a data run's) bytes; a cut-off last record ends the walk if
    ``partial``, else it is an error."""
    view = memoryview(buf)
    pos, n = 0, len(buf)
    unpack = _REC.unpack_from
    while pos < n:
        if pos + 9 > n:
            if partial:
                return
            raise ValueError(f"record header cut off at byte {pos}")
        op, ln = unpack(buf, pos)
        end = pos + 9 + ln
        if end > n:
            if partial:
                return
            raise ValueError(f"record at byte {pos} runs past the chunk")
        yield op, view[pos + 9:end]
        pos = end
