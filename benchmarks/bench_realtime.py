#!/usr/bin/env python3
"""Does real time at Ts = 1 ms, rtf 1 hold on this machine?  The machine's bare sleep loop
against real-time SIL runs, interleaved.

    benchmarks/bench_realtime.py [--runs 20] [--scenario FILE] [--rtf 1] [--no-pin] [--live]
                       [--controller-cmd "CMD" --commander NAME] [--out DIR]
                       [--json FILE] [--markdown FILE]

Before every SIL run, the baseline: a child Python process runs an absolute-deadline
``time.sleep`` loop at one period (Ts / rtf; 1 ms) for ``--sleep-s`` (3 s), on the plant's CPU
when the nodes are pinned; a period counts *late* if woken more than one period after its
deadline (also its median and p99 lateness, ms).  Then the SIL run: plant, trajectory,
controller and recorder in real time (``SilConfig(realtime=True)``), recorded; from the
plant's timing file the drive state at the end, late commands, missed samples and overrun
steps, from the bag (:func:`epw_analysis.load.analyze_bag`) the worse wheel's
max |S - S_ref| (mm).

Goals (one verdict each; exit code 0 if all pass, else 1):

- every run ends with the drive running;
- late + missed <= max(1 %, 3 x that run's sleep-loop late share) of the samples (late counts
  command messages, missed counts samples; a late command usually leaves its sample missed
  too, so the sum is conservative and can exceed 100 %);
- max |S - S_ref| <= 0.1 mm in every run (the built-in FSMC only; reported, not judged, for
  an outside controller or another kind);
- the pass count k / N runs (a run passes if it meets every judged goal).

Bags and logs go to ``--out DIR`` (kept), else to a temporary folder removed at the end but
for the runs that failed (printed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)

MIN_SHARE = 0.01  # late+missed allowance floor (share of samples)
SLEEP_FACTOR = 3.0  # late+missed allowance: this many times the sleep loop's late share
MAX_ERROR_MM = 0.1  # max |S - S_ref| goal of the built-in FSMC (mm)
SLEEP_S = 3.0  # s of sleep loop before each run


# --- the bare sleep loop ------------------------------------------------------------------
def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-quantile (0..1, nearest rank) of ``values``; nan if empty."""
    if not values:
        return math.nan
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def lateness_stats(lateness: Sequence[float], late_s: float) -> dict[str, float]:
    """Figures of a sleep loop's wake-up lateness (s): ``periods``, ``late_share`` (woken
    more than ``late_s`` after the deadline), ``median_ms``, ``p99_ms``, ``max_ms``."""
    n = len(lateness)
    return {"periods": n,
            "late_share": sum(x > late_s for x in lateness) / n if n else math.nan,
            "median_ms": percentile(lateness, 0.5) * 1e3,
            "p99_ms": percentile(lateness, 0.99) * 1e3,
            "max_ms": max(lateness) * 1e3 if n else math.nan}


def sleep_loop(seconds: float, period: float) -> dict[str, float]:
    """Run an absolute-deadline ``time.sleep`` loop (deadline k: t0 + k ``period``, s) for
    ``seconds``; its :func:`lateness_stats` with one period as the late threshold."""
    n = max(1, round(seconds / period))
    clock, sleep = time.monotonic, time.sleep
    lateness = [0.0] * n
    t0 = clock() + period
    for k in range(n):
        due = t0 + k * period
        wait = due - clock()
        if wait > 0:
            sleep(wait)
        lateness[k] = clock() - due
    return lateness_stats(lateness, period)


def sleep_loop_child(seconds: float, period: float, cpu: int | None) -> dict[str, float]:
    """:func:`sleep_loop` in a fresh Python process (on CPU ``cpu`` if given)."""
    cmd = [sys.executable, "-m", "benchmarks.bench_realtime", "--sleep-loop", str(seconds),
           "--sleep-period", repr(period)]
    if cpu is not None:
        cmd += ["--sleep-cpu", str(cpu)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True,
                         timeout=seconds * 3 + 30).stdout
    return json.loads(out.strip().splitlines()[-1])


