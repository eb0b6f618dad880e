"""Chunked MCAP (v0 format) writer, written for speed and for crash recovery.

It produces chunked files (zstd or uncompressed) with message indexes, a summary section
(schemas, channels, statistics, chunk, attachment and metadata indexes), summary offsets and
CRCs, so any MCAP reader can seek; every finished chunk is flushed, so a crash loses at most
the open one.

No longer the bags' default writer (foxglove-sdk's is, see :mod:`.mcap_backends`): kept as
backend ``hand``, the baseline of ``scripts/bench_bag_writer.py``.  Measured there in one run
(161,130 messages of 120 B, zstd, CPU time): 2.30 µs a message against foxglove-sdk's 2.20
and the ``mcap`` package's 10.92; on the recorder's path (a lockstep SIL) 24.3 against 23.4
and 35.1 (README, "Benchmarks").
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import BinaryIO

import zstandard

from epw_msgs_py.errors import BagError
from epw_msgs_py.storage.mcap_records import (
    CHUNK_HEAD,
    MAGIC,
    MAX_U64,
    MSG_HEAD,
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
    U8,
    U16,
    U32,
    U64,
    pack_bytes,
    pack_record,
    pack_str,
    pack_str_map,
)
from epw_msgs_py.validate import integer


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
        self._attachment_indexes: list[bytes] = []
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
        self._out(pack_record(OP_HEADER, pack_str(profile) + pack_str(library)))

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
        body = U16.pack(sid) + pack_str(name) + pack_str(encoding) + pack_bytes(data)
        self._schemas.append(body)
        self._put(pack_record(OP_SCHEMA, body))
        return sid

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        """Register a channel; returns its id (1, 2, ...)."""
        cid = len(self._channels) + 1
        body = (
            U16.pack(cid) + U16.pack(schema_id) + pack_str(topic) + pack_str(message_encoding)
            + pack_str_map(metadata)
        )
        self._channels.append(body)
        self._index.append([])
        self.channel_counts[cid] = 0
        self._put(pack_record(OP_CHANNEL, body))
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
        rec = pack_record(OP_METADATA, pack_str(name) + pack_str_map(metadata))
        self._out(rec)
        self._metadata_indexes.append(U64.pack(offset) + U64.pack(len(rec)) + pack_str(name))

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int,
                       create_time: int) -> None:
        """Write an Attachment record (outside chunks, with its CRC) and index it."""
        self.flush_chunk()
        offset = self._pos
        body = (U64.pack(log_time) + U64.pack(create_time) + pack_str(name) + pack_str(media_type)
                + U64.pack(len(data)) + data)
        body += U32.pack(zlib.crc32(body))
        rec = pack_record(OP_ATTACHMENT, body)
        self._out(rec)
        self._attachment_indexes.append(
            U64.pack(offset) + U64.pack(len(rec)) + U64.pack(log_time) + U64.pack(create_time)
            + U64.pack(len(data)) + pack_str(name) + pack_str(media_type))

    def write_message(
        self, channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes
    ) -> None:
        """Append one message (times in ns) to the open chunk."""
        head = MSG_HEAD.pack(OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time,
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
        start, end, n = MAX_U64, 0, 0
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
        body_head = CHUNK_HEAD.pack(start, end, len(raw), zlib.crc32(raw))
        body_head += pack_str(self._compression) + U64.pack(len(data))
        self._out(REC.pack(OP_CHUNK, len(body_head) + len(data)) + body_head)
        self._out(data)
        chunk_length = self._pos - chunk_start
        index_offsets = bytearray()
        index_start = self._pos
        for cid, idx in enumerate(self._index):
            if not idx:
                continue
            index_offsets += U16.pack(cid) + U64.pack(self._pos)
            entries = struct.pack(f"<{len(idx)}Q", *idx)
            self._out(pack_record(OP_MESSAGE_INDEX, U16.pack(cid) + pack_bytes(entries)))
            idx.clear()
        self._chunk_indexes.append(
            struct.pack("<QQQQ", start, end, chunk_start, chunk_length)
            + pack_bytes(bytes(index_offsets))
            + U64.pack(self._pos - index_start)
            + pack_str(self._compression)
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
        self._out(pack_record(OP_DATA_END, U32.pack(self._crc)))
        summary_start = self._pos
        self._crc = 0  # from here on: summary CRC
        groups: list[tuple[int, int, int]] = []

        def group(op: int, bodies: list[bytes]) -> None:
            if not bodies:
                return
            start = self._pos
            for body in bodies:
                self._out(pack_record(op, body))
            groups.append((op, start, self._pos - start))

        group(OP_SCHEMA, self._schemas)
        group(OP_CHANNEL, self._channels)
        counts = b"".join(U16.pack(c) + U64.pack(k) for c, k in self.channel_counts.items())
        stats = (
            U64.pack(self.message_count)
            + U16.pack(len(self._schemas))
            + U32.pack(len(self._channels))
            + U32.pack(len(self._attachment_indexes))
            + U32.pack(len(self._metadata_indexes))
            + U32.pack(len(self._chunk_indexes))
            + U64.pack(self.start_time or 0)
            + U64.pack(self.end_time or 0)
            + pack_bytes(counts)
        )
        group(OP_STATISTICS, [stats])
        group(OP_CHUNK_INDEX, self._chunk_indexes)
        group(OP_ATTACHMENT_INDEX, self._attachment_indexes)
        group(OP_METADATA_INDEX, self._metadata_indexes)
        offsets_start = self._pos
        for op, start, length in groups:
            self._out(pack_record(OP_SUMMARY_OFFSET, U8.pack(op) + U64.pack(start)
                              + U64.pack(length)))
        footer_head = REC.pack(OP_FOOTER, 20) + U64.pack(summary_start) + U64.pack(
            offsets_start
        )
        crc = zlib.crc32(footer_head, self._crc)
        self._f.write(footer_head + U32.pack(crc) + MAGIC)
        self._f.close()
        self.closed = True

    def discard(self) -> None:
        """Close the file without finishing it (the caller deletes it)."""
        if not self.closed:
            self._f.close()
            self.closed = True

