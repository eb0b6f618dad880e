"""``python -m epw_controller.ts_limit``: the predicted largest stable sample period per
controller, from the eigenvalues of the sampled loop linearised about the cruise
(:mod:`epw_controller.discrete`).

For each kind it scans Ts (default 0.5-5 ms by 0.1 ms) and prints the spectral radius ρ of
the discrete closed loop, the largest Ts below which every scanned Ts is stable (bisected to
0.01 ms) and the stable windows beyond it, for the plant as the SIL integrates it (RK4, the
scenario's sub-steps) and for the converged zero-order-hold plant.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from epw_controller.discrete import EXACT, SIMULATOR, Cruise, SampledLoop, largest_stable_ts
from epw_controller.smc import KINDS, ControllerParams
from epw_plant.params import EPWParams


def windows(scan: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The scanned Ts ranges (s) where ρ < 1."""
    out: list[tuple[float, float]] = []
    for ts, rho in scan:
        if rho < 1.0:
            if out and abs(out[-1][1] - ts) < 1.5e-4:
                out[-1] = (out[-1][0], ts)
            else:
                out.append((ts, ts))
    return out


def scan_all(kind: str, substeps: int, grade: float, lo: float, hi: float, step: float,
             delay: int = 0, **ctl: float) -> tuple[float | None, list[tuple[float, float]]]:
    """(largest stable Ts from ``lo``, the whole scan [(Ts, ρ)]) of one controller."""
    p = EPWParams()
    params = ControllerParams(kind=kind, delay_compensation=delay, **ctl)  # type: ignore[arg-type]

    def make(ts: float) -> SampledLoop:
        return SampledLoop(p, p, params, ts, Cruise(2.3, grade), delay=delay, substeps=substeps)

    first, _ = largest_stable_ts(make, lo, hi, step=step)
    scan = []
    for ts in np.arange(lo, hi + step / 2, step):
        try:
            rho = make(float(ts)).spectral_radius()
        except RuntimeError:
            rho = float("inf")
        scan.append((float(ts), rho))
    return first, scan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    ap.add_argument("--grade", type=float, default=0.1, help="tan ψ at the cruise (0.1)")
    ap.add_argument("--lo", type=float, default=0.0005, help="first Ts (s)")
    ap.add_argument("--hi", type=float, default=0.005, help="last Ts (s)")
    ap.add_argument("--step", type=float, default=0.0001, help="scan step (s)")
    ap.add_argument("--rho", action="store_true", help="print ρ at every scanned Ts")
    a = ap.parse_args(argv)
    print(f"cruise 2.3 m/s, grade {a.grade:g}, nominal plant; ρ = spectral radius of the "
          "sampled loop; stable windows in ms")
    for kind in a.kinds:
        for name, sub in (("simulator RK4", SIMULATOR), ("converged ZOH", EXACT)):
            first, scan = scan_all(kind, sub, a.grade, a.lo, a.hi, a.step)
            lim = "none" if first is None else f"{first * 1e3:.2f} ms"
            win = ", ".join(f"{w0 * 1e3:.1f}-{w1 * 1e3:.1f}" for w0, w1 in windows(scan))
            print(f"{kind:6s} {name} ({sub:2d} sub-steps): largest stable Ts {lim}; "
                  f"stable at {win}")
            if a.rho:
                print("   " + " ".join(f"{ts * 1e3:.1f}:{r:.3f}" for ts, r in scan))
    return 0


if __name__ == "__main__":
    sys.exit(main())
