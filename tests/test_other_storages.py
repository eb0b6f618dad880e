"""Other storages: sqlite3 bags (metadata v4..v9, the db schema of each era), rosbag2's zstd
FILE and MESSAGE compression, ``.mcap.zstd``.

One short paper-scenario run (MCAP, the project's writer) is copied into every variant: v8/v9
and the compressed ones by rosbags' writer (an independent one), v4..v7 by hand here with the
DDL and the metadata keys rosbag2 of that era wrote (ros2/rosbag2: foxy/humble/iron
``sqlite_storage.cpp`` and ``yaml.hpp`` / ``metadata_io.cpp``).  Each variant must read back
as the original: the same messages in the same order, ``info``'s counts/topics/types/time
range, the analysis's metrics (to 1e-12) and, in one ROS test, what replay publishes.
"""

from __future__ import annotations

import math
import os
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from testdata import rosbags_copy

from epw_analysis.load import analyze_bag
from epw_bag import tools
from epw_bag.opener import open_bag
from epw_bag.rosbags_source import RosbagsBag
from epw_replay import node as replay_cli
from epw_sil.cli import analyze as analyze_cli
from epw_sil.cli import simulate

# rmw/types.h enum order: what rosbag2 wrote as ints in metadata v4..v8
RMW = {
    "history": ["system_default", "keep_last", "keep_all", "unknown"],
    "reliability": ["system_default", "reliable", "best_effort", "unknown", "best_available"],
    "durability": ["system_default", "transient_local", "volatile", "unknown",
                   "best_available"],
    "liveliness": ["system_default", "automatic", "manual_by_node", "manual_by_topic",
                   "unknown", "best_available"],
}
FOXY_DDL = """
CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL,
  serialization_format TEXT NOT NULL,offered_qos_profiles TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
"""
HUMBLE_DDL = """
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY,ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY,metadata_version INTEGER NOT NULL,
  metadata TEXT NOT NULL);
""" + FOXY_DDL + "INSERT INTO schema (schema_version, ros_distro) VALUES (3, 'humble');"
IRON_DDL = """
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY,ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY,metadata_version INTEGER NOT NULL,
  metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL,
  serialization_format TEXT NOT NULL,offered_qos_profiles TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY,topic_type TEXT NOT NULL,
  encoding TEXT NOT NULL,encoded_message_definition TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
INSERT INTO schema (schema_version, ros_distro) VALUES (4, 'iron');
"""
DDL_OF_VERSION = {4: FOXY_DDL, 5: HUMBLE_DDL, 6: HUMBLE_DDL, 7: IRON_DDL}


def _qos_string(profiles: Any) -> str:
    """QoS as rosbag2 v4..v8 stored it: a YAML string, policies as rmw enum ints."""
    if not profiles:
        return ""
    out = []
    for q in profiles:
        d = dict(q)
        for key, names in RMW.items():
            if isinstance(d.get(key), str):
                d[key] = names.index(d[key])
        out.append(d)
    return yaml.safe_dump(out, sort_keys=False, default_flow_style=False).strip()


