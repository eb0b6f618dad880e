"""The reference node: per-wheel references for every sample, ``lead`` samples ahead of the plant.

On ``/clock`` t_k it publishes ``/epw/wheel_reference`` (and ``/epw/steering_state``) of the
samples up to k + ``lead`` not yet sent (on the first clock samples 0 .. lead), so the
controller holds the reference of a sample well before the plant's state of that sample
arrives: the per-sample critical path is one plant <-> controller round trip, and the
reference node never has to be scheduled within a sample period.  References are computed
sample by sample in order, exactly as ``epw_sil.offline.run`` does
(``ReferenceGenerator.step(delta_cmd)``, wheel angles in rad); when the clock jumps ahead
(real-time catch-up) the samples in between are computed but only those from t_k on are
published.

Modes (parameter ``mode``, fixed at start-up):

- ``scenario`` (default): the centre profile of the scenario through the electronic
  differential; the steering command is the scenario's profile ``steering(t)`` until the first
  valid ``/epw/steering_angle`` (std_msgs/Float64, rad, |δ| <= ``steering.delta_max``) arrives;
  from then on the latest teleop value is the command.  ``/epw/cmd_vel`` is ignored (warned
  once).
- ``cmd_vel``: free driving from rest: ``FreeDriveGenerator`` turns the latest
  ``/epw/cmd_vel`` (TwistStamped, linear.x m/s, angular.z rad/s) into the references; with no
  command for ``freedrive.timeout`` of simulated time it brakes to rest.  A stamp of 0 means
  "now"; other stamps must be within ``freedrive.timeout`` of the current sample.
  ``/epw/steering_state`` then carries zeros.

NaN/inf or out-of-range steering angles, cmd_vel with stale or future stamps or non-finite
values are refused with a throttled warning; the last valid command stays in force.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.errors import ContractError
from epw_msgs_py.runtime.nodebase import SilNode, run_node, stop_requested
from epw_msgs_py.runtime.params import (
    Spec,
    StartupError,
    common_specs,
    declare,
    declare_scenario,
    idle_spec,
    install_guard,
    name_list,
    runtime_specs,
    scenario_from,
    table1_specs,
    trajectory_specs,
)
from epw_sil.offline import make_parts, reference_angles
from epw_sil.scenario import Scenario
from epw_trajectory.freedrive import FreeDriveGenerator, FreeDriveParams

MODES = ("scenario", "cmd_vel")
_FD_UNITS = {"v_max": "m/s", "accel_max": "m/s^2", "jerk_max": "m/s^3", "omega_max": "rad/s",
             "yaw_accel_max": "rad/s^2", "yaw_jerk_max": "rad/s^3", "wheel_speed_max": "m/s",
             "timeout": "s"}


def own_specs() -> list[Spec]:
    """The reference node's own parameters."""
    fd = FreeDriveParams()
    return [
        Spec("mode", "scenario", "", "scenario: the scenario's profile and steering (teleop "
             "steering overrides); cmd_vel: free driving from /epw/cmd_vel", choices=MODES),
        idle_spec(),
        Spec("clock_jump_max", 1.0, "s", "a /clock further ahead of the last one is ignored "
             "(counted) as forged", 0.01, 86400.0),
        Spec("lead", 25, "1", "samples the reference is published ahead of /clock: the "
             "controller never waits for it; a teleop steering command acts this many "
             "samples later (keep it within the controller's stamp_window)", 1, 1000),
    ] + [
        Spec(f"freedrive.{f.name}", float(getattr(fd, f.name)), _FD_UNITS[f.name],
             f"free-drive limit {f.name} (mode cmd_vel)",
             getattr(fd, f.name) / 1000.0, getattr(fd, f.name) * 1000.0)
        for f in dataclasses.fields(FreeDriveParams)
    ]


def param_specs(scn: Scenario) -> list[Spec]:
    """Every parameter of the reference node for scenario ``scn`` (besides ``scenario``)."""
    return (common_specs(scn) + trajectory_specs(scn)
            + table1_specs(scn.params, ("L", "l", "R")) + own_specs() + runtime_specs())


