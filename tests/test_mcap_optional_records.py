"""Every record the MCAP specification makes optional may be missing: statistics, channels
and schemas repeated in the summary, chunking, message and chunk indexes, summary offsets.
The project's reader must give what the ``mcap`` library's streaming reader finds in the data
section (message count, topics, types, time range), and the bag tool must list it all."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import IndexType, Writer

from epw_bag import tools as bag_tool
from epw_bag.mcap_reader import McapFile
from epw_bag.opener import open_bag
from epw_bag.tools import format_info

VARIANTS = {
    "all records": {},
    "no statistics": {"use_statistics": False},
    "channels only in the data": {"repeat_channels": False},
    "schemas only in the data": {"repeat_schemas": False},
    "neither repeated nor counted": {"repeat_channels": False, "repeat_schemas": False,
                                     "use_statistics": False},
    "unchunked": {"use_chunking": False},
    "unchunked, bare summary": {"use_chunking": False, "use_statistics": False,
                                "repeat_channels": False, "repeat_schemas": False},
    "no indexes": {"index_types": IndexType.NONE},
    "no summary offsets, no statistics": {"use_summary_offsets": False,
                                          "use_statistics": False},
}
F64 = b"\x00\x01\x00\x00" + bytes(8)  # std_msgs/Float64 0.0, little-endian CDR


def _write(path: Path, **opts: object) -> None:
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=64, **opts)  # small chunks: several of them
        w.start("ros2", "test")
        s1 = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        s2 = w.register_schema("std_msgs/msg/Bool", "ros2msg", b"bool data")
        ca = w.register_channel("/a", "cdr", s1)
        cb = w.register_channel("/b", "cdr", s2)
        for k in range(9):
            w.add_message(ca if k % 3 else cb, log_time=1_000 + 10 * k, data=F64,
                          publish_time=1_000 + 10 * k, sequence=k)
        w.finish()


def _stream_truth(path: Path) -> tuple[int, dict[str, str], int, int]:
    """(messages, topic -> type, first, last log time) from the data section alone."""
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    times: list[int] = []
    with open(path, "rb") as f:
        for rec in StreamReader(f, skip_magic=False).records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, rec.schema_id)
            elif isinstance(rec, Message):
                times.append(rec.log_time)
    topics = {t: schemas[s] for t, s in channels.values()}
    return len(times), topics, min(times), max(times)


@pytest.mark.parametrize("variant", VARIANTS)
def test_reader_agrees_with_the_streaming_reader(variant: str, tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    _write(path, **VARIANTS[variant])
    n, topics, t0, t1 = _stream_truth(path)
    with McapFile(path) as m:
        info = m.info
        assert info.complete and not info.problem, info.problem
        assert info.message_count == n
        got = {ch.topic: info.schemas[ch.schema_id].name for ch in info.channels.values()}
        assert got == topics
        assert (info.start_time, info.end_time) == (t0, t1)
        assert len(list(m.iter_messages())) == n
        assert sum(info.channel_counts.values()) == n
    with open_bag(path) as bag:
        text = format_info(bag)
    for topic, typ in topics.items():
        assert topic in text and typ in text, text


# --- a summary that disagrees with the data: the data section is the truth ---------------

_STATS = struct.Struct("<QHIIIIQQ")


def _patch_statistics(path: Path, **fields: int) -> None:
    """Rewrite the Statistics record of ``path`` in place (and the footer's summary CRC, so the
    file stays valid): ``message_count``, ``start``, ``end`` or ``channel_delta`` (added to the
    first per-channel count)."""
    raw = bytearray(path.read_bytes())
    footer = len(raw) - 8 - 29
    _op, _ln, summary_start, _offsets, _crc = struct.unpack_from("<BQQQI", raw, footer)
    pos = summary_start
    while raw[pos] != 0x0B:
        pos += 9 + struct.unpack_from("<Q", raw, pos + 1)[0]
    body = pos + 9
    values = list(_STATS.unpack_from(raw, body))
    if "message_count" in fields:
        values[0] = fields["message_count"]
    if "start" in fields:
        values[6] = fields["start"]
    if "end" in fields:
        values[7] = fields["end"]
    _STATS.pack_into(raw, body, *values)
    if "channel_delta" in fields:
        at = body + _STATS.size + 4 + 2
        (k,) = struct.unpack_from("<Q", raw, at)
        struct.pack_into("<Q", raw, at, k + fields["channel_delta"])
    crc = zlib.crc32(bytes(raw[summary_start:footer + 1 + 8 + 8 + 8]))
    struct.pack_into("<I", raw, footer + 25, crc)
    path.write_bytes(bytes(raw))


LIES = {
    "start 1 ms late": {"start": 1_000_000},
    "end 1 ns early": {"end": 79},
    "one message too many": {"message_count": 10},
    "a channel count off by one": {"channel_delta": 1},
}


def _write_from_zero(path: Path) -> None:
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=64)
        w.start("ros2", "test")
        s1 = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        ca = w.register_channel("/a", "cdr", s1)
        cb = w.register_channel("/b", "cdr", s1)
        for k in range(9):  # the first message at log time 0, the last at 80 ns
            w.add_message(ca if k % 3 else cb, log_time=10 * k, data=F64, publish_time=10 * k,
                          sequence=k)
        w.finish()


@pytest.mark.parametrize("lie", LIES)
def test_statistics_that_disagree_with_the_data_lose(lie: str, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    path = bag / "bag_0.mcap"
    _write_from_zero(path)
    assert bag_tool.main(["reindex", str(bag)]) == 0  # metadata.yaml from the honest file
    honest = (bag / "metadata.yaml").read_text()
    _patch_statistics(path, **LIES[lie])
    with open(path, "rb") as f:  # the oracle reads the lie
        stats = make_reader(f).get_summary().statistics
    assert (stats.message_count, stats.message_start_time, stats.message_end_time,
            sum(stats.channel_message_counts.values())) != (9, 0, 80, 9)
    n, _topics, t0, t1 = _stream_truth(path)
    assert (n, t0, t1) == (9, 0, 80)
    with McapFile(path) as m:
        info = m.info
        assert (info.message_count, info.start_time, info.end_time) == (9, 0, 80)
        assert sorted(info.channel_counts.values()) == [3, 6]
        assert len(list(m.iter_messages())) == 9
    with open_bag(bag) as b:
        assert (b.message_count, b.start_ns, b.end_ns, b.duration_ns) == (9, 0, 80, 80)
        assert b.notes == [] and b.problems == []  # no false warning about metadata.yaml
        assert {t.name: t.message_count for t in b.topics.values()} == {"/a": 6, "/b": 3}
    capsys.readouterr()
    assert bag_tool.main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "Duration:          0.000000080s" in out and "Note:" not in out, out
    assert bag_tool.main(["reindex", str(bag)]) == 0
    assert (bag / "metadata.yaml").read_text() == honest  # not overwritten with the lie
