"""The rosbag2 bag writer and reader, checked against rosbags, mcap and the fixtures."""

from __future__ import annotations

import json
import math
import shutil
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from testdata import ENCODERS, write_sample_bag
from testdata import ROSBAG2_FIXTURES as FIXTURES

from epw_bag.errors import BagError
from epw_bag.opener import open_bag
from epw_bag.writer import Rosbag2Writer
from epw_msgs_py import codec, contract, convert, msgdefs

_FX = pytest.mark.rosbag2_fixtures

SHARE = Path(sys.prefix) / "share"
STEPS = 60


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[str, int, Any]]]:
    """A bag of every contract topic, with small chunks so it has several."""
    bag = tmp_path_factory.mktemp("io") / "sim_run"
    written = write_sample_bag(bag, steps=STEPS, chunk_size=16 * 1024)
    return bag, written


def _expected(topic: str, values: tuple[Any, ...]) -> Any:
    return ENCODERS[topic](*values)


# --- field-by-field comparison of decoded messages from other libraries -------------------


def _same(actual: Any, expected: Any, path: str = "msg") -> None:
    """Compare a message from rosbags / mcap_ros2 with an rclpy message, field by field."""
    fields = getattr(type(expected), "get_fields_and_field_types", None)
    if fields is not None:
        for name in fields():
            _same(getattr(actual, name), getattr(expected, name), f"{path}.{name}")
        return
    if isinstance(expected, str | int | float | bool):
        assert actual == expected, path
        return
    exp = list(expected)
    act = list(actual)
    assert len(act) == len(exp), path
    for i, (a, e) in enumerate(zip(act, exp, strict=True)):
        _same(a, e, f"{path}[{i}]")


def test_rosbags_reads_folder_and_file_field_by_field(sample: Any) -> None:
    bag, written = sample
    store = get_typestore(Stores.ROS2_JAZZY)
    for path in (bag, bag / "sim_run_0.mcap"):
        with AnyReader([path], default_typestore=store) as reader:
            assert reader.message_count == len(written)
            assert {c.topic: c.msgtype for c in reader.connections} == {
                n: s.type_name for n, s in contract.TOPICS.items()
            }
            got = [(c.topic, t, reader.deserialize(raw, c.msgtype))
                   for c, t, raw in reader.messages()]
        assert [(tp, t) for tp, t, _ in got] == [(tp, t) for tp, t, _ in written]
        for (topic, _t, msg), (_, _, values) in zip(got, written, strict=True):
            _same(msg, _expected(topic, values), topic)