def legacy_sqlite_bag(src: Path, out: Path, version: int) -> Path:
    """``src`` as rosbag2 of metadata ``version`` (4: Foxy, 5: Humble, 6: pre-Iron,
    7: Iron) wrote it to sqlite3."""
    ddl = DDL_OF_VERSION[version]
    out.mkdir()
    db = out / f"{out.name}_0.db3"
    con = sqlite3.connect(db)
    con.executescript(ddl)
    with open_bag(src) as bag:
        defs = bag.definitions()
        ids: dict[str, int] = {}
        entries = []
        for i, (name, t) in enumerate(bag.topics.items(), 1):
            ids[name] = i
            qos = _qos_string(t.offered_qos_profiles)
            row: tuple[Any, ...] = (i, name, t.type, "cdr", qos)
            if ddl is IRON_DDL:
                row += (t.type_description_hash,)
            con.execute(f"INSERT INTO topics VALUES({','.join('?' * len(row))})", row)
            tm: dict[str, Any] = {"name": name, "type": t.type, "serialization_format": "cdr",
                                  "offered_qos_profiles": qos}
            if version >= 7:
                tm["type_description_hash"] = t.type_description_hash
            entries.append({"topic_metadata": tm, "message_count": t.message_count})
        if ddl is IRON_DDL:
            for typ, (_enc, text) in defs.items():
                h = next(t.type_description_hash for t in bag.topics.values() if t.type == typ)
                con.execute("INSERT INTO message_definitions (topic_type, encoding, "
                            "encoded_message_definition, type_description_hash) "
                            "VALUES (?, ?, ?, ?)", (typ, "ros2msg", text, h))
        con.executemany("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                        ((ids[t], lt, data) for t, lt, data in bag.messages()))
        count, start, end = bag.message_count, bag.start_ns or 0, bag.end_ns or 0
    times = {"duration": {"nanoseconds": end - start},
             "starting_time": {"nanoseconds_since_epoch": start}, "message_count": count}
    if version == 4:  # Foxy's key order
        info: dict[str, Any] = {"version": 4, "storage_identifier": "sqlite3",
                                "relative_file_paths": [db.name], **times,
                                "topics_with_message_count": entries,
                                "compression_format": "", "compression_mode": ""}
    else:
        info = {"version": version, "storage_identifier": "sqlite3", **times,
                "topics_with_message_count": entries, "compression_format": "",
                "compression_mode": "", "relative_file_paths": [db.name],
                "files": [{"path": db.name, "starting_time": times["starting_time"],
                           "duration": times["duration"], "message_count": count}]}
        if version >= 6:
            info["custom_data"] = {}
    text = yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)
    if ddl is not FOXY_DDL:
        con.execute("INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)",
                    (version, text))
    con.commit()
    con.close()
    (out / "metadata.yaml").write_text(text)
    return out


