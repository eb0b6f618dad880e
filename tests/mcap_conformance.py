"""The MCAP conformance suite's files (foxglove/mcap ``tests/conformance``), rebuilt here.

foxglove/mcap generates its reader test files from six inputs (NoData, OneSchemalessMessage,
OneMessage, OneAttachment, OneMetadata, TenMessages) and every sensible combination of ten
feature flags: ``ch`` chunks, ``mx`` message indexes, ``st`` statistics, ``rsh``/``rch``
schemas/channels repeated in the summary, ``ax``/``mdx`` attachment/metadata indexes, ``chx``
chunk indexes, ``sum`` summary offsets, ``pad`` extra bytes at the end of every record that
may have them.  This module follows its ``scripts/generate-inputs.ts`` and
``variants/generateTestVariants.ts`` record by record (hand-assembled: the ``mcap`` package's
writer can neither pad records nor leave out Data End), so the 416 files are byte-identical
to the suite's (``tests/golden/mcap_conformance.sha256`` holds the SHA-256 of each file, as
its Git LFS pointers give them, commit 37cb2d1b of foxglove/mcap).
"""

from __future__ import annotations

import itertools
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from epw_bag.mcap_records import (
    MAGIC,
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
    pack_bytes,
    pack_str,
    pack_str_map,
)

FEATURES = ("ch", "mx", "st", "rsh", "rch", "ax", "mdx", "chx", "sum", "pad")
PAD = b"\x01\xff\xff"  # what the suite's record builder appends with padRecords


@dataclass(frozen=True)
class Rec:
    """One input record: ``kind`` is Schema, Channel, Message, Attachment or Metadata."""

    kind: str
    f: dict[str, object] = field(default_factory=dict)


def _schema() -> Rec:
    return Rec("Schema", {"id": 1, "name": "Example", "encoding": "c", "data": b"\x04\x05\x06"})


def _channel(schema_id: int, encoding: str, meta: dict[str, str], topic: str = "example") -> Rec:
    return Rec("Channel", {"id": 1, "schema_id": schema_id, "topic": topic,
                           "encoding": encoding, "metadata": meta})


def _message(log: int, pub: int, seq: int) -> Rec:
    return Rec("Message", {"channel": 1, "seq": seq, "log": log, "pub": pub,
                           "data": b"\x01\x02\x03"})


INPUTS: dict[str, list[Rec]] = {
    "NoData": [],
    "OneSchemalessMessage": [_channel(0, "text", {}), _message(2, 1, 10)],
    "OneMessage": [_schema(), _channel(1, "a", {"foo": "bar"}), _message(2, 1, 10)],
    "OneAttachment": [Rec("Attachment", {"name": "myFile",
                                         "media_type": "application/octet-stream",
                                         "log": 2, "create": 1, "data": b"\x01\x02\x03"})],
    "OneMetadata": [Rec("Metadata", {"name": "myMetadata", "metadata": {"foo": "bar"}})],
    "TenMessages": [_schema(), _channel(1, "a", {"foo": "bar"})] + [
        _message(t, t, seq) for seq, t in enumerate((0, 2, 1, 3, 3, 5, 4, 7, 8, 9))
    ],
}


def _sensible(kinds: set[str], feats: frozenset[str]) -> bool:
    """generateTestVariants' rules: a feature only where the data gives it something."""
    if "ax" in feats and "Attachment" not in kinds:
        return False
    if "mdx" in feats and "Metadata" not in kinds:
        return False
    if "rsh" in feats and "Schema" not in kinds:
        return False
    if "rch" in feats and "Channel" not in kinds:
        return False
    if not kinds & {"Message", "Channel", "Schema"} and feats & {"ch", "chx", "mx"}:
        return False
    if "sum" in feats and not feats & {"chx", "rsh", "rch", "mdx", "ax", "st"}:
        return False
    return not (feats & {"chx", "mx"} and "ch" not in feats)


