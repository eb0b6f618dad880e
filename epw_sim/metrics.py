"""Run metrics, accumulated sample by sample in bounded memory (offline runs and bags alike).

Per wheel (right, left): max and RMS position and velocity tracking error, final position and
its error, peak |V|, peak |i_d|, peak |i_q|, peak |Cem|, and two chattering measures of v_q:
its total variation per second (Σ|Δv_q| / duration, V/s) and the RMS of v_q minus its
``window``-long trailing moving average (V).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

WHEELS = ("right", "left")


@dataclass
class _Wheel:
    max_e: float = 0.0
    sum_e2: float = 0.0
    max_ev: float = 0.0
    sum_ev2: float = 0.0
    final_pos: float = math.nan
    final_ref: float = math.nan
    peak_v: float = 0.0
    peak_id: float = 0.0
    peak_iq: float = 0.0
    peak_cem: float = 0.0
    tv_vq: float = 0.0
    last_vq: float | None = None
    ma_buf: deque[float] = field(default_factory=deque)
    ma_sum: float = 0.0
    sum_dev2: float = 0.0
    n_dev: int = 0


class MetricsAccumulator:
    """Feed ``add`` once per sample, then read ``summary()``.

    ``window`` is the moving-average length in samples (5 ms at Ts = 1 ms → 5).
    """

    def __init__(self, window: int = 5) -> None:
        self.window = max(1, int(window))
        self.w = [_Wheel(), _Wheel()]
        self.n = 0
        self.t_first = math.nan
        self.t_last = math.nan

    def add(
        self,
        t: float,
        pos: tuple[float, float],
        ref_pos: tuple[float, float],
        vel: tuple[float, float],
        ref_vel: tuple[float, float],
        v_q: tuple[float, float],
        v_mag: tuple[float, float],
        i_d: tuple[float, float],
        i_q: tuple[float, float],
        cem: tuple[float, float],
    ) -> None:
        """One sample; positions m, velocities m/s, voltages V, currents A, torque N*m."""
        if self.n == 0:
            self.t_first = t
        self.t_last = t
        self.n += 1
        for i, w in enumerate(self.w):
            e = abs(pos[i] - ref_pos[i])
            ev = abs(vel[i] - ref_vel[i])
            w.max_e = max(w.max_e, e)
            w.sum_e2 += e * e
            w.max_ev = max(w.max_ev, ev)
            w.sum_ev2 += ev * ev
            w.final_pos = pos[i]
            w.final_ref = ref_pos[i]
            w.peak_v = max(w.peak_v, abs(v_mag[i]))
            w.peak_id = max(w.peak_id, abs(i_d[i]))
            w.peak_iq = max(w.peak_iq, abs(i_q[i]))
            w.peak_cem = max(w.peak_cem, abs(cem[i]))
            vq = v_q[i]
            if w.last_vq is not None:
                w.tv_vq += abs(vq - w.last_vq)
            w.last_vq = vq
            w.ma_buf.append(vq)
            w.ma_sum += vq
            if len(w.ma_buf) > self.window:
                w.ma_sum -= w.ma_buf.popleft()
            if len(w.ma_buf) == self.window:
                dev = vq - w.ma_sum / self.window
                w.sum_dev2 += dev * dev
                w.n_dev += 1

    @property
    def duration(self) -> float:
        """Time covered by the samples (s)."""
        return self.t_last - self.t_first if self.n > 1 else 0.0

    def summary(self) -> dict[str, dict[str, float]]:
        """Metrics per wheel, keyed ``right`` / ``left``."""
        out: dict[str, dict[str, float]] = {}
        dur = self.duration
        for name, w in zip(WHEELS, self.w):
            n = max(self.n, 1)
            out[name] = {
                "max_pos_error_m": w.max_e,
                "rms_pos_error_m": math.sqrt(w.sum_e2 / n),
                "max_vel_error_mps": w.max_ev,
                "rms_vel_error_mps": math.sqrt(w.sum_ev2 / n),
                "final_pos_m": w.final_pos,
                "final_pos_error_m": w.final_pos - w.final_ref,
                "peak_v_mag_V": w.peak_v,
                "peak_abs_i_d_A": w.peak_id,
                "peak_abs_i_q_A": w.peak_iq,
                "peak_abs_cem_Nm": w.peak_cem,
                "tv_v_q_per_s_Vps": w.tv_vq / dur if dur > 0 else math.nan,
                "rms_v_q_minus_ma_V": math.sqrt(w.sum_dev2 / w.n_dev) if w.n_dev else math.nan,
            }
        return out


ROWS = (
    ("max |S - S_ref|", "max_pos_error_m", 1e3, "mm"),
    ("RMS  S - S_ref", "rms_pos_error_m", 1e3, "mm"),
    ("max |v - v_ref|", "max_vel_error_mps", 1e3, "mm/s"),
    ("final S", "final_pos_m", 1.0, "m"),
    ("final S - S_ref", "final_pos_error_m", 1e3, "mm"),
    ("peak |V|", "peak_v_mag_V", 1.0, "V"),
    ("peak |Id|", "peak_abs_i_d_A", 1.0, "A"),
    ("peak |Iq|", "peak_abs_i_q_A", 1.0, "A"),
    ("peak |Cem|", "peak_abs_cem_Nm", 1.0, "N*m"),
    ("TV(Vq) per s", "tv_v_q_per_s_Vps", 1.0, "V/s"),
    ("RMS Vq - MA5ms", "rms_v_q_minus_ma_V", 1.0, "V"),
)


def format_table(
    summary: dict[str, dict[str, float | None]], extra: Sequence[tuple[str, str]] = ()
) -> str:
    """A fixed-width text table of ``summary`` (+ ``extra`` (label, value) rows); a metric
    that is None (its topic missing from a bag) reads ``n/a``."""
    lines = [f"{'metric':<18} {'right':>14} {'left':>14}  unit", "-" * 56]
    for label, key, scale, unit in ROWS:
        r, lft = (("n/a" if v is None else f"{v * scale:.6g}")
                  for v in (summary["right"][key], summary["left"][key]))
        lines.append(f"{label:<18} {r:>14} {lft:>14}  {unit}")
    for label, value in extra:
        lines.append(f"{label:<18} {value:>29}")
    return "\n".join(lines)
