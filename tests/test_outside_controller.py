"""The plug-in point: ``examples/pi_controller.py`` in place of epw_controller
(``epw-sil --controller-cmd``), in lockstep and in real time: it holds the command authority
the run gives it, tracks the reference, and the drive stays running; without the key the
plant does not obey it."""

from __future__ import annotations

import importlib.util
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from types import ModuleType

from epw_analysis.load import analyze_bag
from epw_msgs_py.auth import CommandAuth, new_key
from epw_sil.launcher import ROOT, next_domain

EXAMPLE = ROOT / "examples" / "pi_controller.py"
DURATION = 2.0  # s of the paper scenario: acceleration from rest, on the 10 % grade
# Measured 0.0550 mm (both wheels, every run: lockstep is deterministic; in-process with the
# same law 0.055 mm); the built-in FSMC gives 0.0127 mm on the same 2 s.
MAX_POS_ERROR_M = 0.1e-3


def _example() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pi_controller_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_examples_tag_is_the_one_the_plant_verifies():
    key = new_key()
    auth = CommandAuth(key)
    tag = _example().tag
    for side, stamp, v_d, v_q in [(0, 0, 0.0, 0.0), (1, 123_000_000, -1.5, 97.25)]:
        t = tag(bytes.fromhex(key), side, stamp, v_d, v_q)
        assert auth.verify(side, stamp, v_d, v_q, t)
        assert not auth.verify(1 - side, stamp, v_d, v_q, t)  # bound to the side
        assert not auth.verify(side, stamp + 1_000_000, v_d, v_q, t)  # and to the stamp
    assert tag(b"", 0, 0, 1.0, 2.0) == 0.0


def _run(tmp_path: Path, controller_cmd: list[str], *options: str, duration: float = DURATION
         ) -> tuple[subprocess.CompletedProcess[str], Path]:
    scn = tmp_path / "short.yaml"
    scn.write_text(f"duration: {duration}\n")
    bag = tmp_path / "bag"
    env = dict(os.environ, TMPDIR=str(tmp_path), ROS_DOMAIN_ID=str(next_domain()))
    p = subprocess.run(
        [sys.executable, "-m", "epw_sil.cli.sil", "--no-pin", "--scenario", str(scn),
         "--out", str(bag), "--controller-cmd", shlex.join(controller_cmd),
         "--commander", "pi_controller", *options],
        env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    return p, bag


def test_the_example_drives_the_sil_in_lockstep_and_tracks(tmp_path):
    p, bag = _run(tmp_path, [sys.executable, str(EXAMPLE)])
    assert p.returncode == 0, p.stderr
    timing = json.loads((bag / "logs" / "plant_timing.json").read_text())
    drive = timing["drive"]
    assert drive["state"] == "running" and not drive["fault"], drive
    # every sample took the outside controller's command, none was refused
    assert drive["counters"]["applied"] == timing["steps"] == round(DURATION * 1000) + 1
    assert drive["counters"]["refused"] == 0
    assert "pi_controller" in (bag / "logs" / "plant.log").read_text()  # the commander
    run = analyze_bag(bag)
    assert run.samples == timing["steps"]
    for side, m in run.wheels.items():
        assert m["max_pos_error_m"] < MAX_POS_ERROR_M, (side, m["max_pos_error_m"])
        assert m["peak_v_mag_V"] > 10  # it really drove the chair (up the grade)
    assert "max |S - S_ref|" in p.stdout


def test_without_the_run_s_key_the_plant_refuses_the_outside_controller(tmp_path):
    # the same controller started outside the run's authority: its commands are refused,
    # the lockstep plant finds no valid command, stops safe and says which peer is silent
    p, bag = _run(tmp_path, ["env", "-u", "EPW_COMMAND_KEY", sys.executable, str(EXAMPLE)])
    assert p.returncode == 1, p.stderr
    timing = json.loads((bag / "logs" / "plant_timing.json").read_text())
    drive = timing["drive"]
    assert drive["counters"]["applied"] == 0 and drive["counters"]["refused"] > 0, drive
    assert drive["state"] != "running" and "peer lost" in drive["fault"], drive
    assert "plant exited with code 4" in p.stderr


def test_the_example_drives_the_sil_in_real_time(tmp_path):
    # a quarter of real time: 4 ms of wall time per sample.  Measured on the 2-CPU VM at a
    # load of 10-17: 0.11-1.06 mm in six of seven runs, 29.6 mm in one; the fresh command at
    # 736-838 of 1001 samples in three (held commands cost accuracy on the grade, and how
    # many there are depends on the load).  So in real time this checks the protocol
    # (commands in time, authenticated, a healthy drive); lockstep above checks the tracking.
    # At --rtf 1 under that load every command came late (the built-in controller's too).
    p, bag = _run(tmp_path, [sys.executable, str(EXAMPLE)], "--realtime", "--rtf", "0.25",
                  duration=1.0)
    assert p.returncode == 0, p.stderr
    timing = json.loads((bag / "logs" / "plant_timing.json").read_text())
    drive = timing["drive"]
    assert timing["mode"] == "realtime"
    assert drive["state"] == "running" and not drive["fault"], drive
    assert drive["counters"]["refused"] == 0
    assert drive["counters"]["applied"] > 0.1 * timing["steps"], drive["counters"]
    assert max(w["peak_v_mag_V"] for w in analyze_bag(bag).wheels.values()) > 10