def test_mcap_ros2_decoder_reads_field_by_field(sample: Any) -> None:
    bag, written = sample
    with open(bag / "sim_run_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        header = reader.get_header()
        assert header.profile == "ros2" and header.library.startswith("foxglove-sdk-python/")
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(written)
        assert len(summary.chunk_indexes) > 1
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        got = [(ch.topic, m.log_time, m.publish_time, m.sequence, ros)
               for _s, ch, m, ros in reader.iter_decoded_messages(log_time_order=True)]
    assert [(g[0], g[1]) for g in got] == [(w[0], w[1]) for w in written]
    for (topic, lt, pt, _seq, ros), (_, _, values) in zip(got, written, strict=True):
        assert pt == lt
        _same(ros, _expected(topic, values), topic)
    per_topic: dict[str, list[int]] = {}
    for topic, _lt, _pt, seq, _ros in got:
        per_topic.setdefault(topic, []).append(seq)
    assert all(seqs == list(range(1, STEPS + 1)) for seqs in per_topic.values())


def test_mcap_schemas_channels_and_rosbag2_record(sample: Any) -> None:
    bag, _ = sample
    with open(bag / "sim_run_0.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {s.type_name for s in contract.TOPICS.values()}
        for name, schema in schemas.items():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == msgdefs.full_definition(name)[1]
        odom = schemas["nav_msgs/msg/Odometry"].data.decode()
        assert odom.startswith((SHARE / "nav_msgs/msg/Odometry.msg").read_text())
        assert "\n" + "=" * 80 + "\nMSG: geometry_msgs/PoseWithCovariance\n" in odom
        for ch in summary.channels.values():
            spec = contract.topic(ch.topic)
            assert ch.message_encoding == "cdr"
            assert summary.schemas[ch.schema_id].name == spec.type_name
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"]) == \
                spec.offered_qos_profiles
            pkg, ns, typ = spec.type_name.split("/")
            doc = json.loads((SHARE / pkg / ns / f"{typ}.json").read_text())
            assert ch.metadata["topic_type_hash"] == doc["type_hashes"][0]["hash_string"]
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert len(records) == 2  # at open and before close; the last one counts
    final = yaml.safe_load(records[-1].metadata["serialized_metadata"])
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert final == meta
    assert final["ros_distro"] == "jazzy"
    assert yaml.safe_load(records[0].metadata["serialized_metadata"])["message_count"] == 0


def test_metadata_yaml_v9(sample: Any) -> None:
    bag, written = sample
    text = (bag / "metadata.yaml").read_text()
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert list(info) == [
        "version", "storage_identifier", "duration", "starting_time", "message_count",
        "topics_with_message_count", "compression_format", "compression_mode",
        "relative_file_paths", "files", "custom_data", "ros_distro",
    ]
    last = written[-1][1]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["duration"] == {"nanoseconds": last}
    assert info["starting_time"] == {"nanoseconds_since_epoch": 0}
    assert info["message_count"] == len(written)
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == ["sim_run_0.mcap"]
    assert info["files"] == [{
        "path": "sim_run_0.mcap", "starting_time": {"nanoseconds_since_epoch": 0},
        "duration": {"nanoseconds": last}, "message_count": len(written),
    }]
    assert info["custom_data"] is None and info["ros_distro"] == "jazzy"
    counts = Counter(t for t, _, _ in written)
    topics = {e["topic_metadata"]["name"]: e for e in info["topics_with_message_count"]}
    assert set(topics) == set(contract.TOPICS)
    for name, entry in topics.items():
        tm = entry["topic_metadata"]
        spec = contract.topic(name)
        assert list(tm) == ["name", "type", "serialization_format", "offered_qos_profiles",
                            "type_description_hash"]
        assert tm["type"] == spec.type_name and tm["serialization_format"] == "cdr"
        assert tm["offered_qos_profiles"] == spec.offered_qos_profiles  # a list in v9
        assert tm["type_description_hash"] == spec.type_hash
        assert entry["message_count"] == counts[name]
    assert "  compression_format: ''\n" in text and "  custom_data: ~\n" in text


def test_own_reader(sample: Any) -> None:
    bag, written = sample
    for path in (bag, bag / "sim_run_0.mcap"):
        with open_bag(path) as b:
            assert b.message_count == len(written) and b.complete and not b.notes
            assert (b.start_ns, b.end_ns, b.duration_ns) == (0, written[-1][1], written[-1][1])
            assert b.ros_distro == "jazzy"
            assert {n: t.type for n, t in b.topics.items()} == {
                n: s.type_name for n, s in contract.TOPICS.items()
            }
            odom = b.topics[contract.ODOM]
            assert odom.message_count == STEPS
            spec = contract.topic(contract.ODOM)
            assert list(odom.offered_qos_profiles) == spec.offered_qos_profiles
            assert odom.type_description_hash == contract.topic(contract.ODOM).type_hash
            assert [(t, lt) for t, lt, _ in b.messages()] == [(t, lt) for t, lt, _ in written]
            dec = list(b.decoded([contract.WHEEL_STATES, contract.ODOM], start_ns=10**6,
                                 end_ns=5 * 10**6))
            assert [lt for _, lt, _ in dec] == [lt for lt in range(10**6, 5 * 10**6 + 1, 10**6)
                                                for _ in range(2)]
            want = {(t, lt): v for t, lt, v in written}
            for topic, lt, msg in dec:
                assert msg == _expected(topic, want[(topic, lt)])
            assert b.definitions()["nav_msgs/msg/Odometry"] == msgdefs.full_definition(
                "nav_msgs/msg/Odometry")
    with open_bag(bag) as b, pytest.raises(BagError, match="no topic"):
        next(b.messages(["/nope"]))


@pytest.mark.parametrize("which", ["sample", pytest.param("wbag", marks=_FX),
                                   pytest.param("talker", marks=_FX)])
def test_topic_filter_uses_message_indexes_consistently(sample: Any, which: str) -> None:
    path = {"sample": sample[0], "wbag": FIXTURES / "wbag", "talker": FIXTURES / "talker"}[which]
    with open_bag(path) as b:
        everything = list(b.records())
        for chosen in ([next(iter(b.topics))], list(b.topics)[1:3]):
            want = set(chosen)
            assert list(b.records(chosen)) == [r for r in everything if r[0] in want]


def test_uncompressed_out_of_order_and_custom_data(tmp_path: Path) -> None:
    path = tmp_path / "raw"
    times = [5, 3, 9, 1, 7] * 300
    with Rosbag2Writer(path, compression="none", chunk_size=4096,
                       custom_data={"scenario": "ramp"}) as w:
        w.add_topic(contract.GRADE, "std_msgs/msg/Float64")
        w.add_topic("/other", "std_msgs/msg/Float64")  # not a contract topic: default QoS
        for i, t in enumerate(times):
            w.write_msg(contract.GRADE if i % 2 else "/other", convert.float64(float(i)), t)
        assert w.message_count == len(times)
    with open(path / "raw_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {""}
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"] == {"scenario": "ramp"}
    other = next(e for e in info["topics_with_message_count"]
                 if e["topic_metadata"]["name"] == "/other")
    assert other["topic_metadata"]["offered_qos_profiles"][0]["depth"] == 10
    with open_bag(path) as b:
        got = [lt for _, lt, _ in b.messages()]
        assert got == sorted(times) and (b.start_ns, b.end_ns) == (1, 9)
        # equal times keep write order
        vals = [m.data for t, lt, m in b.decoded() if lt == 5]
        assert vals == sorted(vals)
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert [t for _, t, _ in r.messages()] == sorted(times)


def test_writer_errors_and_lifecycle(tmp_path: Path) -> None:
    path = tmp_path / "b"
    w = Rosbag2Writer(path)
    w.add_contract_topics([contract.CLOCK])
    w.add_topic(contract.CLOCK, "rosgraph_msgs/msg/Clock")  # identical: no-op
    with pytest.raises(BagError, match="already added with type"):
        w.add_topic(contract.CLOCK, "std_msgs/msg/Float64")
    with pytest.raises(BagError, match="not of the form"):
        w.add_topic("/x", "Float64")
    with pytest.raises(BagError, match="no .msg or .idl"):
        w.add_topic("/x", "std_msgs/msg/Nope")
    with pytest.raises(BagError, match="not a contract topic"):
        w.add_contract_topics(["/x"])
    with pytest.raises(BagError, match="was not added"):
        w.write("/epw/odom", b"", 0)
    with pytest.raises(BagError, match="must be serialized bytes"):
        w.write(contract.CLOCK, "text", 0)  # type: ignore[arg-type]
    with pytest.raises(BagError, match="log_time_ns=-1"):
        w.write(contract.CLOCK, codec.serialize(convert.clock(0)), -1)
    with pytest.raises(BagError, match="is rosgraph_msgs/msg/Clock, got a std_msgs"):
        w.write_msg(contract.CLOCK, convert.float64(1.0), 0)
    w.add_topic(contract.GRADE, "std_msgs/msg/Float64")
    with pytest.raises(BagError, match=r"12 CDR bytes\) but got 44 bytes"):
        w.write(contract.GRADE, codec.serialize(convert.vector3_stamped(0, 0.1, 0.0)), 0)
    w.write(contract.CLOCK, bytearray(codec.serialize(convert.clock(0))), 0)
    assert w.close() == path and w.close() == path
    with pytest.raises(BagError, match="already closed"):
        w.write(contract.CLOCK, codec.serialize(convert.clock(1)), 1)
    with open_bag(path) as b:
        assert b.message_count == 1
        assert [e["message_count"] for e in b.metadata["topics_with_message_count"]] == [1, 0]
    with pytest.raises(BagError, match="not an empty folder"):
        Rosbag2Writer(path)
    with pytest.raises(BagError, match="compression"):
        Rosbag2Writer(tmp_path / "c", compression="bz2")
    assert not (tmp_path / "c").exists()


def test_abort_and_discard_on_error_leave_nothing(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "run"
    w = Rosbag2Writer(path)
    w.add_contract_topics()
    w.write(contract.CLOCK, codec.serialize(convert.clock(1)), 1)
    w.abort()
    assert not path.exists()
    with pytest.raises(RuntimeError), Rosbag2Writer(path, discard_on_error=True) as w:
        w.add_contract_topics()
        w.write(contract.CLOCK, codec.serialize(convert.clock(1)), 1)
        raise RuntimeError("simulation failed")
    assert not path.exists()
    # an existing empty folder stays, only the writer's files go
    path.mkdir()
    Rosbag2Writer(path).abort()
    assert path.is_dir() and not any(path.iterdir())
    # without discard_on_error the partial bag is finished and valid
    path.rmdir()
    with pytest.raises(RuntimeError), Rosbag2Writer(path) as w:
        w.add_contract_topics([contract.CLOCK])
        w.write(contract.CLOCK, codec.serialize(convert.clock(1)), 1)
        raise RuntimeError("stop")
    with open_bag(path) as b:
        assert b.message_count == 1


# --- other writers' bags ----------------------------------------------------------------


@_FX
def test_fixture_talker_v4_metadata_with_qos_string() -> None:
    with open_bag(FIXTURES / "talker") as b:
        assert b.version == 4 and b.message_count == 20 and len(b.files) == 1
        assert {n: (t.type, t.message_count) for n, t in b.topics.items()} == {
            "/topic": ("std_msgs/msg/String", 10),
            "/rosout": ("rcl_interfaces/msg/Log", 10),
            "/parameter_events": ("rcl_interfaces/msg/ParameterEvent", 0),
        }
        qos = b.topics["/rosout"].offered_qos_profiles[0]
        assert (qos["reliability"], qos["durability"], qos["lifespan"]) == (
            "reliable", "transient_local", {"sec": 10, "nsec": 0})
        assert b.start_ns == 1585866235112411371 and b.duration_ns == 4531096768
        msgs = list(b.decoded(["/topic"]))
        assert [m.data for _, _, m in msgs] == [f"Hello, world! {i}" for i in range(10)]
        assert not set(b.topics) & set(contract.TOPICS)  # none of the project's topics


@_FX
def test_fixture_wbag_five_split_files_merge_in_time_order() -> None:
    with open_bag(FIXTURES / "wbag") as b:
        assert len(b.files) == 5 and b.message_count == 6074
        got = list(b.messages())
        assert len(got) == 6074
        times = [lt for _, lt, _ in got]
        assert times == sorted(times)
        assert Counter(t for t, _, _ in got) == {n: t.message_count for n, t in b.topics.items()}
        assert b.notes  # its metadata.yaml times disagree with its files
        first = next(b.decoded(["AAA"]))[2]
        assert first.data.startswith("Hello, world!")
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([FIXTURES / "wbag"], default_typestore=store) as r:
        assert sorted(t for _, t, _ in r.messages()) == times


# --- damaged bags -----------------------------------------------------------------------


def test_truncated_and_empty_inputs(sample: Any, tmp_path: Path) -> None:
    bag, written = sample
    data = (bag / "sim_run_0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="truncated"):
        open_bag(cut)
    with open_bag(cut, tolerant=True) as b:
        assert not b.complete and "no footer" in b.problems[0]
        got = list(b.messages())
        assert 0 < len(got) == b.message_count < len(written)
        assert [(t, lt) for t, lt, _ in got] == [(t, lt) for t, lt, _ in written[: len(got)]]
    # a bag folder whose file was cut off by a crash (metadata.yaml present)
    folder = tmp_path / "crashed"
    shutil.copytree(bag, folder)
    (folder / "sim_run_0.mcap").write_bytes(data[: len(data) // 3])
    with pytest.raises(BagError, match="truncated"):
        open_bag(folder)
    with open_bag(folder, tolerant=True) as b:
        assert 0 < b.message_count == sum(1 for _ in b.messages()) < len(written)
        assert b.topics[contract.ODOM].message_count < STEPS
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(BagError, match="empty file"):
        open_bag(empty)
    (tmp_path / "nothing").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        open_bag(tmp_path / "nothing")
    with pytest.raises(BagError, match="no such"):
        open_bag(tmp_path / "missing")
    notmcap = tmp_path / "x.mcap"
    notmcap.write_bytes(b"hello world, not an mcap file")
    with pytest.raises(BagError, match="bad magic"):
        open_bag(notmcap, tolerant=True)
    gone = tmp_path / "gone"
    shutil.copytree(bag, gone)
    (gone / "sim_run_0.mcap").unlink()
    with pytest.raises(BagError, match="missing"):
        open_bag(gone)
    with open_bag(gone, tolerant=True) as b:
        assert b.message_count == 0 and list(b.messages()) == [] and not b.complete


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_partial_last_chunk_is_salvaged(tmp_path: Path, compression: str) -> None:
    """Complete messages of a chunk cut in the middle are recovered (for zstd: those in its
    complete compressed blocks, by streaming decompression)."""
    path = tmp_path / "one"
    n = 20_000
    with Rosbag2Writer(path, compression=compression, chunk_size=4 << 20) as w:
        w.add_topic(contract.GRADE, "std_msgs/msg/Float64")
        for i in range(n):
            w.write_msg(contract.GRADE, convert.float64(i * 0.5), i)
    data = (path / "one_0.mcap").read_bytes()
    with open(path / "one_0.mcap", "rb") as f:
        (chunk,) = make_reader(f).get_summary().chunk_indexes  # everything in one chunk
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: chunk.chunk_start_offset + chunk.chunk_length * 2 // 3])
    with open_bag(cut, tolerant=True) as b:
        vals = [m.data for _, _, m in b.decoded()]
        assert b.message_count == len(vals)
    assert n // 3 < len(vals) < n
    assert vals == [i * 0.5 for i in range(len(vals))]


def test_write_throughput_smoke(tmp_path: Path) -> None:
    """Writing is linear and cheap (no timing assertion, just a larger bag read back)."""
    n = 20_000
    payload = codec.serialize(convert.vector3_stamped(1, 1.0, 2.0))
    with Rosbag2Writer(tmp_path / "big") as w:
        w.add_contract_topics([contract.SLIDING_SURFACE, contract.CLOCK])
        for i in range(n):
            w.write(contract.SLIDING_SURFACE, payload, i)
    with open_bag(tmp_path / "big") as b:
        assert b.message_count == n and sum(1 for _ in b.messages()) == n
        assert math.isclose(b.duration_ns, n - 1)
