"""Stand-in for ``epw_sil.batch`` until that package is merged: the same interface
(``RunMetrics``, ``run_one``, ``run_batch``) over the scalar offline loop, one run after the
other.  The campaign imports ``epw_sil.batch`` when it exists and this module otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

from epw_sil.metrics import MetricsAccumulator
from epw_sil.offline import StepRecord, run
from epw_sil.scenario import Scenario


@dataclass(frozen=True)
class RunMetrics:
    """One run's figures, the worse wheel of each (m, V, A, V/s)."""

    max_abs_e_m: float
    rms_e_m: float
    final_e_m: float
    peak_abs_v: float
    peak_abs_iq: float
    tv_vq_per_s: float
    stable: bool  # the drive ran to the end (no safe stop)

    def as_dict(self) -> dict[str, float | bool]:
        return asdict(self)


def run_one(scn: Scenario) -> RunMetrics:
    """``scn`` through the offline loop, its metrics."""
    acc = MetricsAccumulator(window=max(1, round(0.005 / scn.ts)))
    R = scn.params.R

    def on_step(rec: StepRecord) -> None:
        o = rec.out
        acc.add(o.t, (o.wheel_angle[0] * R, o.wheel_angle[1] * R),
                (rec.ref0[0][0] * R, rec.ref0[0][1] * R),
                (o.wheel_speed[0] * R, o.wheel_speed[1] * R),
                (rec.ref0[1][0] * R, rec.ref0[1][1] * R),
                rec.applied.v_q, rec.applied.magnitude, o.i_d, o.i_q, o.cem)

    res = run(scn, on_step)
    s = acc.summary()
    w = list(s.values())

    def worst(key: str) -> float:
        return max(abs(x[key]) for x in w)

    fin = max((x["final_pos_error_m"] for x in w), key=abs)
    tv = worst("tv_v_q_per_s_Vps")
    return RunMetrics(worst("max_pos_error_m"), worst("rms_pos_error_m"), fin,
                      worst("peak_v_mag_V"), worst("peak_abs_i_q_A"),
                      tv if math.isfinite(tv) else 0.0,
                      res.drive.state.value == "running")


def run_batch(scns: Sequence[Scenario], workers: int | None = None) -> list[RunMetrics]:
    """``run_one`` of each (in this process; ``workers`` ignored)."""
    return [run_one(s) for s in scns]