# --- one run's record and its judgement (pure) -------------------------------------------
@dataclass
class RunRecord:
    """One real-time SIL run and the sleep loop before it."""

    run: int
    sleep: dict[str, float]  # lateness_stats of the sleep loop before the run
    steps: int = 0  # samples the plant took (0: no timing file)
    late: int = 0  # command messages after their deadline
    missed: int = 0  # samples run on the held command
    overruns: int = 0  # plant steps more than one period late
    drive: str = "unknown"  # running / safe_stop / held at the end
    fault: str | None = None  # the drive's fault reason
    max_error_mm: float | None = None  # worse wheel's max |S - S_ref| (mm); None: unknown
    wall_s: float = math.nan  # the plant's wall time, first sample to last command (s)
    error: str = ""  # why the run failed (a node failing, no end in time), "" if it did not
    note: str = ""  # why max |S - S_ref| is unknown (the analysis' complaint)
    bag: str | None = None

    @property
    def late_missed_share(self) -> float:
        """(late + missed) / samples; inf without samples."""
        return (self.late + self.missed) / self.steps if self.steps else math.inf


def allowed_share(sleep_late_share: float) -> float:
    """The late+missed share allowed a run whose sleep loop woke late ``sleep_late_share``
    of its periods: max(1 %, 3 x it)."""
    if not math.isfinite(sleep_late_share):
        return MIN_SHARE
    return max(MIN_SHARE, SLEEP_FACTOR * sleep_late_share)


def run_checks(rec: RunRecord, judge_error: bool) -> dict[str, bool | None]:
    """Per goal whether ``rec`` meets it (``error`` None if not judged), and ``passed``."""
    checks: dict[str, bool | None] = {
        "drive": rec.drive == "running" and not rec.error,
        "timing": rec.late_missed_share <= allowed_share(rec.sleep.get("late_share", math.nan)),
        "error": (rec.max_error_mm is not None and rec.max_error_mm <= MAX_ERROR_MM)
        if judge_error else None,
    }
    checks["passed"] = all(v is not False for v in checks.values())
    return checks


@dataclass
class Goal:
    """One verdict line: ``passed`` None if not judged."""

    name: str
    passed: bool | None
    detail: str = ""


def verdicts(records: Sequence[RunRecord], judge_error: bool) -> list[Goal]:
    """The verdict per goal over all runs (see the module doc)."""
    checks = [run_checks(r, judge_error) for r in records]
    n = len(records)

    def failing(key: str) -> list[int]:
        return [r.run for r, c in zip(records, checks) if c[key] is False]

    def goal(name: str, key: str) -> Goal:
        bad = failing(key)
        return Goal(name, n > 0 and not bad,
                    f"{n - len(bad)} / {n}" + (f"; failed: runs {_runs(bad)}" if bad else ""))

    errs = [r.max_error_mm for r in records if r.max_error_mm is not None]
    worst = f"worst {max(errs):.4f} mm" if errs else "no value"
    goals = [goal("every run ends with the drive running", "drive"),
             goal(f"late+missed <= max({MIN_SHARE:.0%}, {SLEEP_FACTOR:g} x sleep-loop late)",
                  "timing")]
    if judge_error:
        g = goal(f"max |S - S_ref| <= {MAX_ERROR_MM:g} mm", "error")
        g.detail += f" ({worst})"
        goals.append(g)
    else:
        goals.append(Goal(f"max |S - S_ref| <= {MAX_ERROR_MM:g} mm", None,
                          f"not judged (outside controller); {worst}"))
    k = sum(bool(c["passed"]) for c in checks)
    goals.append(Goal("runs passing", n > 0 and k == n, f"{k} / {n} runs"))
    return goals


def _runs(nums: Sequence[int]) -> str:
    return ", ".join(map(str, nums[:10])) + (f" (+{len(nums) - 10})" if len(nums) > 10 else "")


def exit_code(goals: Sequence[Goal]) -> int:
    """0 if no judged goal fails, else 1."""
    return 0 if all(g.passed is not False for g in goals) else 1


HEADERS = ("run", "sleep late %", "sleep p99 ms", "late", "missed", "late+missed %",
           "overruns", "max|e| mm", "drive", "wall s", "pass")


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x * 100:.2f}"


