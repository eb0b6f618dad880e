"""MCAP (v0 format) reader, indexed when it can be and tolerant of crashes when asked.

Every record the specification makes optional may be absent (summary, statistics, repeated
schemas and channels, chunk, message, attachment and metadata indexes, summary offsets,
chunking itself) or padded.  The data section is the truth: the summary is used only when its
Statistics agree with the message indexes (read from the data section; about 16 bytes a
message), else the records are scanned from the start.  In tolerant mode the scan stops quietly
at the first incomplete record and still salvages the complete messages of a cut-off chunk.

Why hand-written (``benchmarks/bench_bag_read.py``, 171,872 messages, one run): reading every
message in log-time order takes 0.80 s here and 11.1 s with the ``mcap`` package's (1.6)
``make_reader`` (13.8x); of the file cut at 5, 10, ... 95 % its seeking reader gives no message,
its streaming reader (the exception caught) 2.0 % fewer than this one (it drops the cut
chunk's complete messages).  Checking the summary against the message indexes costs about
13 ms at opening there (0.7 ms unchecked).
"""

from __future__ import annotations

import heapq
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import zstandard

from epw_bag.errors import BagError
from epw_bag.mcap_records import (
    CHUNK_HEAD,
    FOOTER,
    MAGIC,
    MAX_U64,
    MSG_FIELDS,
    OP_ATTACHMENT,
    OP_ATTACHMENT_INDEX,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    REC,
    U32,
    U64,
    AttachmentRef,
    Channel,
    Schema,
    chunk_messages,
    decompress,
    is_sorted,
    iter_records,
    parse_attachment,
    parse_channel,
    parse_metadata,
    parse_schema,
    read_bytes,
    read_str,
)

__all__ = ["McapFile", "FileInfo", "Schema", "Channel", "AttachmentRef"]

_LOOSE_BLOCK = 4 << 20  # bytes of un-chunked messages read at a time