class TrajectoryNode(SilNode):
    """See the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("epw_trajectory", **kwargs)
        scn = declare_scenario(self)
        specs = param_specs(scn)
        values = declare(self, specs)
        self.apply_scheduling(values)
        self.commanders = name_list(values["commander"])
        self.startup_timeout = values["startup_timeout"]
        self.scn = scn = scenario_from(scn, values)
        self.mode = values["mode"]
        self.gen = make_parts(scn)[1]
        fd_values = {k.split(".", 1)[1]: v for k, v in values.items()
                     if k.startswith("freedrive.")}
        try:
            self.fd = FreeDriveGenerator(FreeDriveParams(**fd_values), scn.params.L, scn.ts)
        except ValueError as err:
            raise StartupError(f"parameters freedrive.*: {err}") from err
        self.R = scn.params.R
        self.ts = scn.ts
        self.ts_ns = scn.ts_ns
        self.n = scn.n_steps
        self.delta_max = scn.steering_shaper.delta_max
        self.lead = values["lead"]
        self.warn_period = values["warn_period"]
        self.others = values["wait_for_subscribers"]
        install_guard(self, specs, self._apply)

        self._ready = False
        self.next = 0  # next sample to compute
        self.now_ns = -1  # latest clock
        self.first_k = -1  # sample of the first clock
        self.clock_jump_ns = round(values["clock_jump_max"] * 1e9)
        self.teleop: float | None = None
        self._cmd_vel_warned = False
        for topic, cb in ((c.CLOCK, self._on_clock), (c.STEERING_ANGLE, self._on_steering),
                          (c.CMD_VEL, self._on_cmd_vel)):
            spec = c.TOPICS[topic]
            self.create_subscription(spec.msg_class, topic, cb, spec.qos, raw=True)
        # publishers after the subscriptions: a node seen publishing references (the plant's
        # test for "the reference node is up") has its /clock subscription already
        mk = self.create_publisher
        self.pub_ref = mk(c.TOPICS[c.WHEEL_REFERENCE].msg_class, c.WHEEL_REFERENCE,
                          c.TOPICS[c.WHEEL_REFERENCE].qos)
        self.pub_state = mk(c.TOPICS[c.STEERING_STATE].msg_class, c.STEERING_STATE,
                            c.TOPICS[c.STEERING_STATE].qos)
        self.start_diagnostics(lambda: self.problem_report(
            "running" if self._ready else "waiting for /clock",
            {"mode": self.mode, "next_sample": self.next,
             "steering": "teleop" if self.teleop is not None else "scenario"}))
        self.get_logger().info(f"mode {self.mode}: {self.n + 1} samples")

    def _apply(self, changes: dict[str, Any]) -> str | None:
        if "warn_period" in changes:
            self.warn_period = changes["warn_period"]
        return None

    # --- inputs --------------------------------------------------------------------------
    def _on_steering(self, data: bytes) -> None:
        try:
            delta = codec.decode_float64(data, "steering_angle")
        except ContractError as err:
            self.warn("steer_bad", f"{c.STEERING_ANGLE}: message rejected ({err}); keeping "
                      f"{self._command_text()}")
            return
        if abs(delta) > self.delta_max:
            self.warn("steer_range", f"{c.STEERING_ANGLE}: message rejected: steering_angle="
                      f"{delta!r} rad is out of range [{-self.delta_max:g}, "
                      f"{self.delta_max:g}] rad; keeping {self._command_text()}")
            return
        if self.teleop is None:
            self.get_logger().info(f"teleop steering takes over: {delta:g} rad")
        self.teleop = delta

    def _command_text(self) -> str:
        if self.teleop is None:
            return "the scenario's steering profile"
        return f"the last valid steering angle {self.teleop:g} rad"

    def _on_cmd_vel(self, data: bytes) -> None:
        if self.mode != "cmd_vel":
            if not self._cmd_vel_warned:
                self._cmd_vel_warned = True
                self.get_logger().warning(f"{c.CMD_VEL} ignored: mode is scenario (start "
                                          "with -p mode:=cmd_vel for free driving)")
            return
        try:
            stamp, v, w = codec.decode_twist_stamped(data)
        except ContractError as err:
            self.warn("vel_bad", f"{c.CMD_VEL}: message rejected ({err}); keeping the last "
                      "valid command")
            return
        now = max(self.now_ns, 0)
        if stamp == 0:
            stamp = now
        age = (now - stamp) * 1e-9
        limit = self.fd.p.timeout
        if age > limit or -age > limit:
            what = "stale" if age > 0 else "future"
            self.warn(f"vel_{what}", f"{c.CMD_VEL}: message rejected: {what} stamp "
                      f"t={stamp * 1e-9:.6f} s, now t={now * 1e-9:.6f} s (accepted: within "
                      f"{limit:g} s, or 0 for now)")
            return
        try:
            self.fd.command(v, w, stamp * 1e-9)
        except ValueError as err:
            self.warn("vel_bad", f"{c.CMD_VEL}: message rejected ({err})")

    def _on_clock(self, data: bytes) -> None:
        try:
            now = codec.decode_clock(data)
        except ContractError as err:
            self.warn("clock_bad", f"{c.CLOCK}: message rejected ({err})")
            return
        if now % self.ts_ns:
            self.warn("clock_grid", f"{c.CLOCK}: t={now * 1e-9:.9f} s is not on the "
                      f"{self.ts_ns} ns sample grid; ignored")
            return
        if now < self.now_ns:
            self.warn("clock_back", f"{c.CLOCK}: time went back to t={now * 1e-9:.6f} s "
                      f"(was {self.now_ns * 1e-9:.6f} s); ignored (restart this node for a "
                      "new run)")
            return
        end = self.n * self.ts_ns
        jump = self.clock_jump_ns if self.now_ns >= 0 else end
        if now > end or now - self.now_ns > jump:
            # a forged clock must not carry the node past the samples the plant still needs
            self.warn("clock_future", f"{c.CLOCK}: t={now * 1e-9:.6f} s ignored: beyond "
                      + (f"the run's end t={end * 1e-9:g} s" if now > end else
                         f"clock_jump_max ({self.clock_jump_ns * 1e-9:g} s) ahead of "
                         f"t={self.now_ns * 1e-9:.6f} s"))
            return
        self.now_ns = now
        self.set_sim_time(now)
        if not self._ready:
            pubs = [(self.pub_ref, c.WHEEL_REFERENCE, c.RIGHT_MOTOR_CMD_VOLTAGE, True),
                    (self.pub_state, c.STEERING_STATE, None, False)]
            ready, why = self.wait_subscribers(pubs, self.others, stop_requested,
                                               self.startup_timeout)
            if not ready and why is None:
                return
            if why is not None:
                self.get_logger().warning(f"start-up: going on after {self.startup_timeout:g} "
                                          f"s without: {why}")
            self._ready = True
        k = now // self.ts_ns
        if self.first_k < 0:
            self.first_k = k  # (joining a running SIL: nothing older is needed)
        last = min(k + self.lead, self.n)
        while self.next <= last:
            # samples the clock jumped over are published too: after a real-time catch-up
            # the controller drops them as stale, but a clock that jumped ahead of the plant
            # (forged) must not leave the plant's next samples without a reference
            self._sample(self.next, publish=self.next >= self.first_k)

    # --- one sample ----------------------------------------------------------------------
    def _sample(self, j: int, publish: bool) -> None:
        self.next = j + 1
        R = self.R
        t = j * self.ts  # as PlantStepper.t
        if self.mode == "cmd_vel":
            r0, r1 = self.fd.step_at(t)
            delta_cmd = delta = rate = 0.0
        else:
            gen = self.gen
            delta_cmd = self.scn.steering(t) if self.teleop is None else self.teleop
            delta, rate = gen.delta, gen.delta_rate
            r0, r1 = gen.step(delta_cmd)
        if publish:
            ref, state = codec.reference_payloads(
                reference_angles(r0, R), reference_angles(r1, R), j * self.ts_ns, self.ts_ns,
                delta_cmd, delta, rate,
            )
            self.pub_ref.publish(ref)
            self.pub_state.publish(state)


def main(argv: list[str] | None = None) -> int:
    """``python -m epw_trajectory [--ros-args ...]``; ``--help`` lists every parameter."""
    from epw_msgs_py.runtime.params import help_specs

    return run_node("epw_trajectory", TrajectoryNode, argv, specs=lambda: help_specs(param_specs),
                    about=__doc__ or "")
