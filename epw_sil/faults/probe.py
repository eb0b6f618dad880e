"""What the fault drill measures a run with: the SIL it starts, waits, the bag's stamps and
samples, the recorder's and the nodes' last words."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_sil import drill
from epw_sil.launcher import SilConfig, SilRun, next_domain, sil_env

NS = 1_000_000_000
TS = 1_000_000  # the scenarios' 1 ms
HUGE_NS = (2**31 - 1) * NS
PY = sys.executable


# --- helpers --------------------------------------------------------------------------------
def _scenario(d: Path, text: str) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    p = d / "scenario.yaml"
    p.write_text(text)
    return p


PLANT_TOPICS = (*codec.PLANT_PAYLOAD_TOPICS, *codec.VOLTAGE_PAYLOAD_TOPICS, c.PLANT_STATS,
                c.SCENE_CHAIR)
"""Every topic the plant publishes (a plant with wait_for_subscribers waits on each)."""
PACE_WINDOW = 150  # samples a flooded plant may run ahead of the flooder (recorder_window)
OUTSIDERS = ("rogue", "bad_stamps", "publisher_only", "hostile")
"""The drill's own outside nodes (and their ``_watcher`` nodes)."""


CONTROLLER: dict[str, Any] = {"cmd": None, "commander": None}
"""The controller under test: ``cmd`` None for the project's, else an outside controller's
command line, and ``commander`` its node name when it is not ``epw_controller``
(``epw-fault-drill --controller-cmd CMD [--commander NAME]``), in every fault's SIL."""


def sil_config(scn: Path | None, **kw: Any) -> SilConfig:
    """A fault's SIL configuration, with the controller under test."""
    return SilConfig(scenario=scn, controller_cmd=CONTROLLER["cmd"],
                     commander=CONTROLLER["commander"], **kw)


def _start(d: Path, scn: Path | None, **kw: Any) -> SilRun:
    logs = d / "logs"
    kw.setdefault("bag", d / "bag")
    return SilRun(sil_config(scn, **kw), logs, sil_env(logs, next_domain()), python=PY)


def _merge_figures(sil: SilRun) -> dict[str, Any] | None:
    """The merge of the run's bag parts (recorder ``parts``): parts, incomplete ones, total."""
    r = sil.merge_report
    if r is None:
        return None
    return {"parts": list(r.parts), "incomplete": [list(x) for x in r.incomplete],
            "total": r.total, "notes": list(r.notes)}