def variants() -> Iterator[tuple[str, str, frozenset[str]]]:
    """``(name, input name, features)`` of every file of the suite (416 of them)."""
    for base, records in INPUTS.items():
        kinds = {r.kind for r in records}
        for k in range(len(FEATURES) + 1):
            for combo in itertools.combinations(FEATURES, k):
                feats = frozenset(combo)
                if _sensible(kinds, feats):
                    yield "-".join([base, *sorted(feats)]), base, feats


class _Builder:
    """McapRecordBuilder: records into one buffer, optionally padded."""

    def __init__(self, pad: bool) -> None:
        self.buf = bytearray()
        self.pad = PAD if pad else b""

    def record(self, op: int, body: bytes, paddable: bool = True) -> int:
        """Append a record; returns its length in bytes (opcode and length included)."""
        if paddable:
            body += self.pad
        self.buf += struct.pack("<BQ", op, len(body)) + body
        return 9 + len(body)

    def schema(self, r: Rec) -> None:
        f = r.f
        self.record(OP_SCHEMA, struct.pack("<H", f["id"]) + pack_str(f["name"])
                    + pack_str(f["encoding"]) + pack_bytes(f["data"]))

    def channel(self, r: Rec) -> None:
        f = r.f
        self.record(OP_CHANNEL, struct.pack("<HH", f["id"], f["schema_id"]) + pack_str(f["topic"])
                    + pack_str(f["encoding"]) + pack_str_map(f["metadata"]))

    def message(self, r: Rec) -> None:
        f = r.f
        self.record(OP_MESSAGE, struct.pack("<HIQQ", f["channel"], f["seq"], f["log"], f["pub"])
                    + f["data"], paddable=False)


