"""Analyse recorded runs: the paper's Figures 5-15, the path, and a metrics table.

    epw-analyze BAG [--out DIR] [options]
    epw-analyze BAG1 BAG2 [...] --out DIR [--labels A,B,...]

One bag (a rosbag2 folder or a lone .mcap): writes metrics.md, metrics.json and the figures
into DIR (default BAG/report/, or <stem>_report/ beside a lone .mcap).  Several bags: writes
DIR/comparison.md, DIR/comparison.json and overlay figures, and each run's metrics into
DIR/<label>/.  Bags are read tolerantly: a truncated file is analysed up to the cut and its
problems are reported.  Samples are joined by header stamp (a recorder logs receive times).
A bag with ``/diagnostics`` also gets, per node, the worst level, the level transitions and the
final key/values (metrics.md/json, terminal summary) and ``drive_state.png`` (the plant's drive
state, brake and level over time); the recorder's anomaly counters are shown when present.

Exit status: 0 analysed; 2 bad arguments, or a path that is not a readable bag, or a report
folder that cannot be written; 3 some bag holds none of the project's topics (the other bags
are still analysed and every report is still written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from epw_analysis.compare import write_comparison
from epw_analysis.load import analyze_bag, default_out_dir
from epw_analysis.report import format_value, summary_lines, write_report
from epw_analysis.result import AnalysisError, RunAnalysis
from epw_core.errors import EpwError
from epw_core.validate import integer, positive
from epw_plant.params import EPWParams, ParameterError
from epw_sim.metrics import format_table

EXIT_OK, EXIT_USAGE, EXIT_NO_PROJECT_TOPICS = 0, 2, 3


class UsageError(EpwError):
    """A command-line value that cannot be used."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="exit status: 0 analysed, 2 bad arguments or unreadable bag/report folder, "
               "3 a bag without any of the project's topics",
    )
    ap.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                    help="rosbag2 folder or .mcap file")
    ap.add_argument("--out", type=Path, help="report folder (required with several bags)")
    ap.add_argument("--labels", help="comma-separated names of the runs (default: folder names)")
    ap.add_argument("--wheel-radius", type=float, metavar="M",
                    help=f"wheel radius R in m (default: Table 1, {EPWParams().R:g})")
    ap.add_argument("--params", type=Path, metavar="FILE",
                    help="YAML of Table 1 overrides (R, R_s, L_d, L_q, friction, masses)")
    ap.add_argument("--no-figures", action="store_true", help="metrics only")
    ap.add_argument("--run-figures", action="store_true",
                    help="with several bags, also draw each run's own figures")
    ap.add_argument("--buckets", type=int, default=2048,
                    help="time buckets kept per plotted series (default 2048)")
    prog = ap.add_mutually_exclusive_group()
    prog.add_argument("--progress", action="store_true", help="progress bar on stderr")
    prog.add_argument("--no-progress", action="store_true", help="never a progress bar")
    ap.add_argument("--quiet", action="store_true", help="no summary on stdout")
    return ap.parse_args(argv)


def _labels(args: argparse.Namespace) -> list[str]:
    if args.labels is None:
        names = [p.name if p.is_dir() else p.stem for p in args.bags]
        names = [n or str(p) for n, p in zip(names, args.bags)]
        if len(set(names)) != len(names):  # e.g. runA/bag and runB/bag
            names = [f"{i + 1}_{n}" for i, n in enumerate(names)]
        return names
    labels = [s.strip() for s in args.labels.split(",")]
    if len(labels) != len(args.bags) or not all(labels):
        raise UsageError(f"--labels {args.labels!r}: give one non-empty name per bag "
                         f"({len(args.bags)})")
    if len(set(labels)) != len(labels):
        raise UsageError(f"--labels {args.labels!r}: names must differ")
    return labels


def metrics_text(run: RunAnalysis) -> str:
    """The per-wheel table for the terminal (a run with samples)."""
    assert run.wheels is not None  # every run with samples has them
    lines = [format_table(run.wheels)]
    if run.energy:
        e = run.energy
        lines.append(f"{'energy in':<18} {format_value(e.get('input_J')):>29}  J "
                     "(ZOH voltage x trapezoid current)")
    if run.realtime:
        for topic, info in run.realtime["topics"].items():
            for name, value in info["counters"].items():
                lines.append(f"{(topic + ' ' + name):<33} {value:>14g}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        labels = _labels(args)
        if len(args.bags) > 1 and args.out is None:
            raise UsageError("several bags are compared into one folder: give --out DIR")
        integer("--buckets", args.buckets, lo=16, error=UsageError)
        params = EPWParams.from_yaml(args.params) if args.params else EPWParams()
        if args.wheel_radius is not None:
            positive("--wheel-radius", args.wheel_radius, unit="m", error=UsageError)
    except (UsageError, ParameterError) as exc:
        print(f"analyze.py: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    progress = args.progress or (not args.no_progress and sys.stderr.isatty())
    runs: list[RunAnalysis] = []
    status = EXIT_OK
    try:
        for bag, label in zip(args.bags, labels):
            run = analyze_bag(bag, params=params, wheel_radius=args.wheel_radius,
                                label=label, buckets=args.buckets, progress=progress)
            runs.append(run)
            if not run.has_project_topics:
                status = EXIT_NO_PROJECT_TOPICS
            if progress and run.samples and not args.no_figures and (
                    len(args.bags) == 1 or args.run_figures):
                print("drawing the figures ...", file=sys.stderr)
            if len(args.bags) == 1:
                out = args.out or default_out_dir(bag)
                write_report(run, out, figures=not args.no_figures)
            else:
                write_report(run, args.out / _safe(run.label),
                               figures=args.run_figures and not args.no_figures)
            if not args.quiet:
                print("\n".join(summary_lines(run)))
                if run.samples:
                    print(metrics_text(run))
                print()
        if len(runs) > 1:
            if progress and not args.no_figures:
                print("drawing the overlay figures ...", file=sys.stderr)
            write_comparison(runs, args.out, figures=not args.no_figures)
    except AnalysisError as exc:
        print(f"analyze.py: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if not args.quiet:
        where = args.out if len(runs) > 1 else (args.out or default_out_dir(args.bags[0]))
        what = "comparison.md" if len(runs) > 1 else "metrics.md"
        print(f"report: {where / what}")
    for run in runs:
        if not run.has_project_topics:
            print(f"analyze.py: {run.path}: {run.no_topics_reason}; nothing to analyse",
                  file=sys.stderr)
    return status


def _safe(label: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_.+" else "_" for ch in label) or "run"


if __name__ == "__main__":
    sys.exit(main())