def _until(pred: Any, timeout: float, what: str, step: float = 0.005) -> float:
    """Wait for ``pred()``; the monotonic time it became true (RuntimeError on timeout)."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise RuntimeError(what)
        time.sleep(step)
    return time.monotonic()


def _end(sil: SilRun, timeout: float = 120.0) -> dict[str, int | None]:
    """Wait for the plant, then stop the others (what is left of them) like SilRun.wait."""
    try:
        sil.procs["plant"].wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    sil._stop(["plant"], grace=10.0)
    sil._stop(["trajectory", "controller"])
    sil._stop(["recorder"])
    sil.merge()  # recorder "parts": the nodes' parts into the run's bag (SilError: a FAIL)
    return {n: p.returncode for n, p in sil.procs.items()}


def _drive(sil: SilRun) -> dict[str, Any]:
    try:
        return json.loads(sil.timing_file.read_text())["drive"]
    except (OSError, ValueError, KeyError):
        return {}


def _tracebacks(sil: SilRun) -> list[str]:
    return [n for n in sil.procs if "Traceback" in sil.log(n)]


def _n_of(scn: Path) -> int:
    from epw_sim.scenario import load_scenario

    return load_scenario(scn).n_steps


def _bag_stamps(bag: Path, exclude: dict[str, set[bytes]] | None = None,
                tolerant: bool = False) -> tuple[dict[str, list[int]], dict[str, list[bytes]]]:
    """Per topic the header stamps (ns) in the bag, without the outside nodes' messages
    (``exclude``: their exact bytes); also the wheel_states payloads kept."""
    from epw_bag.opener import open_bag
    from epw_recorder.node import read_stamp

    exclude = exclude or {}
    stamps: dict[str, list[int]] = {}
    ws: dict[str, list[bytes]] = {c.WHEEL_STATES: []}
    with open_bag(bag, tolerant=tolerant) as b:
        want = [t for t in drill.SAMPLE_TOPICS if t in b.topics]
        for topic, _lt, data in b.messages(want):
            if data in exclude.get(topic, ()):
                continue
            st = read_stamp(data)
            if st is not None:
                stamps.setdefault(topic, []).append(st)
            if topic == c.WHEEL_STATES:
                ws[topic].append(data)
    return stamps, ws


def _wheels(payloads: list[bytes]) -> tuple[dict[int, tuple], list[str]]:
    """stamp -> (angles, speeds) of the SIL's wheel_states; problems (undecodable, two
    different messages for one stamp)."""
    out: dict[int, tuple] = {}
    problems: list[str] = []
    undecodable = [0]
    for data in payloads:
        try:
            st, pos, vel = codec.decode_wheel_states(data)
        except Exception:  # noqa: BLE001 (the plant never sends one: an outsider's)
            undecodable[0] += 1
            continue
        if st in out and out[st] != (pos, vel):
            problems.append(f"two different wheel_states for t={st * 1e-9:.3f} s")
        out[st] = (pos, vel)
    if undecodable[0]:
        problems.append(f"note: {undecodable[0]} undecodable wheel_states (not the plant's) "
                        "skipped")
    return out, problems


def _compare_offline(scn: Path, wheels: dict[int, tuple], problems: list[str]
                     ) -> dict[str, Any]:
    from epw_sim.offline import run
    from epw_sim.scenario import load_scenario

    recs: list[Any] = []
    run(load_scenario(scn), recs.append)
    mismatch = next((p for p in problems if not p.startswith("note:")), None)
    for r in recs:
        got = wheels.get(r.t_ns)
        if got != (tuple(r.out.wheel_angle), tuple(r.out.wheel_speed)):
            mismatch = mismatch or (f"t={r.t_ns * 1e-9:.3f} s: bag {got}, offline "
                                    f"{(tuple(r.out.wheel_angle), tuple(r.out.wheel_speed))}")
            break
    return {"bit_for_bit": mismatch is None, "mismatch": mismatch, "offline_samples": len(recs),
            "wheel_states_notes": [p for p in problems if p.startswith("note:")]}


def _in_bag(bag: Path, sent: dict[str, set[bytes]]) -> dict[str, list[tuple[int, bytes]]]:
    """Per topic, the (log time, bytes) of the bag's messages that are among ``sent``."""
    from epw_bag.opener import open_bag

    out: dict[str, list[tuple[int, bytes]]] = {t: [] for t in sent}
    with open_bag(bag) as b:
        for topic, lt, data in b.messages([t for t in sent if t in b.topics]):
            if bytes(data) in sent[topic]:
                out[topic].append((lt, bytes(data)))
    return out


def _recorder_meta(bag: Path) -> dict[str, str]:
    from epw_bag.opener import open_bag
    from epw_recorder.node import METADATA_NAME

    with open_bag(bag) as b:
        for mf in b._mcaps:
            for name, meta in mf.info.metadata:
                if name == METADATA_NAME:
                    return dict(meta)
    return {}


def _final_diagnostics(bag: Path) -> dict[str, dict[str, str]]:
    """The last /diagnostics status of every node in the bag (name -> key -> value)."""
    from epw_bag.opener import open_bag

    out: dict[str, dict[str, str]] = {}
    try:
        with open_bag(bag) as b:
            if c.DIAGNOSTICS not in b.topics:
                return out
            for _t, _lt, msg in b.decoded([c.DIAGNOSTICS]):
                for s in msg.status:
                    out[s.name] = {"message": s.message,
                                   **{kv.key: kv.value for kv in s.values}}
    except Exception:  # noqa: BLE001 (a figure, not a verdict)
        pass
    return out


def _log_rejections(text: str) -> int:
    """Rejections a node logged: throttled lines plus their '+N more' (a lower bound)."""
    n = 0
    for ln in text.splitlines():
        if "rejected" in ln or "refused" in ln or "ignored" in ln:
            m = re.search(r"\(\+(\d+) more since the last report\)", ln)
            n += 1 + (int(m.group(1)) if m else 0)
    return n


def _kill(sil: SilRun, name: str) -> float:
    sil.procs[name].send_signal(signal.SIGKILL)
    return time.time()
