"""The SIL processes end to end: bag = offline run, tracking bounds, counts, determinism.

The default recording is in-process (``SilConfig.recorder="parts"``): each node writes a bag
part and the launcher merges them; one run with the recorder process (``recorder="node"``)
checks it records the same messages and reports its health."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from offline_ref import flat, offline_messages

from epw_bag.opener import open_bag
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_sil.launcher import SilConfig, SilRun, next_domain, sil_env
from epw_sim.scenario import load_scenario

# published once per sample by the SIL (steering_angle and cmd_vel only come from a teleop)
PER_SAMPLE = sorted(set(c.TOPICS) - {c.STEERING_ANGLE, c.CMD_VEL})
LEAD = 25  # samples the trajectory publishes ahead (its parameter lead)
AHEAD = {c.WHEEL_REFERENCE, c.STEERING_STATE}  # published LEAD samples ahead
CLOCK_LOGGED = AHEAD | {c.SCENE_REFERENCE}  # logged at the /clock the reference node took
TAGGED = {  # flat() keys of the tags (epw_msgs_py.auth, keyed per run), by topic
    c.DRIVE_COMMAND: ("effort[0]", "effort[1]"),  # the commander's
    c.DRIVE_STATE: ("effort[2]",),  # the plant's
    c.WHEEL_REFERENCE: ("points[0].effort[0]",),  # the reference node's
}
SIL_PARTS = ("epw_plant", "epw_controller", "epw_trajectory")  # the merge's order


def untagged(topic: str, data: bytes) -> bytes:
    """A payload with its tags zeroed (they differ run to run: a key per run)."""
    if topic == c.DRIVE_COMMAND:  # (the last 16 bytes: effort, 2 doubles)
        return data[:-16] + bytes(16)
    if topic == c.DRIVE_STATE:  # (effort[2], then effort[3] = 0)
        return data[:-16] + bytes(8) + data[-8:]
    if topic == c.WHEEL_REFERENCE:  # (re-encoded untagged)
        stamp, dt, ref0, ref1 = codec.decode_wheel_reference(data, 1_000_000)
        return codec.reference_payloads(ref0, ref1, stamp, dt, 0.0, 0.0, 0.0)[0]
    return data


def run_sil(tmp: Path, scenario: Path, **cfg_kw) -> tuple[Path, SilRun]:
    """One recorded lockstep run; returns the bag folder and the finished run."""
    bag = tmp / "bag"
    logs = tmp / "logs"
    logs.mkdir(parents=True)
    cfg = SilConfig(scenario=scenario, bag=bag, **cfg_kw)
    want = {"plant": 0, "trajectory": 0, "controller": 0}
    if cfg.record and cfg.recorder == "node":
        want["recorder"] = 0
    with SilRun(cfg, logs, sil_env(logs, next_domain())) as sil:
        codes = sil.wait(timeout=120)
        if codes != want:
            pytest.fail(f"exit codes {codes}\n" + "\n".join(
                f"--- {n}.log (end)\n{sil.log(n)[-2000:]}" for n in codes), pytrace=False)
    return bag, sil


def assert_bag_is_offline(bag: Path, scn: Any) -> dict[str, list]:
    """Every per-sample message of ``bag`` equals the offline run of ``scn`` bit for bit, the
    tags aside (keyed per run, 0 offline); returns the bag's decoded messages by topic."""
    expected = offline_messages(scn)
    n = scn.n_steps + 1
    with open_bag(bag) as b:
        got: dict[str, list] = {}
        for topic, _lt, msg in b.decoded(PER_SAMPLE):
            got.setdefault(topic, []).append(msg)
    for topic in PER_SAMPLE:
        assert len(got.get(topic, ())) == n, topic
        for k, (m, e) in enumerate(zip(got[topic], expected[topic])):
            f, x = flat(m, bits=True), flat(e, bits=True)
            for key in TAGGED.get(topic, ()):
                f.pop(key)
                x.pop(key)
            assert f == x, (topic, k)
    return got


