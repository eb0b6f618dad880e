#!/usr/bin/env python3
"""Benchmark a campaign: N paper-scenario runs with varied plant parameters, batched, beside
sequential single runs timed in the same invocation.

    benchmarks/bench_campaign.py [--runs N] [--sample K] [--workers W] [--spread F] [--seed S]

The runs are the paper scenario (FSMC, Ts = 1 ms, 11.5 s) with M, the Je scale, R_s, L_q and
φ_f each drawn uniformly within ±``spread`` (default 20 %) of Table 1 (numpy, seeded). Times
:func:`epw_sim.batch.run_batch` over all of them and :func:`epw_sim.batch.run_one` on K of
them spread over the set (sequential, in this process, half before the batch and half after)
and extrapolates that to N, and reports the largest difference of every metric between the
two on those K runs. Goal: N = 1000 in
under 60 s on 2 cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)
import numpy as np

from epw_core.errors import EpwError
from epw_sim.batch import RunMetrics, run_batch, run_one
from epw_sim.scenario import Scenario, load_scenario

VARIED = ("M", "inertia_scale", "R_s", "L_q", "phi_f")
GOAL_S = 60.0


class UsageError(EpwError):
    """A command-line value that cannot be used."""


def campaign(runs: int, spread: float, seed: int) -> list[Scenario]:
    """The paper scenario ``runs`` times, each varied parameter drawn uniformly in
    ``1 ± spread`` times its nominal value."""
    base = load_scenario()
    rng = np.random.default_rng(seed)
    f = rng.uniform(1.0 - spread, 1.0 + spread, (runs, len(VARIED)))
    p = base.params
    out = []
    for row in f:
        k = dict(zip(VARIED, (float(v) for v in row)))
        params = p.replace(M=p.M * k["M"], R_s=p.R_s * k["R_s"], L_q=p.L_q * k["L_q"],
                           phi_f=p.phi_f * k["phi_f"])
        out.append(dataclasses.replace(base, params=params,
                                       inertia_scale=base.inertia_scale * k["inertia_scale"]))
    return out


def max_differences(a: list[RunMetrics], b: list[RunMetrics]) -> dict[str, float]:
    """The largest |a - b| of every float metric (and of the final state) over the runs; a
    verdict or step count that differs anywhere gives inf."""
    out: dict[str, float] = {}
    for x, y in zip(a, b):
        for key, vx in x.as_dict().items():
            vy = y.as_dict()[key]
            if isinstance(vx, float) and isinstance(vy, float):
                d = abs(vx - vy)
            else:
                d = 0.0 if vx == vy else float("inf")
            out[key] = max(out.get(key, 0.0), d)
    return out


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1000, help="runs in the campaign (1000)")
    ap.add_argument("--sample", type=int, default=10,
                    help="runs timed one by one and compared (10)")
    ap.add_argument("--workers", type=int, default=None,
                    help="worker processes of the batch (default: one per CPU)")
    ap.add_argument("--spread", type=float, default=0.2, help="relative spread (0.2 = ±20 %%)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.runs < 1:
        raise UsageError(f"--runs {args.runs}: must be >= 1")
    if not 1 <= args.sample <= args.runs:
        raise UsageError(f"--sample {args.sample}: must be in [1, --runs = {args.runs}]")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be >= 1")
    if not 0.0 <= args.spread < 0.9:
        raise UsageError(f"--spread {args.spread}: must be in [0, 0.9)")
    return args


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except UsageError as exc:
        print(f"bench_campaign.py: error: {exc}", file=sys.stderr)
        return 2
    scns = campaign(args.runs, args.spread, args.seed)
    s0 = scns[0]
    print(f"{args.runs} runs of the paper scenario ({s0.controller.kind}, Ts = "
          f"{s0.ts * 1e3:g} ms, {s0.duration:g} s = {s0.n_steps + 1} samples, RK4 "
          f"x{s0.substeps}), {', '.join(VARIED)} uniform within ±{args.spread:.0%}, "
          f"seed {args.seed}")
    pick = sorted({round(i * (args.runs - 1) / max(args.sample - 1, 1))
                   for i in range(args.sample)})
    # the sequential runs bracket the batch (half before, half after), so a change of the
    # machine's load during the invocation hits both alike
    before, after = pick[0::2], pick[1::2]
    single: dict[int, RunMetrics] = {}
    t0 = time.perf_counter()
    single.update((i, run_one(scns[i])) for i in before)
    t_single = time.perf_counter() - t0
    t0 = time.perf_counter()
    batch = run_batch(scns, workers=args.workers)
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    single.update((i, run_one(scns[i])) for i in after)
    t_single += time.perf_counter() - t0
    t_one = t_single / len(pick)
    t_seq = t_one * args.runs
    diff = max_differences([batch[i] for i in pick], [single[i] for i in pick])
    unstable = sum(not m.stable for m in batch)
    print(f"batch       {t_batch:8.2f} s  ({t_batch / args.runs * 1e3:.1f} ms a run; "
          f"workers: {args.workers or 'one per CPU'})")
    print(f"sequential  {t_seq:8.2f} s  (run_one {t_one:.3f} s a run: {len(pick)} runs one "
          f"after the other, {len(before)} before the batch and {len(after)} after, times "
          f"{args.runs})")
    print(f"speed-up    x{t_seq / t_batch:.1f}")
    err = max(diff[k] for k in diff if k.startswith("max_abs_e") or k.startswith("rms"))
    print(f"batch - scalar on the {len(pick)} timed runs: max |Δ| position error {err:.3g} m, "
          f"peak |V| {diff['peak_abs_v']:.3g} V, TV(v_q) {diff['tv_vq']:.3g} V/s, final state "
          f"{max(v for k, v in diff.items() if k.startswith('final_')):.3g}; verdicts "
          f"{'equal' if diff['stable'] == 0 and diff['steps'] == 0 else 'DIFFER'}")
    worst = max(m.max_abs_e_m for m in batch)
    print(f"campaign: {args.runs - unstable} stable, {unstable} not; max |e| up to "
          f"{worst * 1e3:.4f} mm, peak |V| up to {max(m.peak_abs_v for m in batch):.1f} V")
    if args.runs == 1000:
        verdict = "met" if t_batch < GOAL_S else "NOT met"
        print(f"goal: 1000 runs in under {GOAL_S:g} s: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
