"""The fault drill's decisions (``epw-fault-drill``): which faults there are, what each
must show, the verdict from a run's raw figures, and the Markdown table.

Pure: no middleware, no processes.  The script runs each fault in a fresh SIL and collects a
*figures* dict per fault (plain numbers, strings, lists; it also goes to the JSON report);
:func:`judge` turns it into the table row and the list of checks behind the verdict, so the
pass/fail rules can be tested without a single run (``tests/test_fault_drill.py``).

Figures every fault may carry: ``exit`` (node -> exit code), ``logs_traceback`` (names of
logs holding a Traceback), ``detect_s``, ``lost`` (messages missing from the bag over the
per-sample topics of the nodes that ran to the end), ``error`` (the drill itself could not
run the fault: always a FAIL, with the reason).

Recording: the SIL's default (``SilConfig.recorder = "parts"``) has no recorder process; each
node writes a bag part and the launcher merges them at the end.  A parts bag holds what the
nodes publish (every sample of their views), the commands the plant receives and the
operator inputs the reference node receives, and each node's /diagnostics; not what an
outside node publishes on other topics.  The faults about the recorder itself run with
``recorder = "node"`` (the recorder process takes everything off the graph): the stamp
faults, the recorder kill, ``hostile_flood_recorder``.  A fault's figures say which
(``recorder``).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from epw_core.errors import EpwError
from epw_msgs_py import codec
from epw_plant.params import EPWParams
from epw_sil.drill_report import format_failures, format_table, jsonable

__all__ = ["Fault", "Row", "judge", "select", "format_table", "format_failures", "jsonable"]

R_WHEEL = EPWParams().R
"""Wheel radius (m, Table 1): centre position = mean of the wheel angles x R."""

PLANT_SAMPLE_TOPICS = codec.PLANT_PAYLOAD_TOPICS + codec.VOLTAGE_PAYLOAD_TOPICS
"""The plant's per-sample topics: its control output, ``/clock``, the views.  A parts bag has
every sample of each (each node records them in-process)."""
CONTROLLER_SAMPLE_TOPICS = codec.COMMAND_PAYLOAD_TOPICS
"""The controller's: the command (in a parts bag through the plant's input log: the plant
records every command it receives) and the sliding surface."""
TRAJECTORY_SAMPLE_TOPICS = codec.REFERENCE_PAYLOAD_TOPICS
SAMPLE_TOPICS = PLANT_SAMPLE_TOPICS + CONTROLLER_SAMPLE_TOPICS + TRAJECTORY_SAMPLE_TOPICS
"""Topics with one message per sample k = 0..n, header stamp k Ts."""
PUBLISHED_BY = {"plant": PLANT_SAMPLE_TOPICS, "controller": CONTROLLER_SAMPLE_TOPICS,
                "trajectory": TRAJECTORY_SAMPLE_TOPICS}
PART_OF = {"plant": "epw_plant", "controller": "epw_controller", "trajectory": "epw_trajectory"}
"""The bag part each SIL node writes (recorder ``parts``: ``<log dir>/parts/<node name>``)."""
FLOOD_FAMILIES = ("commands", "operator", "controller_inputs", "clock")
TAKEN_BY: dict[str, tuple[str, ...]] = {
    "commands": ("epw_plant",), "operator": ("epw_trajectory",),
    "controller_inputs": ("epw_controller", "epw_trajectory"), "clock": ()}
"""The nodes that act on each flood family (and must count what they refuse): the reference
node takes its time from the drive state, no node acts on /clock."""
LOGGED_INPUTS = ("commands", "operator")
"""Flood families whose messages a parts bag holds: the plant logs every command it
receives, the reference node every operator input; a forged drive state, reference or
/clock reaches no part."""

STOP_WITHIN_S = 3.0
ROLLBACK_MAX_M = 0.05
AT_REST_RAD_S = 1e-2  # |omega_r| + |omega_l| after held_t + 0.2 s
DETECT_SLACK_S = 0.05  # wall-clock measurement granularity of the drill (log polling, jitter)
WATCH_PERIOD_S = 0.05  # the plant's liveness check period


@dataclass(frozen=True)
class Fault:
    name: str
    expectation: str
    quick: bool = False


CATALOGUE: tuple[Fault, ...] = (
    Fault("rt_controller_kill",
          "paper scenario in real time, controller SIGKILLed at t = 7 s: safe stop within "
          f"command_timeout (+{DETECT_SLACK_S:g} s measuring slack) of the kill, at rest "
          f"within {STOP_WITHIN_S:g} s, rollback < {ROLLBACK_MAX_M * 100:g} cm, held to the "
          "end (speeds ~0 from held_t + 0.2 s), plant exit 4, 11,501 wheel_states"),
    Fault("rogue_1e9V",
          "lockstep; an outside node sends /epw/drive/cmd_voltage with 1e9 V at the current "
          "stamp (untagged, forged tags, or a genuine command's right half with a forged "
          "left half): every one refused whole and counted (drive.counters and the plant's "
          "/diagnostics), every one in the bag (the plant's input log, at a plant sample at "
          "or after its stamp), drive running, plant exit 0, wheel_states = offline run bit "
          "for bit", quick=True),
    Fault("negative_stamp",
          "recorder process (recorder=node): one message per stamped input topic with "
          "sec = -1: recorder exit 0, bag finished and readable, bag duration = the "
          "scenario's (±1 s), each recorded and counted as an anomaly; the SIL runs on "
          "(plant exit 0)", quick=True),
    Fault("huge_stamp",
          "recorder process: one message per stamped input topic stamped 2^31-1 s: as "
          "negative_stamp"),
    Fault("publisher_only",
          "an outside node holding only a /epw/drive/cmd_voltage publisher before the start: "
          "plant starts (no start-up timeout) and the run ends normally, plant exit 0, in "
          "normal time (< 2x the reference run + 10 s)", quick=True),
    Fault("publisher_only_wheel_states",
          "as publisher_only, the outside node holding only publishers of "
          "/epw/drive/state (the controller's one input) and /epw/wheel_states (a view; a "
          "bag player, a second simulator): the run still starts and ends normally, plant "
          "exit 0"),
    Fault("lockstep_controller_kill",
          "controller SIGKILLed mid-run: detected within peer_timeout (+ one 50 ms watch "
          "period + slack), controller named in the plant log, safe state simulated to the "
          "end (held), plant's topics complete in the bag, the bag merged from the three "
          "parts (the killed node's cut off, reported incomplete), plant exit 4", quick=True),
    Fault("lockstep_trajectory_kill",
          "trajectory SIGKILLed mid-run: detected within peer_timeout (+ watch period + "
          "slack), 'reference node lost' named, safe state to the end, plant's topics "
          "complete, the bag merged (the killed node's part reported incomplete), plant "
          "exit 4"),
    Fault("lockstep_recorder_kill",
          "recorder process (recorder=node) SIGKILLed mid-run: the plant never stalls "
          "('recorder stalled' after recorder_timeout, all samples done), drive running, "
          "plant exit 0"),
    Fault("controller_restart",
          "lockstep, controller SIGKILLed and restarted within peer_timeout: run completes, "
          "every node exit 0, wheel_states = offline run bit for bit"),
    Fault("sigterm_launcher",
          "run_sil.sh on a 60 s scenario, SIGTERM mid-run: exit 143, no node process left "
          "within 15 s, the parts merged (none left), bag finished (metadata.yaml) and "
          "readable"),
    Fault("startup_failure",
          "run_sil.sh with a bad scenario key / --inertia-scale -1: nonzero exit, the failing "
          "node's own error line on stderr, no bag folder left", quick=True),
    Fault("cli",
          "--help exit 0 listing params.R_s; -p params.Rs:=2.7 exit 2 naming params.R_s; "
          "--params-file /nonexistent.yaml exit 2 with one line", quick=True),
    Fault("hostile_flood",
          ">= 10,000 hostile messages per input family (commands, operator inputs, controller "
          "inputs, /clock): NaN/inf/huge values, stale/future(beyond the controller's "
          "window)/negative/huge/malformed stamps, garbage, wrong frame ids and names, "
          "forged tags, a genuine command with one tag forged: no Traceback, every node exit "
          "0, wheel_states = offline bit for bit; every hostile command the plant received "
          "refused or malformed and in the bag (its input log), the hostile operator inputs "
          "in the bag (the reference node's), none of the other families in it, refusals in "
          "the controller's and the reference node's /diagnostics"),
    Fault("hostile_flood_recorder",
          "hostile_flood with the recorder process (recorder=node; the bag is what it took "
          "off the graph; a 20 s scenario, as the recorder, not the flooder, paces the "
          "plant): no Traceback, every node exit 0 (the recorder too), wheel_states "
          "= offline bit for bit, the plant's refusals counted, recorder anomalies counted "
          "on every family"),
    Fault("hostile_flood_no_clock_jumps",
          "hostile_flood without the /clock stamps the trajectory node "
          "takes (on-grid future and 2^31-1 s): as hostile_flood"),
    Fault("hostile_forged_inputs",
          "plausible forgeries of the inputs the nodes act on: drive states a few samples "
          "ahead (inside the controller's stamp_window: only their tags tell them), "
          "references past the reference node's lead, hard-turn operator inputs, recorder "
          "progress far ahead and replayed, /clock a few samples ahead on the grid (no node "
          "acts on it): every forgery refused and counted in /diagnostics, the operator "
          "inputs in the bag, every node exit 0, wheel_states = offline bit for bit, no "
          "legitimate sample lost"),
)
BY_NAME = {f.name: f for f in CATALOGUE}


def select(only: Sequence[str] | None, quick: bool) -> list[Fault]:
    """The faults to run: ``only`` (in catalogue order; EpwError naming an unknown one and
    the closest name), else the quick subset or all."""
    if only:
        bad = [n for n in only if n not in BY_NAME]
        if bad:
            close = difflib.get_close_matches(bad[0], list(BY_NAME), n=1)
            hint = f"; did you mean {close[0]}?" if close else ""
            raise EpwError(f"unknown fault {bad[0]!r}{hint} (known: {', '.join(BY_NAME)})")
        return [f for f in CATALOGUE if f.name in set(only)]
    return [f for f in CATALOGUE if f.quick or not quick]


# --- figures from a bag -------------------------------------------------------------------
def missing_samples(stamps: Iterable[int], n: int, ts_ns: int) -> int:
    """How many of the stamps k ts_ns (k = 0..n) are not among ``stamps``."""
    have = {s // ts_ns for s in stamps if s % ts_ns == 0 and 0 <= s <= n * ts_ns}
    return n + 1 - len(have)


def lost_by_topic(stamps: Mapping[str, Iterable[int]], topics: Iterable[str], n: int,
                  ts_ns: int) -> dict[str, int]:
    """Per topic, the samples missing from the bag (a topic not in ``stamps``: all n + 1)."""
    return {t: missing_samples(stamps.get(t, ()), n, ts_ns) for t in topics}


def centre(position: Sequence[float]) -> float:
    """Centre position (m) from the two wheel angles (rad)."""
    return 0.5 * (position[0] + position[1]) * R_WHEEL


def stop_figures(wheels: Mapping[int, tuple[Sequence[float], Sequence[float]]],
                 kill_t: float, held_t: float | None) -> dict[str, float | None]:
    """Stopping distance (centre at held_t minus at kill_t), rollback (max centre minus
    final), largest |omega_r| + |omega_l| from held_t + 0.2 s on; ``wheels``: stamp (ns) ->
    (angles, speeds)."""
    if not wheels:
        return {"stopping_distance_m": None, "rollback_m": None, "speed_after_hold": None}
    ts = sorted(wheels)
    s = {t: centre(wheels[t][0]) for t in ts}

    def at(t_s: float) -> float:
        ns = round(t_s * 1e9)
        near = min(ts, key=lambda t: abs(t - ns))
        return s[near]

    out: dict[str, float | None] = {"rollback_m": max(s.values()) - s[ts[-1]]}
    out["stopping_distance_m"] = None if held_t is None else at(held_t) - at(kill_t)
    if held_t is None:
        out["speed_after_hold"] = None
    else:
        after = [abs(wheels[t][1][0]) + abs(wheels[t][1][1]) for t in ts
                 if t > round(held_t * 1e9) + 200_000_000]
        out["speed_after_hold"] = max(after) if after else None
    return out


def log_time(line: str) -> float | None:
    """Wall time (s since the epoch) of an rclpy log line ``[LEVEL] [1712.345] [node]: ...``."""
    parts = line.split("] [", 2)
    if len(parts) < 2:
        return None
    try:
        return float(parts[1])
    except ValueError:
        return None


def first_log_time(text: str, marker: str) -> float | None:
    """Wall time of the first log line containing ``marker``."""
    for ln in text.splitlines():
        if marker in ln:
            return log_time(ln)
    return None


# --- verdicts -------------------------------------------------------------------------------
@dataclass
class Row:
    fault: str
    detect: str
    outcome: str
    lost: str
    exit: str
    verdict: str
    checks: list[tuple[bool, str]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return self.verdict == "PASS"


def _s(v: float | None, digits: int = 3) -> str:
    return "—" if v is None else f"{v:.{digits}f} s"


def _m(v: float | None) -> str:
    return "—" if v is None else f"{v * 100:.1f} cm"


def _exit(fig: Mapping[str, Any], who: Sequence[str] = ("plant",)) -> str:
    codes = fig.get("exit") or {}
    parts = [f"{n} {codes[n]}" for n in who if n in codes]
    return ", ".join(parts) or "—"


def _lost(fig: Mapping[str, Any]) -> str:
    lost = fig.get("lost")
    if lost is None:
        return "—"
    if isinstance(lost, Mapping):
        total = sum(lost.values())
        if not total:
            return "0"
        worst = sorted(((v, k) for k, v in lost.items() if v), reverse=True)[:2]
        names = ", ".join(f"{k.rsplit('/', 1)[-1]} {v}" for v, k in worst)
        return f"{total} ({names}" + (
            ", ...)" if sum(1 for v in lost.values() if v) > 2 else ")")
    return str(lost)


class _Checks:
    def __init__(self) -> None:
        self.items: list[tuple[bool, str]] = []

    def __call__(self, ok: object, text: str) -> bool:
        self.items.append((bool(ok), text))
        return bool(ok)


def _common(ck: _Checks, fig: Mapping[str, Any]) -> None:
    tb = fig.get("logs_traceback") or []
    ck(not tb, "no Traceback in any log" + (f" (found in {', '.join(tb)})" if tb else ""))


def _judge_rt(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    d = fig.get("drive") or {}
    kill = fig.get("kill_t")
    timeout = fig.get("command_timeout", 0.05)
    detect = None if d.get("fault_t") is None or kill is None else d["fault_t"] - kill
    stop_t = None if d.get("held_t") is None or kill is None else d["held_t"] - kill
    ck("command timeout" in (d.get("fault") or ""), f"fault = command timeout ({d.get('fault')})")
    ck(detect is not None and -DETECT_SLACK_S <= detect <= timeout + DETECT_SLACK_S,
       f"safe stop {_s(detect)} after the kill (limit {timeout:g} + {DETECT_SLACK_S:g} s)")
    ck(stop_t is not None and stop_t <= STOP_WITHIN_S,
       f"at rest {_s(stop_t)} after the kill (limit {STOP_WITHIN_S:g} s)")
    rb = fig.get("rollback_m")
    ck(rb is not None and rb < ROLLBACK_MAX_M, f"rollback {_m(rb)} (< {ROLLBACK_MAX_M * 100:g} cm)")
    sp = fig.get("speed_after_hold")
    ck(d.get("state") == "held" and sp is not None and sp < AT_REST_RAD_S,
       f"held to the end: state {d.get('state')}, max |w_r|+|w_l| {sp} rad/s after held_t+0.2")
    ck((fig.get("exit") or {}).get("plant") == 4, "plant exit 4")
    ck(fig.get("wheel_states") == fig.get("n", 0) + 1,
       f"{fig.get('wheel_states')} wheel_states in the bag (expected {fig.get('n', 0) + 1})")
    outcome = (f"{d.get('state')}; stop {_s(stop_t, 2)}, distance "
               f"{_m(fig.get('stopping_distance_m'))}, rollback {_m(rb)}; max gap before kill "
               f"{_s(fig.get('max_gap_before_kill_s'))}")
    return _s(detect), outcome


def _bit_for_bit(ck: _Checks, fig: Mapping[str, Any]) -> None:
    ck(fig.get("bit_for_bit") is True and fig.get("mismatch") is None,
       "wheel_states = offline run bit for bit" + (
           f" (first mismatch: {fig.get('mismatch')})" if fig.get("mismatch") else ""))


def _judge_rogue(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    d = fig.get("drive") or {}
    n = d.get("counters") or {}
    sent = fig.get("sent", 0)
    ck(sent > 0, f"{sent} rogue commands sent ({fig.get('kinds') or {}})")
    ck(n.get("refused") == sent, f"drive.counters: refused {n.get('refused')} of {sent} sent")
    diag = fig.get("diagnostics_refused")
    ck(diag == sent, f"plant /diagnostics: refused_commands {diag} of {sent} sent")
    # (recorder parts: the plant records every command it receives, at its current sample)
    got = fig.get("forged_in_bag")
    ck(got == sent, f"{got} of {sent} rogue commands in the bag (the plant's input log)")
    early = fig.get("forged_logged_before_stamp")
    ck(got and early == 0, f"each logged at a plant sample at or after its stamp "
       f"({early} before it or off the grid)")
    ck(n.get("invalid", 0) == 0 and d.get("state") == "running",
       f"drive {d.get('state')}, invalid {n.get('invalid')}")
    ck((fig.get("exit") or {}).get("plant") == 0, "plant exit 0")
    _bit_for_bit(ck, fig)
    return "per message", (f"{n.get('refused')}/{sent} refused, {got} in the bag; drive "
                           f"{d.get('state')}")


def _judge_stamp(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    codes = fig.get("exit") or {}
    ck(codes.get("recorder") == 0, f"recorder exit {codes.get('recorder')}")
    ck(fig.get("bag_finished") is True, "bag finished (metadata.yaml, open_bag reads it)"
       + (f": {fig.get('bag_error')}" if fig.get("bag_error") else ""))
    dur, want = fig.get("bag_duration_s"), fig.get("scenario_duration_s")
    ck(dur is not None and want is not None and abs(dur - want) <= 1.0,
       f"bag duration {_s(dur)} (scenario {want} s)")
    sent = fig.get("sent_topics") or []
    rec = fig.get("recorded_topics") or []
    ck(sent and set(sent) <= set(rec),
       f"recorded {len(set(rec) & set(sent))} of {len(sent)} bad-stamped messages"
       + (f" (missing {sorted(set(sent) - set(rec))})" if set(sent) - set(rec) else ""))
    anom = fig.get("anomalies_by_topic") or {}
    counted = [t for t in sent if anom.get(t)]
    ck(sent and len(counted) == len(sent),
       f"counted as anomalies on {len(counted)} of {len(sent)} topics"
       + (f" (not on {sorted(set(sent) - set(counted))})" if len(counted) < len(sent) else ""))
    ck(codes.get("plant") == 0, f"the SIL ran on: plant exit {codes.get('plant')}"
       + (f" ({fig.get('fault')})" if fig.get("fault") else ""))
    outcome = (f"{fig.get('anomalies_total')} anomalies in epw_recorder; bag {_s(dur, 2)}; drive "
               f"{(fig.get('drive') or {}).get('state')}")
    if fig.get("fault"):
        outcome += f" ({fig['fault'][:90]})"
    return "—", outcome


def _judge_publisher_only(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    codes = fig.get("exit") or {}
    fault = (fig.get("drive") or {}).get("fault")
    ck(codes.get("plant") == 0, f"plant exit {codes.get('plant')}"
       + (f" ({fault})" if fault else ""))
    ck(fig.get("started") is True and not fig.get("startup_timeout"),
       "plant started without a start-up timeout")
    wall, ref = fig.get("wall_s"), fig.get("reference_wall_s")
    ck(wall is not None and ref is not None and wall <= 2 * ref + 10,
       f"run {_s(wall, 1)} wall (reference run {_s(ref, 1)})")
    return _s(fig.get("start_s"), 1) + " to step 0", f"ended normally in {_s(wall, 1)}"


def _judge_lockstep_kill(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    d = fig.get("drive") or {}
    who = fig.get("killed")
    codes = fig.get("exit") or {}
    detect = fig.get("detect_s")
    if who == "recorder":
        limit = fig.get("recorder_timeout", 2.0) + 1.0 + WATCH_PERIOD_S + DETECT_SLACK_S
        ck(fig.get("stalled_logged") is True, "'recorder stalled' in the plant log")
        ck(detect is not None and detect <= limit,
           f"given up on {_s(detect)} after the kill (limit recorder_timeout + 1 s for the "
           f"window to fill + {WATCH_PERIOD_S + DETECT_SLACK_S:g} s = {limit:g} s)")
        ck(fig.get("done_all") is True, f"plant finished all {fig.get('n', 0) + 1} samples")
        ck(d.get("state") == "running" and d.get("recorder_lost") is True,
           f"drive {d.get('state')}, recorder_lost {d.get('recorder_lost')}")
        ck(codes.get("plant") == 0, f"plant exit {codes.get('plant')}")
        outcome = f"plant went on without it; {d.get('unwatched')} samples unwatched"
        return _s(detect), outcome
    limit = fig.get("peer_timeout", 2.0) + WATCH_PERIOD_S + DETECT_SLACK_S
    ck(detect is not None and detect <= limit,
       f"detected {_s(detect)} after the kill (limit {limit:g} s)")
    # recorder parts: the killed node's part has no footer; the merge still takes what it
    # wrote and says the part is incomplete
    merge = fig.get("merge") or {}
    parts = merge.get("parts") or []
    cut = [name for name, _why in merge.get("incomplete") or []]
    part = PART_OF.get(who or "", "?")
    ck(set(parts) == set(PART_OF.values()) and cut == [part],
       f"bag merged from the parts {parts}, incomplete {cut} (expected only {part})")
    name = {"controller": "controller", "trajectory": "reference node lost"}[str(who)]
    ck(name in (d.get("fault") or "") and fig.get("named_in_log") is True,
       f"'{name}' named: {d.get('fault')}")
    ck(d.get("state") == "held", f"drive {d.get('state')} at the end")
    plant_lost = sum((fig.get("lost") or {}).values())
    ck(fig.get("lost") is not None and plant_lost == 0, f"plant's topics complete ({plant_lost} "
       "missing)")
    ck(codes.get("plant") == 4, f"plant exit {codes.get('plant')}")
    return _s(detect), f"{d.get('state')}: {(d.get('fault') or '')[:80]}"


def _judge_restart(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    codes = fig.get("exit") or {}
    ck(codes and all(v == 0 for v in codes.values()), f"exit codes {codes}")
    ck(fig.get("restarted_after_s") is not None and
       fig["restarted_after_s"] < fig.get("peer_timeout", 5.0),
       f"restarted {_s(fig.get('restarted_after_s'))} after the kill (< peer_timeout)")
    _bit_for_bit(ck, fig)
    return "—", f"rejoined; drive {(fig.get('drive') or {}).get('state')}"


def _judge_sigterm(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    ck(fig.get("launcher_exit") == 143, f"launcher exit {fig.get('launcher_exit')}")
    left = fig.get("left_after_15s")
    ck(left == [], f"node processes left 15 s after SIGTERM: {left}")
    left_parts = fig.get("parts_left")
    ck(left_parts == [], f"the nodes' bag parts merged: {left_parts} left in the run folder")
    ck(fig.get("bag_finished") is True, "bag finished and readable"
       + (f": {fig.get('bag_error')}" if fig.get("bag_error") else ""))
    return (_s(fig.get("exit_after_s"), 2) + " to exit",
            f"stopped; bag {fig.get('bag_messages')} messages")


def _judge_startup(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    cases = fig.get("cases") or {}
    for name, case in cases.items():
        ck(case.get("exit") not in (0, None), f"{name}: exit {case.get('exit')}")
        ck(case.get("error_line") is True, f"{name}: the node's own error line on stderr"
           + ("" if case.get("error_line") else f" (stderr tail: {case.get('stderr_tail')!r})"))
        ck(case.get("bag_left") is False, f"{name}: no bag folder left")
    ck(len(cases) == 2, f"{len(cases)} of 2 cases run")
    took = ", ".join(f"{n} {_s(c.get('wall_s'), 1)}" for n, c in cases.items())
    return took, "refused at start-up"


def _judge_cli(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    cases = fig.get("cases") or {}
    h = cases.get("help") or {}
    ck(h.get("exit") == 0 and h.get("lists_R_s"), f"--help exit {h.get('exit')}, lists "
       f"params.R_s: {h.get('lists_R_s')}")
    t = cases.get("typo") or {}
    ck(t.get("exit") == 2 and t.get("names_R_s"), f"-p params.Rs:=2.7 exit {t.get('exit')}, "
       f"names params.R_s: {t.get('names_R_s')}")
    p = cases.get("params_file") or {}
    ck(p.get("exit") == 2 and p.get("lines") == 1, f"--params-file /nonexistent.yaml exit "
       f"{p.get('exit')}, {p.get('lines')} line(s)")
    return "—", "; ".join(f"{k} exit {v.get('exit')}" for k, v in cases.items())


def _refusals(values: Mapping[str, Any] | None) -> int:
    """The inputs a node refused, from its final /diagnostics (``refused_*`` values)."""
    total = 0
    for k, v in (values or {}).items():
        if k.startswith("refused_"):
            try:
                total += int(v)
            except (TypeError, ValueError):
                pass
    return total


def _judge_flood(fig: Mapping[str, Any], ck: _Checks) -> tuple[str, str]:
    d = fig.get("drive") or {}
    sent = fig.get("sent_by_family") or {}
    families = fig.get("families") or FLOOD_FAMILIES
    for fam in families:
        ck(sent.get(fam, 0) >= fig.get("per_family_goal", 10_000),
           f"{fam}: {sent.get(fam, 0)} sent (goal {fig.get('per_family_goal', 10_000)})")
    codes = fig.get("exit") or {}
    ck(codes and all(v == 0 for v in codes.values()), f"every node survived: exit {codes}")
    ck(codes.get("plant") == 0, f"plant exit {codes.get('plant')}"
       + (f" ({d.get('fault')})" if d.get("fault") else ""))
    _bit_for_bit(ck, fig)
    n = d.get("counters") or {}
    cmd_counted = sum(n.get(k, 0) for k in ("refused", "malformed", "stale", "future",
                                            "invalid", "duplicate"))
    if "commands" in families:
        ck(cmd_counted > 0, f"the plant counted {cmd_counted} command refusals")
    recorder = fig.get("recorder", "parts")
    in_bag = fig.get("hostile_in_bag") or {}
    diag = fig.get("diagnostics_final") or {}
    if fig.get("forged", False):  # every kind of forgery (progress: parts) refused as such
        want = [("controller", "forged0"), ("controller", "forged1"), ("trajectory",
                "time_forged"), ("trajectory", "steer_forged"), ("trajectory", "vel_forged"),
                *[("plant", f"progress_{k}") for k in fig.get("progress_sent") or ()]]
        forged = {f"{n} {k}": (diag.get(f"epw_{n}") or {}).get(f"refused_{k}") for n, k in want}
        ck(all(str(v).isdigit() and int(str(v)) > 0 for v in forged.values()),
           f"forgeries refused as such (tags that do not verify), in /diagnostics: {forged}")
    if recorder == "parts":
        if "commands" in families:
            got = in_bag.get("commands")
            taken = n.get("refused", 0) + n.get("malformed", 0)
            ck(got and got == taken,
               f"every hostile command the plant received is in the bag (its input log) and "
               f"was refused or malformed: {got} in the bag, {n.get('refused')} refused + "
               f"{n.get('malformed')} malformed")
        if "operator" in families:
            got = in_bag.get("operator")
            ck(got, f"{got} hostile operator inputs in the bag (the reference node's input log)")
        others = {f: in_bag.get(f) for f in families if f not in LOGGED_INPUTS}
        ck(all(v == 0 for v in others.values()),
           f"no forged state, reference or /clock in the bag (no part logs them): {others}")
    # every node that takes a family counts what it refuses (no node takes /clock)
    takers = sorted({t for f in families if f != "commands" for t in TAKEN_BY[f]})
    refused = {t: _refusals(diag.get(t)) for t in takers}
    if takers:
        ck(all(refused.values()), f"refusals in the final /diagnostics: {refused}")
    if recorder == "node":
        by_fam = fig.get("recorder_anomalies_by_family") or {}
        ck(fig.get("recorder_anomalies", 0) > 0 and all(by_fam.get(f) for f in families),
           f"recorder anomalies {fig.get('recorder_anomalies')}, by family {by_fam}")
    rate = fig.get("rate_per_s")
    counted = ", ".join(f"{t.removeprefix('epw_')} {v}" for t, v in refused.items())
    outcome = (f"sent {sum(sent.values())} at {rate:.0f}/s; plant refused {cmd_counted}"
               + (f", {counted}" if counted else "")
               + (f"; in the bag: "
                  f"{', '.join(f'{k} {v}' for k, v in in_bag.items() if v) or 'none'}"
                  if recorder == "parts" else
                  f"; recorder anomalies {fig.get('recorder_anomalies')}")
               + f"; drive {d.get('state')}"
               if rate else f"drive {d.get('state')}")
    return "per message", outcome


_JUDGES = {
    "rt_controller_kill": _judge_rt,
    "rogue_1e9V": _judge_rogue,
    "negative_stamp": _judge_stamp,
    "huge_stamp": _judge_stamp,
    "publisher_only": _judge_publisher_only,
    "publisher_only_wheel_states": _judge_publisher_only,
    "lockstep_controller_kill": _judge_lockstep_kill,
    "lockstep_trajectory_kill": _judge_lockstep_kill,
    "lockstep_recorder_kill": _judge_lockstep_kill,
    "controller_restart": _judge_restart,
    "sigterm_launcher": _judge_sigterm,
    "startup_failure": _judge_startup,
    "cli": _judge_cli,
    "hostile_flood": _judge_flood,
    "hostile_flood_recorder": _judge_flood,
    "hostile_flood_no_clock_jumps": _judge_flood,
    "hostile_forged_inputs": _judge_flood,
}
EXIT_OF = {"sigterm_launcher": ("launcher",), "startup_failure": ("launcher",), "cli": ()}


def judge(name: str, fig: Mapping[str, Any]) -> Row:
    """The table row of fault ``name`` from its figures, with every check behind the verdict."""
    ck = _Checks()
    if fig.get("error"):
        ck(False, f"the drill could not run it: {fig['error']}")
        return Row(name, "—", f"drill error: {fig['error'][:100]}", _lost(fig), _exit(fig),
                   "FAIL", ck.items)
    _common(ck, fig)
    detect, outcome = _JUDGES[name](fig, ck)
    if name in ("sigterm_launcher", "startup_failure"):
        codes = fig.get("launcher_exit")
        exit_text = str(codes) if codes is not None else ", ".join(
            f"{k} {v.get('exit')}" for k, v in (fig.get("cases") or {}).items())
    elif name == "cli":
        exit_text = ", ".join(f"{v.get('exit')}" for v in (fig.get("cases") or {}).values())
    elif name in ("negative_stamp", "huge_stamp", "hostile_flood_recorder",
                  "lockstep_recorder_kill"):
        exit_text = _exit(fig, ("plant", "recorder"))
    else:
        exit_text = _exit(fig)
    verdict = "PASS" if all(ok for ok, _ in ck.items) else "FAIL"
    return Row(name, detect, outcome, _lost(fig), exit_text, verdict, ck.items)
