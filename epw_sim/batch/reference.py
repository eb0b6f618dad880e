"""The reference samples of many runs that share a centre profile but not their steering.

:class:`~epw_trajectory.differential.ReferenceGenerator` over U lanes at once: the centre
profile is sampled once a time (shared), the steering shaper propagates each lane with its
own exact transition (the scalar shaper's own matrices, through its own ``_propagate``), and
the electronic differential's two formulas that call ``math`` have twins here:
:func:`yaw_rates` (``differential.yaw_rate``) and :func:`shaper_command`
(``SteeringShaper.command`` without its finiteness check: the commands come from finite
profiles). ``tests/test_batch.py`` holds every term equal to the scalar generator's.
Used from ``engine.VECTOR_REFS`` distinct steerings on (one scalar generator costs about a
seventh of a run; this one barely more for all of them). ``np.tan`` may round the last bit
unlike ``math.tan``: such runs agree with the scalar loop to about 1e-13, not to the bit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from epw_sim.batch import vector
from epw_sim.scenario import Scenario
from epw_trajectory.differential import reference_angles
from epw_trajectory.steering import SteeringShaper


def yaw_rates(v: float, a: float, delta: np.ndarray, delta_rate: np.ndarray,
              l: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """``differential.yaw_rate`` of U lanes: (ω, ω') at centre speed ``v`` and acceleration
    ``a``, steering ``delta`` and its rate (np.tan for math.tan)."""
    tan_d = np.tan(delta)
    sec2 = 1.0 + tan_d * tan_d
    return v * tan_d / l, (a * tan_d + v * sec2 * delta_rate) / l


def shaper_command(u: np.ndarray, delta_cmd: np.ndarray, dmax: np.ndarray | float,
                   step: np.ndarray | float) -> np.ndarray:
    """``SteeringShaper.command`` of U lanes: the held command after ``delta_cmd`` (rad),
    clipped to ±``dmax`` and rate limited by ``step`` = rate_max ts."""
    target = np.minimum(np.maximum(delta_cmd, -dmax), dmax)
    return u + np.minimum(np.maximum(target - u, -step), step)


def _col(values: Sequence[float]) -> np.ndarray | float:
    v0 = values[0]
    return v0 if all(v == v0 for v in values) else np.array(values, dtype=float)


def tabulate(scns: Sequence[Scenario]) -> np.ndarray:
    """The table ``(n + 1, 8, U)`` of :func:`epw_sim.batch.engine._references` for U runs
    with one centre profile, sample grid and wheel radius (ref0's positions, speeds,
    accelerations, ref1's accelerations, in wheel angles), as ``offline.run`` computes them."""
    s0 = scns[0]
    profile = s0.trajectory
    ts, n = s0.ts, s0.n_steps
    gens = [s.trajectory_config.build() for s in scns]
    shapers = [g.shaper for g in gens]
    full = [np.array(c) for c in zip(*(sh._full for sh in shapers))]
    half = [np.array(c) for c in zip(*(sh._half for sh in shapers))]
    dmax = _col([sh.p.delta_max for sh in shapers])
    step = _col([sh.p.rate_max * sh.ts for sh in shapers])
    h = _col([g.half_track for g in gens])
    length = _col([g.length for g in gens])
    R = s0.trajectory_config.params.R
    steer = vector.Profiles([s.steering for s in scns])
    U = len(scns)
    delta = np.zeros(U)
    rate = np.zeros(U)
    u = np.zeros(U)
    theta = np.zeros(U)

    def sample(t: float, theta: np.ndarray, d: np.ndarray, r: np.ndarray
               ) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        s, v, a, _ = profile.sample(t)
        w, dw = yaw_rates(v, a, d, r, length)
        return (s + h * theta, s - h * theta, v + h * w, v - h * w, a + h * dw, a - h * dw), w

    cur, w_now = sample(0.0, theta, delta, rate)
    tab = np.empty((n + 1, 8, U))
    for k in range(n + 1):
        t0 = k * ts
        t1 = (k + 1) * ts
        u = shaper_command(u, steer(t0), dmax, step)  # as offline.run: command at k ts
        w0 = w_now
        d_mid, r_mid = SteeringShaper._propagate(half, delta, rate, u)
        w_mid = sample(t0 + 0.5 * ts, theta, d_mid, r_mid)[1]
        delta, rate = SteeringShaper._propagate(full, delta, rate, u)
        s, v, a, _ = profile.sample(t1)
        w1, dw1 = yaw_rates(v, a, delta, rate, length)
        theta = theta + ts / 6.0 * (w0 + 4.0 * w_mid + w1)
        w_now = w1
        nxt = (s + h * theta, s - h * theta, v + h * w1, v - h * w1, a + h * dw1, a - h * dw1)
        p0, v0, a0 = reference_angles(_ref(cur), R)
        a1 = reference_angles(_ref(nxt), R)[2]
        tab[k] = (p0[0], p0[1], v0[0], v0[1], a0[0], a0[1], a1[0], a1[1])
        cur = nxt
    return tab


class _Ref:
    """The fields of a WheelReference that ``reference_angles`` reads."""

    __slots__ = ("position", "velocity", "acceleration")

    def __init__(self, c: tuple[np.ndarray, ...]) -> None:
        self.position = (c[0], c[1])
        self.velocity = (c[2], c[3])
        self.acceleration = (c[4], c[5])


def _ref(c: tuple[np.ndarray, ...]) -> _Ref:
    return _Ref(c)
