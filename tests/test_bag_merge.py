"""Per-node bag parts and their merge (epw_bag.merge), checked with the ``mcap``,
``mcap_ros2`` and ``rosbags`` readers (independent of the project's reader)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from epw_bag import tools as bag_tool
from epw_bag.errors import BagError
from epw_bag.merge import MergeError, PartWriter, merge_parts
from epw_bag.writer import Rosbag2Writer
from epw_core.errors import EpwError
from epw_msgs_py import codec, contract

MS = 1_000_000
STEPS = 200
C = contract
PLANT = (C.CLOCK, C.RIGHT_MOTOR_CURRENT, C.PLANT_STATS)
CONTROLLER = (C.SLIDING_SURFACE, C.RIGHT_MOTOR_VOLTAGE)
TRAJECTORY = (C.STEERING_STATE, C.STEERING_ANGLE, C.GRADE)  # (GRADE: declared, no message)
NODES = {"epw_plant": PLANT, "epw_controller": CONTROLLER, "epw_trajectory": TRAJECTORY}

Written = list[tuple[int, int, str, int, bytes]]  # (part index, sequence, topic, log time, data)


def _step_messages(node: str, k: int) -> list[tuple[str, int, bytes]]:
    """What ``node`` writes at step ``k``: every part has messages at k ms (ties across parts)
    and the controller and trajectory also between samples (interleaved)."""
    t = k * MS
    if node == "epw_plant":
        return [(C.CLOCK, t, codec.clock(t)),
                (C.RIGHT_MOTOR_CURRENT, t, codec.vector3_stamped(t, 0.01 * k, 3.0)),
                (C.PLANT_STATS, t, codec.plant_stats(t, 0, 0, 0, k))]
    if node == "epw_controller":
        return [(C.SLIDING_SURFACE, t, codec.vector3_stamped(t, 0.5, -0.25 * k)),
                (C.RIGHT_MOTOR_VOLTAGE, t + MS // 2, codec.vector3_stamped(t, 1.0, 20.0 - k))]
    return [(C.STEERING_ANGLE, t, codec.steering(t, 0.001 * k)),
            (C.STEERING_STATE, t + MS // 4, codec.vector3_stamped(t, 0.1, 0.2, 0.3 * k))]


def _write_parts(folder: Path, **kwargs: Any) -> tuple[list[Path], dict[str, Written]]:
    """The three SIL parts of a ``STEPS`` long run; returns their folders and what each part
    wrote, as ``(0, sequence, topic, log time, data)`` (the part index is set by the caller)."""
    written: dict[str, Written] = {n: [] for n in NODES}
    writers = {n: PartWriter(folder, n, topics, **kwargs.get(n, {}))
               for n, topics in NODES.items()}
    for k in range(STEPS):
        for node, w in writers.items():
            for topic, t, data in _step_messages(node, k):
                w.write(topic, data, t)
                written[node].append((0, len(written[node]), topic, t, data))
    writers["epw_plant"].add_metadata("plant_counters", {"steps": str(STEPS)})
    for w in writers.values():
        w.close()
    return [folder / n for n in NODES], written


def _expected(order: list[str], written: dict[str, Written]) -> list[tuple[str, int, bytes]]:
    """The merge order: (log time, part index, sequence in the part)."""
    rows = [(t, i, seq, topic, data) for i, node in enumerate(order)
            for _, seq, topic, t, data in written[node]]
    return [(topic, t, data) for t, _i, _s, topic, data in sorted(rows)]


def _file_order(bag: Path) -> list[tuple[str, int, bytes]]:
    """``(topic, log time, data)`` of every message in the order of the MCAP file (the
    ``mcap`` package's streaming reader: chunks opened, nothing sorted)."""
    (mcap_file,) = bag.glob("*.mcap")
    channels: dict[int, str] = {}
    out = []
    with mcap_file.open("rb") as f:
        for rec in StreamReader(f).records:
            if isinstance(rec, Channel):
                channels[rec.id] = rec.topic
            elif isinstance(rec, Message):
                assert rec.publish_time == rec.log_time
                out.append((channels[rec.channel_id], rec.log_time, bytes(rec.data)))
    return out


def _info(bag: Path) -> dict[str, Any]:
    doc = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))
    return doc["rosbag2_bagfile_information"]


