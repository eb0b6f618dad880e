"""A tracking observer of each wheel's position, speed and acceleration, driven by the torque.

With an encoder the measured speed is Δcounts/Ts, quantised to one count a sample (3.2 mm/s
of rim with 2,500 lines ×4), and its difference over one sample, the differentiator's e'',
to 3.2 m/s². What reaches the law of that quantisation is what makes v_q jump from sample to
sample. The law's own model says where the acceleration comes from: integrating the non-salient
eq. (20) once,

    a S_r'' + b S_l'' + c S_r' = R P φ_f i_q,r − τ_r        (and the same with r, l swapped)

where τ (the slope's and every unmodelled torque, per wheel) changes slowly. So the
acceleration is the model's A⁻¹(R P φ_f i_q − c S') (A = [[a, b], [b, a]]), from the measured
q currents, plus a disturbance acceleration d = −A⁻¹τ. Per wheel the observer tracks
x = (S, S', d) with

    S(k+1) = S + Ts S' + Ts²/2 (ā + d),   S'(k+1) = S' + Ts (ā + d),   d(k+1) = d

(ā the model acceleration averaged over the sample, from the currents at both ends) and
corrects with the encoder position: x⁺ = x⁻ + L (S_meas − S⁻). The gains L place the three
eigenvalues of the error map (I − L H) F at exp(−λ Ts) (λ = ``observer_bandwidth``, rad/s):
the estimation error decays like a triple pole at −λ, whatever the inputs, since they are
known. The law then reads S' and S'' from the observer: the quantisation reaches them only
through L, that is filtered by the triple pole, while the acceleration's fast part comes
from the currents (their noise through R P φ_f / a, about 0.02 m/s² for 0.05 A).
"""

from __future__ import annotations

import math

import numpy as np

from epw_core.validate import positive


def observer_gains(bandwidth: float, ts: float) -> tuple[float, float, float]:
    """(l_S, l_S', l_d) (1, 1/s, 1/s²) placing the error map's three eigenvalues at
    exp(-``bandwidth`` ``ts``) (module doc)."""
    positive("observer bandwidth", bandwidth, unit="rad/s")
    positive("observer ts", ts, unit="s")
    p = math.exp(-bandwidth * ts)
    f = np.array([[1.0, ts, 0.5 * ts * ts], [0.0, 1.0, ts], [0.0, 0.0, 1.0]])
    h = f[0]  # H F: the predicted position's row
    # det(zI - (I - L H) F) = det(zI - F) (1 + h (zI - F)^-1 L) = (z - p)^3, at three z
    zs = (0.0, -1.0, 2.0)
    rows = [h @ np.linalg.inv(z * np.eye(3) - f) for z in zs]
    rhs = [((z - p) / (z - 1.0)) ** 3 - 1.0 for z in zs]
    gains = np.linalg.solve(np.array(rows), np.array(rhs))
    return float(gains[0]), float(gains[1]), float(gains[2])


class WheelObserver:
    """The observer of both wheels (right, left) for the law's nominal constants: ``a``, ``b``,
    ``c`` of eq. (20) and the torque constant ``kt`` = R P φ_f (module doc)."""

    def __init__(self, a: float, b: float, c: float, kt: float, bandwidth: float,
                 ts: float) -> None:
        det = a * a - b * b
        self._ia, self._ib = a / det, -b / det  # A⁻¹ = [[ia, ib], [ib, ia]]
        self._c, self._kt, self.ts = c, kt, ts
        self.gains = observer_gains(bandwidth, ts)
        # (S, S', d) per wheel and the last model acceleration; None before the first sample
        self.state: list[float] | None = None

    def model_accel(self, i_q: tuple[float, float], v: tuple[float, float]
                    ) -> tuple[float, float]:
        """A⁻¹(kt i_q − c S') (m/s²) at the q currents ``i_q`` (A) and rim speeds ``v`` (m/s)."""
        tr = self._kt * i_q[0] - self._c * v[0]
        tl = self._kt * i_q[1] - self._c * v[1]
        return (self._ia * tr + self._ib * tl, self._ib * tr + self._ia * tl)

    def update(self, s: tuple[float, float], v_meas: tuple[float, float],
               i_q: tuple[float, float], acc0: tuple[float, float]
               ) -> tuple[tuple[float, float], tuple[float, float]]:
        """One sample: from the measured rim positions ``s`` (m) and q currents ``i_q`` (A),
        the estimated rim speeds (m/s) and accelerations (m/s²). The first sample starts at
        ``s``, the measured speeds ``v_meas`` and the accelerations ``acc0`` (m/s²)."""
        x = self.state
        if x is None:
            am = self.model_accel(i_q, v_meas)
            d = (acc0[0] - am[0], acc0[1] - am[1])
            self.state = [s[0], v_meas[0], d[0], s[1], v_meas[1], d[1], am[0], am[1]]
            return v_meas, acc0
        ts = self.ts
        l1, l2, l3 = self.gains
        am = self.model_accel(i_q, (x[1], x[4]))
        out = []
        for w in (0, 1):
            pos, vel, dist = x[3 * w], x[3 * w + 1], x[3 * w + 2]
            acc = 0.5 * (x[6 + w] + am[w]) + dist
            pos_p = pos + ts * vel + 0.5 * ts * ts * acc
            vel_p = vel + ts * acc
            r = s[w] - pos_p
            out += [pos_p + l1 * r, vel_p + l2 * r, dist + l3 * r]
        self.state = [*out, am[0], am[1]]
        return (out[1], out[4]), (am[0] + out[2], am[1] + out[5])
