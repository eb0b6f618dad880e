"""Plausibility of the controller's inputs: what the plant cannot have measured, or the
reference node cannot have meant, is refused before it reaches the control law.

The bounds are the drive's own self-check bounds (``epw_plant.drive.DriveParams``): a forged
or corrupt message with an absurd value (1e300 A, a wheel 1e6 m away) must not turn into a
command.  Without a key (nodes started by hand) plausible forgeries pass: then nothing is
authenticated (``epw_msgs_py.auth``); with one a forgery is refused before this check."""

from __future__ import annotations

from typing import Any

from epw_plant.drive import DriveParams

DRIVE_STATE, WHEEL_STATES, CURRENT, REFERENCE = "drive_state", "wheel_states", "current", \
    "reference"
ACCEL_MAX = 100.0  # m/s^2: no wheelchair reference asks for 10 g


def implausible(kind: str, msg: Any, p: DriveParams, wheel_radius: float) -> str | None:
    """Why decoded input ``msg`` (the ``epw_msgs_py.codec`` decoder's tuple) cannot be, or
    None.  Positions are bounded by what ``speed_max`` allows since t = 0 (plus 1 m)."""
    R = wheel_radius
    t = msg[0] * 1e-9
    s_max = p.speed_max * t + 1.0
    if kind == DRIVE_STATE:  # (stamp, angles, speeds, i_d, i_q)
        return (_over("wheel angle", msg[1], s_max / R, "rad")
                or _over("wheel speed", msg[2], p.speed_max / R, "rad/s")
                or _over("current", (*msg[3], *msg[4]), p.current_max, "A"))
    if kind == WHEEL_STATES:
        return (_over("wheel angle", msg[1], s_max / R, "rad")
                or _over("wheel speed", msg[2], p.speed_max / R, "rad/s"))
    if kind == CURRENT:
        return _over("current", msg[1:3], p.current_max, "A")
    for point in (msg[2], msg[3]):
        pos, vel, acc = point
        why = (_over("reference angle", pos, s_max / R, "rad")
               or _over("reference speed", vel, p.speed_max / R, "rad/s")
               or _over("reference acceleration", acc, ACCEL_MAX / R, "rad/s^2"))
        if why:
            return why
    return None


def _over(what: str, values: Any, limit: float, unit: str) -> str | None:
    for v in values:
        if abs(v) > limit:
            return f"{what} {v!r} {unit}: must be within +-{limit:.6g} {unit}"
    return None