def build(base: str, feats: frozenset[str]) -> bytes:
    """The bytes of the suite's file ``base`` with features ``feats`` (see ``generateFile``)."""
    records = INPUTS[base]
    b = _Builder("pad" in feats)
    b.buf += MAGIC
    b.record(OP_HEADER, pack_str("") + pack_str(""))
    chunk = _Builder(False) if "ch" in feats else None
    index: dict[int, list[tuple[int, int]]] | None = {} if "mx" in feats else None
    c_start = c_end = n_in_chunk = 0
    metadata_idx: list[bytes] = []
    attachment_idx: list[bytes] = []
    chunk_idx: list[bytes] = []
    n_msg = n_ch = n_sch = n_att = n_meta = 0
    t0: int | None = None
    t1: int | None = None
    counts: dict[int, int] = {}
    for r in records:
        f = r.f
        if r.kind == "Schema":
            n_sch += 1
            (chunk or b).schema(r)
        elif r.kind == "Channel":
            n_ch += 1
            if chunk is not None and index is not None:
                index.setdefault(f["id"], [])
            (chunk or b).channel(r)
        elif r.kind == "Message":
            n_msg += 1
            counts[f["channel"]] = counts.get(f["channel"], 0) + 1
            lt = f["log"]
            if chunk is not None:
                if n_in_chunk == 0 or lt < c_start:
                    c_start = lt
                if n_in_chunk == 0 or lt > c_end:
                    c_end = lt
                if index is not None:
                    index.setdefault(f["channel"], []).append((lt, len(chunk.buf)))
                n_in_chunk += 1
            (chunk or b).message(r)
            t0 = lt if t0 is None or lt < t0 else t0
            t1 = lt if t1 is None or lt > t1 else t1
        elif r.kind == "Attachment":
            n_att += 1
            offset = len(b.buf)
            body = (struct.pack("<QQ", f["log"], f["create"]) + pack_str(f["name"])
                    + pack_str(f["media_type"]) + struct.pack("<Q", len(f["data"])) + f["data"])
            length = b.record(OP_ATTACHMENT, body + struct.pack("<I", zlib.crc32(body)))
            if "ax" in feats:
                attachment_idx.append(
                    struct.pack("<QQQQQ", offset, length, f["log"], f["create"], len(f["data"]))
                    + pack_str(f["name"]) + pack_str(f["media_type"]))
        elif r.kind == "Metadata":
            n_meta += 1
            offset = len(b.buf)
            length = b.record(OP_METADATA, pack_str(f["name"]) + pack_str_map(f["metadata"]))
            if "mdx" in feats:
                metadata_idx.append(struct.pack("<QQ", offset, length) + pack_str(f["name"]))
    if chunk is not None:
        raw = bytes(chunk.buf)
        chunk_offset = len(b.buf)
        chunk_len = b.record(OP_CHUNK, struct.pack("<QQQI", c_start, c_end, len(raw),
                                                   zlib.crc32(raw))
                             + pack_str("") + struct.pack("<Q", len(raw)) + raw, paddable=False)
        offsets: list[tuple[int, int]] = []
        mi_len = 0
        for cid, entries in (index or {}).items():
            offsets.append((cid, len(b.buf)))
            mi_len += b.record(OP_MESSAGE_INDEX, struct.pack("<H", cid) + pack_bytes(
                b"".join(struct.pack("<QQ", t, o) for t, o in entries)))
        if "chx" in feats:
            chunk_idx.append(
                struct.pack("<QQQQ", c_start, c_end, chunk_offset, chunk_len)
                + pack_bytes(b"".join(struct.pack("<HQ", c, o) for c, o in offsets))
                + struct.pack("<Q", mi_len) + pack_str("")
                + struct.pack("<QQ", len(raw), len(raw)))
    b.record(OP_DATA_END, struct.pack("<I", zlib.crc32(bytes(b.buf))), paddable=False)
    summary_start = len(b.buf)
    groups: list[tuple[int, int, int]] = []

    def group(op: int, write: object) -> None:
        start = len(b.buf)
        write()  # type: ignore[operator]
        if len(b.buf) != start:
            groups.append((op, start, len(b.buf) - start))

    def repeated(kind: str) -> None:
        for r in records:
            if r.kind == kind:
                (b.schema if kind == "Schema" else b.channel)(r)

    group(OP_SCHEMA, lambda: repeated("Schema") if "rsh" in feats else None)
    group(OP_CHANNEL, lambda: repeated("Channel") if "rch" in feats else None)

    def stats() -> None:
        if "st" in feats:
            b.record(OP_STATISTICS, struct.pack(
                "<QHIIIIQQ", n_msg, n_sch, n_ch, n_att, n_meta, 1 if chunk is not None else 0,
                t0 or 0, t1 or 0) + pack_bytes(
                    b"".join(struct.pack("<HQ", c, k) for c, k in counts.items())))

    group(OP_STATISTICS, stats)
    for op, bodies in ((OP_METADATA_INDEX, metadata_idx), (OP_ATTACHMENT_INDEX, attachment_idx),
                       (OP_CHUNK_INDEX, chunk_idx)):
        group(op, lambda op=op, bodies=bodies: [b.record(op, body) for body in bodies])
    has_summary = len(b.buf) != summary_start
    offsets_start = 0
    if "sum" in feats:
        offsets_start = len(b.buf)
        for op, start, length in groups:
            b.record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length))
    head = struct.pack("<BQQQ", OP_FOOTER, 20, summary_start if has_summary else 0,
                       offsets_start)
    crc = zlib.crc32(head, zlib.crc32(bytes(b.buf[summary_start:])))
    b.buf += head + struct.pack("<I", crc) + MAGIC
    return bytes(b.buf)


def write_all(folder: Path) -> dict[str, Path]:
    """Write every file of the suite into ``folder``; name -> path."""
    out: dict[str, Path] = {}
    for name, base, feats in variants():
        path = folder / f"{name}.mcap"
        path.write_bytes(build(base, feats))
        out[name] = path
    return out
