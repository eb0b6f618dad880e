"""MCAP (v0 format) record layout of :mod:`.mcap_reader`.

The magic, the record opcodes, the fixed-size field layouts (little-endian) and the
length-prefixed string / bytes / string-map fields of https://mcap.dev/spec.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import zstandard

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

U8 = struct.Struct("<B")
U16 = struct.Struct("<H")
U32 = struct.Struct("<I")
U64 = struct.Struct("<Q")
REC = struct.Struct("<BQ")
MSG_HEAD = struct.Struct("<BQHIQQ")  # record header + channel, sequence, log, publish time
MSG_FIELDS = struct.Struct("<HIQQ")
CHUNK_HEAD = struct.Struct("<QQQI")
FOOTER = struct.Struct("<BQQQI")  # opcode, length 20, summary_start, offset_start, crc
MAX_U64 = 2**64 - 1


def pack_str(s: str) -> bytes:
    b = s.encode("utf-8")
    return U32.pack(len(b)) + b


def pack_bytes(b: bytes) -> bytes:
    return U32.pack(len(b)) + b


def pack_str_map(d: dict[str, str]) -> bytes:
    body = b"".join(pack_str(k) + pack_str(v) for k, v in d.items())
    return U32.pack(len(body)) + body


def pack_record(op: int, body: bytes) -> bytes:
    return REC.pack(op, len(body)) + body


def read_str(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[pos:pos + n]).decode("utf-8"), pos + n


def read_bytes(buf: bytes | memoryview, pos: int) -> tuple[bytes, int]:
    (n,) = U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("byte array runs past its record")
    return bytes(buf[pos:pos + n]), pos + n


def read_str_map(buf: bytes | memoryview, pos: int) -> tuple[dict[str, str], int]:
    (n,) = U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out: dict[str, str] = {}
    while pos < end:
        k, pos = read_str(buf, pos)
        v, pos = read_str(buf, pos)
        out[k] = v
    return out, end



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


@dataclass(frozen=True)
class AttachmentRef:
    """Where an Attachment record is (``offset``/``length`` of the whole record, bytes) and
    what its index says of it; times in ns."""

    name: str
    media_type: str
    log_time: int
    create_time: int
    offset: int
    length: int


def parse_schema(body: bytes | memoryview) -> Schema:
    (sid,) = U16.unpack_from(body, 0)
    name, p = read_str(body, 2)
    enc, p = read_str(body, p)
    data, _ = read_bytes(body, p)
    return Schema(sid, name, enc, data)


def parse_channel(body: bytes | memoryview) -> Channel:
    cid, sid = struct.unpack_from("<HH", body, 0)
    topic, p = read_str(body, 4)
    enc, p = read_str(body, p)
    meta, _ = read_str_map(body, p)
    return Channel(cid, sid, topic, enc, meta)


def parse_metadata(body: bytes | memoryview) -> tuple[str, dict[str, str]]:
    name, p = read_str(body, 0)
    meta, _ = read_str_map(body, p)
    return name, meta


def parse_attachment(body: bytes | memoryview, offset: int) -> tuple[AttachmentRef, bytes]:
    """``(ref, data)`` of the Attachment record body found at ``offset``; ValueError if its
    CRC (0: not computed) does not match."""
    log_time, create_time = struct.unpack_from("<QQ", body, 0)
    name, p = read_str(body, 16)
    media_type, p = read_str(body, p)
    (size,) = U64.unpack_from(body, p)
    p += 8
    if p + size + 4 > len(body):
        raise ValueError("attachment data runs past its record")
    data = bytes(body[p:p + size])
    (crc,) = U32.unpack_from(body, p + size)
    if crc and zlib.crc32(body[:p + size]) != crc:
        raise ValueError("attachment CRC mismatch")
    return AttachmentRef(name, media_type, log_time, create_time, offset, 9 + len(body)), data


def attachment_body(name: str, media_type: str, data: bytes, log_time: int,
                    create_time: int) -> bytes:
    """The body of an Attachment record (with its CRC)."""
    head = (struct.pack("<QQ", log_time, create_time) + pack_str(name) + pack_str(media_type)
            + U64.pack(len(data)) + data)
    return head + U32.pack(zlib.crc32(head))


def decompress(compression: str, data: bytes, size: int, partial: bool) -> bytes:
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


def chunk_messages(
    records: bytes, channel_ids: set[int] | None, offsets: list[int] | None, partial: bool,
    order: int,
) -> list[tuple[int, int, int, int, bytes]]:
    """Message records of a chunk's bytes (at ``offsets`` if given, else all of them)."""
    out: list[tuple[int, int, int, int, bytes]] = []
    append = out.append
    head = MSG_HEAD.unpack_from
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
    rec = REC.unpack_from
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


def is_sorted(msgs: list[tuple[int, int, int, int, bytes]]) -> bool:
    prev = -1
    for m in msgs:
        if m[0] < prev:
            return False
        prev = m[0]
    return True


def iter_records(buf: bytes, partial: bool) -> Iterator[tuple[int, memoryview]]:
    """Records of a chunk's (or a data run's) bytes; a cut-off last record ends the walk if
    ``partial``, else it is an error."""
    view = memoryview(buf)
    pos, n = 0, len(buf)
    unpack = REC.unpack_from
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
