"""``recover`` and ``reindex`` keep what was there: attachments, metadata records, the source's
``ros_distro``; QoS as rosbag2 Jazzy reads it; a nonzero exit when nothing could be kept.
The oracles are the ``mcap`` library's readers and the values in rosbag2 Jazzy's source."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import Writer
from testdata import write_sample_bag

from epw_bag import tools as bag_tool
from epw_bag.opener import open_bag
from epw_bag.writer import Rosbag2Writer
from epw_msgs_py import codec, contract, convert
from epw_msgs_py.contract import normalize_profile

F64 = b"\x00\x01\x00\x00" + bytes(8)  # std_msgs/Float64 0.0, CDR
JAZZY_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE (rmw time.h)
FASTRTPS_FOXY = {"sec": 2147483647, "nsec": 4294967295}
CONNEXT_FOXY = {"sec": 2147483647, "nsec": 2147483647}
# offered_qos_profiles as rosbag2 Foxy wrote it (metadata v4: a YAML string, policies as rmw
# enum ints, Fast DDS's infinite durations)
FOXY_QOS = """- history: 3
  depth: 0
  reliability: 1
  durability: 2
  deadline:
    sec: 2147483647
    nsec: 4294967295
  lifespan:
    sec: 2147483647
    nsec: 4294967295
  liveliness: 1
  liveliness_lease_duration:
    sec: 2147483647
    nsec: 2147483647
  avoid_ros_namespace_conventions: false"""
AS_JAZZY_READS_IT = {
    "history": "unknown", "depth": 0, "reliability": "reliable", "durability": "volatile",
    "deadline": JAZZY_INFINITE, "lifespan": JAZZY_INFINITE, "liveliness": "automatic",
    "liveliness_lease_duration": JAZZY_INFINITE, "avoid_ros_namespace_conventions": False,
}


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = bag_tool.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _foreign_mcap(path: Path, *, distro: str = "humble", qos: str = FOXY_QOS,
                  cut: int = 0) -> None:
    """A lone .mcap as another writer makes it: a ``rosbag2`` record naming ``distro``, an
    attachment and a metadata record among the messages; ``cut`` bytes cut off its end."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=200)
        w.start("ros2", "other writer")
        w.add_metadata("rosbag2", {"ROS_DISTRO": distro, "serialized_metadata": ""})
        sid = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        cid = w.register_channel("/x", "cdr", sid, {"offered_qos_profiles": qos})
        for k in range(20):
            w.add_message(cid, log_time=1_000 + k, data=F64, publish_time=1_000 + k,
                          sequence=k)
            if k == 3:
                w.add_attachment(create_time=5, log_time=4, name="calib.yaml",
                                 media_type="application/yaml", data=b"k: 1\n")
                w.add_metadata("operator", {"name": "ada", "site": "lab 2"})
        w.finish()
    if cut:
        path.write_bytes(path.read_bytes()[:-cut])


def _mcap_view(path: Path) -> tuple[list[Any], list[Any], int]:
    """Attachments and metadata records (the mcap library's indexed reader) and messages."""
    with open(path, "rb") as f:
        r = make_reader(f)
        att = [(a.name, a.media_type, a.log_time, a.create_time, bytes(a.data))
               for a in r.iter_attachments()]
        meta = [(m.name, dict(m.metadata)) for m in r.iter_metadata() if m.name != "rosbag2"]
        n = sum(1 for _ in r.iter_messages())
    return att, meta, n


@pytest.mark.parametrize("cut", [0, 60], ids=["complete", "summary cut off"])
def test_recover_keeps_attachments_metadata_and_distro(
    cut: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "src.mcap"
    _foreign_mcap(src, cut=cut)
    code, out, err = run(capsys, "recover", src, "--out", tmp_path / "rec")
    assert code == 0 and err == "", err
    assert re.search(r"recovered 20 messages on 1 topics, 1 attachment\(s\), "
                     r"1 metadata record\(s\) into", out), out
    att, meta, n = _mcap_view(tmp_path / "rec" / "rec_0.mcap")
    assert n == 20
    assert att == [("calib.yaml", "application/yaml", 4, 5, b"k: 1\n")]
    assert meta == [("operator", {"name": "ada", "site": "lab 2"})]
    info = yaml.safe_load((tmp_path / "rec" / "metadata.yaml").read_text())
    assert info["rosbag2_bagfile_information"]["ros_distro"] == "humble"
    with open_bag(tmp_path / "rec") as b:
        assert b.ros_distro == "humble"
        assert list(b.topics["/x"].offered_qos_profiles) == [AS_JAZZY_READS_IT]


def test_recover_keeps_the_distro_of_metadata_yaml(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "iron_bag"
    write_sample_bag(bag, steps=20)
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("ros_distro: jazzy", "ros_distro: iron"))
    code, _, _ = run(capsys, "recover", bag, "--out", tmp_path / "rec")
    assert code == 0
    with open_bag(tmp_path / "rec") as b:
        assert b.ros_distro == "iron" and b.message_count == 20 * len(contract.TOPICS)


def test_reindex_reads_qos_and_distro_as_rosbag2_jazzy_does(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "foxy"
    bag.mkdir()
    _foreign_mcap(bag / "foxy_0.mcap", distro="foxy")
    code, _, err = run(capsys, "reindex", bag)
    assert code == 0, err
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "foxy"
    (topic,) = info["topics_with_message_count"]
    assert topic["topic_metadata"]["offered_qos_profiles"] == [AS_JAZZY_READS_IT]
    assert topic["message_count"] == 20


def test_a_v4_metadata_yaml_qos_string_is_read_as_jazzy_reads_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "v4"
    bag.mkdir()
    _foreign_mcap(bag / "v4_0.mcap", qos="")
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "version": 4, "storage_identifier": "mcap", "relative_file_paths": ["v4_0.mcap"],
        "duration": {"nanoseconds": 19}, "starting_time": {"nanoseconds_since_epoch": 1_000},
        "message_count": 20, "compression_format": "", "compression_mode": "",
        "topics_with_message_count": [{"message_count": 20, "topic_metadata": {
            "name": "/x", "type": "std_msgs/msg/Float64", "serialization_format": "cdr",
            "offered_qos_profiles": FOXY_QOS}}],
    }}))
    with open_bag(bag) as b:
        assert list(b.topics["/x"].offered_qos_profiles) == [AS_JAZZY_READS_IT]
        assert b.notes == []
    code, _, _ = run(capsys, "recover", bag, "--out", tmp_path / "rec")
    assert code == 0
    code, _, _ = run(capsys, "reindex", bag)  # the QoS only metadata.yaml had is kept
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    (topic,) = info["topics_with_message_count"]
    assert topic["topic_metadata"]["offered_qos_profiles"] == [AS_JAZZY_READS_IT]
    assert code == 0
    with open(tmp_path / "rec" / "rec_0.mcap", "rb") as f:
        (channel,) = make_reader(f).get_summary().channels.values()
    assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == [AS_JAZZY_READS_IT]


