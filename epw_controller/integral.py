"""Integral action on the sliding surface with anti-windup (the ``ifsmc`` kind).

The FSMC's robust term U_c(σ) is a finite gain K = 1.5 u_max/σ_max around σ = 0 that
saturates at 5/6 u_max (5 V with the defaults). A constant voltage error ΔV of the law's
model (a φ_f error is ΔV = P Ω Δφ_f, about 1.1 V per per cent at cruise) leaves a steady
σ = ΔV/K, and beyond 5 V none at all. ``ifsmc`` adds the integral voltage

    u_I(k+1) = clip(u_I(k) - K_i Ts σ_k · gate_k, -u_I,max, u_I,max),  v_q += u_I(k)

(forward Euler: the command at t_k holds u_I(k), built from σ up to t_{k-1}). In steady
state σ = 0 whatever the constant ΔV (|ΔV| ≤ u_I,max), so the error dynamics
e'' + 2k e' + k² e = σ bring e to zero. The state is kept in volts, so retuning K_i does
not kick the command.

Anti-windup at the inverter limit: ``gate`` is 0 while the command's |v_dq| exceeds
``v_max`` (the inverter's limit, 150 V) and the increment -K_i Ts σ has the sign of v_q
(it would deepen the saturation): the integral then holds instead of winding up, and starts
to unwind the first sample σ turns. The clip bounds it besides (a disturbance beyond
u_I,max is beyond what the law may assume). |v_dq|² is compared with v_max² (plain
arithmetic: the batched twin gives the same bits, ``epw_sim.batch.vector.integral_step``).
"""

from __future__ import annotations


def integral_step(u: float, sigma: float, v_d: float, v_q: float, k_i: float, ts: float,
                  limit: float, v_max: float) -> float:
    """u_I (V) of the next sample from ``u`` (V), the surface ``sigma`` (m/s²) and the
    command (``v_d``, ``v_q``, V) that holds ``u``; gain ``k_i`` (V/(m/s²)/s), period
    ``ts`` (s), bound ``limit`` (V), inverter limit ``v_max`` (V)."""
    if sigma * v_q < 0.0 and v_d * v_d + v_q * v_q > v_max * v_max:
        return u  # saturated and the increment would deepen it: hold
    u = u - k_i * ts * sigma
    return min(max(u, -limit), limit)
