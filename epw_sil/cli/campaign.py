"""Run a campaign: many scenarios varied as a spec says, one table, one report.

    epw-campaign SPEC.yaml --out DIR [--backend {local,dask}] [--workers N]
                 [--scheduler tcp://HOST:PORT] [--seed S] [--runs N] [--only ROW]
                 [--no-progress] [--no-report]

Writes ``DIR/runs.parquet`` (one row per run: parameters, metrics, verdict), ``DIR/spec.yaml``
(the resolved spec: the same table again), ``DIR/report.md`` and its PNGs, and the scenario
files of the worst runs (``DIR/worst/run_N.yaml``).  ``--only ROW`` re-runs that row of the
campaign alone (same metrics to 1e-9), writes its scenario file and prints the equivalent
``scripts/simulate.py`` command.  A bad spec or option: one line, exit 2.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import yaml

from epw_campaign import report, runner, table
from epw_campaign.execute import execute, scenario_yaml, select
from epw_campaign.spec import load_spec
from epw_core.errors import EpwError

ROOT = Path(__file__).resolve().parents[2]
N_WORST_FILES = 5


class UsageError(EpwError):
    """A command-line value that cannot be used."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="epw-campaign", description=__doc__.split("\n\n")[0])
    ap.add_argument("spec", type=Path, help="campaign spec (YAML; see campaigns/)")
    ap.add_argument("--out", type=Path, required=True, help="output folder (new or empty)")
    ap.add_argument("--backend", choices=runner.BACKENDS, default="local")
    ap.add_argument("--workers", type=int, help="worker processes (default: the CPUs)")
    ap.add_argument("--scheduler", help="dask: an existing cluster's tcp://HOST:PORT")
    ap.add_argument("--seed", type=int, help="override the spec's seed")
    ap.add_argument("--runs", type=int, help="override the spec's number of random draws")
    ap.add_argument("--only", type=int, metavar="ROW", help="re-run that row alone")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    ap.add_argument("--no-report", action="store_true", help="table and spec only")
    return ap.parse_args(argv)


def _check(args: argparse.Namespace) -> None:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be >= 1")
    if args.scheduler is not None and args.backend != "dask":
        raise UsageError("--scheduler: only with --backend dask")
    if args.out.exists() and (not args.out.is_dir() or any(args.out.iterdir())):
        raise UsageError(f"--out {args.out}: exists and is not an empty folder; choose a new one")


def _command(*parts: object) -> str:
    return " ".join(shlex.quote(str(p)) for p in parts)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        _check(args)
        spec = load_spec(args.spec, metrics=runner.metric_names(), seed=args.seed,
                         runs=args.runs)
        runs = select(spec, args.only)
    except EpwError as exc:
        print(f"epw-campaign: error: {exc}", file=sys.stderr)
        return 2
    from tqdm import tqdm

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "spec.yaml").write_text(yaml.safe_dump(spec.resolved(), sort_keys=False))
    bar = tqdm(total=len(runs), unit="run", file=sys.stderr, disable=args.no_progress,
               desc=spec.name, dynamic_ncols=True)
    t0 = time.perf_counter()
    try:
        tab = execute(spec, runs, backend=args.backend, workers=args.workers,
                      scheduler=args.scheduler, on_done=bar.update)
    except EpwError as exc:
        bar.close()
        print(f"epw-campaign: error: {exc}", file=sys.stderr)
        return 2
    bar.close()
    wall = time.perf_counter() - t0
    path = table.write(tab, args.out)
    # (the report names its own folder's spec.yaml, not this path: a results folder may be
    # moved, as the shipped ones are)
    rerun = _command("scripts/campaign.py", "FOLDER/spec.yaml")
    verdicts = tab["verdict"].to_pylist()
    print(f"{len(runs)} runs in {wall:.1f} s ({args.backend}): "
          + ", ".join(f"{k} {verdicts.count(k)}" for k in table.VERDICTS))
    print(f"table: {path}")
    if args.only is not None:
        run = runs[0]
        scen = args.out / f"run_{run.index}.yaml"
        scen.write_text(scenario_yaml(run, spec))
        row = tab.to_pylist()[0]
        for k, v in row.items():
            print(f"  {k}: {v}")
        print("same run in simulate: " + _command("scripts/simulate.py", "--scenario", scen,
                                                   "--no-bag"))
        return 0
    if not args.no_report:
        e = tab[spec.report["error"]].to_pylist()
        worst = sorted(range(len(runs)), key=lambda i: (verdicts[i] != "unstable", -e[i]))
        wdir = args.out / "worst"
        wdir.mkdir()
        for i in worst[:N_WORST_FILES]:
            (wdir / f"run_{runs[i].index}.yaml").write_text(scenario_yaml(runs[i], spec))
        rep = report.write_report(tab, spec, args.out, rerun)
        print(f"report: {rep}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
