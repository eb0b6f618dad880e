"""The bag writer's MCAP backends (foxglove-sdk, the mcap package) write
the same rosbag2 bag, read back by independent readers (mcap, rosbags) and the project's."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from testdata import ENCODERS, sample_values

from epw_bag.errors import BagError
from epw_bag.mcap_backends import BACKENDS
from epw_bag.opener import open_bag
from epw_bag.tools import recover
from epw_bag.writer import Rosbag2Writer
from epw_msgs_py import codec, contract, convert

STEPS = 40


def _mcap_view(path: Path) -> dict[str, Any]:
    """Everything rosbag2 cares about in an MCAP file, read by the mcap library (CRCs
    checked), with ids replaced by names."""
    with open(path, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        head = r.get_header()
        s = r.get_summary()
        assert s is not None
        topic = {c.id: c.topic for c in s.channels.values()}
        st = s.statistics
        return {
            "profile": head.profile,
            "schemas": sorted((x.name, x.encoding, x.data) for x in s.schemas.values()),
            "channels": sorted((c.topic, c.message_encoding, s.schemas[c.schema_id].name,
                                sorted(c.metadata.items())) for c in s.channels.values()),
            "statistics": (st.message_count, st.message_start_time, st.message_end_time,
                           sorted((topic[k], n) for k, n in st.channel_message_counts.items()),
                           st.metadata_count, st.attachment_count),
            "compression": {c.compression for c in s.chunk_indexes},
            "message_indexes": all(c.message_index_offsets for c in s.chunk_indexes),
            "metadata_index": [m.name for m in s.metadata_indexes],
            "messages": [(c.topic, m.sequence, m.log_time, m.publish_time, m.data)
                         for _, c, m in r.iter_messages(log_time_order=False)],
            "metadata": [(m.name, m.metadata) for m in r.iter_metadata()],
            "attachments": [(a.name, a.media_type, a.data, a.log_time, a.create_time)
                            for a in r.iter_attachments()],
        }


@pytest.fixture(scope="module")
def records() -> list[tuple[str, int, bytes]]:
    """Every contract topic for STEPS samples, serialized once (rclpy leaves the CDR
    padding bytes undefined, so each writer gets the very same bytes)."""
    return [(topic, k * 10**6, codec.serialize(ENCODERS[topic](*values)))
            for k in range(STEPS) for topic, values in sample_values(k).items()]


def _write(bag: Path, records: list[tuple[str, int, bytes]], **kwargs: Any) -> None:
    with Rosbag2Writer(bag, chunk_size=8 * 1024, **kwargs) as w:
        w.add_contract_topics()
        for topic, t, data in records:
            w.write(topic, data, t)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_backends_write_the_same_bag(tmp_path: Path, compression: str,
                                     records: list[tuple[str, int, bytes]]) -> None:
    views, yamls = {}, {}
    for backend in BACKENDS:
        bag = tmp_path / backend / "run"
        _write(bag, records, compression=compression, backend=backend)
        v = views[backend] = _mcap_view(bag / "run_0.mcap")
        yamls[backend] = (bag / "metadata.yaml").read_text()
        assert v["profile"] == "ros2"
        assert v["compression"] == {"" if compression == "none" else compression}
        assert v["message_indexes"] and v["metadata_index"] == ["rosbag2", "rosbag2"]
        assert [(t, lt, d) for t, _, lt, _, d in v["messages"]] == records
        final = yaml.safe_load(v["metadata"][-1][1]["serialized_metadata"])
        assert final == yaml.safe_load(yamls[backend])["rosbag2_bagfile_information"]
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
            assert rd.message_count == len(records)
            got = [(c.topic, t, rd.deserialize(raw, c.msgtype).header.stamp.nanosec)
                   for c, t, raw in rd.messages() if c.topic == contract.WHEEL_STATES]
            assert got == [(contract.WHEEL_STATES, k * 10**6, k * 10**6) for k in range(STEPS)]
        with open_bag(bag) as b:
            assert b.message_count == len(records) and b.complete
    for backend, v in views.items():  # the mcap package's writer as the oracle of the other
        assert v == views["mcap"], backend
        assert yamls[backend] == yamls["mcap"], backend


@pytest.mark.parametrize("backend", BACKENDS)
def test_attachments_metadata_ros_distro(tmp_path: Path, backend: str) -> None:
    bag = tmp_path / "b"
    with Rosbag2Writer(bag, backend=backend, ros_distro="rolling") as w:
        w.add_contract_topics([contract.CLOCK, contract.GRADE])
        w.write(contract.CLOCK, codec.serialize(convert.clock(5)), 5)
        w.write_attachment("scenario.yaml", "application/yaml", b"ts: 0.001\n", 7, 3)
        w.write_metadata("run", {"who": "test"})
        with pytest.raises(BagError, match="log_time_ns=-1"):
            w.write_attachment("x", "text/plain", b"", -1, 0)
        with pytest.raises(BagError, match="'rosbag2'"):
            w.write_metadata("rosbag2", {})
    v = _mcap_view(bag / "b_0.mcap")
    assert v["attachments"] == [("scenario.yaml", "application/yaml", b"ts: 0.001\n", 7, 3)]
    assert [n for n, _ in v["metadata"]] == ["rosbag2", "run", "rosbag2"]
    assert v["metadata"][1] == ("run", {"who": "test"})
    assert v["statistics"][-2:] == (3, 1)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "rolling"
    assert [t["message_count"] for t in info["topics_with_message_count"]] == [1, 0]
    # a topic without messages: in metadata.yaml always, an MCAP channel where the
    # backend writes channels up front (foxglove-sdk writes one with its first message)
    channels = [c[0] for c in v["channels"]]
    assert channels == ([contract.CLOCK] if backend == "foxglove"
                        else sorted([contract.CLOCK, contract.GRADE]))
    with open_bag(bag) as b:
        assert b.ros_distro == "rolling" and b.message_count == 1


def test_publish_time_needs_a_backend_that_keeps_it(tmp_path: Path) -> None:
    data = codec.serialize(convert.clock(5))
    with Rosbag2Writer(tmp_path / "fg", backend="foxglove") as w:
        w.add_contract_topics([contract.CLOCK])
        w.write(contract.CLOCK, data, 5, 5)
        with pytest.raises(BagError, match="publish_time_ns=4 .*backend='mcap'"):
            w.write(contract.CLOCK, data, 6, 4)
        assert w.message_count == 1
    with Rosbag2Writer(tmp_path / "mc", backend="mcap") as w:
        w.add_contract_topics([contract.CLOCK])
        w.write(contract.CLOCK, data, 6, 4)
    assert _mcap_view(tmp_path / "mc" / "mc_0.mcap")["messages"][0][1:4] == (1, 6, 4)


def test_backend_choice(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(BagError, match="backend"):
        Rosbag2Writer(tmp_path / "a", backend="rust")
    monkeypatch.setenv("EPW_BAG_WRITER", "nope")
    with pytest.raises(BagError, match="EPW_BAG_WRITER='nope'"):
        Rosbag2Writer(tmp_path / "b")
    monkeypatch.setenv("EPW_BAG_WRITER", "mcap")
    with Rosbag2Writer(tmp_path / "c") as w:
        assert w.backend == "mcap"
    monkeypatch.delenv("EPW_BAG_WRITER")
    with Rosbag2Writer(tmp_path / "d") as w:
        assert w.backend == "foxglove"
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


CRASH = """
import os, sys
from epw_msgs_py import codec, convert, contract
from epw_bag.writer import Rosbag2Writer
w = Rosbag2Writer(sys.argv[1], chunk_size=4096)
w.add_contract_topics([contract.CLOCK])
for k in range(int(sys.argv[2])):
    w.write(contract.CLOCK, codec.serialize(convert.clock(k)), k)
