"""MCAP (v0 format) record layout shared by :mod:`.mcap_writer` and :mod:`.mcap_reader`.

The magic, the record opcodes, the fixed-size field layouts (little-endian) and the
length-prefixed string / bytes / string-map fields of https://mcap.dev/spec.
"""

from __future__ import annotations

import struct

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09  # written by mcap_writer; the reader skips them (as any record)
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