@pytest.fixture(scope="module")
def original(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """0.3 s of the paper scenario (every topic the simulation writes), MCAP."""
    d = tmp_path_factory.mktemp("storages")
    scn = d / "short.yaml"
    scn.write_text("duration: 0.3\n")
    out = d / "orig"
    assert simulate.main(["--scenario", str(scn), "--out", str(out), "--quiet"]) == 0
    return out


VARIANTS = ["sqlite3-v9", "sqlite3-v8", "sqlite3-v7", "sqlite3-v6", "sqlite3-v5",
            "sqlite3-v4", "sqlite3-file", "sqlite3-message", "mcap-file", "mcap-message",
            "lone-db3", "lone-mcap-zstd"]


@pytest.fixture(scope="module")
def variants(original: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("variants")
    v: dict[str, Path] = {}
    for ver in (9, 8):
        v[f"sqlite3-v{ver}"] = rosbags_copy(original, d / f"v{ver}", version=ver)
    for ver in (7, 6, 5, 4):
        v[f"sqlite3-v{ver}"] = legacy_sqlite_bag(original, d / f"v{ver}", ver)
    for storage in ("sqlite3", "mcap"):
        for mode in ("file", "message"):
            v[f"{storage}-{mode}"] = rosbags_copy(original, d / f"{storage}_{mode}",
                                                  storage=storage, compression=mode)
    v["lone-db3"] = v["sqlite3-v9"] / "v9.db3"
    v["lone-mcap-zstd"] = v["mcap-file"] / "mcap_file.mcap.zstd"
    return v


def _summary(path: Path) -> tuple[Any, ...]:
    with open_bag(path) as b:
        topics = {n: (t.type, t.message_count, t.serialization_format,
                      tuple(dict(q) for q in t.offered_qos_profiles))
                  for n, t in b.topics.items()}
        return b.message_count, b.start_ns, b.end_ns, topics, list(b.messages())


def test_file_layouts_are_the_ones_rosbag2_writes(variants: dict[str, Path]) -> None:
    assert (variants["sqlite3-file"] / "sqlite3_file.db3.zstd").is_file()
    assert (variants["mcap-file"] / "mcap_file.mcap.zstd").is_file()
    for name, ver in [("sqlite3-v9", 9), ("sqlite3-v8", 8), ("sqlite3-v5", 5),
                      ("sqlite3-v4", 4)]:
        info = yaml.safe_load((variants[name] / "metadata.yaml").read_text())
        assert info["rosbag2_bagfile_information"]["version"] == ver
    info = yaml.safe_load((variants["sqlite3-message"] / "metadata.yaml").read_text())
    assert info["rosbag2_bagfile_information"]["compression_mode"] == "message"
    with sqlite3.connect(variants["sqlite3-message"] / "sqlite3_message.db3") as con:
        blob = con.execute("SELECT data FROM messages LIMIT 1").fetchone()[0]
    assert blob[:4] == b"\x28\xb5\x2f\xfd"  # each payload a zstd frame


@pytest.mark.parametrize("name", VARIANTS)
def test_variant_reads_as_the_original(
    name: str, original: Path, variants: dict[str, Path]
) -> None:
    count, start, end, topics, messages = _summary(original)
    got = _summary(variants[name])
    assert got[:3] == (count, start, end)
    assert got[3] == topics
    assert got[4] == messages  # same (topic, log time, bytes), same order
    with open_bag(variants[name]) as b:
        assert not b.problems and not b.notes
        assert b.storage_identifier == ("mcap" if "mcap" in name else "sqlite3")
        if name.startswith("sqlite3-v"):
            assert b.version == int(name[-1])
        if name in ("sqlite3-v9", "sqlite3-v7", "mcap-message"):
            with open_bag(original) as a:
                assert b.definitions() == a.definitions()
                assert {n: t.type_description_hash for n, t in b.topics.items()} == \
                    {n: t.type_description_hash for n, t in a.topics.items()}


def _info_lines(capsys: pytest.CaptureFixture[str], path: Path) -> list[str]:
    assert tools.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    skip = ("Files:", "Bag size:", "Storage id:", "ROS Distro:", " " * 19 + "v", "Note:")
    return [ln for ln in out.splitlines() if ln.strip() and not ln.startswith(skip)
            and not ln.strip().endswith((".db3", ".mcap", ".zstd"))]


@pytest.mark.parametrize("name", ["sqlite3-v9", "sqlite3-v5", "sqlite3-v4", "sqlite3-file",
                                  "mcap-file", "lone-db3", "lone-mcap-zstd"])
def test_info_gives_the_originals_counts_topics_and_times(
    name: str, original: Path, variants: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    want = _info_lines(capsys, original)
    assert any(ln.startswith("Messages:") for ln in want)
    assert sum("Topic: " in ln for ln in want) >= 10
    assert _info_lines(capsys, variants[name]) == want


def _close(a: Any, b: Any, where: str = "") -> None:
    if isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12), (where, a, b)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]")
    else:
        assert a == b, (where, a, b)


@pytest.mark.parametrize("name", ["sqlite3-v9", "sqlite3-v4", "sqlite3-message",
                                  "mcap-file"])
def test_analysis_gives_the_originals_metrics(
    name: str, original: Path, variants: dict[str, Path]
) -> None:
    def result(p: Path) -> dict[str, Any]:
        j = analyze_bag(p).to_json()
        for k in ("bag", "label", "analysis_time_s"):
            j.pop(k)
        return j

    want = result(original)
    assert want["samples"] == 301 and want["wheels"]["right"]["rms_pos_error_m"] is not None
    _close(want, result(variants[name]))


def test_analyze_cli_on_a_sqlite3_bag(variants: dict[str, Path], tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    rc = analyze_cli.main([str(variants["sqlite3-v5"]), "--out", str(tmp_path / "rep"),
                           "--no-figures", "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    assert (tmp_path / "rep" / "metrics.md").is_file()


def _bad(tmp: Path, case: str, good: Path) -> Path:
    """A bag that is broken in the way ``case`` says."""
    meta = yaml.safe_load((good / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    d = tmp / case
    d.mkdir()
    db = d / "v9.db3"
    if case == "random-db3":
        db.write_bytes(os.urandom(4096))
        return db
    if case == "empty-db3":
        db.write_bytes(b"")
        return db
    if case == "sqlite-without-tables":
        sqlite3.connect(db).close()
        sqlite3.connect(db).execute("CREATE TABLE other(x)").connection.commit()
        return db
    if case == "random-mcap-zstd":
        f = d / "x.mcap.zstd"
        f.write_bytes(os.urandom(4096))
        return f
    db.write_bytes((good / "v9.db3").read_bytes())
    if case == "missing-table":
        con = sqlite3.connect(db)
        con.execute("DROP TABLE messages")
        con.commit()
        con.close()
    elif case == "random-db3-in-bag":
        db.write_bytes(os.urandom(8192))
    elif case == "lz4-compression":
        info.update(compression_format="lz4", compression_mode="file")
    elif case == "unknown-mode":
        info.update(compression_format="zstd", compression_mode="chunk")
    elif case == "unknown-storage":
        info.update(storage_identifier="rosbag_v2")
    (d / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return d


BAD = ["random-db3", "empty-db3", "sqlite-without-tables", "random-mcap-zstd",
       "missing-table", "random-db3-in-bag", "lz4-compression", "unknown-mode",
       "unknown-storage"]


@pytest.mark.parametrize("case", BAD)
def test_anything_else_is_one_clear_line(
    case: str, variants: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = _bad(tmp_path, case, variants["sqlite3-v9"])
    words = {"random-db3": "not a rosbag2 sqlite3 database", "empty-db3": "empty file",
             "sqlite-without-tables": "missing tables", "random-mcap-zstd": "not a zstd",
             "missing-table": "missing tables", "random-db3-in-bag": "not a rosbag2 sqlite3",
             "lz4-compression": "'lz4'", "unknown-mode": "'chunk'",
             "unknown-storage": "'rosbag_v2'"}[case]
    runs = [(tools.main, ["info", str(bad)], "bag_tool.py info: error: "),
            (tools.main, ["info", "--tolerant", str(bad)], "bag_tool.py info: error: "),
            (analyze_cli.main, [str(bad), "--out", str(tmp_path / "rep"), "--no-figures",
                                "--no-progress"], "analyze.py: error: "),
            (replay_cli.main, [str(bad)], "epw-replay: error: ")]
    for main, argv, prefix in runs:
        assert main(argv) == 2, (main, case)
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(prefix), err
        assert words in err and "Traceback" not in err, err


def test_undecodable_message_payload_is_reported_not_raised(
    variants: dict[str, Path], tmp_path: Path
) -> None:
    d = tmp_path / "bag"
    d.mkdir()
    src = variants["sqlite3-message"]
    for f in src.iterdir():
        (d / f.name).write_bytes(f.read_bytes())
    con = sqlite3.connect(d / "sqlite3_message.db3")
    con.execute("UPDATE messages SET data = x'00010203' WHERE id = 5")
    con.commit()
    con.close()
    with open_bag(d, tolerant=True) as b:
        assert isinstance(b, RosbagsBag)
        n = sum(1 for _ in b.messages())
        assert n == b.message_count - 1
        assert len(b.problems) == 1 and "not a zstd frame" in b.problems[0]
    with open_bag(d) as b, pytest.raises(Exception, match="not a zstd frame"):
        list(b.messages())


def test_file_compressed_copies_are_removed_on_close(variants: dict[str, Path]) -> None:
    for name in ("mcap-file", "sqlite3-file"):
        b = open_bag(variants[name])
        tmp = Path(b.tmp.name)  # type: ignore[attr-defined]
        assert any(tmp.iterdir())
        b.close()
        assert not tmp.exists()


def test_split_sqlite3_files_merge_in_log_time_order(original: Path, tmp_path: Path) -> None:
    """Two files whose times interleave: messages come merged by log time."""
    one = legacy_sqlite_bag(original, tmp_path / "one", 5)
    meta = yaml.safe_load((one / "metadata.yaml").read_text())
    a, b = one / "one_0.db3", one / "one_1.db3"
    b.write_bytes(a.read_bytes())
    for f, keep in ((a, 0), (b, 1)):
        con = sqlite3.connect(f)
        con.execute("DELETE FROM messages WHERE id % 2 != ?", (keep,))
        con.commit()
        con.close()
    meta["rosbag2_bagfile_information"]["relative_file_paths"] = [a.name, b.name]
    (one / "metadata.yaml").write_text(yaml.safe_dump(meta))
    with open_bag(one) as bag, open_bag(original) as ref:
        assert bag.message_count == ref.message_count
        got = list(bag.messages())
        assert [lt for _t, lt, _d in got] == sorted(lt for _t, lt, _d in got)
        assert sorted(got) == sorted(ref.messages())


def test_replay_of_a_sqlite3_bag_publishes_the_recorded_messages(
    original: Path, variants: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from epw_msgs_py import contract as c
    from epw_msgs_py.convert import message_class
    from epw_replay.node import Player
    from epw_sil.launcher import next_domain

    domain = next_domain()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node("storages_test", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    prefix = f"/s{os.getpid()}"
    topics = [c.WHEEL_STATES, c.RIGHT_MOTOR_VOLTAGE, c.STEERING_ANGLE]
    got: dict[str, list[bytes]] = {prefix + t: [] for t in topics}
    lock = threading.Lock()
    try:
        with Player(variants["sqlite3-v5"], rate=5.0, topics=topics,
                    remap={t: prefix + t for t in topics}) as player:
            for p in player.plans:
                node.create_subscription(
                    message_class(p.type), p.published,
                    lambda data, k=p.published: (lock.acquire(), got[k].append(bytes(data)),
                                                 lock.release()),
                    c.topic(p.recorded).qos, raw=True)
            player.attach(node)
            assert player.wait_for_subscribers(10.0), "no discovery within 10 s"
            stats = player.play()
        with open_bag(original) as ref:
            want = {prefix + t: [d for _t, _lt, d in ref.messages([t])] for t in topics}
        assert stats.published == {k: len(v) for k, v in want.items()}
        deadline = time.monotonic() + 10.0
        while any(len(got[k]) < len(v) for k, v in want.items()):
            assert time.monotonic() < deadline, {k: len(v) for k, v in got.items()}
            time.sleep(0.01)
        with lock:
            assert got == want
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        th.join(timeout=5)


def test_truncated_mcap_zstd_is_an_error_or_read_tolerantly(
    original: Path, variants: dict[str, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    d = tmp_path / "cut"
    d.mkdir()
    src = variants["mcap-file"]
    (d / "metadata.yaml").write_bytes((src / "metadata.yaml").read_bytes())
    data = (src / "mcap_file.mcap.zstd").read_bytes()
    (d / "mcap_file.mcap.zstd").write_bytes(data[: len(data) * 2 // 3])
    assert tools.main(["info", str(d)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "zstd stream cut off" in err and "/tmp/epw_bag_" not in err
    with open_bag(d, tolerant=True) as b, open_bag(original) as ref:
        got = list(b.messages())
        assert 0 < len(got) < ref.message_count
        assert got == list(ref.messages())[: len(got)]
        assert any("cut off" in p for p in b.problems)


@pytest.mark.parametrize("name", ["sqlite3-v9", "sqlite3-v4", "sqlite3-message"])
def test_recover_of_a_sqlite3_bag_is_an_mcap_bag_of_the_same_messages(
    name: str, original: Path, variants: dict[str, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "recovered"
    assert tools.main(["recover", str(variants[name]), "--out", str(out)]) == 0
    assert "recovered" in capsys.readouterr().out
    want, got = _summary(original), _summary(out)
    assert got[:3] == want[:3] and got[4] == want[4]
    assert {n: t[:2] for n, t in got[3].items()} == {n: t[:2] for n, t in want[3].items()}
    with open_bag(out) as b:
        assert b.storage_identifier == "mcap" and not b.problems