def table_rows(records: Sequence[RunRecord], judge_error: bool) -> list[list[str]]:
    """One row of strings per run, in :data:`HEADERS` order."""
    rows = []
    for r in records:
        c = run_checks(r, judge_error)
        e = "-" if r.max_error_mm is None else f"{r.max_error_mm:.4f}"
        rows.append([str(r.run), _pct(r.sleep.get("late_share", math.nan)),
                     f"{r.sleep.get('p99_ms', math.nan):.3f}", str(r.late), str(r.missed),
                     _pct(r.late_missed_share), str(r.overruns), e, r.drive,
                     "-" if not math.isfinite(r.wall_s) else f"{r.wall_s:.2f}",
                     "yes" if c["passed"] else "NO"])
    return rows


def format_table(rows: Sequence[Sequence[str]], headers: Sequence[str] = HEADERS) -> str:
    """A plain-text table, columns right-aligned to their widest cell."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(headers, widths))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def markdown_table(rows: Sequence[Sequence[str]], headers: Sequence[str] = HEADERS) -> str:
    """The same table in Markdown (numbers right-aligned, the drive column left; a ``|`` in
    a cell escaped, as in ``max|e|``, so that it does not split the column)."""
    align = ["---" if h == "drive" else "--:" for h in headers]

    def row(cells: Sequence[str]) -> str:
        return "| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |"

    lines = [row(headers), "|" + "|".join(align) + "|", *(row(r) for r in rows)]
    return "\n".join(lines)


def verdict_lines(goals: Sequence[Goal]) -> list[str]:
    """``PASS`` / ``FAIL`` / ``n/a``, the goal, its detail."""
    word = {True: "PASS", False: "FAIL", None: "n/a "}
    return [f"{word[g.passed]}  {g.name}: {g.detail}" for g in goals]


# --- the machine ------------------------------------------------------------------------
def cpu_model(text: str) -> str:
    """The first ``model name`` of a /proc/cpuinfo text ('unknown' if none)."""
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("model name", "Model") and value.strip():
            return value.strip()
    return "unknown"


def machine() -> dict[str, Any]:
    """CPU model, cores, kernel, Python, the checkout's commit and whether it is dirty."""
    from epw_sil.launcher import ROOT

    try:
        model = cpu_model(Path("/proc/cpuinfo").read_text())
    except OSError:
        model = platform.processor() or "unknown"

    def git(*a: str) -> str:
        try:
            return subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    return {"cpu": model, "cores": os.cpu_count(), "usable_cpus": len(os.sched_getaffinity(0)),
            "kernel": platform.release(), "python": platform.python_version(),
            "commit": git("rev-parse", "--short", "HEAD") or "unknown",
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


def machine_lines(m: dict[str, Any]) -> list[str]:
    """The machine block of the report."""
    la = " / ".join(" ".join(f"{x:.2f}" for x in m[k]) for k in ("load_before", "load_after")
                    if k in m)
    return [f"machine: {m['cpu']}, {m['cores']} cores ({m['usable_cpus']} usable), "
            f"Linux {m['kernel']}, Python {m['python']}",
            f"load average (1, 5, 15 min) before / after: {la}",
            f"commit {m['commit']}" + (" (dirty tree)" if m["dirty"] else " (clean tree)")]


# --- one SIL run --------------------------------------------------------------------------
def max_error_mm(bag: Path) -> float | None:
    """The worse wheel's max |S - S_ref| of the bag (mm), None if not computable."""
    from epw_analysis.load import analyze_bag

    wheels = analyze_bag(bag).wheels or {}
    vals = [w.get("max_pos_error_m") for w in wheels.values()]
    errs = [float(v) for v in vals if v is not None]
    if not errs or len(errs) < len(vals):
        return None
    return max(errs) * 1e3


def sil_run(i: int, cfg_kw: dict[str, Any], folder: Path, sleep: dict[str, float],
            timeout: float) -> RunRecord:
    """Real-time SIL run number ``i`` into ``folder`` (``bag/``, ``logs/``)."""
    from epw_sil.launcher import SilConfig, SilError, SilRun, failure_text, next_domain, sil_env

    rec = RunRecord(run=i, sleep=sleep, bag=str(folder / "bag"))
    logs = folder / "logs"
    cfg = SilConfig(realtime=True, bag=folder / "bag", **cfg_kw)
    with SilRun(cfg, logs, sil_env(logs, next_domain())) as run:
        try:
            run.wait(timeout=timeout)
        except SilError as err:
            rec.error = str(err)
        run.stop()
    # (the plant's exit code 4, a drive fault, is the drive state below)
    failures = [failure_text(n, c, line) for n, c, line in run.failures()
                if not (n == "plant" and c == 4)]
    if failures and not rec.error:
        rec.error = "failed: " + ", ".join(failures)
    if run.timing_file.exists():
        t = run.timing()
        rec.steps, rec.late, rec.missed = int(t["steps"]), int(t["late"]), int(t["missed"])
        rec.overruns, rec.wall_s = int(t["overruns"]), float(t["wall_s"])
        drive: dict[str, Any] = t.get("drive") or {}
        rec.drive, rec.fault = str(drive.get("state", "unknown")), drive.get("fault")
    elif not rec.error:
        rec.error = "no timing file from the plant"
    if (folder / "bag" / "metadata.yaml").is_file():
        try:
            rec.max_error_mm = max_error_mm(folder / "bag")
        except Exception as err:  # (a benchmark reports it and goes on)
            rec.note = f"analysis: {err}"
        else:
            if rec.max_error_mm is None:
                rec.note = "analysis: max |S - S_ref| not computable from the bag"
    else:
        rec.note = "no finished bag"
    return rec


def run_json(rec: RunRecord, judge_error: bool) -> dict[str, Any]:
    """``rec``'s figures for ``--json``: its fields, the late+missed share and its allowance,
    and ``checks`` (:func:`run_checks`)."""
    return {**asdict(rec), "late_missed_share": rec.late_missed_share,
            "allowed_share": allowed_share(rec.sleep.get("late_share", math.nan)),
            "checks": run_checks(rec, judge_error)}


def _json_safe(x: Any) -> Any:
    """``x`` with every non-finite float as None (strict JSON)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


# --- the benchmark -----------------------------------------------------------------------
def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="benchmarks/bench_realtime.py",
                                 description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=20, help="real-time SIL runs (default 20)")
    ap.add_argument("--scenario", type=Path, help="scenario YAML merged over the paper's")
    ap.add_argument("--rtf", type=float, default=1.0, help="real-time factor (default 1)")
    ap.add_argument("--no-pin", action="store_true", help="do not pin the nodes to CPUs")
    ap.add_argument("--live", action="store_true", help="also start the live bridge")
    ap.add_argument("--controller-cmd", metavar="CMD",
                    help="run CMD (an outside controller) in place of epw_controller")
    ap.add_argument("--commander", metavar="NAME", help="the outside controller's node name")
    ap.add_argument("--sleep-s", type=float, default=SLEEP_S,
                    help=f"seconds of sleep loop before each run (default {SLEEP_S:g})")
    ap.add_argument("--out", type=Path, help="keep every run's bag and logs in DIR (new)")
    ap.add_argument("--json", type=Path, help="write all figures there")
    ap.add_argument("--markdown", type=Path, help="write the table as Markdown there")
    ap.add_argument("--sleep-loop", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--sleep-period", type=float, default=1e-3, help=argparse.SUPPRESS)
    ap.add_argument("--sleep-cpu", type=int, help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def _error(text: str) -> int:
    print(f"benchmarks/bench_realtime.py: error: {text}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """``benchmarks/bench_realtime.py``: the exit code 0 if every goal passes, 1 if not, 2 for bad
    options."""
    args = parse_args(argv)
    if args.sleep_loop is not None:  # the child of sleep_loop_child
        if args.sleep_cpu is not None:
            os.sched_setaffinity(0, {args.sleep_cpu})
        print(json.dumps(sleep_loop(args.sleep_loop, args.sleep_period)), flush=True)
        return 0
    if args.runs < 1 or args.rtf <= 0 or args.sleep_s <= 0:
        return _error("--runs, --rtf and --sleep-s must be positive")
    cmd = shlex.split(args.controller_cmd) if args.controller_cmd is not None else None
    if cmd is not None and not cmd:
        return _error("--controller-cmd: empty command")
    if args.commander is not None and cmd is None:
        return _error("--commander names an outside controller: give --controller-cmd too")
    if args.out is not None and args.out.exists() and any(args.out.iterdir()):
        return _error(f"--out {args.out}: exists and is not empty")
    from epw_core.scenario_file import ScenarioError, load_file
    from epw_sil.launcher import cpu_plan

    try:
        scn = load_file(args.scenario)
        ts, duration = scn.grid()
    except ScenarioError as err:
        return _error(str(err))
    kind = str((scn.data.get("controller") or {}).get("kind", "fsmc"))
    judge_error = cmd is None and kind == "fsmc"
    pin = not args.no_pin
    cpu = int(plan["plant"]) if pin and (plan := cpu_plan()) else None
    cfg_kw: dict[str, Any] = dict(
        scenario=args.scenario.resolve() if args.scenario else None, rtf=args.rtf, pin=pin,
        controller_cmd=cmd, commander=args.commander, live=args.live)
    timeout = 120.0 + 3.0 * duration / args.rtf
    period = ts / args.rtf

    m = machine()
    m["load_before"] = list(os.getloadavg())
    root = args.out.resolve() if args.out else Path(tempfile.mkdtemp(prefix="epw_bench_rt_"))
    root.mkdir(parents=True, exist_ok=True)
    records: list[RunRecord] = []
    label = " ".join(cmd) if cmd else kind
    print(f"{args.runs} real-time run(s) of {duration:g} s at Ts = {ts * 1e3:g} ms, rtf "
          f"{args.rtf:g}, controller {label}, {'pinned' if pin else 'not pinned'}; "
          f"each after {args.sleep_s:g} s of sleep loop at {period * 1e3:g} ms "
          f"(CPU {cpu if cpu is not None else 'any'}); work in {root}",
          file=sys.stderr, flush=True)
    for i in range(1, args.runs + 1):
        sleep = sleep_loop_child(args.sleep_s, period, cpu)
        rec = sil_run(i, cfg_kw, root / f"run{i:02d}", sleep, timeout)
        records.append(rec)
        c = run_checks(rec, judge_error)
        e = "-" if rec.max_error_mm is None else f"{rec.max_error_mm:.4f} mm"
        print(f"run {i}: sleep late {_pct(sleep['late_share'])} %, late {rec.late}, missed "
              f"{rec.missed}, overruns {rec.overruns}, max|e| {e}, drive {rec.drive}"
              f"{' (' + rec.fault + ')' if rec.fault else ''}"
              f"{'; ' + rec.error if rec.error else ''}{'; ' + rec.note if rec.note else ''}"
              f": {'pass' if c['passed'] else 'FAIL'}",
              file=sys.stderr, flush=True)
    m["load_after"] = list(os.getloadavg())

    goals = verdicts(records, judge_error)
    rows = table_rows(records, judge_error)
    print("\n".join(machine_lines(m)))
    print(f"scenario {args.scenario or 'paper'} ({duration:g} s, Ts = {ts * 1e3:g} ms), "
          f"rtf {args.rtf:g}, controller {label}, {'pinned' if pin else 'not pinned'}"
          f"{', live bridge' if args.live else ''}")
    print()
    print(format_table(rows))
    print()
    print("\n".join(verdict_lines(goals)))
    failed = [r for r, c in zip(records, (run_checks(r, judge_error) for r in records))
              if not c["passed"]]
    if args.out:
        print(f"bags and logs: {root}")
    else:
        for r in records:
            if r not in failed:
                shutil.rmtree(root / f"run{r.run:02d}", ignore_errors=True)
        if failed:
            print(f"bags and logs of the failed runs ({_runs([r.run for r in failed])}): {root}")
        else:
            shutil.rmtree(root, ignore_errors=True)
    if args.json:
        res = {"machine": m,
               "config": {"runs": args.runs, "scenario": str(args.scenario or "paper"),
                          "ts_s": ts, "duration_s": duration, "rtf": args.rtf, "pin": pin,
                          "live": args.live, "controller": label, "sleep_s": args.sleep_s,
                          "judge_error": judge_error},
               "runs": [run_json(r, judge_error) for r in records],
               "goals": [asdict(g) for g in goals], "passed": exit_code(goals) == 0}
        args.json.write_text(json.dumps(_json_safe(res), indent=2, default=str) + "\n")
    if args.markdown:
        md = [f"{machine_lines(m)[0]}; {machine_lines(m)[2]}", "", markdown_table(rows), "",
              *(f"- {line}" for line in verdict_lines(goals))]
        args.markdown.write_text("\n".join(md) + "\n")
    return exit_code(goals)


if __name__ == "__main__":
    sys.exit(main())
