"""The launcher (``epw-sil``): failure reports, empty bags, signals, NaN."""

from __future__ import annotations

import math
import os
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from testdata import ENCODERS, sample_values, write_sample_bag

from epw_bag.opener import open_bag
from epw_bag.writer import Rosbag2Writer
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_sil.cli.sil import nonfinite_metrics, summary
from epw_sil.launcher import (
    ROOT,
    SilError,
    bag_samples,
    failed_nodes,
    failure_text,
    last_error_line,
    next_domain,
    signal_exit_code,
)


# --- pure parts -----------------------------------------------------------------------------
def test_exit_code_after_a_signal():
    assert signal_exit_code(signal.SIGINT) == 130
    assert signal_exit_code(signal.SIGTERM) == 143
    assert signal_exit_code(signal.SIGHUP) == 129


def test_last_error_line_of_a_node_log():
    log = ("[INFO] [1.0] [epw_plant]: lockstep: 501 samples\n"
           "epw_plant: error: parameter plant.inertia_scale=-1.0: must be a number in "
           "[0.01, 100]\n")
    assert last_error_line(log).startswith("epw_plant: error: parameter plant.inertia_scale")
    fault = ("[INFO] [1.0] [x]: go\n[ERROR] [2.0] [epw_plant]: drive fault: overcurrent\n"
             "[INFO] bye\n")
    assert last_error_line(fault) == "[ERROR] [2.0] [epw_plant]: drive fault: overcurrent"
    tb = 'Traceback (most recent call last):\n  File "x.py", line 1\nZeroDivisionError: division\n'
    assert last_error_line(tb) == "ZeroDivisionError: division"
    assert last_error_line("[INFO] [1.0] [x]: all fine\n") is None
    assert last_error_line("") is None


def test_failed_nodes_tell_a_failure_from_a_stop():
    codes = {"controller": 2, "plant": 3, "trajectory": 0, "recorder": -signal.SIGTERM}
    stopped = {"plant": signal.SIGTERM, "trajectory": signal.SIGTERM,
               "recorder": signal.SIGTERM}
    # the plant's 3 answers a signal, the recorder died of it during start-up: not failures
    assert failed_nodes(codes, stopped) == ["controller"]
    # not signalled: a plant ending with 3 or 4 (drive fault) has failed
    assert failed_nodes({"plant": 4, "trajectory": 0}, {"trajectory": 2}) == ["plant"]
    assert failed_nodes({"plant": 3}, {}) == ["plant"]
    # killed after the grace period: a failure even though it was signalled
    assert failed_nodes({"recorder": -signal.SIGKILL}, {"recorder": signal.SIGINT}) == [
        "recorder"]
    assert failed_nodes({"plant": None, "recorder": 0}, {}) == []


def test_failure_text_names_node_code_and_line():
    assert failure_text("plant", 4, "[ERROR] drive fault") == (
        "plant exited with code 4: [ERROR] drive fault")
    assert failure_text("recorder", -9, None) == (
        "recorder was killed by SIGKILL (no error line in its log)")


def test_nonfinite_metrics_are_listed_by_name_and_wheel():
    wheels = {"right": {"a": 1.0, "b": math.nan, "c": None},
              "left": {"a": math.inf, "b": 0.0, "c": None}}
    assert nonfinite_metrics(wheels) == ["b (right)", "a (left)"]
    assert nonfinite_metrics({"right": {"a": 0.0}}) == []


def test_bag_samples_counts_data_topics_only(tmp_path):
    assert bag_samples(tmp_path / "none") is None
    write_sample_bag(tmp_path / "full", steps=3)
    assert bag_samples(tmp_path / "full") == 3 * len(c.TOPICS)
    with Rosbag2Writer(tmp_path / "diag_only") as bag:  # what a run failing at start leaves
        bag.add_contract_topics()
    assert bag_samples(tmp_path / "diag_only") == 0
    (tmp_path / "bare").mkdir()
    assert bag_samples(tmp_path / "bare") == 0


