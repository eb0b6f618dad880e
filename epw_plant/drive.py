"""The drive's safety layer: command watchdog, safe state, parking brake, plant self-check.

Pure logic (no middleware), in samples of the plant's period ``ts``; the plant node feeds it
commands and the measured state, and applies what :meth:`DriveSupervisor.actuate` returns.

**Safe state: active short circuit (ASC).** On a fault the inverter closes all three low-side
switches: v_d = v_q = 0. The magnets' back-EMF then drives a current through R_s that brakes
the motor in proportion to its speed (from 2.3 m/s on the 10 % grade the chair is at rest about
1.2 s later), the DC link gets no uncontrolled regenerated energy, and no healthy controller is
needed. The alternative, zero torque (pulse inhibit / STO), would let the chair roll freely
down a slope until the brake engages; at high speed its diode-rectified back-EMF can also
overcharge the DC link. ASC alone does not hold the chair: on a grade it creeps back (here 0.13
m/s on 10 %), hence the **parking brake**: a spring-applied electromagnetic brake on each wheel
(modelled as a saturated spring-damper lock, :class:`BrakeParams`), commanded on once both
wheels are below ``engage_speed`` (or ``engage_after`` s into the safe stop at the latest),
acting ``delay`` s later, and never released except by an explicit :meth:`release`.

The sequence follows IEC 61800-5-2's SS1 (stop, then hold) and ISO 7176-14's demand that an
electric wheelchair stops and stays stopped when its control signal is lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

from epw_core.scenario_file import paper_default
from epw_core.validate import number, positive
from epw_plant.params import EPWParams, ParameterError

_TABLE1 = EPWParams()  # the brake is rated from Table 1 (its one source)

# The inverter: |v_dq| <= V_dc / sqrt(2) in the power-invariant d-q frame (SVPWM, linear
# range: phase peak V_dc / sqrt(3), times sqrt(3/2)); a 212 V DC link gives 150 V, 25 % above
# the motor's rated 120 V (Table 1 V_n), and above the paper scenario's peak (120.3 V, SMC).
DEFAULT_V_LIMIT: float = paper_default("plant", "v_bus_limit")
"""Inverter voltage limit |v_dq| per motor (V), on by default: the paper scenario's
``plant.v_bus_limit``, its one source."""


class DriveState(str, Enum):
    """What the drive does: track commands, stop safely (ASC), or hold (ASC + brake)."""

    RUNNING = "running"
    SAFE_STOP = "safe_stop"
    HELD = "held"


@dataclass(frozen=True)
class BrakeParams:
    """The parking brake of each wheel (a lock spring-damper saturated at the holding force).

    ``torque``: holding torque at the wheel, N*m; the default equals the motor's rated torque
    Cem_n (1.27 N*m) at the motor shaft through the gear (1.27 / 0.03 = 42.3 N*m), 2.4 times
    what the 10 % grade asks of each wheel (17.4 N*m): it holds the chair up to a 24 % grade.
    ``stiffness`` (N/m) and ``damping`` (N*s/m) of the lock at the rim: static deflection
    under the 10 % load 10 µm, lock mode about 40 Hz (well inside RK4's range at 0.5 ms).
    """

    torque: float = _TABLE1.Cem_n / _TABLE1.gear_ratio
    engage_speed: float = 0.1  # m/s: both wheels slower than this -> brake on
    engage_after: float = 2.0  # s into a safe stop: brake on whatever the speed
    delay: float = 0.03  # s from command to holding (armature drop-out)
    stiffness: float = 1.0e7  # N/m
    damping: float = 5.0e4  # N*s/m

    def __post_init__(self) -> None:
        for name, unit in (("torque", "N*m"), ("engage_speed", "m/s"), ("engage_after", "s"),
                           ("stiffness", "N/m"), ("damping", "N*s/m")):
            positive(f"brake.{name}", getattr(self, name), unit=unit, error=ParameterError)
        number("brake.delay", self.delay, lo=0.0, hi=10.0, hi_open=True, unit="s",
               error=ParameterError)


@dataclass(frozen=True)
class DriveParams:
    """Watchdog, limits and self-check bounds of the drive."""

    command_timeout: float = 0.3  # s without a valid command -> safe stop (README: why)
    v_limit: float | None = DEFAULT_V_LIMIT  # V: the inverter clamps above (None = off)
    v_fault: float = 2 * DEFAULT_V_LIMIT  # V: commands above are a controller fault
    speed_max: float = 20.0  # m/s: a wheel faster than this is physically impossible
    current_max: float = 200.0  # A: a d-q current beyond this is impossible at 150 V
    brake: BrakeParams = field(default_factory=BrakeParams)

    def __post_init__(self) -> None:
        for name, unit in (("command_timeout", "s"), ("v_fault", "V"), ("speed_max", "m/s"),
                           ("current_max", "A")):
            positive(name, getattr(self, name), unit=unit, error=ParameterError)
        if self.v_limit is not None:
            positive("v_limit", self.v_limit, unit="V", error=ParameterError)
            number("v_fault", self.v_fault, lo=self.v_limit, unit="V (v_limit)",
                   error=ParameterError)


class Actuation(NamedTuple):
    """What the inverter and the brake do over the coming period."""

    v_d: tuple[float, float]  # V (right, left)
    v_q: tuple[float, float]
    braking: bool  # the parking brakes hold: integrate with ParkingBrake.force
    state: DriveState


class ParkingBrake:
    """Two spring-applied brakes: off, commanded (engaging after ``delay``) or holding.

    Holding, each wheel sees ``F = -sat(k (S - S_a) + c S', F_max)`` with an anchor ``S_a``
    set where the brake grips; when the spring is stretched beyond ``F_max / k`` the wheel
    slips and the anchor follows (:meth:`slip`).  ``force`` is what the integrator evaluates
    at every stage; the audit counts its power as brake dissipation.
    """

    def __init__(self, p: BrakeParams, wheel_radius: float) -> None:
        self.p = p
        self.f_max = p.torque / wheel_radius
        self.k = p.stiffness
        self.c = p.damping
        self.commanded_at: float | None = None  # s
        self.anchor: tuple[float, float] | None = None  # (S_r, S_l) where it grips, m

    @property
    def holding(self) -> bool:
        return self.anchor is not None

    def command(self, t: float) -> None:
        """Command the brake on at time ``t`` (s); it grips ``delay`` later."""
        if self.commanded_at is None:
            self.commanded_at = t

    def update(self, t: float, s: tuple[float, float]) -> None:
        """At a sample boundary: grip once the delay has passed; let a slipping wheel's
        anchor follow."""
        if self.commanded_at is None:
            return
        if self.anchor is None:
            if t >= self.commanded_at + self.p.delay - 1e-12:
                self.anchor = s
            return
        lim = self.f_max / self.k
        self.anchor = tuple(  # type: ignore[assignment]
            si - max(-lim, min(lim, si - ai)) for si, ai in zip(s, self.anchor))

    def release(self) -> None:
        self.commanded_at = None
        self.anchor = None

    def force(self, s_r: float, v_r: float, s_l: float, v_l: float) -> tuple[float, float]:
        """Brake forces on the wheels (N, opposing the motion), (0, 0) when not holding."""
        a = self.anchor
        if a is None:
            return 0.0, 0.0
        k, c, fm = self.k, self.c, self.f_max
        fr = -(k * (s_r - a[0]) + c * v_r)
        fl = -(k * (s_l - a[1]) + c * v_l)
        return max(-fm, min(fm, fr)), max(-fm, min(fm, fl))


class StateFault(NamedTuple):
    """A plant state that cannot be: the variable, its value and the bound."""

    variable: str
    value: float
    rule: str

    def __str__(self) -> str:
        return f"plant state {self.variable}={self.value!r}: {self.rule}"


_STATE_NAMES = ("S_r", "dS_r", "S_l", "dS_l", "i_d_r", "i_d_l", "i_q_r", "i_q_l")


def check_state(x: list[float], p: DriveParams) -> StateFault | None:
    """None if the 8 model states are finite and physically possible, else the first that
    is not."""
    for i, v in enumerate(x):
        name = _STATE_NAMES[i]
        if not math.isfinite(v):
            return StateFault(name, v, "must be finite")
        if i in (1, 3) and abs(v) > p.speed_max:
            return StateFault(name, v, f"|speed| must be <= {p.speed_max:g} m/s")
        if i >= 4 and abs(v) > p.current_max:
            return StateFault(name, v, f"|current| must be <= {p.current_max:g} A")
    return None


class CommandCheck(NamedTuple):
    """A command's verdict: beyond the inverter's limit (the inverter clamps it), or why it
    is a fault."""

    clamped: bool
    fault: str | None


def check_command(v_d: float, v_q: float, p: DriveParams, side: str) -> CommandCheck:
    """Non-finite or ``|v_dq|`` beyond ``v_fault``: a fault; beyond ``v_limit``: clamped."""
    if not (math.isfinite(v_d) and math.isfinite(v_q)):
        return CommandCheck(False, f"{side} command v_d={v_d!r}, v_q={v_q!r} V: must be "
                            "finite")
    mag = math.hypot(v_d, v_q)
    if mag > p.v_fault:
        return CommandCheck(False, f"{side} command |V|={mag:.6g} V: must be <= "
                            f"{p.v_fault:g} V (the inverter gives {p.v_limit or 0:g} V)")
    return CommandCheck(p.v_limit is not None and mag > p.v_limit, None)


@dataclass
class Counters:
    """What the drive counted since the start (for /diagnostics and the log)."""

    applied: int = 0  # samples run on fresh commands
    missed: int = 0  # samples run on the held command (none arrived in time)
    clamped: int = 0  # command messages clamped to v_limit
    invalid: int = 0  # command messages that were a fault (NaN, beyond v_fault)
    refused: int = 0  # command messages not from the commander (bad or missing tag)
    malformed: int = 0  # command messages that broke the contract
    stale: int = 0  # command messages for a past sample
    late: int = 0  # command messages after their deadline (real time)
    future: int = 0  # command messages for a sample not reached yet
    duplicate: int = 0  # a second valid command for a sample


class DriveSupervisor:
    """Decides, sample by sample, what the inverter applies and when the brake acts.

    ``command(k, side, v_d, v_q)`` offers a validated, authenticated command for sample k;
    ``actuate(k, speeds)`` gives the actuation over [t_k, t_k+1]; ``fault(k, why)`` enters the
    safe stop from outside (liveness timeout, plant self-check, operator stop); ``release``
    is the only way back to running.
    """

    def __init__(self, p: DriveParams, ts: float, wheel_radius: float) -> None:
        self.p = p
        self.ts = ts
        self.timeout_samples = max(1, round(p.command_timeout / ts))
        self.brake = ParkingBrake(p.brake, wheel_radius)
        self.state = DriveState.RUNNING
        self.fault_reason = ""
        self.fault_k: int | None = None
        self.n = Counters()
        self._cmd: list[tuple[float, float] | None] = [None, None]
        self._held = ((0.0, 0.0), (0.0, 0.0))  # (v_d, v_q) pairs last applied
        self._last_valid_k = 0
        self._last_valid_t = 0.0  # sample time of the last fresh command (s)
        self.armed = False  # the watchdog runs from the first fresh command on (the drive
        # holds zero volts until then; the node bounds that wait by its start-up timeout)
        self.max_gap = 0.0  # longest time between two fresh commands (s of sample time)
        self.stopped_k: int | None = None  # first sample at rest after the fault

    # --- inputs ----------------------------------------------------------------------------
    def command(self, k: int, side: int, v_d: float, v_q: float) -> bool:
        """Offer the commander's command for sample k (right = 0, left = 1).  True when both
        sides of sample k are now there.  A fault command enters the safe stop."""
        if self._cmd[side] is not None:
            self.n.duplicate += 1
            return False
        chk = check_command(v_d, v_q, self.p, ("right", "left")[side])
        if chk.fault is not None:
            self.n.invalid += 1
            self.fault(k, chk.fault)
            return False
        if chk.clamped:
            self.n.clamped += 1
        self._cmd[side] = (v_d, v_q)
        return self._cmd[1 - side] is not None

    def command_pair(self, k: int, v_d: tuple[float, float], v_q: tuple[float, float]
                     ) -> bool:
        """Offer one command message for sample k, both motors ((right, left) v_d, v_q in
        V); True when sample k's command is complete.  Counted once per message: a second
        message for the sample is one duplicate, a faulty one one invalid command (the
        first motor's fault names it)."""
        if self._cmd[0] is not None or self._cmd[1] is not None:
            self.n.duplicate += 1
            return False
        checks = [check_command(v_d[s], v_q[s], self.p, ("right", "left")[s]) for s in (0, 1)]
        fault = next((chk.fault for chk in checks if chk.fault is not None), None)
        if fault is not None:
            self.n.invalid += 1
            self.fault(k, fault)
            return False
        self.n.clamped += any(chk.clamped for chk in checks)
        self._cmd = [(v_d[0], v_q[0]), (v_d[1], v_q[1])]
        return True

    def fault(self, k: int, why: str) -> bool:
        """Enter the safe stop at sample k for ``why``; False if already there."""
        if self.state is not DriveState.RUNNING:
            return False
        self.state = DriveState.SAFE_STOP
        self.fault_reason = why
        self.fault_k = k
        self.stopped_k = None
        return True

    def release(self, k: int, commander_alive: bool | None = None) -> tuple[bool, str]:
        """Release the brake and resume: only when held (at rest, brake gripping) and the
        commander is back (``commander_alive``; None: a valid command came within the
        timeout)."""
        if self.state is DriveState.RUNNING:
            return False, "the drive is running; nothing to release"
        if self.state is not DriveState.HELD:
            return False, "the chair is still stopping; the brake is not holding yet"
        if commander_alive is None:
            commander_alive = k - self._last_valid_k <= self.timeout_samples
        if not commander_alive:
            return False, "no commander: start the controller before releasing the brake"
        self.brake.release()
        self.state = DriveState.RUNNING
        self.fault_reason = ""
        self._last_valid_k = k  # the watchdog starts afresh
        self._last_valid_t = k * self.ts
        return True, "brake released; the drive follows its commander again"

    # --- one sample ------------------------------------------------------------------------
    def actuate(self, k: int, s: tuple[float, float], v: tuple[float, float]) -> Actuation:
        """The actuation over [t_k, t_k+1] from the commands offered for sample k, the
        wheel positions ``s`` and speeds ``v`` (m, m/s) at t_k.  The watchdog counts sample
        time: in real time that is the wall clock, except while the machine itself stalls
        (the plant re-anchors its schedule after a burst of catch-up steps), so a stall that
        stopped every process is not blamed on the controller."""
        r, lft = self._cmd
        self._cmd = [None, None]
        fresh = r is not None and lft is not None
        now = k * self.ts
        if fresh:
            if self.armed:
                self.max_gap = max(self.max_gap, now - self._last_valid_t)
            self.armed = True
            self._last_valid_k = k
            self._last_valid_t = now
        if self.state is DriveState.RUNNING:
            if fresh:
                self.n.applied += 1
                self._held = ((r[0], lft[0]), (r[1], lft[1]))  # type: ignore[index]
            else:
                self.n.missed += 1
                gap = now - self._last_valid_t
                if self.armed and gap >= self.p.command_timeout - 1e-9:
                    self.fault(k, f"command timeout: no valid command for {gap:.3f} s "
                               f"(limit {self.p.command_timeout:g} s)")
        if self.state is DriveState.RUNNING:
            v_d, v_q = self._held
            return Actuation(v_d, v_q, False, self.state)
        t = k * self.ts
        brake = self.brake
        slow = max(abs(v[0]), abs(v[1])) < self.p.brake.engage_speed
        assert self.fault_k is not None
        if slow or t >= self.fault_k * self.ts + self.p.brake.engage_after:
            brake.command(t)
        brake.update(t, s)
        if brake.holding:
            self.state = DriveState.HELD
            if self.stopped_k is None and slow:
                self.stopped_k = k
        return Actuation((0.0, 0.0), (0.0, 0.0), brake.holding, self.state)

    # --- health ----------------------------------------------------------------------------
    def report(self) -> tuple[int, str, dict[str, object]]:
        """(level 0/1/2, message, values) for /diagnostics."""
        n = self.n
        values: dict[str, object] = {
            "drive_state": self.state.value,
            "brake": "engaged" if self.brake.holding else (
                "engaging" if self.brake.commanded_at is not None else "released"),
            "fault": self.fault_reason,
            **{f"{k}_commands": v for k, v in vars(n).items() if k not in ("applied",)},
            "applied_samples": n.applied,
            "max_command_gap_ms": round(self.max_gap * 1e3, 3),
        }
        values["missed_samples"] = values.pop("missed_commands")
        if self.state is not DriveState.RUNNING:
            return 2, f"{self.state.value}: {self.fault_reason}", values
        bad = n.refused + n.invalid + n.malformed + n.late + n.missed + n.clamped
        if bad:
            return 1, "running; commands refused, late, missed or clamped (see values)", values
        return 0, "running", values
