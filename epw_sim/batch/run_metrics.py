"""One run's metrics as a table row, and the scalar reference that computes them.

:func:`run_one` is the project's scalar core (:func:`epw_sim.offline.run`) with the metrics of
:class:`epw_sim.metrics.MetricsAccumulator`, fed as ``epw-simulate`` feeds them, plus the
verdicts a campaign needs:

* **unstable** — the plant state at a sample fails the drive's self-check
  (:func:`epw_plant.drive.check_state`: not finite, |wheel speed| > 20 m/s, |i| > 200 A). As in
  the plant node, the run ends there: the metrics cover the samples before it and stay finite.
* **drive fault** — a command the drive refuses (:func:`epw_plant.drive.check_command`: not
  finite, or |v_dq| > v_fault = 300 V): the drive enters its safe stop (short circuit, then the
  parking brake) and the run goes on in it, as ``epw-simulate`` shows it.

A run is ``stable`` when neither happens.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from epw_core.errors import EpwError
from epw_plant.drive import DriveParams, check_command, check_state
from epw_plant.model import STATE_NAMES
from epw_plant.plant import PlantOutput
from epw_sim.metrics import MetricsAccumulator
from epw_sim.offline import StepRecord, run
from epw_sim.scenario import Scenario


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of one run (SI; per wheel: right, left)."""

    max_abs_e_right_m: float  # max |S - S_ref| of the right wheel (m at the rim)
    max_abs_e_left_m: float
    max_abs_e_m: float  # the larger of the two
    rms_e_m: float  # the larger of the two wheels' RMS of S - S_ref (m)
    peak_abs_v: float  # max |v_dq| applied, both motors (V)
    tv_vq: float  # the larger motor's total variation of applied v_q per second, Σ|Δv_q|/T (V/s)
    stable: bool  # no state fault and no drive fault
    unstable_t: float | None  # s: first sample whose state failed the self-check (run ends)
    fault_t: float | None  # s: first command the drive refused (safe stop from there on)
    steps: int  # samples evaluated (n_steps + 1 for a complete run)
    final_state: tuple[float, ...]  # the 8 model states at the last evaluated sample

    def as_dict(self) -> dict[str, float | int | bool | None]:
        """A table row: plain floats, ints, bools; a time that did not happen is None."""
        row: dict[str, float | int | bool | None] = {
            "max_abs_e_right_m": float(self.max_abs_e_right_m),
            "max_abs_e_left_m": float(self.max_abs_e_left_m),
            "max_abs_e_m": float(self.max_abs_e_m),
            "rms_e_m": float(self.rms_e_m),
            "peak_abs_v": float(self.peak_abs_v),
            "tv_vq": float(self.tv_vq),
            "stable": bool(self.stable),
            "unstable_t": None if self.unstable_t is None else float(self.unstable_t),
            "fault_t": None if self.fault_t is None else float(self.fault_t),
            "steps": int(self.steps),
        }
        for name, v in zip(STATE_NAMES, self.final_state):
            row[f"final_{name}"] = float(v)
        return row


def metrics_window(ts: float) -> int:
    """The moving-average window of ``epw-simulate``'s metrics (5 ms) in samples."""
    return max(1, round(0.005 / ts))


def from_accumulator(acc: MetricsAccumulator, unstable_t: float | None, fault_t: float | None,
                     final_state: tuple[float, ...]) -> RunMetrics:
    """The row of a run whose samples ``acc`` accumulated."""
    s = acc.summary()
    r, lft = s["right"], s["left"]
    dur = acc.duration
    tv = [w.tv_vq / dur if dur > 0 else 0.0 for w in acc.w]  # one sample: no variation
    return RunMetrics(
        max_abs_e_right_m=r["max_pos_error_m"], max_abs_e_left_m=lft["max_pos_error_m"],
        max_abs_e_m=max(r["max_pos_error_m"], lft["max_pos_error_m"]),
        rms_e_m=max(r["rms_pos_error_m"], lft["rms_pos_error_m"]),
        peak_abs_v=max(r["peak_v_mag_V"], lft["peak_v_mag_V"]),
        tv_vq=max(tv),
        stable=unstable_t is None and fault_t is None,
        unstable_t=unstable_t, fault_t=fault_t, steps=acc.n, final_state=final_state,
    )


class _StateFaultError(EpwError):
    """Raised from the step callback to end a run at a state the drive's self-check refuses
    (caught before the ValueError clause: it never leaves :func:`run_one`)."""


def _truth(rec: StepRecord) -> PlantOutput:
    """The plant's exact output of a record (``truth`` where the plant has sensors, whose
    readings ``out`` then holds), as ``epw-simulate``'s metrics read it."""
    return getattr(rec, "truth", rec.out)


def _state(o: PlantOutput, R: float) -> list[float]:
    """The 8 model states of an output (positions and speeds back from wheel angles)."""
    return [o.wheel_angle[0] * R, o.wheel_speed[0] * R, o.wheel_angle[1] * R,
            o.wheel_speed[1] * R, o.i_d[0], o.i_d[1], o.i_q[0], o.i_q[1]]


def run_one(scn: Scenario) -> RunMetrics:
    """The metrics of ``scn`` run by the scalar core (the reference of :func:`run_batch`)."""
    acc = MetricsAccumulator(window=metrics_window(scn.ts))
    R = scn.params.R
    dp = DriveParams(v_limit=scn.v_bus_limit)  # what offline.run's supervisor uses
    seen: dict[str, object] = {"fault_t": None, "last": None, "state": (0.0,) * 8}

    def on_step(rec: StepRecord) -> None:
        o = _truth(rec)
        x = _state(o, R)
        if rec.k > 0 and check_state(x, dp) is not None:
            raise _StateFaultError
        if seen["fault_t"] is None:
            for side in (0, 1):
                if check_command(rec.cmd.v_d[side], rec.cmd.v_q[side], dp, "").fault:
                    seen["fault_t"] = o.t
                    break
        acc.add(o.t, (o.wheel_angle[0] * R, o.wheel_angle[1] * R),
                (rec.ref0[0][0] * R, rec.ref0[0][1] * R),
                (o.wheel_speed[0] * R, o.wheel_speed[1] * R),
                (rec.ref0[1][0] * R, rec.ref0[1][1] * R),
                rec.applied.v_q, rec.applied.magnitude, o.i_d, o.i_q, o.cem)
        seen["last"] = rec.k
        seen["state"] = tuple(x)

    unstable_t: float | None = None
    try:
        run(scn, on_step)
    except _StateFaultError:
        unstable_t = (int(seen["last"]) + 1) * scn.ts  # type: ignore[call-overload]
    except (ArithmeticError, ValueError) as exc:
        # a diverged state that broke the arithmetic within one sample (math.cos(inf) in the
        # pose, an overflow); anything else, a bad scenario above all, is the caller's
        last = seen["last"]
        if last is None or (type(exc) is ValueError and "math domain" not in str(exc)):
            raise
        unstable_t = (int(last) + 1) * scn.ts  # type: ignore[call-overload]
    fault_t = seen["fault_t"]
    assert fault_t is None or isinstance(fault_t, float)
    final = seen["state"]
    assert isinstance(final, tuple)
    if not all(math.isfinite(v) for v in final):  # cannot happen: checked before it is kept
        raise AssertionError("non-finite state kept")
    return from_accumulator(acc, unstable_t, fault_t, final)
