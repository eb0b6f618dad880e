"""``epw-sil`` (``scripts/run_sil.sh``): the SIL as separate processes, then its summary.

    epw-sil [--controller {fsmc,smc} | --controller-cmd "CMD" [--commander NAME]]
            [--inertia-scale X] [--realtime [--rtf X]] [--out DIR] [--scenario FILE]
            [--teleop] [--no-pin] [--live [--live-host H] [--live-port P] [--http-port P]
            [--live-allow-network] [--live-token-file F]]

This module composes the process runtime (:mod:`epw_sil.launcher`: start, wait,
stop, signals, failures) with the analysis (:mod:`epw_analysis`): the runtime knows nothing
of the analysis, so it stays below the composition layer.

The run's key (``EPW_COMMAND_KEY``, new every run) goes to the live bridge and ``--teleop``
in their environment, and to ``LOGS/command.key`` (mode 0600, in the run's private log
folder; its path is printed, the key is not) for an ``epw-teleop`` or ``epw-live`` started in
another terminal (``--key-file``); the file is removed when the run ends.

End: the bag folder gets ``logs/`` (every node's stderr) and ``report/summary.txt`` (the table
of ``epw-simulate``, computed from the bag).  A failed run (a node failing, the exit code 1)
still prints the summary if the bag is complete; a summary with a non-finite metric is an
error naming the metric and its topics.  SIGINT, SIGTERM or SIGHUP: every node is stopped,
exit 128 + the signal's number.  A failed run leaves no bag without a sample.

``--controller-cmd "CMD"`` runs CMD (split like a shell command line, no shell) in place of
``epw_controller``: with the run's environment (the command key ``EPW_COMMAND_KEY`` included,
the venv's ``bin`` first on ``PATH``), in the launcher's working directory; the plant and the
reference node then obey and wait for the node named ``--commander`` (README, "Bring your own
controller").
"""

from __future__ import annotations

import argparse
import math
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from epw_msgs_py.auth import KEY_ENV, write_key
from epw_sil.launcher import (
    KEY_FILE,
    ROOT,
    STOP_SIGNALS,
    SilConfig,
    SilError,
    SilRun,
    bag_samples,
    die_with_parent,
    failure_text,
    signal_exit_code,
    sil_env,
)


def nonfinite_metrics(wheels: Mapping[str, Mapping[str, float | None]]) -> list[str]:
    """``metric (side)`` of every non-finite value of an analysis summary (None = not
    computable, not listed)."""
    return [f"{key} ({side})" for side, row in wheels.items() for key, v in row.items()
            if v is not None and not math.isfinite(v)]


