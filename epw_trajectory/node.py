"""The reference node: per-wheel references for every sample, ``lead`` samples ahead of the plant.

Its time base is the plant's drive state (``/epw/drive/state``, stamped t_k, sent every sample
like ``/clock``, which cannot carry a tag): with ``EPW_COMMAND_KEY`` set a state whose tag
does not verify (``epw_msgs_py.auth``: forged, or from another run) is refused and counted
(``refused_time_forged`` in ``/diagnostics``), and the references it publishes carry its own
tags, which the controller verifies.  On the plant's state t_k (its "clock") it publishes
``/epw/wheel_reference`` (and ``/epw/steering_state``) of the samples up to k + ``lead`` not
yet sent (on the first clock samples 0 .. lead), so the
controller holds the reference of a sample well before the plant's state of that sample
arrives: the per-sample critical path is one plant <-> controller round trip, and the
reference node never has to be scheduled within a sample period.  References are computed
sample by sample in order, exactly as ``epw_sim.offline.run`` does
(``ReferenceGenerator.step(delta_cmd)``, wheel angles in rad); when the clock jumps ahead
(real-time catch-up) the samples in between are computed and published too; only samples
before the first clock (joining a running SIL) are computed without being published.

Modes (parameter ``mode``, fixed at start-up):

- ``scenario`` (default): the centre profile of the scenario through the electronic
  differential; the steering command is the scenario's profile ``steering(t)`` until the first
  valid ``/epw/steering_angle`` (sensor_msgs/JointState ``steering``, position [δ] rad,
  |δ| <= ``steering.delta_max``) arrives; from then on the latest teleop value is the command.
  ``/epw/cmd_vel`` is ignored (warned once).
- ``cmd_vel``: free driving from rest: ``FreeDriveGenerator`` turns the latest
  ``/epw/cmd_vel`` (TwistStamped, linear.x m/s, angular.z rad/s) into the references; with no
  command for ``freedrive.timeout`` of simulated time it brakes to rest.  Without a key a
  stamp of 0 means "now" and other stamps must be within ``freedrive.timeout`` of the current
  sample; a signed command is taken at the current sample.
  ``/epw/steering_state`` then carries zeros.

Which clocks are taken and which samples go out: ``epw_trajectory.clock.ClockFollower``.

NaN/inf or out-of-range steering angles, cmd_vel with stale or future stamps or non-finite
values are refused with a throttled warning; the last valid command stays in force.  With
``EPW_COMMAND_KEY`` the operator inputs must carry an operator front-end's tag
(``epw_msgs_py.auth``) and a signed stamp newer than the last one taken: forged inputs are
counted as ``refused_steer_forged`` / ``refused_vel_forged``, replayed ones as
``refused_steer_replayed`` / ``refused_vel_replayed``; every input is logged to the bag as it
came.
"""

from __future__ import annotations

from typing import Any

from epw_core.scenario_file import ScenarioFile
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, AuthError, CommandAuth, Freshness
from epw_msgs_py.errors import ContractError
from epw_nodekit.nodebase import SilNode, run_node
from epw_nodekit.params import (
    Spec,
    StartupError,
    declare,
    declare_scenario,
    install_guard,
    name_list,
)
from epw_nodekit.views import ViewSet
from epw_plant.scene import ReferenceScene
from epw_trajectory.clock import ClockFollower
from epw_trajectory.config import TrajectoryConfig
from epw_trajectory.differential import reference_angles
from epw_trajectory.freedrive import FreeDriveGenerator, FreeDriveParams
from epw_trajectory.node_params import node_specs, trajectory_config_from


def param_specs(scenario: ScenarioFile) -> list[Spec]:
    """Every parameter of the reference node for ``scenario`` (besides ``scenario``)."""
    return node_specs(TrajectoryConfig.from_file(scenario))