@pytest.fixture(scope="module")
def paper_8s(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("e2e")
    scenario = tmp / "scenario.yaml"
    scenario.write_text("duration: 8.0\n")  # slope 4.5-5.5 s, steering 6-7.5 s
    bag, sil = run_sil(tmp, scenario)
    return load_scenario(scenario), bag, sil


def test_bag_matches_the_offline_run(paper_8s):
    scn, bag, _ = paper_8s
    expected = offline_messages(scn)
    n = scn.n_steps + 1
    with open_bag(bag) as b:
        got: dict[str, list] = {}
        raw: dict[str, list] = {}
        for topic, lt, msg in b.decoded(PER_SAMPLE):
            got.setdefault(topic, []).append((lt, msg))
        for topic, lt, data in b.messages(PER_SAMPLE):
            raw.setdefault(topic, []).append((lt, data))
    worst = 0.0
    for topic in PER_SAMPLE:
        assert len(got.get(topic, ())) == n, topic
        stamps = [codec.stamp_ns(sm_bytes) for _, sm_bytes in raw[topic]]
        assert stamps == [k * scn.ts_ns for k in range(n)], topic
        exp = [flat(m) for m in expected[topic]]
        ranges = {
            key: max(abs(e[key] - exp[0][key]) for e in exp) or 1.0
            for key, v in exp[0].items() if isinstance(v, float)
        }
        for (_, m), e in zip(got[topic], exp):
            f = flat(m)
            assert f.keys() == e.keys(), topic
            for key, v in e.items():
                if key in TAGGED.get(topic, ()):
                    continue  # a tag (epw_msgs_py.auth), keyed per run: 0 in the offline run
                if isinstance(v, float):
                    d = abs(f[key] - v) / ranges[key]
                    worst = max(worst, d)
                    assert d <= 1e-9, (topic, key, f[key], v)
                else:
                    assert f[key] == v, (topic, key)
    assert worst == 0.0  # in fact bit for bit: the same core calls on the same floats


def test_log_times_are_the_recording_nodes_sim_time(paper_8s):
    """Log time = the simulated time of the node that recorded the message in its part:
    the plant logs its sample k at t_k (its applied voltages of sample k with the state of
    k + 1, at t_{k+1}) and every command it receives at its current sample; the controller
    its sliding surface at the stamp it answered; the trajectory the latest /clock it took,
    so a reference goes in LEAD samples before its stamp (the first LEAD at t = 0).  The
    merged file is in log-time order."""
    from mcap.reader import make_reader

    scn, bag, sil = paper_8s
    ts = scn.ts_ns
    n = scn.n_steps
    (mcap,) = bag.glob("*.mcap")
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        lag: dict[str, list[int]] = {}
        last = 0
        for _s, ch, m in reader.iter_messages(log_time_order=False):  # the file's order
            assert m.log_time >= last, (ch.topic, m.log_time, last)
            last = m.log_time
            if ch.topic in PER_SAMPLE:
                stamp = codec.stamp_ns(m.data)
                assert stamp % ts == 0, (ch.topic, stamp)
                lag.setdefault(ch.topic, []).append(m.log_time - stamp)
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
    assert last == n * ts
    for topic in PER_SAMPLE:
        d = lag[topic]
        assert len(d) == n + 1, topic
        if topic in AHEAD:
            want = [max(0, k - LEAD) * ts - k * ts for k in range(n + 1)]
        elif topic in (c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE):
            want = [ts] * n + [0]  # the last sample's: at t_n, there is no t_{n+1}
        else:
            want = [0] * (n + 1)
        assert d == want, (topic, [(k, a, b) for k, (a, b) in enumerate(zip(d, want))
                                   if a != b][:5])
    # no recorder process: no recorder's metadata record; the parts merged, none cut off
    assert "epw_recorder" not in meta
    report = sil.merge_report
    assert report is not None and report.parts == SIL_PARTS and report.incomplete == ()
    with open_bag(bag) as b:
        counts = {t: i.message_count for t, i in b.topics.items()}
    assert dict(report.messages) == counts and report.total == sum(counts.values())
    assert not any(sil.parts_dir.glob("*")), "the parts are removed once merged"


def test_each_node_reports_its_health_in_the_bag(paper_8s):
    """Every SIL node writes its own /diagnostics into its part: all there, all OK."""
    scn, bag, _ = paper_8s
    with open_bag(bag) as b:
        status: dict[str, list] = {}
        for _t, lt, msg in b.decoded([c.DIAGNOSTICS]):
            for s in msg.status:
                status.setdefault(s.name, []).append((lt, s))
    assert set(status) == set(SIL_PARTS), set(status)
    for name, got in status.items():
        assert all(s.level == b"\x00" for _lt, s in got), (name, [s.message for _, s in got])
        assert all(s.hardware_id == "epw-sil" for _lt, s in got)
        final = {kv.key: kv.value for kv in got[-1][1].values}
        assert final, name
    plant = {kv.key: kv.value for kv in status["epw_plant"][-1][1].values}
    assert plant["drive_state"] == "running" and plant["authenticated"] == "True", plant
    assert all(plant[k] == "0" for k in ("late_commands", "missed_samples",
                                          "refused_commands", "stale_commands")), plant
    # the plant's report is logged at its sample: the last at the run's last sample
    assert all(lt % scn.ts_ns == 0 for lt, _s in status["epw_plant"])
    assert status["epw_plant"][-1][0] == scn.n_steps * scn.ts_ns


def test_tracking_bounds_and_counts(paper_8s):
    scn, bag, sil = paper_8s
    R = scn.params.R
    err = [0.0, 0.0]
    v_max = i_d_max = 0.0
    with open_bag(bag) as b:
        counts = {t: i.message_count for t, i in b.topics.items()}
        ref: dict[int, tuple[float, float]] = {}
        pos: dict[int, tuple[float, float]] = {}
        for topic, _lt, msg in b.decoded([c.WHEEL_STATES, c.WHEEL_REFERENCE,
                                          c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE,
                                          c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT]):
            t = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec  # (not the log time)
            if topic == c.WHEEL_STATES:
                pos[t] = tuple(msg.position)
            elif topic == c.WHEEL_REFERENCE:
                ref[t] = tuple(msg.points[0].positions)
            elif topic.endswith("voltage"):
                v_max = max(v_max, abs(msg.vector.z))
            else:
                i_d_max = max(i_d_max, abs(msg.vector.x))
    assert len(pos) == scn.n_steps + 1 and pos.keys() == ref.keys()
    for t, p in pos.items():
        for i in range(2):
            err[i] = max(err[i], abs(p[i] - ref[t][i]) * R)
    assert max(err) <= 3e-3, err
    assert v_max <= 120.0
    assert i_d_max <= 0.05
    n = scn.n_steps + 1
    assert all(counts[t] == n for t in PER_SAMPLE), counts
    assert counts[c.STEERING_ANGLE] == 0 and counts[c.CMD_VEL] == 0
    assert counts[c.PLANT_STATS] >= 1
    # the parts' topics: the contract's, the plant's stats, every node's /diagnostics and the
    # 3D scene (one frame every 33 samples)
    assert set(counts) == set(c.TOPICS) | {c.PLANT_STATS, c.DIAGNOSTICS, *c.SCENE_TOPICS}, \
        set(counts)
    assert counts[c.SCENE_CHAIR] == counts[c.SCENE_REFERENCE] == (n - 1) // 33 + 1, counts
    assert sil.timing()["steps"] == n
    assert "recorder" not in sil.codes  # no recorder process with parts
    assert "Traceback" not in "".join(sil.log(x) for x in ("plant", "controller",
                                                            "trajectory"))


def _payloads(bag: Path) -> list[tuple[str, int | None, bytes]]:
    """(topic, log time, payload without tags) of every message but /diagnostics (they go
    by the wall clock), sorted.  Log times of the plant and the controller are simulated
    time, the same every run; the trajectory's (the /clock it took) are given as None."""
    with open_bag(bag) as b:
        return sorted((t, None if t in CLOCK_LOGGED else lt, untagged(t, data))
                      for t, lt, data in b.messages() if t != c.DIAGNOSTICS)


def test_lockstep_is_deterministic_and_both_recorders_agree(tmp_path):
    """Two runs recorded in parts: the same messages at the same log times.  A third with the
    recorder process: the same per-sample messages, and the recorder's report of health."""
    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration: 0.6\ngrade:\n  points: [[0.2, 0.0], [0.4, 0.1]]\n"
                        "steering:\n  points_deg: [[0.1, 0.0], [0.3, 5.0]]\n")
    runs = [run_sil(tmp_path / f"run{i}", scenario) for i in range(2)]
    payloads = [_payloads(bag) for bag, _ in runs]
    n = round(0.6 / 0.001) + 1
    assert len(payloads[0]) >= n * len(PER_SAMPLE)
    assert sum(t == c.DRIVE_COMMAND for t, _lt, _d in payloads[0]) == n
    assert payloads[0] == payloads[1]
    # the tags are there, keyed per run: the full commands differ between the runs
    with open_bag(runs[0][0]) as b0, open_bag(runs[1][0]) as b1:
        cmds = [[d for _t, _lt, d in b.messages([c.DRIVE_COMMAND])] for b in (b0, b1)]
    assert len(cmds[0]) == n and all(a != b for a, b in zip(*cmds))
    assert [untagged(c.DRIVE_COMMAND, a) for a in cmds[0]] == [
        untagged(c.DRIVE_COMMAND, b) for b in cmds[1]]

    bag, sil = run_sil(tmp_path / "node", scenario, recorder="node")
    assert sil.merge_report is None and not any(sil.parts_dir.glob("*"))  # no parts

    def per_sample(rows):  # (receive times: log times not compared)
        return sorted((t, d) for t, _lt, d in rows if t in PER_SAMPLE)
    assert per_sample(_payloads(bag)) == per_sample(payloads[0])
    from mcap.reader import make_reader

    (mcap,) = bag.glob("*.mcap")
    with open(mcap, "rb") as f:
        meta = {r.name: r.metadata for r in make_reader(f).iter_metadata()}
    rec = meta["epw_recorder"]
    assert rec["anomalies"] == "0" and rec["callback_errors"] == "0", rec
    with open_bag(bag) as b:
        mine = [s for _t, _lt, msg in b.decoded([c.DIAGNOSTICS]) for s in msg.status
                if s.name == "epw_recorder"]
    assert mine, "no /diagnostics from the recorder"
    assert all(s.level == b"\x00" for s in mine), [s.message for s in mine]
    final = {kv.key: kv.value for kv in mine[-1].values}
    assert final["anomalies"] == "0" and int(final["messages"]) > 0