def summary(bag: Path, timing: Mapping[str, float] | None, controller: str) -> str:
    """simulate.py's summary table, from the bag; SilError if it has no complete sample or
    a metric is not finite (naming the metric, the wheel and the topics it comes from)."""
    # (imported here: the nodes start without waiting the second the analysis takes to load)
    from epw_analysis.load import METRIC_TOPICS, analyze_bag
    from epw_sim.metrics import format_table

    run = analyze_bag(bag)
    if not run.wheels or any(v is None for w in run.wheels.values() for v in w.values()):
        raise SilError("\n  ".join(["summary: no complete samples in the bag", *run.warnings]))
    bad = nonfinite_metrics(run.wheels)
    if bad:
        key, side = bad[0].split(" ", 1)
        topics = METRIC_TOPICS.get(key, ())
        value = run.wheels[side.strip("()")][key]
        raise SilError(
            f"summary: {key} {side} = {value}: the bag holds non-finite values"
            + (f" on {' or '.join(topics)}" if topics else "")
            + (f" ({len(bad) - 1} more non-finite metric(s))" if len(bad) > 1 else ""))
    extra = [("controller", controller), ("samples", str(run.samples))]
    if timing:
        extra += [("wall time", f"{timing['wall_s']:.3f} s (x{timing['real_time_factor']:.2f}"
                   " real time)"), ("step rate", f"{timing['steps_per_s']:.0f} steps/s")]
        if timing.get("mode") == "realtime":
            extra.append(("late / missed", f"{timing['late']:.0f} / {timing['missed']:.0f}"))
    return format_table(run.wheels, extra)  # type: ignore[arg-type]


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="epw-sil", description=(__doc__ or "").split("\n\n")[0])
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--controller", choices=("fsmc", "smc"))
    which.add_argument("--controller-cmd", metavar="CMD",
                       help="run CMD (an outside controller) in place of epw_controller")
    ap.add_argument("--commander", metavar="NAME",
                    help="node name the plant obeys (default epw_controller); the outside "
                         "controller's node name")
    ap.add_argument("--inertia-scale", type=float)
    ap.add_argument("--realtime", action="store_true", help="pace the plant to the wall clock")
    ap.add_argument("--rtf", type=float, default=1.0, help="real-time factor (with --realtime)")
    ap.add_argument("--out", type=Path, help="bag folder to create (default bags/sil_<date>)")
    ap.add_argument("--scenario", type=Path, help="scenario YAML merged over the paper's")
    ap.add_argument("--teleop", action="store_true",
                    help="also start scripts/teleop.py on this terminal (use with --realtime)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="wall-time limit (s)")
    ap.add_argument("--no-pin", action="store_true",
                    help="do not pin the nodes to CPUs (see cpu_plan)")
    ap.add_argument("--live", action="store_true",
                    help="also start the live bridge: Foxglove WebSocket and the dashboard "
                         "(docs/live.md); use with --realtime to watch at leisure")
    ap.add_argument("--live-host", default="127.0.0.1",
                    help="address the live servers listen on (default loopback; another "
                         "needs --live-allow-network and a token)")
    ap.add_argument("--live-allow-network", action="store_true",
                    help="let the live bridge listen on a --live-host other than loopback; "
                         "it needs a token: EPW_LIVE_TOKEN or --live-token-file (docs/live.md)")
    ap.add_argument("--live-token-file", metavar="FILE",
                    help="the token the live bridge's clients must give")
    ap.add_argument("--live-port", type=int, default=8765, help="Foxglove WebSocket port")
    ap.add_argument("--http-port", type=int, default=8080, help="dashboard port")
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """``epw-sil``: start the run, forward stop signals, report; the exit code (0, 1 for
    a failed run, 2 for bad options, 128 + signal number when stopped by a signal)."""
    args = parse_args(argv)
    if args.controller_cmd is not None and not shlex.split(args.controller_cmd):
        print("run_sil: error: --controller-cmd: empty command", file=sys.stderr)
        return 2
    if args.commander is not None and args.controller_cmd is None:
        print("run_sil: error: --commander names an outside controller: give --controller-cmd "
              "too (the built-in one is epw_controller)", file=sys.stderr)
        return 2
    if args.out is None:
        kind = args.controller or ("outside" if args.controller_cmd else "scenario")
        args.out = ROOT / "bags" / f"sil_{kind}_" \
                                   f"{time.strftime('%Y_%m_%d-%H_%M_%S')}"
    if args.out.exists():
        print(f"run_sil: error: --out {args.out}: already exists; choose a new folder",
              file=sys.stderr)
        return 2
    if args.scenario is not None and not args.scenario.is_file():
        print(f"run_sil: error: --scenario {args.scenario}: no such file", file=sys.stderr)
        return 2
    caught = {"sig": 0}

    def on_signal(signum: int, _frame: object) -> None:
        caught["sig"] = caught["sig"] or signum

    previous = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    try:
        return _run(args, lambda: caught["sig"])
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _say(text: str) -> None:
    print(f"run_sil: {text}", file=sys.stderr, flush=True)


def _run(args: argparse.Namespace, caught: Callable[[], int]) -> int:
    cfg = SilConfig(scenario=args.scenario.resolve() if args.scenario else None,
                    controller=args.controller, inertia_scale=args.inertia_scale,
                    realtime=args.realtime, rtf=args.rtf, bag=args.out.resolve(),
                    pin=not args.no_pin, commander=args.commander,
                    controller_cmd=shlex.split(args.controller_cmd) if args.controller_cmd
                    else None, live=args.live,
                    live_args=["--host", args.live_host, "--port", str(args.live_port),
                               "--http-port", str(args.http_port),
                               *(["--allow-network"] if args.live_allow_network else []),
                               *(["--token-file", str(Path(args.live_token_file).resolve())]
                                 if args.live_token_file else [])])
    bag = cfg.bag
    assert bag is not None
    work = Path(tempfile.mkdtemp(prefix="epw_sil_"))
    env = sil_env(work)
    key_file = work / KEY_FILE  # (the operator front-ends' key: not copied into the bag)
    write_key(key_file, env[KEY_ENV])
    teleop = None
    error = ""
    _say(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, "
         f"{'real time x' + format(args.rtf, 'g') if args.realtime else 'lockstep'}; "
         f"logs in {work}")
    _say(f"operator key: {key_file} (mode 0600): epw-teleop --key-file {key_file}, "
         f"epw-live --key-file {key_file}")
    with SilRun(cfg, work, env) as run:
        try:
            _say("pids " + " ".join(f"{n}={p.pid}" for n, p in run.procs.items()))
            if args.live:
                _say(f"live: dashboard http://{args.live_host}:{args.http_port}/, Foxglove "
                     f"ws://{args.live_host}:{args.live_port} (logs/live.log)")
            if args.teleop:
                if not args.realtime:
                    _say("note: --teleop without --realtime: the lockstep run may end before "
                         "you steer")
                teleop = subprocess.Popen([sys.executable, "-m", "epw_teleop.node"],
                                          env=env, preexec_fn=die_with_parent)
            run.wait(args.timeout, interrupted=caught)
        except SilError as err:
            error = str(err)
        finally:
            if teleop is not None:
                if teleop.poll() is None:
                    teleop.send_signal(caught() or signal.SIGINT)
                try:
                    teleop.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    teleop.kill()
                    teleop.wait()
        run.stop()  # (nothing left to stop: every node has been waited for)
    sig = run.interrupted or caught()
    failures = run.failures()
    failed = bool(sig or failures or error)
    samples = bag_samples(bag)
    kept = samples is not None and not (failed and samples == 0)
    if samples is not None and not kept:
        shutil.rmtree(bag, ignore_errors=True)
    key_file.unlink(missing_ok=True)  # the run is over: its key with it
    if kept:
        shutil.copytree(work, bag / "logs", dirs_exist_ok=True)
    for name, code, line in failures:
        _say(f"error: {failure_text(name, code, line)}")
    if error and not failures:
        _say(f"error: {error}")
    if sig:
        _say(f"stopped by {signal.Signals(sig).name}: every node was signalled and has ended")
    complete = kept and run.codes.get("recorder", 0) == 0 and (bag / "metadata.yaml").is_file()
    if complete and not sig:
        timing = run.timing() if run.timing_file.exists() else None
        try:
            label = args.controller or args.controller_cmd or "scenario default"
            text = summary(bag, timing, label)
        except SilError as err:
            _say(f"error: {err}")
            failed = True
        else:
            rdir = bag / "report"
            rdir.mkdir(exist_ok=True)
            (rdir / "summary.txt").write_text(text + "\n")
            print(text)
    if kept:
        print(f"bag: {bag}" + ("" if complete else " (not finished: see epw-bag recover)"))
    elif samples is not None:
        _say(f"no bag: the run ended before its first sample; removed {bag}")
    if sig:
        return signal_exit_code(sig)
    if failed:
        _say(f"the run failed; logs in {work}")
        return 1
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