class TrajectoryNode(SilNode):
    """See the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("epw_trajectory", **kwargs)
        cfg = declare_scenario(self, TrajectoryConfig.from_file)
        specs = node_specs(cfg)
        values = declare(self, specs)
        self.apply_scheduling(values)
        self.commanders = name_list(values["commander"])
        self.startup_timeout = values["startup_timeout"]
        self.scn = scn = trajectory_config_from(cfg, values)
        self.mode = values["mode"]
        self.gen = scn.build()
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

        self._ready = False  # the subscribers of the references are there
        self._waiting = False  # for them (a clock came)
        try:
            self.auth = CommandAuth.from_env()
        except ContractError as err:
            raise StartupError(f"environment {err}") from err
        self.clock = ClockFollower(self.ts_ns, self.n, self.lead,
                                   round(values["clock_jump_max"] * 1e9), c.DRIVE_STATE)
        self.teleop: float | None = None
        self._windows = {c.STEERING_ANGLE: Freshness(), c.CMD_VEL: Freshness()}
        self._cmd_vel_warned = False
        for topic, cb in ((c.DRIVE_STATE, self._on_clock),
                          (c.STEERING_ANGLE, self._on_steering),
                          (c.CMD_VEL, self._on_cmd_vel)):
            spec = c.TOPICS[topic]
            self.create_subscription(spec.msg_class, topic, cb, spec.qos, raw=True)
        # publishers after the subscriptions: a node seen publishing references (the plant's
        # test for "the reference node is up") has its time base's subscription already
        mk = self.create_publisher
        self.pub_ref = mk(c.TOPICS[c.WHEEL_REFERENCE].msg_class, c.WHEEL_REFERENCE,
                          c.TOPICS[c.WHEEL_REFERENCE].qos)
        self.pub_state = mk(c.TOPICS[c.STEERING_STATE].msg_class, c.STEERING_STATE,
                            c.TOPICS[c.STEERING_STATE].qos)
        self.views = ViewSet([(1, self.pub_state)])  # the steering state: a view
        spec = c.topic(c.SCENE_REFERENCE)
        self.pub_scene = mk(spec.msg_class, spec.name, spec.qos)
        self.scene = ReferenceScene(scn.params.L, scn.ts, c.ODOM_FRAME)
        self.scene_view = ViewSet([(0, self.pub_scene)])
        self.start_diagnostics(lambda: self.problem_report(
            "running" if self._ready else f"waiting for {c.DRIVE_STATE}",
            {"mode": self.mode, "next_sample": self.clock.next,
             "authenticated": self.auth is not None,
             "steering": "teleop" if self.teleop is not None else "scenario"}))
        self.open_part(values["record_dir"], [c.WHEEL_REFERENCE, c.STEERING_STATE,
                                              c.STEERING_ANGLE, c.CMD_VEL, c.SCENE_REFERENCE])
        self.get_logger().info(f"mode {self.mode}: {self.n + 1} samples")
        if self.auth is None:
            self.get_logger().warning(f"{KEY_ENV} is not set: its time base and the "
                                      f"operator inputs ({c.STEERING_ANGLE}, {c.CMD_VEL}) are "
                                      "not authenticated and the references carry no tags")

    def _apply(self, changes: dict[str, Any]) -> str | None:
        if "warn_period" in changes:
            self.warn_period = changes["warn_period"]
        return None

    # --- inputs --------------------------------------------------------------------------
    def record_time_ns(self) -> int:
        return max(self.clock.now_ns, 0)

    def _fresh(self, topic: str, key: str, stamp: int) -> bool:
        """With a key: the input's signed stamp must be newer than the last one taken."""
        window = self._windows[topic]
        if self.auth is None or window.take(stamp):
            return True
        self.warn(f"{key}_replayed", f"{topic}: message refused: stamp {stamp} ns is not "
                  f"newer than the last taken ({window.last} ns): a replay")
        return False

    def _on_steering(self, data: bytes) -> None:
        self.record(c.STEERING_ANGLE, data)  # an operator input: logged as it came
        try:
            stamp, delta = codec.decode_steering(data, self.auth)
        except AuthError as err:
            self.warn("steer_forged", f"{c.STEERING_ANGLE}: message refused: {err}")
            return
        except ContractError as err:
            self.warn("steer_bad", f"{c.STEERING_ANGLE}: message rejected ({err}); keeping "
                      f"{self._command_text()}")
            return
        if abs(delta) > self.delta_max:
            self.warn("steer_range", f"{c.STEERING_ANGLE}: message rejected: steering_angle="
                      f"{delta!r} rad is out of range [{-self.delta_max:g}, "
                      f"{self.delta_max:g}] rad; keeping {self._command_text()}")
            return
        if not self._fresh(c.STEERING_ANGLE, "steer", stamp):
            return
        if self.teleop is None:
            self.get_logger().info(f"teleop steering takes over: {delta:g} rad")
        self.teleop = delta

    def _command_text(self) -> str:
        if self.teleop is None:
            return "the scenario's steering profile"
        return f"the last valid steering angle {self.teleop:g} rad"

    def _on_cmd_vel(self, data: bytes) -> None:
        self.record(c.CMD_VEL, data)
        try:
            stamp, v, w = codec.decode_twist_stamped(data, self.auth)
        except AuthError as err:  # (counted in either mode)
            self.warn("vel_forged", f"{c.CMD_VEL}: message refused: {err}")
            return
        except ContractError as err:
            if self.mode == "cmd_vel":
                self.warn("vel_bad", f"{c.CMD_VEL}: message rejected ({err}); keeping the "
                          "last valid command")
                return
        if self.mode != "cmd_vel":
            if not self._cmd_vel_warned:
                self._cmd_vel_warned = True
                self.get_logger().warning(f"{c.CMD_VEL} ignored: mode is scenario (start "
                                          "with -p mode:=cmd_vel for free driving)")
            return
        now = max(self.clock.now_ns, 0)
        if self.auth is not None:  # signed: the sender's clock, for order only
            if not self._fresh(c.CMD_VEL, "vel", stamp):
                return
            stamp = now
        elif stamp == 0:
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
        """The time base: the plant's drive state of sample k (verified with a key)."""
        try:
            now = codec.decode_drive_state(data, self.auth)[0]
        except AuthError as err:
            self.warn("time_forged", f"{c.DRIVE_STATE}: refused as a time base: {err}")
            return
        except ContractError as err:
            self.warn("time_bad", f"{c.DRIVE_STATE}: refused as a time base ({err})")
            return
        refusal = self.clock.take(now, verified=self.auth is not None)
        if refusal is not None:
            self.warn(*refusal)
            return
        self.set_sim_time(now)
        if self._ready:
            self._publish_due()
        elif not self._waiting:
            # clocks taken meanwhile move the clock on; their samples go out once ready
            self._waiting = True
            pubs = [(self.pub_ref, c.WHEEL_REFERENCE, c.DRIVE_COMMAND, True),
                    (self.pub_state, c.STEERING_STATE, None, False)]
            self.when_subscribers_ready(pubs, self.others, self._on_ready,
                                        self.startup_timeout)

    def _on_ready(self, why: str | None) -> None:
        if why is not None:
            self.get_logger().warning(f"start-up: going on after {self.startup_timeout:g} "
                                      f"s without: {why}")
        self._ready = True
        self._publish_due()

    def _publish_due(self) -> None:
        clock = self.clock
        for j in clock.due():
            self._sample(j, publish=clock.publishes(j))

    # --- one sample ----------------------------------------------------------------------
    def _sample(self, j: int, publish: bool) -> None:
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
        markers = self.scene.step(j, j * self.ts_ns, r0.velocity[0], r0.velocity[1])
        if publish:
            ref, state = codec.reference_payloads(
                reference_angles(r0, R), reference_angles(r1, R), j * self.ts_ns, self.ts_ns,
                delta_cmd, delta, rate, self.auth,
            )
            self.pub_ref.publish(ref)
            if self.views.due(j):
                self.pub_state.publish(state)
            t = max(self.clock.now_ns, 0)
            self.write_part(c.WHEEL_REFERENCE, ref, t)
            self.write_part(c.STEERING_STATE, state, t)
            if markers is not None:
                for _i, publish_scene in self.scene_view.due(j):
                    publish_scene(markers)
                self.write_part(c.SCENE_REFERENCE, markers, t)


def main(argv: list[str] | None = None) -> int:
    """``python -m epw_trajectory [--ros-args ...]``; ``--help`` lists every parameter."""
    from epw_nodekit.params import help_specs

    return run_node("epw_trajectory", TrajectoryNode, argv, specs=lambda: help_specs(param_specs),
                    about=__doc__ or "")
