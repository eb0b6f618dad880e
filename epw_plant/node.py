"""The plant node: owns simulated time, publishes the measured state, applies the commands.

Lockstep (``mode:=lockstep``, default): for k = 0 .. n it publishes the plant's messages of
sample k (``/epw/wheel_states`` and both currents first, the controller's inputs; then
``/clock``, motor states, odometry, grade), waits for both ``cmd_voltage`` messages stamped
t_k, applies them over one period (``Plant.step``; ``Plant.preview`` at the last sample) and
publishes the applied voltages of sample k.  No timer, no sim-time wait: the run goes as fast
as the loop closes, and gives the numbers of ``epw_plant.offline.run`` bit for bit.

Real time (``mode:=realtime``): the spin loop paces sample k to ``t0 + k Ts/rtf`` (monotonic
clock; the executor waits at most until the next deadline).
At each deadline the commands stamped t_k are applied if both arrived; otherwise the last
applied ones are held (a *missed* command).  A command arriving after its deadline is counted
*late* and dropped.  Steps the plant itself takes more than one period late (CPU overload) are
*overrun* steps.  The counters go to ``/epw/plant/stats`` (JointState, names late_commands,
missed_commands, overrun_steps, steps; position = counts) every ``stats_period`` of simulated
time and at the end, and into the log at the end.

The node ends by itself after the last sample once its messages are acknowledged by every
subscriber (``ack_timeout``), exit code 0; a signal before that ends it with exit code 3.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

from rclpy.duration import Duration

from epw_msgs_py import contract as c
from epw_msgs_py import wire
from epw_msgs_py.errors import ContractError
from epw_msgs_py.nodekit import SilNode, run_node
from epw_msgs_py.rosparams import (
    Spec,
    common_specs,
    declare,
    declare_scenario,
    install_guard,
    plant_specs,
    runtime_specs,
    scenario_from,
    table1_specs,
)
from epw_plant.offline import make_parts
from epw_plant.scenario import Scenario

MODES = ("lockstep", "realtime")
MAX_CATCHUP = 50  # steps one timer tick may take before the schedule is re-anchored

# wire.plant_payloads order, and the publishing order of one sample (controller inputs first)
_STATE_TOPICS = wire.PLANT_PAYLOAD_TOPICS
_ORDER = (1, 3, 4, 0, 2, 5, 6)


def own_specs() -> list[Spec]:
    """The plant node's own parameters (besides the scenario's)."""
    return [
        Spec("mode", "lockstep", "", "lockstep: wait for every command; realtime: pace to the "
             "wall clock", choices=MODES),
        Spec("rtf", 1.0, "1", "real-time factor of realtime mode (2 = twice as fast as real "
             "time)", 0.01, 100.0, dynamic=True),
        Spec("stats_period", 0.1, "s", "simulated time between /epw/plant/stats messages",
             1e-3, 3600.0, dynamic=True),
        Spec("ack_timeout", 10.0, "s", "at the end, how long to wait for subscribers to "
             "acknowledge the last messages", 0.0, 600.0),
        Spec("timing_file", "", "", "if set, write the run's wall time and step rate there "
             "as JSON at the end"),
        Spec("recorder_window", 300, "1", "lockstep with wait_for_subscribers > 0: stay at "
             "most this many samples ahead of the recorder's progress (0 = off); keeps its "
             "queues (depth 1000) from overflowing", 0, 900),
    ]


def param_specs(scn: Scenario) -> list[Spec]:
    """Every parameter of the plant node for scenario ``scn`` (besides ``scenario``)."""
    return (common_specs(scn) + plant_specs(scn) + table1_specs(scn.params) + own_specs()
            + runtime_specs())


class PlantNode(SilNode):
    """See the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("epw_plant", **kwargs)
        scn = declare_scenario(self)
        specs = param_specs(scn)
        values = declare(self, specs)
        self.apply_scheduling(values)
        self.scn = scn = scenario_from(scn, values)
        self.mode = values["mode"]
        self.rtf = values["rtf"]
        self.warn_period = values["warn_period"]
        self.others = values["wait_for_subscribers"]
        self.ack_timeout = values["ack_timeout"]
        self.timing_file = values["timing_file"]
        self.plant = make_parts(scn)[0]
        self.ts_ns = scn.ts_ns
        self.n = scn.n_steps
        self._stats_every = max(1, round(values["stats_period"] / scn.ts))
        self.window = values["recorder_window"] if self.others and self.mode == "lockstep" else 0
        self.recorded_k = -1  # recorder's progress (sample index)
        self._blocked = False
        self._t_blocked = 0.0
        install_guard(self, specs, self._apply)

        self.pubs = {t: self.create_publisher(c.TOPICS[t].msg_class, t, c.TOPICS[t].qos)
                     for t in (*_STATE_TOPICS, c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE)}
        self.pubs[wire.PLANT_STATS] = self.create_publisher(
            wire.PLANT_STATS_SPEC.msg_class, wire.PLANT_STATS, wire.PLANT_STATS_SPEC.qos)
        p = self.pubs
        self._pub_state = [(i, p[_STATE_TOPICS[i]].publish) for i in _ORDER]
        self._pub_volt = (p[c.RIGHT_MOTOR_VOLTAGE].publish, p[c.LEFT_MOTOR_VOLTAGE].publish)
        for side, topic in enumerate((c.RIGHT_MOTOR_CMD_VOLTAGE, c.LEFT_MOTOR_CMD_VOLTAGE)):
            self.create_subscription(
                c.TOPICS[topic].msg_class, topic,
                lambda data, s=side, t=topic: self._on_cmd(s, t, data),
                c.TOPICS[topic].qos, raw=True,
            )
        if self.window:
            spec = wire.RECORDER_PROGRESS_SPEC
            self.create_subscription(spec.msg_class, spec.name, self._on_progress, spec.qos,
                                     raw=True)
        self.k = 0
        self._cmd: list[tuple[float, float] | None] = [None, None]
        self._held = ((0.0, 0.0), (0.0, 0.0))  # (v_d, v_q) pairs last applied
        self.late = self.missed = self.overruns = 0
        self._t_start = self._t_end = 0.0
        self._timer: Any = None
        self.get_logger().info(
            f"{self.mode}: {self.n + 1} samples of {scn.ts * 1e3:g} ms "
            f"({scn.duration:g} s), controller inputs on {c.WHEEL_STATES}"
            + (f", rtf {self.rtf:g}" if self.mode == "realtime" else "")
        )

    # --- parameters at run time ----------------------------------------------------------
    def _apply(self, changes: dict[str, Any]) -> str | None:
        if "warn_period" in changes:
            self.warn_period = changes["warn_period"]
        if "stats_period" in changes:
            self._stats_every = max(1, round(changes["stats_period"] / self.scn.ts))
        if "rtf" in changes:
            self.rtf = changes["rtf"]
            if self._timer is not None:
                self._start_timer()
        return None

    # --- start ---------------------------------------------------------------------------
    def start(self, stop: Any) -> None:
        cmd = c.RIGHT_MOTOR_CMD_VOLTAGE
        # (topic -> (peer role, strict)): the controller must be subscribed to its inputs;
        # the node publishing references need only be up (a bag replayer publishes them
        # without taking /clock; the latched /clock reaches a late reference node anyway)
        needs = {c.CLOCK: (c.WHEEL_REFERENCE, False), c.WHEEL_STATES: (cmd, True),
                 c.RIGHT_MOTOR_CURRENT: (cmd, True), c.LEFT_MOTOR_CURRENT: (cmd, True)}
        pubs = [(pub, t, *needs.get(t, (None, False))) for t, pub in self.pubs.items()]
        if not self.wait_subscribers(pubs, self.others, stop):
            return
        self.get_logger().info("subscribers ready; step 0")
        self._t_start = time.perf_counter()
        self._publish_state()
        if self.mode == "realtime":
            self._start_timer()

    def _start_timer(self) -> None:
        """(Re)start the real-time schedule: sample k is now."""
        period = self.scn.ts / self.rtf
        self._rate = 1.0 / period
        self._period = period
        self._t0 = time.monotonic() - self.k * period
        self._timer = True

    def paced(self) -> bool:
        return self.mode == "realtime"

    def spin_timeout(self) -> float:
        if self._timer is None:
            return 0.05
        return max(0.0, min(0.05, self._t0 + (self.k + 1) * self._period - time.monotonic()))

    def after_spin(self) -> None:
        if self._timer is not None and not self.finished:
            if time.monotonic() >= self._t0 + (self.k + 1) * self._period:
                self._tick()

    # --- one sample ----------------------------------------------------------------------
    def _publish_state(self) -> None:
        data = wire.plant_payloads(self.plant.output(), self.k * self.ts_ns)
        for i, publish in self._pub_state:
            publish(data[i])

    def _on_cmd(self, side: int, topic: str, data: bytes) -> None:
        if self.finished:
            return
        try:
            stamp, v_d, v_q, _ = wire.decode_vector3_stamped(data)
        except ContractError as err:
            self.warn(f"bad{side}", f"{topic}: message rejected ({err}); keeping the last "
                      "valid command")
            return
        expected = self.k * self.ts_ns
        if stamp != expected:
            if stamp < expected and self.mode == "realtime":
                self.late += 1
                self.warn(f"late{side}", f"{topic}: command for t={stamp * 1e-9:.6f} s came "
                          f"after its deadline (late commands: {self.late})")
                return
            what = "stale" if stamp < expected else "future"
            self.warn(f"{what}{side}", f"{topic}: message rejected: {what} stamp "
                      f"t={stamp * 1e-9:.9f} s, expected the current sample "
                      f"t={expected * 1e-9:.9f} s")
            return
        if self._cmd[side] is not None:
            self.warn(f"dup{side}", f"{topic}: second command for t={stamp * 1e-9:.6f} s "
                      "ignored (keeping the first)")
            return
        self._cmd[side] = (v_d, v_q)
        if self.mode == "lockstep" and self._cmd[1 - side] is not None:
            self._advance()

    def _advance(self) -> None:
        """Apply the command of sample k (or hold the last one) and go to k + 1."""
        r, lft = self._cmd
        if r is None or lft is None:
            self.missed += 1
            v_d, v_q = self._held
        else:
            v_d, v_q = (r[0], lft[0]), (r[1], lft[1])
            self._held = (v_d, v_q)
        self._cmd = [None, None]
        k = self.k
        plant = self.plant
        applied = plant.step(v_d, v_q) if k < self.n else plant.preview(v_d, v_q)
        stamp = k * self.ts_ns
        if k < self.n:
            self.k = k + 1
            if self.window and self.k - self.recorded_k > self.window:
                self._blocked = True  # the recorder is behind: publish once it catches up
                self._t_blocked = time.monotonic()
            else:
                self._publish_state()
        vr, vl = wire.voltage_payloads(applied, stamp)
        self._pub_volt[0](vr)
        self._pub_volt[1](vl)
        if k == self.n or k % self._stats_every == 0:
            self._publish_stats(stamp, k + 1)
        if k == self.n:
            self._t_end = time.perf_counter()
            self.end_run()

    def _on_progress(self, data: bytes) -> None:
        try:
            self.recorded_k = max(self.recorded_k, wire.decode_clock(data) // self.ts_ns)
        except ContractError as err:
            self.warn("progress", f"{wire.RECORDER_PROGRESS}: message rejected ({err})")
            return
        if self._blocked:
            if self.k - self.recorded_k <= self.window // 2:
                self._blocked = False
                self._publish_state()
            elif time.monotonic() - self._t_blocked > 5.0:
                self.warn("blocked", f"waiting for the recorder: it has sample "
                          f"{self.recorded_k}, the plant is at {self.k}")

    def _tick(self) -> None:
        due = int((time.monotonic() - self._t0) * self._rate)
        taken = 0
        while self.k < due and not self.finished:
            if taken == MAX_CATCHUP:
                self.overruns += due - self.k
                self._t0 = time.monotonic() - self.k / self._rate
                break
            if taken:
                self.overruns += 1
            self._advance()
            taken += 1

    def _publish_stats(self, stamp: int, steps: int) -> None:
        self.pubs[wire.PLANT_STATS].publish(
            wire.plant_stats(stamp, self.late, self.missed, self.overruns, steps))

    # --- end -----------------------------------------------------------------------------
    def finish(self, executor: Any) -> None:
        self._timer = None
        log = self.get_logger()
        if not self.finished:
            log.warning(f"stopped by a signal at sample {self.k} of {self.n}")
            self.exit_code = 3
            return
        wall = self._t_end - self._t_start
        steps = self.n + 1
        rate = steps / wall if wall > 0 else math.inf
        rtf = self.scn.duration / wall if wall > 0 else math.inf
        waited = [pub.wait_for_all_acked(Duration(seconds=self.ack_timeout))
                  for pub in self.pubs.values()]
        log.info(
            f"done: {steps} samples in {wall:.3f} s wall ({rate:.0f} steps/s, real-time "
            f"factor {rtf:.2f}); late commands {self.late}, missed {self.missed}, overrun "
            f"steps {self.overruns}"
            + ("" if all(waited) else "; some subscribers did not acknowledge in time")
        )
        if self.timing_file:
            with open(self.timing_file, "w") as f:
                json.dump({"mode": self.mode, "steps": steps, "wall_s": wall,
                           "steps_per_s": rate, "real_time_factor": rtf, "ts_s": self.scn.ts,
                           "late": self.late, "missed": self.missed,
                           "overruns": self.overruns}, f)


def main(argv: list[str] | None = None) -> int:
    """``python -m epw_plant [--ros-args ...]``; ``--help`` lists every parameter."""
    from epw_msgs_py.rosparams import help_specs

    return run_node("epw_plant", PlantNode, argv, specs=lambda: help_specs(param_specs),
                    about=__doc__ or "")