def _bag_with_nan(path: Path, steps: int = 60, bad_step: int = 30) -> None:
    with Rosbag2Writer(path) as bag:
        bag.add_contract_topics()
        for step in range(steps):
            t = step * 1_000_000
            for topic, values in sample_values(step).items():
                data = codec.serialize(ENCODERS[topic](*values))
                if topic == c.WHEEL_STATES and step >= bad_step:  # (the encoder refuses NaN)
                    marker = (1234.5, 1234.5)
                    data = codec.serialize(ENCODERS[topic](values[0], marker, *values[2:]))
                    data = data.replace(struct.pack("<d", 1234.5), struct.pack("<d", math.nan))
                bag.write(topic, data, t)


def test_summary_refuses_non_finite_values_and_names_the_topic(tmp_path):
    write_sample_bag(tmp_path / "ok", steps=60)
    assert "max |S - S_ref|" in summary(tmp_path / "ok", None, "fsmc")  # the control
    _bag_with_nan(tmp_path / "nan")
    with pytest.raises(SilError, match=r"rms_pos_error_m \(right\) = nan: the bag holds "
                                       r"non-finite values on /epw/wheel_states"):
        summary(tmp_path / "nan", None, "fsmc")


# --- the launcher as a process ------------------------------------------------------------
def _launcher(tmp_path: Path, *args: str, stderr: object = subprocess.PIPE
              ) -> subprocess.Popen[str]:
    """``python -m epw_sil.cli.sil`` (``epw-sil``) on its own domain, its work folder under
    ``tmp_path``."""
    env = dict(os.environ, TMPDIR=str(tmp_path), ROS_DOMAIN_ID=str(next_domain()))
    return subprocess.Popen(
        [sys.executable, "-m", "epw_sil.cli.sil", "--no-pin", *args],
        env=env, cwd=ROOT,
        stdout=subprocess.PIPE, stderr=stderr, text=True)  # type: ignore[call-overload]


def _pids(stderr: str) -> dict[str, int]:
    line = next(ln for ln in stderr.splitlines() if ln.startswith("run_sil: pids "))
    return {n: int(p) for n, p in re.findall(r"(\w+)=(\d+)", line)}