os._exit(0)  # a crash: no close, no flush of anything still buffered in the process
"""


def test_crash_loses_at_most_the_open_chunk(tmp_path: Path) -> None:
    """foxglove-sdk writes each finished chunk to the file: a killed writer's bag is
    salvaged up to the last finished chunk."""
    n = 2000
    bag = tmp_path / "crashed"
    subprocess.run([sys.executable, "-c", CRASH, str(bag), str(n)], check=True, timeout=60,
                   cwd=Path(__file__).parent.parent)
    assert not (bag / "metadata.yaml").exists()
    res = recover(bag, tmp_path / "saved")
    per_chunk = 4096 // (31 + len(codec.serialize(convert.clock(0)))) + 1
    assert n - per_chunk <= res.messages < n
    with open_bag(res.out) as b:
        assert [lt for _, lt, _ in b.messages()] == list(range(res.messages))


def test_schemaless_channel_needs_the_mcap_backend(tmp_path: Path) -> None:
    with Rosbag2Writer(tmp_path / "fg", backend="foxglove") as w, \
            pytest.raises(BagError, match="without a schema .*backend='mcap'"):
        w.add_topic("/raw", "", [], definition=("", b""), type_hash="")
    with Rosbag2Writer(tmp_path / "mc", backend="mcap") as w:
        w.add_topic("/raw", "", [], definition=("", b""), type_hash="")
        w.write("/raw", b"\x01\x02", 3)
    with open(tmp_path / "mc" / "mc_0.mcap", "rb") as f:
        r = make_reader(f)
        (ch,) = r.get_summary().channels.values()
        assert ch.schema_id == 0 and [m.data for _, _, m in r.iter_messages()] == [b"\x01\x02"]