@pytest.mark.parametrize(
    ("duration", "expected"),
    [
        (FASTRTPS_FOXY, JAZZY_INFINITE),
        (CONNEXT_FOXY, JAZZY_INFINITE),
        (JAZZY_INFINITE, JAZZY_INFINITE),  # = Cyclone's Foxy 0x7FFFFFFFFFFFFFFF ns
        ({"sec": 9223372037, "nsec": 0}, JAZZY_INFINITE),  # saturates at INT64_MAX ns
        ({"sec": 2147483651, "nsec": 294967295}, JAZZY_INFINITE),  # same total as Fast DDS
        ({"sec": 1, "nsec": 500}, {"sec": 1, "nsec": 500}),
        ({"sec": 0, "nsec": 0}, {"sec": 0, "nsec": 0}),
        ({"sec": 2147483647, "nsec": 0}, {"sec": 2147483647, "nsec": 0}),
    ],
)
def test_durations_as_rosbag2_jazzy_decodes_them(duration: dict[str, int],
                                                 expected: dict[str, int]) -> None:
    """rosbag2 jazzy qos.cpp convert<rmw_time_t>::decode: rmw_time_equal (total ns,
    saturated at INT64_MAX) with any Foxy infinity gives RMW_DURATION_INFINITE."""
    got = normalize_profile({"deadline": duration, "lifespan": duration,
                             "liveliness_lease_duration": duration})
    assert got == {k: expected for k in ("deadline", "lifespan", "liveliness_lease_duration")}


def test_nothing_to_recover_exits_2_and_leaves_no_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty"  # a complete bag: topics, the rosbag2 record, no message
    with Rosbag2Writer(empty) as w:
        w.add_contract_topics()
    code, out, err = run(capsys, "recover", empty, "--out", tmp_path / "rec")
    assert code == 2 and out == "" and not (tmp_path / "rec").exists()
    assert err.count("\n") == 1 and "nothing to recover" in err, err


def test_only_an_attachment_is_recovered(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "att.mcap"
    with open(src, "wb") as f:
        w = Writer(f)
        w.start("ros2", "x")
        w.add_attachment(create_time=1, log_time=2, name="map.pgm",
                         media_type="image/x-portable-graymap", data=b"P5 1 1 255\n\x00")
        w.finish()
    code, out, _ = run(capsys, "recover", src, "--out", tmp_path / "rec")
    assert code == 0 and "recovered 0 messages on 0 topics, 1 attachment(s) into" in out
    att, _meta, n = _mcap_view(tmp_path / "rec" / "rec_0.mcap")
    assert n == 0 and att == [("map.pgm", "image/x-portable-graymap", 2, 1,
                               b"P5 1 1 255\n\x00")]


def test_writer_attachment_metadata_and_distro(tmp_path: Path) -> None:
    bag = tmp_path / "w"
    with Rosbag2Writer(bag, ros_distro="rolling") as w:
        w.add_contract_topics([contract.CLOCK])
        w.write(contract.CLOCK, codec.serialize(convert.clock(7)), 7)
        w.write_attachment("notes.txt", "text/plain", b"hello", 7, 3)
        w.write_metadata("run", {"id": "42"})
    att, meta, n = _mcap_view(bag / "w_0.mcap")
    assert (att, meta, n) == ([("notes.txt", "text/plain", 7, 3, b"hello")],
                              [("run", {"id": "42"})], 1)
    with open(bag / "w_0.mcap", "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert (stats.attachment_count, stats.metadata_count) == (1, 3)  # + 2 rosbag2 records
    with open_bag(bag) as b:
        assert b.ros_distro == "rolling"
        (rec,) = [m for m in b.metadata_records() if m[0] == "rosbag2"][-1:]
        assert yaml.safe_load(rec[1]["serialized_metadata"])["ros_distro"] == "rolling"
