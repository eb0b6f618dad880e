"""scripts/bag_tool.py: info, reindex, recover; bad input exits 2."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from testdata import ROSBAG2_FIXTURES as FIXTURES
from testdata import write_sample_bag

from epw_bag import tools as bag_tool
from epw_bag.opener import open_bag
from epw_msgs_py import contract

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "bag_tool.py"

_FX = pytest.mark.rosbag2_fixtures



def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = bag_tool.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("tool") / "sim"
    write_sample_bag(bag, steps=400, chunk_size=32 * 1024)
    return bag


def _recovered_count(out: str) -> int:
    m = re.search(r"recovered (\d+) messages", out)
    assert m, out
    return int(m.group(1))


# --- info -------------------------------------------------------------------------------


@pytest.mark.rosbag2_fixtures
def test_info_talker_like_ros2_bag_info(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "info", FIXTURES / "talker")
    assert code == 0 and err == ""
    assert "Files:             talker.mcap\n" in out
    assert "Storage id:        mcap\n" in out
    assert "Duration:          4.531096768s\n" in out
    assert "(1585866235.112411371)" in out and "(1585866239.643508139)" in out
    assert "Messages:          20\n" in out
    assert re.search(r"Bag size:          12\.\d KiB", out)
    for line in (
        "Topic: /topic | Type: std_msgs/msg/String | Count: 10 | Serialization Format: cdr",
        "Topic: /rosout | Type: rcl_interfaces/msg/Log | Count: 10 | Serialization Format: cdr",
        "Topic: /parameter_events | Type: rcl_interfaces/msg/ParameterEvent | Count: 0 | "
        "Serialization Format: cdr",
    ):
        assert line in out
    assert "Topic information: Topic: /topic" in out


@pytest.mark.rosbag2_fixtures
def test_info_wbag_lists_five_files(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "info", FIXTURES / "wbag")
    assert code == 0
    assert "Files:             wbag_0.mcap\n" + "".join(
        f"                   wbag_{i}.mcap\n" for i in range(1, 5)
    ) in out
    assert "Messages:          6074\n" in out
    assert out.count("| Type: std_msgs/msg/String |") == 8
    assert "Topic: AAA | Type: std_msgs/msg/String | Count: 804 |" in out
    assert "Note: metadata.yaml says start 2623 ns" in out
    code, out, _ = run(capsys, "info", FIXTURES / "talker" / "talker.mcap")
    assert code == 0 and "Messages:          20\n" in out


def test_info_own_bag(sample: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "info", sample)
    assert code == 0 and "ROS Distro:        jazzy\n" in out
    assert f"Messages:          {400 * len(contract.TOPICS)}\n" in out
    for name, spec in contract.TOPICS.items():
        assert f"Topic: {name} | Type: {spec.type_name} | Count: 400 |" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["info", "/definitely/not/here"], "no such bag"),
        pytest.param(["info", FIXTURES / "README.md"], "not a bag", marks=_FX),
        pytest.param(["info", FIXTURES], "not a bag", marks=_FX),
        pytest.param(["reindex", FIXTURES / "README.md"], "not a bag folder", marks=_FX),
        (["recover", "/definitely/not/here", "--out", "OUT"], "no such"),
        pytest.param(["recover", FIXTURES / "README.md", "--out", "OUT"], "not a bag", marks=_FX),
    ],
)
def test_bad_input_exits_2_with_one_message(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[Any], needle: str
) -> None:
    out_dir = tmp_path / "out"
    code, out, err = run(capsys, *[out_dir if a == "OUT" else a for a in argv])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("bag_tool.py ") and needle in err
    assert not out_dir.exists()


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        bag_tool.main(["recover", "x.mcap"])  # --out missing
    assert info.value.code == 2
    capsys.readouterr()


def test_script_runs_standalone(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "info", str(tmp_path / "missing")],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert proc.returncode == 2 and "no such bag" in proc.stderr and proc.stdout == ""


# --- reindex ----------------------------------------------------------------------------


def test_reindex_rebuilds_the_same_metadata(
    sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "sim"
    shutil.copytree(sample, bag)
    original = (bag / "metadata.yaml").read_text()
    (bag / "metadata.yaml").unlink()
    code, out, _ = run(capsys, "reindex", bag)
    assert code == 0 and "wrote" in out and f"{400 * len(contract.TOPICS)} messages" in out
    assert yaml.safe_load((bag / "metadata.yaml").read_text()) == yaml.safe_load(original)
    assert (bag / "metadata.yaml").read_text() == original


@pytest.mark.rosbag2_fixtures
def test_reindex_wbag_copy_fixes_its_times(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "wbag"
    shutil.copytree(FIXTURES / "wbag", bag)
    bag.chmod(0o755)
    code, _, _ = run(capsys, "reindex", bag)
    assert code == 0
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["message_count"] == 6074
    assert info["relative_file_paths"] == [f"wbag_{i}.mcap" for i in range(5)]
    assert sum(f["message_count"] for f in info["files"]) == 6074
    with open_bag(bag) as b:
        assert b.notes == [] and b.message_count == 6074


def test_reindex_refuses_truncated_files(
    sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "sim"
    shutil.copytree(sample, bag)
    f = bag / "sim_0.mcap"
    f.write_bytes(f.read_bytes()[:5000])
    code, _, err = run(capsys, "reindex", bag)
    assert code == 2 and "truncated" in err and "recover" in err


# --- recover ----------------------------------------------------------------------------


def _records(path: Path, tolerant: bool = False) -> list[tuple[str, int, int, bytes]]:
    with open_bag(path, tolerant=tolerant) as b:
        return list(b.records())


def test_recover_truncated_mcap(
    sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = (sample / "sim_0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    code, _, err = run(capsys, "info", cut)
    assert code == 2 and "truncated" in err and "recover" in err
    out_bag = tmp_path / "saved"
    code, out, _ = run(capsys, "recover", cut, "--out", out_bag)
    assert code == 0
    saved = _recovered_count(out)
    got = _records(out_bag)
    assert saved == len(got) == len(_records(cut, tolerant=True)) > 0
    with open_bag(out_bag) as b:
        assert b.complete and b.message_count == saved
        assert set(b.topics) == set(contract.TOPICS)
        odom = b.topics[contract.ODOM]
        assert list(odom.offered_qos_profiles) == contract.topic(contract.ODOM).offered_qos_profiles
        assert odom.type_description_hash == contract.topic(contract.ODOM).type_hash
    # the salvaged messages are exactly the first ones of the original, bytes and times
    assert got == _records(sample)[:saved]
    with AnyReader([out_bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert sum(1 for c, _, raw in r.messages() if r.deserialize(raw, c.msgtype)) == saved
    # recovering into an existing folder is refused
    code, _, err = run(capsys, "recover", cut, "--out", out_bag)
    assert code == 2 and "already exists" in err


def test_recover_with_nothing_to_salvage_fails_and_leaves_no_bag(
    sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = (sample / "sim_0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:64])  # the header record, not one complete message
    out_bag = tmp_path / "saved"
    code, out, err = run(capsys, "recover", cut, "--out", out_bag)
    assert code == 2 and "no complete message to salvage" in err, (out, err)
    assert not out_bag.exists()


def test_recover_after_a_real_crash(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A writer process that dies without closing leaves complete chunks and no metadata."""
    bag = tmp_path / "crash"
    code = textwrap.dedent(f"""
        import os
        from epw_bag.writer import Rosbag2Writer
        from epw_msgs_py import contract
        from epw_msgs_py import codec, convert
        w = Rosbag2Writer({str(bag)!r}, chunk_size=8192)
        w.add_contract_topics([contract.CLOCK, contract.ODOM])
        for i in range(3000):
            t = i * 1_000_000
            w.write(contract.CLOCK, codec.serialize(convert.clock(t)), t)
            w.write(contract.ODOM, codec.serialize(convert.odometry(t, i, 0, 0, 1, 0)), t)
        os._exit(3)
    """)
    proc = subprocess.run([sys.executable, "-c", code], timeout=120, cwd=tmp_path)
    assert proc.returncode == 3
    assert not (bag / "metadata.yaml").exists()
    rc, _, err = run(capsys, "info", bag)
    assert rc == 2 and "truncated" in err
    rc, out, _ = run(capsys, "recover", bag, "--out", tmp_path / "saved")
    assert rc == 0
    saved = _recovered_count(out)
    assert 0 < saved < 6000 and saved == len(_records(tmp_path / "saved"))
    times = [lt for _, lt, _, _ in _records(tmp_path / "saved")]
    assert times == sorted(times) and times[0] == 0


@pytest.mark.rosbag2_fixtures
def test_recover_complete_fixtures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for name, count in (("talker", 20), ("wbag", 6074)):
        rc, out, _ = run(capsys, "recover", FIXTURES / name, "--out", tmp_path / name)
        assert rc == 0 and _recovered_count(out) == count
        assert [r[:3] for r in _records(tmp_path / name)] == [
            r[:3] for r in _records(FIXTURES / name)
        ]
    with open_bag(tmp_path / "talker") as b, open_bag(FIXTURES / "talker") as orig:
        assert b.topics["/parameter_events"].message_count == 0
        assert b.definitions() == orig.definitions()