@pytest.fixture(scope="module")
def parts(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Path], dict[str, Written]]:
    return _write_parts(tmp_path_factory.mktemp("parts"))


# --- the merge ---------------------------------------------------------------------------


def test_merge_keeps_every_message_in_order(parts: tuple[list[Path], dict[str, Written]],
                                            tmp_path: Path) -> None:
    folders, written = parts
    report = merge_parts(folders, tmp_path / "bag")
    got = _file_order(tmp_path / "bag")
    want = _expected(list(NODES), written)
    assert len(want) == STEPS * 7
    assert got == want  # every message once, bytes identical, in the merge order
    times = [t for _, t, _ in got]
    assert times == sorted(times)
    # ties: at each k ms the plant's messages, then the controller's, then the trajectory's
    tie = [topic for topic, t, _ in got if t == 5 * MS]
    assert tie == [*PLANT, C.SLIDING_SURFACE, C.STEERING_ANGLE]
    assert report.total == len(want) and report.parts == tuple(NODES)
    assert report.incomplete == () and report.metadata == 1 and report.notes == ()
    assert dict(report.messages) == {
        C.CLOCK: STEPS, C.RIGHT_MOTOR_CURRENT: STEPS, C.PLANT_STATS: STEPS,
        C.SLIDING_SURFACE: STEPS, C.RIGHT_MOTOR_VOLTAGE: STEPS,
        C.STEERING_STATE: STEPS, C.STEERING_ANGLE: STEPS, C.GRADE: 0,
    }


def test_tie_order_follows_the_order_parts_are_given(
        parts: tuple[list[Path], dict[str, Written]], tmp_path: Path) -> None:
    folders, written = parts
    order = ["epw_trajectory", "epw_controller", "epw_plant"]
    merge_parts([folders[list(NODES).index(n)] for n in order], tmp_path / "bag")
    got = _file_order(tmp_path / "bag")
    assert got == _expected(order, written)
    assert [topic for topic, t, _ in got if t == 0] == [C.STEERING_ANGLE, C.SLIDING_SURFACE,
                                                        *PLANT]


def test_metadata_yaml_counts_qos_and_records(parts: tuple[list[Path], dict[str, Written]],
                                             tmp_path: Path) -> None:
    folders, written = parts
    bag = tmp_path / "bag"
    merge_parts(folders, bag, custom_data={"scenario": "paper"})
    info = _info(bag)
    all_times = [t for rows in written.values() for *_, t, _ in rows]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == len(all_times) == sum(
        e["message_count"] for e in info["topics_with_message_count"])
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(all_times)
    assert info["duration"]["nanoseconds"] == max(all_times) - min(all_times)
    assert info["custom_data"] == {"scenario": "paper"} and info["ros_distro"] == "jazzy"
    topics = {e["topic_metadata"]["name"]: e for e in info["topics_with_message_count"]}
    assert list(topics) == [*PLANT, *CONTROLLER, *TRAJECTORY]
    for name, e in topics.items():
        spec = contract.topic(name)
        assert e["message_count"] == (0 if name == C.GRADE else STEPS), name
        assert e["topic_metadata"]["type"] == spec.type_name
        assert e["topic_metadata"]["offered_qos_profiles"] == spec.offered_qos_profiles, name
        assert e["topic_metadata"]["type_description_hash"] == spec.type_hash
    durability = {n: e["topic_metadata"]["offered_qos_profiles"][0]["durability"]
                  for n, e in topics.items()}
    assert durability[C.STEERING_ANGLE] == "volatile" and durability[C.CLOCK] == "transient_local"
    # the MCAP file: zstd chunks, the channels' QoS, the plant's metadata record carried over
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        summary = reader.get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        for ch in summary.channels.values():
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos == contract.topic(ch.topic).offered_qos_profiles, ch.topic
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        assert records["plant_counters"] == {"steps": str(STEPS)}
        final = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
        assert final["message_count"] == info["message_count"]
        decoded = [(ch.topic, msg.log_time, m) for _s, ch, msg, m in
                   reader.iter_decoded_messages(topics=[C.CLOCK, C.STEERING_ANGLE])]
    assert decoded[3][0] == C.STEERING_ANGLE and decoded[3][2].position[0] == pytest.approx(0.001)
    assert (decoded[2][2].clock.sec, decoded[2][2].clock.nanosec) == (0, MS)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert r.message_count == info["message_count"]
        assert {c.topic: c.msgcount for c in r.connections} == {
            n: e["message_count"] for n, e in topics.items()}  # (GRADE from metadata.yaml)