def _processes_mentioning(text: str) -> list[int]:
    """PIDs of the processes whose command line contains ``text`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if text in (d / "cmdline").read_bytes().replace(b"\0", b" ").decode():
                    out.append(int(d.name))
            except OSError:
                continue
    return out


def test_a_bad_scenario_key_fails_with_the_nodes_error_and_leaves_no_bag(tmp_path):
    scn = tmp_path / "bad.yaml"
    scn.write_text("durration: 0.5\n")
    t0 = time.monotonic()
    p = _launcher(tmp_path, "--scenario", str(scn), "--out", str(tmp_path / "bag"))
    out, err = p.communicate(timeout=60)
    took = time.monotonic() - t0
    assert p.returncode == 1, err
    assert re.search(r"run_sil: error: \w+ exited with code 2: epw_\w+: error: parameter "
                     r"scenario=.*unknown key 'durration'", err), err
    # (the recorder made the folder and it was removed, or it was stopped before that)
    assert not (tmp_path / "bag").exists()
    assert "max |S - S_ref|" not in out
    assert took < 25, took
    assert not _processes_mentioning(str(tmp_path / "bag"))


def test_one_node_failing_at_start_up_stops_the_others_promptly(tmp_path):
    scn = tmp_path / "ok.yaml"
    scn.write_text("duration: 0.5\n")
    t0 = time.monotonic()
    p = _launcher(tmp_path, "--scenario", str(scn), "--inertia-scale", "-1",
                  "--out", str(tmp_path / "bag"))
    out, err = p.communicate(timeout=60)
    took = time.monotonic() - t0
    assert p.returncode == 1, err
    assert ("run_sil: error: plant exited with code 2: epw_plant: error: parameter "
            "plant.inertia_scale=-1.0: must be a number in [0.01, 100]") in err, err
    assert not (tmp_path / "bag").exists()
    # the others waited for the plant's first message: they were stopped, not failed
    assert "trajectory exited" not in err and "controller exited" not in err, err
    # they would wait for the plant for ever: the launcher stopped them (within one 20 ms
    # poll; the whole run, start-up included, takes about 5 s here)
    assert took < 25, took
    logs = Path(re.search(r"logs in (\S+)", err).group(1))
    assert not _processes_mentioning(str(logs))


def test_sigterm_stops_every_node_finishes_the_bag_and_exits_143(tmp_path):
    scn = tmp_path / "long.yaml"
    scn.write_text("duration: 60.0\n")
    bag = tmp_path / "bag"
    err_file = tmp_path / "stderr.txt"
    with open(err_file, "w") as err_out:
        p = _launcher(tmp_path, "--scenario", str(scn), "--out", str(bag), stderr=err_out)
        try:
            # samples flowing: the plant's bag part (in the run's work folder) grows; the
            # bag itself is merged from the parts at the end
            deadline = time.monotonic() + 30

            def plant_part() -> int:
                return sum(f.stat().st_size for f in tmp_path.glob(
                    "epw_sil_*/parts/epw_plant/*.mcap"))
            while plant_part() <= 500_000:  # (about 1 kB a sample, uncompressed)
                assert p.poll() is None, err_file.read_text()
                assert time.monotonic() < deadline, err_file.read_text()
                time.sleep(0.05)
            assert not bag.exists()  # (not before the merge)
            p.send_signal(signal.SIGTERM)
            p.communicate(timeout=30)
        finally:
            if p.poll() is None:
                p.kill()
    err = err_file.read_text()
    assert p.returncode == 143, err
    assert "stopped by SIGTERM" in err
    pids = _pids(err)
    assert set(pids) == {"plant", "trajectory", "controller"}  # (in-process recording)
    assert not [n for n, pid in pids.items() if Path(f"/proc/{pid}").exists()], err
    assert not _processes_mentioning(str(bag))
    assert (bag / "metadata.yaml").is_file()
    with open_bag(bag) as b:
        assert b.message_count > 1000
        assert b.topics[c.WHEEL_STATES].message_count > 100
        # the parts of all three nodes went in, each as far as its node got
        assert b.topics[c.WHEEL_REFERENCE].message_count > 100
        assert b.topics[c.SLIDING_SURFACE].message_count > 100
    assert not list((bag / "logs").glob("parts/*")), "the parts are removed once merged"


def test_an_unknown_recorder_kind_is_refused_before_anything_starts(tmp_path):
    from epw_sil.launcher import RECORDERS, SilConfig, SilRun

    assert RECORDERS == ("parts", "node") and SilConfig().recorder == "parts"
    with pytest.raises(SilError, match=r"recorder='tape': must be one of \['parts', 'node'\]"):
        SilRun(SilConfig(recorder="tape"), tmp_path / "logs", {})
    assert not list((tmp_path / "logs").glob("*.log"))  # no node was started


def _udp_table(path, ports):
    head = "  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid\n"
    rows = "".join(f"   {i}: 0100007F:{p:04X} 00000000:0000 07 00000000:00000000 00:00000000 "
                   "00000000     0\n" for i, p in enumerate(ports))
    path.write_text(head + rows)
    return path


def test_a_domain_is_in_use_while_a_socket_holds_one_of_its_ports(tmp_path):
    from epw_sil.launcher import domain_in_use

    table = _udp_table(tmp_path / "udp", [7400 + 250 * 42 + 11, 53])
    assert domain_in_use(42, [table])
    assert not domain_in_use(41, [table]) and not domain_in_use(43, [table])
    assert not domain_in_use(42, [tmp_path / "missing"])  # (unreadable: free)


def test_next_domain_ignores_the_users_domain_once_owned(monkeypatch):
    from epw_sil import domains as launcher

    monkeypatch.setattr(launcher, "_runs", {"n": 0, "own": False, "avoid": set()})
    monkeypatch.setenv("ROS_DOMAIN_ID", "97")
    assert launcher.next_domain() == 97  # (a user's domain: the tests share it)
    launcher.own_domains(97)
    assert "ROS_DOMAIN_ID" not in os.environ
    seen = [launcher.next_domain() for _ in range(300)]
    assert 97 not in seen and all(d in launcher.OWN_DOMAINS for d in seen)
    assert all(a != b for a, b in zip(seen, seen[1:]))  # a new graph every call
