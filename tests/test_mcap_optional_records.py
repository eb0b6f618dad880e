"""Every record the MCAP specification makes optional may be missing: statistics, channels
and schemas repeated in the summary, chunking, message and chunk indexes, summary offsets.
The project's reader must give what the ``mcap`` library's streaming reader finds in the data
section (message count, topics, types, time range), and the bag tool must list it all."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import IndexType, Writer

from epw_msgs_py.storage.mcap_reader import McapFile
from epw_msgs_py.storage.reader import open_bag
from epw_msgs_py.storage.tools import format_info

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