def test_merged_bag_is_the_bag_one_writer_writes(
        parts: tuple[list[Path], dict[str, Written]], tmp_path: Path) -> None:
    """The same messages written in the merge order by one Rosbag2Writer (as a recorder
    does) give the same metadata.yaml and the same MCAP messages."""
    folders, written = parts
    merge_parts(folders, tmp_path / "merged")
    with Rosbag2Writer(tmp_path / "merged_ref") as w:  # (same folder name length: same paths)
        for topics in NODES.values():
            for name in topics:
                spec = contract.topic(name)
                w.add_topic(spec.name, spec.type_name, spec.qos)
        for topic, t, data in _expected(list(NODES), written):
            w.write(topic, data, t)
    info, ref = _info(tmp_path / "merged"), _info(tmp_path / "merged_ref")
    for i in (info, ref):
        for f in i["files"]:
            f.pop("path")
        del i["relative_file_paths"]
    assert info == ref
    assert _file_order(tmp_path / "merged") == _file_order(tmp_path / "merged_ref")


# --- incomplete parts --------------------------------------------------------------------


def test_truncated_part_merges_and_is_reported(tmp_path: Path) -> None:
    folders, written = _write_parts(tmp_path / "parts", epw_controller={"chunk_size": 4096})
    cut_dir = tmp_path / "cut" / "epw_controller"
    cut_dir.mkdir(parents=True)
    (src,) = folders[1].glob("*.mcap")
    data = src.read_bytes()
    (cut_dir / src.name).write_bytes(data[: len(data) * 7 // 10])  # (no metadata.yaml)
    report = merge_parts([folders[0], cut_dir, folders[2]], tmp_path / "bag")
    ((name, why),) = report.incomplete
    assert name == "epw_controller"
    assert "truncated" in why and "no metadata.yaml" in why
    got = _file_order(tmp_path / "bag")
    salvaged = [(topic, t, d) for topic, t, d in got if topic in CONTROLLER]
    ctrl = [(topic, t, d) for _, _, topic, t, d in written["epw_controller"]]
    assert 0.5 * len(ctrl) < len(salvaged) < len(ctrl)
    assert salvaged == ctrl[: len(salvaged)]  # (a prefix: written in log-time order)
    written["epw_controller"] = written["epw_controller"][: len(salvaged)]
    assert got == _expected(list(NODES), written)
    assert _info(tmp_path / "bag")["message_count"] == report.total == len(got)


def test_part_of_a_killed_process_merges(tmp_path: Path) -> None:
    """A node killed by SIGKILL while writing: its part (no footer, no metadata.yaml) still
    gives nearly all it wrote."""
    script = textwrap.dedent(f"""
        import os, signal
        from epw_msgs_py import codec
        from epw_bag.merge import PartWriter
        w = PartWriter({str(tmp_path)!r}, "epw_killed", ["/clock"])
        for k in range(3000):
            w.write("/clock", codec.clock(k * {MS} + 1), k * {MS} + 1)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    assert not (tmp_path / "epw_killed" / "metadata.yaml").exists()
    with PartWriter(tmp_path, "epw_other", [C.GRADE]) as other:
        other.write(C.GRADE, codec.vector3_stamped(0, 0.1, 0.1), 0)
    report = merge_parts([tmp_path / "epw_killed", tmp_path / "epw_other"], tmp_path / "bag")
    assert [name for name, _ in report.incomplete] == ["epw_killed"]
    got = _file_order(tmp_path / "bag")
    assert got[0][0] == C.GRADE
    clocks = [t for topic, t, _ in got if topic == C.CLOCK]
    assert 2500 < len(clocks) <= 3000 and clocks == [k * MS + 1 for k in range(len(clocks))]


# --- errors ------------------------------------------------------------------------------


def test_no_parts_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(MergeError, match=r"parts=\[\]: no bag part"):
        merge_parts([], tmp_path / "bag")
    assert not (tmp_path / "bag").exists()
    assert issubclass(MergeError, BagError) and issubclass(MergeError, EpwError)


def test_existing_out_is_an_error(parts: tuple[list[Path], dict[str, Written]],
                                  tmp_path: Path) -> None:
    out = tmp_path / "bag"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    with pytest.raises(MergeError, match=r"out='.*/bag': already exists and is not an empty"):
        merge_parts(parts[0], out)
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert merge_parts(parts[0], empty).total == STEPS * 7  # (an empty folder will do)


def test_type_clash_is_an_error(parts: tuple[list[Path], dict[str, Written]],
                                tmp_path: Path) -> None:
    with Rosbag2Writer(tmp_path / "foreign") as w:
        w.add_topic(C.CLOCK, "std_msgs/msg/Float64")
        w.write(C.CLOCK, codec.float64(1.0), 5)
    with pytest.raises(MergeError) as err:
        merge_parts([*parts[0], tmp_path / "foreign"], tmp_path / "bag")
    msg = str(err.value)
    assert "topic '/clock'" in msg and "type='std_msgs/msg/Float64' in parts[3]=" in msg
    assert "type='rosgraph_msgs/msg/Clock' in parts[0]=" in msg
    assert not (tmp_path / "bag").exists()


def test_bad_part_lists_are_errors(parts: tuple[list[Path], dict[str, Written]],
                                   tmp_path: Path) -> None:
    folders = parts[0]
    with pytest.raises(MergeError, match=r"parts\[1\]=.*the same part as parts\[0\]"):
        merge_parts([folders[0], folders[0]], tmp_path / "bag")
    with pytest.raises(MergeError, match=r"parts\[1\]='.*nope': cannot be read"):
        merge_parts([folders[0], tmp_path / "nope"], tmp_path / "bag")
    with pytest.raises(MergeError, match="must be a sequence"):
        merge_parts(str(folders[0]), tmp_path / "bag")  # type: ignore[arg-type]
    assert not (tmp_path / "bag").exists()


def test_foreign_part_publish_times_and_attachments(tmp_path: Path) -> None:
    """A part of another writer: publish times (with a writer that keeps them),
    attachments, custom data."""
    with Rosbag2Writer(tmp_path / "rec", backend="mcap", custom_data={"who": "rec"}) as w:
        w.add_contract_topics([C.GRADE])
        w.write(C.GRADE, codec.vector3_stamped(1, 0.0, 0.0), 10, 7)
        w.write_attachment("scenario.yaml", "text/yaml", b"a: 1\n", 3, 4)
    with pytest.raises(BagError, match="backend='mcap'"):
        merge_parts([tmp_path / "rec"], tmp_path / "bag")
    assert not (tmp_path / "bag").exists()
    report = merge_parts([tmp_path / "rec"], tmp_path / "bag", backend="mcap")
    assert report.attachments == 1 and report.total == 1
    assert _info(tmp_path / "bag")["custom_data"] == {"who": "rec"}
    with (tmp_path / "bag" / "bag_0.mcap").open("rb") as f:
        reader = make_reader(f)
        ((_s, _c, msg),) = reader.iter_messages()
        assert (msg.log_time, msg.publish_time) == (10, 7)
        (att,) = reader.iter_attachments()
        assert (att.name, att.data, att.log_time, att.create_time) == (
            "scenario.yaml", b"a: 1\n", 3, 4)


# --- PartWriter --------------------------------------------------------------------------


def test_part_writer_is_a_thin_uncompressed_writer(tmp_path: Path) -> None:
    with PartWriter(tmp_path, "epw_plant", [C.CLOCK, C.PLANT_STATS]) as part:
        assert part.write.__func__ is Rosbag2Writer.write  # (bound once: one call a message)
        assert part.topics == {C.CLOCK: "rosgraph_msgs/msg/Clock",
                               C.PLANT_STATS: "sensor_msgs/msg/JointState"}
        part.write(C.CLOCK, codec.clock(MS), MS)
        assert part.message_count == 1
    assert part.path == tmp_path / "epw_plant" and (part.path / "metadata.yaml").is_file()
    with (part.path / "epw_plant_0.mcap").open("rb") as f:
        assert {c.compression for c in make_reader(f).get_summary().chunk_indexes} == {""}


def test_part_writer_keeps_its_part_on_an_exception_and_abort_removes_it(
        tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), PartWriter(tmp_path, "a", [C.CLOCK]) as part:
        part.write(C.CLOCK, codec.clock(0), 0)
        raise RuntimeError("node failed")
    assert _info(tmp_path / "a")["message_count"] == 1
    other = PartWriter(tmp_path, "b", [C.CLOCK])
    other.write(C.CLOCK, codec.clock(0), 0)
    other.abort()
    assert not (tmp_path / "b").exists()


def test_part_writer_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(BagError, match=r"part 'x': topic='/no/such'.*not a contract topic"):
        PartWriter(tmp_path, "x", [C.CLOCK, "/no/such"])
    with pytest.raises(BagError, match=r"node='a/b': must be a non-empty name"):
        PartWriter(tmp_path, "a/b", [C.CLOCK])
    assert list(tmp_path.iterdir()) == []
    with PartWriter(tmp_path, "x", [C.CLOCK]) as part, \
            pytest.raises(BagError, match="was not added"):
        part.write(C.GRADE, codec.vector3_stamped(0, 0, 0), 0)


# --- epw-bag merge -----------------------------------------------------------------------


def test_cli_merge(parts: tuple[list[Path], dict[str, Written]], tmp_path: Path,
                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bag"
    code = bag_tool.main(["merge", str(out), *map(str, parts[0])])
    stdout, stderr = capsys.readouterr()
    assert code == 0 and stderr == ""
    lines = stdout.splitlines()
    assert lines[0] == (f"merged {STEPS * 7} messages on 8 topics from 3 parts "
                        f"(0 incomplete) into {out}")
    assert f"  {C.CLOCK}: {STEPS}" in lines and f"  {C.GRADE}: 0" in lines
    assert "carried over 1 metadata record(s)" in lines
    assert _info(out)["message_count"] == STEPS * 7
    for folder in parts[0]:  # (the parts are left for the caller)
        assert (folder / "metadata.yaml").is_file()
    code = bag_tool.main(["merge", str(out), str(parts[0][0])])
    stdout, stderr = capsys.readouterr()
    assert code == 2 and stdout == ""
    assert stderr.startswith("bag_tool.py merge: error: out=") and stderr.count("\n") == 1


def test_cli_merge_reports_incomplete_parts(
        parts: tuple[list[Path], dict[str, Written]], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    copy = tmp_path / "epw_plant"
    shutil.copytree(parts[0][0], copy)
    os.remove(copy / "metadata.yaml")  # (a part whose writer did not close it)
    code = bag_tool.main(["merge", "--compression", "none", str(tmp_path / "bag"), str(copy)])
    stdout, _ = capsys.readouterr()
    assert code == 0
    assert "(1 incomplete)" in stdout
    assert "incomplete part 'epw_plant': no metadata.yaml (not closed by its writer)" in stdout