@dataclass
class _Block:
    """A chunk, or a run of messages outside chunks, in file order."""

    start: int
    end: int
    offset: int  # of the chunk record, or of the first loose message
    length: int  # bytes of the record(s) present in the file
    chunk: bool
    index: dict[int, int] | None = None  # channel id -> offset of its message index record
    index_length: int = 0  # bytes of the message index records after the chunk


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
    attachments: list[AttachmentRef] = field(default_factory=list)
    has_summary: bool = False
    has_statistics: bool = False  # the counts and time range come from a Statistics record
    complete: bool = True  # False: truncated or corrupt; only readable parts are listed
    problem: str = ""
    blocks: list[_Block] = field(default_factory=list)
    stated: tuple[int, int] = (0, 0)  # attachments, metadata records the Statistics count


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
        (hlen,) = U64.unpack_from(head, 9)
        body = f.read(hlen)
        if len(body) < hlen:
            return self._fail(info, "truncated inside the header record")
        try:
            info.profile, p = read_str(body, 0)
            info.library, _ = read_str(body, p)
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
        # Statistics, repeated channels and schemas and the indexes are all optional in a
        # summary (rosbag2's noStatistics / noRepeatedChannels, other writers), and a summary
        # may disagree with the data: then the data section is read
        if self._summary_gaps(info) or not self._summary_agrees(info):
            self._scan(info, summary_start)
        return info

    @staticmethod
    def _summary_gaps(info: FileInfo) -> bool:
        """True if the summary leaves out something the data section must give: the
        statistics, or a channel (or its schema) that the statistics or chunk indexes name."""
        if not info.has_statistics:
            return True
        n_att, n_meta = info.stated
        if n_att > len(info.attachments) or n_meta > len(info.metadata):
            return True  # not all of them are indexed
        named = set(info.channel_counts)
        for blk in info.blocks:
            named |= set(blk.index or ())
        if named - set(info.channels):
            return True
        return any(ch.schema_id and ch.schema_id not in info.schemas
                   for ch in info.channels.values())

    def _summary_agrees(self, info: FileInfo) -> bool:
        """True if the Statistics' count, per-channel counts and time range are those of the
        message indexes of every chunk (then the chunks' time ranges are set from them).
        Costs about 3 ms per 100k messages (one read per chunk)."""
        counts: dict[int, int] = {}
        t_min, t_max = MAX_U64, -1
        for blk in info.blocks:
            if blk.index is None:
                return False  # a chunk without message indexes (or without messages)
            found = self._index_span(blk, counts)
            if found is None:
                return False
            if found[1] >= 0:
                blk.start, blk.end = found
                t_min, t_max = min(t_min, found[0]), max(t_max, found[1])
        total = sum(counts.values())
        if total != info.message_count:
            return False
        if total and (info.start_time, info.end_time) != (t_min, t_max):
            return False
        stated = {c: k for c, k in info.channel_counts.items() if k}
        if stated and stated != counts:  # (an empty map: "not available", spec)
            return False
        info.channel_counts = counts
        return True

    def _index_span(self, blk: _Block, counts: dict[int, int]) -> tuple[int, int] | None:
        """First and last log time (-1, -1 if none) of the message indexes of chunk ``blk``,
        their entries added to ``counts``; None if an index is not where it is said to be."""
        base = blk.offset + blk.length
        offsets = blk.index or {}
        if blk.index_length and all(base <= o < base + blk.index_length
                                    for o in offsets.values()):
            self._f.seek(base)
            region, at = self._f.read(blk.index_length), -base
        else:  # (indexes elsewhere than right after their chunk: read them one by one)
            region, at = b"", 0
        times: list[bytes] = []
        for cid, ioff in offsets.items():
            if region:
                head = region[ioff + at:ioff + at + 15]
            else:
                self._f.seek(ioff)
                head = self._f.read(15)
            if len(head) < 15 or head[0] != OP_MESSAGE_INDEX:
                return None
            (nbytes,) = U32.unpack_from(head, 11)
            start = ioff + at + 15
            body = region[start:start + nbytes] if region else self._f.read(nbytes)
            if len(body) < nbytes or nbytes % 16:
                return None
            if nbytes:
                counts[cid] = counts.get(cid, 0) + nbytes // 16
                times.append(body)
        if not times:
            return -1, -1
        stamps = np.frombuffer(b"".join(times), dtype="<u8")[0::2]
        return int(stamps.min()), int(stamps.max())

    def attachment_data(self, ref: AttachmentRef) -> bytes:
        """The data of one attachment of :attr:`FileInfo.attachments` (CRC checked)."""
        self._f.seek(ref.offset)
        rec = self._f.read(ref.length)
        try:
            if len(rec) < 9 or rec[0] != OP_ATTACHMENT:
                raise ValueError("no attachment record there")
            _ref, data = parse_attachment(rec[9:], ref.offset)
        except (ValueError, struct.error) as err:
            raise BagError(f"{self.path}: attachment {ref.name!r} at byte {ref.offset}: "
                           f"{err}") from err
        return data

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
        op, length, summary_start, _offsets, _crc = FOOTER.unpack(raw)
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
            op, ln = REC.unpack_from(buf, pos)
            body = buf[pos + 9:pos + 9 + ln]
            if len(body) < ln:
                raise ValueError("summary record runs past the footer")
            pos += 9 + ln
            if op == OP_SCHEMA:
                s = parse_schema(body)
                info.schemas[s.id] = s
            elif op == OP_CHANNEL:
                c = parse_channel(body)
                info.channels[c.id] = c
            elif op == OP_STATISTICS:
                stats_seen = True
                (info.message_count, _s, _c, n_att, n_meta, _k, t0,
                 t1) = struct.unpack_from("<QHIIIIQQ", body, 0)
                info.stated = (n_att, n_meta)
                if info.message_count:
                    info.start_time, info.end_time = t0, t1
                counts, _ = read_bytes(body, 42)
                for i in range(0, len(counts), 10):
                    cid, k = struct.unpack_from("<HQ", counts, i)
                    info.channel_counts[cid] = k
            elif op == OP_CHUNK_INDEX:
                t0, t1, off, length = struct.unpack_from("<QQQQ", body, 0)
                (map_len,) = U32.unpack_from(body, 32)
                index = {
                    cid: ioff
                    for cid, ioff in struct.iter_unpack("<HQ", body[36:36 + map_len])
                }
                (ilen,) = U64.unpack_from(body, 36 + map_len)
                chunks.append(_Block(t0, t1, off, length, True, index or None, ilen))
            elif op == OP_ATTACHMENT_INDEX:
                off, length = struct.unpack_from("<QQ", body, 0)
                t_log, t_create = struct.unpack_from("<QQ", body, 16)
                name, p = read_str(body, 40)
                media, _ = read_str(body, p)
                info.attachments.append(AttachmentRef(name, media, t_log, t_create, off, length))
            elif op == OP_METADATA_INDEX:
                off, length = struct.unpack_from("<QQ", body, 0)
                self._f.seek(off)
                rec = self._f.read(length)
                if len(rec) == length and rec[0] == OP_METADATA:
                    info.metadata.append(parse_metadata(rec[9:]))
            elif op == OP_SUMMARY_OFFSET:
                break
        info.has_summary = True
        info.has_statistics = stats_seen
        chunks.sort(key=lambda b: (b.start, b.offset))
        info.blocks = chunks

    def _scan(self, info: FileInfo, stop: int) -> None:
        """Walk the data section record by record, collecting schemas, channels, metadata,
        attachments, message counts and the blocks to read messages from (what the summary
        said of them is replaced); stops at the first incomplete record (an error unless
        tolerant)."""
        f = self._f
        pos = self._data_start
        counts: dict[int, int] = {}
        blocks: list[_Block] = []
        metadata: list[tuple[str, dict[str, str]]] = []
        attachments: list[AttachmentRef] = []
        loose: _Block | None = None
        total, t_min, t_max = 0, MAX_U64, -1
        f.seek(pos)
        while pos + 9 <= stop:
            op, ln = REC.unpack(f.read(9))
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
                    sch = parse_schema(body)
                    info.schemas.setdefault(sch.id, sch)
                elif op == OP_CHANNEL:
                    ch = parse_channel(body)
                    info.channels.setdefault(ch.id, ch)
                elif op == OP_METADATA:
                    metadata.append(parse_metadata(body))
                elif op == OP_ATTACHMENT:
                    attachments.append(parse_attachment(body, pos)[0])
                elif op == OP_MESSAGE:
                    cid, _seq, lt, _pt = MSG_FIELDS.unpack_from(body, 0)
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
        info.metadata = metadata
        info.attachments = attachments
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
            n, t0, t1 = 0, MAX_U64, 0
            for op, rec in iter_records(records, partial):
                if op == OP_MESSAGE:
                    cid, _seq, lt, _pt = MSG_FIELDS.unpack_from(rec, 0)
                    counts[cid] = counts.get(cid, 0) + 1
                    n += 1
                    t0, t1 = min(t0, lt), max(t1, lt)
                elif op == OP_SCHEMA:
                    sch = parse_schema(bytes(rec))
                    info.schemas.setdefault(sch.id, sch)
                elif op == OP_CHANNEL:
                    ch = parse_channel(bytes(rec))
                    info.channels.setdefault(ch.id, ch)
        except (ValueError, struct.error, zstandard.ZstdError) as err:
            self._fail(info, f"chunk at byte {pos} is unreadable ({err})")
            return None
        return _Block(t0 if n else 0, t1, pos, 9 + avail, True), n

    def _chunk_records(self, body: bytes, truncated: bool) -> tuple[bytes, bool]:
        """Decompressed records of a chunk body; ``partial`` if some bytes are missing."""
        t0, t1, usize, crc = CHUNK_HEAD.unpack_from(body, 0)
        comp, p = read_str(body, 28)
        (clen,) = U64.unpack_from(body, p)
        p += 8
        data = body[p:p + clen]
        partial = truncated or len(data) < clen
        try:
            raw = decompress(comp, data, usize, partial)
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
        hi = MAX_U64 if end is None else end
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
            (ln,) = U64.unpack_from(raw, 1)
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
            out = chunk_messages(records, channel_ids, offsets, partial, order)
        except (ValueError, struct.error) as err:
            if self.tolerant:
                return []
            raise BagError(f"{self.path}: block at byte {blk.offset}: {err}") from err
        if not is_sorted(out):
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
            (nbytes,) = U32.unpack_from(head, 11)
            body = f.read(nbytes)
            if len(body) < nbytes or nbytes % 16:
                return None
            found.extend(struct.unpack(f"<{nbytes // 8}Q", body)[1::2])
        found.sort()
        return found
