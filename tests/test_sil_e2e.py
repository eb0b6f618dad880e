"""The four SIL processes end to end: bag = offline run, tracking bounds, counts, determinism."""

from __future__ import annotations

from pathlib import Path

import pytest
from offline_ref import flat, offline_messages

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.runtime.launcher import SilConfig, SilRun, next_domain, sil_env
from epw_msgs_py.storage.reader import open_bag
from epw_sil.scenario import load_scenario

# published once per sample by the SIL (steering_angle and cmd_vel only come from a teleop)
PER_SAMPLE = sorted(set(c.TOPICS) - {c.STEERING_ANGLE, c.CMD_VEL})
LEAD = 25  # samples the trajectory publishes ahead (its parameter lead)
WINDOW = 300  # samples the plant may run ahead of the recorder (its recorder_window)
AHEAD = {c.WHEEL_REFERENCE, c.STEERING_STATE}  # published LEAD samples ahead
TAGGED = {c.RIGHT_MOTOR_CMD_VOLTAGE, c.LEFT_MOTOR_CMD_VOLTAGE}  # vector.z: a tag


def run_sil(tmp: Path, scenario: Path, **cfg_kw) -> tuple[Path, SilRun]:
    """One recorded lockstep run; returns the bag folder and the finished run."""
    bag = tmp / "bag"
    logs = tmp / "logs"
    logs.mkdir(parents=True)
    cfg = SilConfig(scenario=scenario, bag=bag, **cfg_kw)
    with SilRun(cfg, logs, sil_env(logs, next_domain())) as sil:
        codes = sil.wait(timeout=120)
        if codes != {"plant": 0, "trajectory": 0, "controller": 0, "recorder": 0}:
            pytest.fail(f"exit codes {codes}\n" + "\n".join(
                f"--- {n}.log (end)\n{sil.log(n)[-2000:]}" for n in codes), pytrace=False)
    return bag, sil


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
                if topic in TAGGED and key == "vector.z":
                    continue  # the commander's tag (epw_msgs_py.auth), not in the offline run
                if isinstance(v, float):
                    d = abs(f[key] - v) / ranges[key]
                    worst = max(worst, d)
                    assert d <= 1e-9, (topic, key, f[key], v)
                else:
                    assert f[key] == v, (topic, key)
    assert worst == 0.0  # in fact bit for bit: the same core calls on the same floats


def test_log_time_is_the_receive_time(paper_8s):
    """Log time = the recorder's sim clock when it received the message: never decreasing
    in the file, and within a few samples of the stamp (the reference LEAD samples ahead);
    at worst within what the recorder window and the topics' depth allow."""
    from mcap.reader import make_reader

    scn, bag, _ = paper_8s
    ts = scn.ts_ns
    (mcap,) = bag.glob("*.mcap")
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        lag: dict[str, list[int]] = {}
        last = 0
        for _s, ch, m in reader.iter_messages(log_time_order=False):  # the recorder's order
            assert m.log_time >= last, (ch.topic, m.log_time, last)
            last = m.log_time
            if ch.topic in PER_SAMPLE:
                lag.setdefault(ch.topic, []).append(m.log_time - codec.stamp_ns(m.data))
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
    assert last == scn.n_steps * ts
    for topic in PER_SAMPLE:
        d = sorted(lag[topic])
        median = d[len(d) // 2]
        if topic in AHEAD:
            # up to LEAD samples ahead (the first LEAD at once: a stamp as log time would
            # give 0); on a loaded machine the reference node's lead shrinks, never below 0
            assert d[0] <= -(LEAD - 2) * ts, (topic, d[0])
            assert -(LEAD + 2) * ts <= median <= 2 * ts, (topic, median)
        else:
            assert -2 * ts <= median <= 2 * ts, (topic, median)
        assert -(LEAD + WINDOW) * ts <= d[0] and d[-1] <= c.DATA_DEPTH * ts, (topic, d[0], d[-1])
    rec = meta["epw_recorder"]
    assert rec["anomalies"] == "0" and rec["callback_errors"] == "0", rec


def test_the_recorder_reports_its_health(paper_8s):
    _scn, bag, _ = paper_8s
    with open_bag(bag) as b:
        mine = [s for _t, _lt, msg in b.decoded([c.DIAGNOSTICS]) for s in msg.status
                if s.name == "epw_recorder"]
    assert mine, "no /diagnostics from the recorder"
    assert all(s.level == b"\x00" for s in mine), [s.message for s in mine]
    final = {kv.key: kv.value for kv in mine[-1].values}
    assert final["anomalies"] == "0" and int(final["messages"]) > 0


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
    assert sil.timing()["steps"] == n
    assert "Traceback" not in "".join(sil.log(x) for x in ("plant", "controller",
                                                            "trajectory", "recorder"))


def test_lockstep_is_deterministic(tmp_path):
    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration: 0.6\ngrade:\n  points: [[0.2, 0.0], [0.4, 0.1]]\n"
                        "steering:\n  points_deg: [[0.1, 0.0], [0.3, 5.0]]\n")
    payloads = []
    for i in range(2):
        bag, _ = run_sil(tmp_path / f"run{i}", scenario)
        with open_bag(bag) as b:
            # the payloads (log times are receive times; /diagnostics go by the wall clock;
            # a command's last 8 bytes, vector.z, are the commander's tag of the run's key)
            payloads.append(sorted((t, data[:-8] if t in TAGGED else data)
                                   for t, _lt, data in b.messages() if t != c.DIAGNOSTICS))
    n = round(0.6 / 0.001) + 1
    assert len(payloads[0]) >= n * len(PER_SAMPLE)
    assert payloads[0] == payloads[1]
