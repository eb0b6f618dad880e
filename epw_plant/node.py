"""The plant node: owns simulated time, publishes the measured state, applies the commands,
and fails safe.

Lockstep (``mode:=lockstep``, default): for k = 0 .. n it publishes sample k
(``/epw/drive/state`` first, the controller's one input; then ``/clock``, then the views:
wheel and motor states, currents, odometry, grade, see ``epw_nodekit.views``), waits
for the ``/epw/drive/cmd_voltage`` stamped t_k, applies it over one period (``Plant.step``;
``Plant.preview`` at the last sample) and publishes the applied voltages of sample k.  No
timer, no sim-time wait: the run goes as fast as the loop closes, and gives the numbers of
``epw_sim.offline.run`` bit for bit.

Real time (``mode:=realtime``): the spin loop paces sample k to ``t0 + k Ts/rtf`` (monotonic
clock).  At each deadline the commands stamped t_k are applied if both arrived; otherwise the
last applied ones are held (a *missed* sample).  A command arriving after its deadline is
counted *late* and dropped; steps the plant itself takes more than one period late are
*overrun* steps.  Counters go to ``/epw/plant/stats`` and ``/diagnostics``.

Safety (``epw_plant.drive.DriveSupervisor``, the decisions; this node only wires them):

- *Commander*: only commands tagged with the ``EPW_COMMAND_KEY`` key (``epw_msgs_py.auth``)
  count; others are refused and counted.  At start-up the plant waits only for the nodes
  named by ``commander``.
- *Watchdog*: no valid command for ``command_timeout`` (real time), a command that is not
  finite or beyond ``drive.v_fault``, an impossible plant state, a lost peer (lockstep: no
  command for ``peer_timeout`` s of wall time, for sample 0 ``startup_timeout``; the log
  names the missing node) or a call of
  ``/epw/plant/safe_stop`` put the drive in its safe state: active short circuit, then the
  parking brake.  Only ``/epw/plant/release_brake`` (std_srvs/Trigger) ends it.
- In lockstep a safe stop no longer waits for commands: the plant simulates the rest of the
  scenario by itself, so the bag shows what the chair does.  A restarted controller rejoins
  at the plant's current sample (its inputs are transient local).
- A recorder that stops taking messages holds the plant back (``recorder_window``) for at most
  ``recorder_timeout`` s; then the plant goes on and counts the samples published unwatched.
  With a key the recorder's progress must carry its tag and a newer stamp than the last one
  taken (``refused_progress_forged``, ``refused_progress_replayed`` in ``/diagnostics``).

The decisions live in pure modules this node only feeds: ``epw_plant.schedule`` (real-time
pacing), ``epw_plant.commands`` (command acceptance), ``epw_plant.drive`` (watchdog, brake),
``epw_plant.backpressure`` (recorder window) and ``epw_plant.liveness`` (lost peers).

Exit code: 0 after the last sample once its messages are acknowledged (at most
``ack_timeout`` s in all, SIGINT ends the wait); 3 if stopped by a signal; 4 if the drive ended
in its safe state or the plant state became impossible.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from std_srvs.srv import Trigger

from epw_core.scenario_file import ScenarioFile
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, AuthError, CommandAuth, Freshness
from epw_msgs_py.errors import ContractError
from epw_nodekit.nodebase import ERROR, WARN, SilNode, run_node, stop_requested
from epw_nodekit.params import (
    Spec,
    StartupError,
    declare,
    declare_scenario,
    install_guard,
    name_list,
)
from epw_nodekit.views import ViewSet
from epw_plant.backpressure import RecorderWindow
from epw_plant.commands import CommandGate
from epw_plant.config import PlantConfig
from epw_plant.drive import DriveState, check_state
from epw_plant.liveness import PeerWatch
from epw_plant.node_params import drive_params, node_specs, plant_config_from
from epw_plant.scene import ChairScene
from epw_plant.schedule import RealTimeHealth, RealTimeSchedule, RoundTrips

FREE_RUN_BATCH = 20  # lockstep after a safe stop: samples per 1 ms timer tick
FIRST_STEP = "first step"  # log mark: the graph is up end to end (drills wait for it)
EXIT_FAULT = 4

# codec.plant_payloads order: the controller's state first, then /clock, then the views
_STATE_TOPICS = codec.PLANT_PAYLOAD_TOPICS
_VIEWS = tuple(i for i, t in enumerate(_STATE_TOPICS) if t not in c.CONTROL_TOPICS)


def param_specs(scenario: ScenarioFile) -> list[Spec]:
    """Every parameter of the plant node for ``scenario`` (besides ``scenario``)."""
    return node_specs(PlantConfig.from_file(scenario))


class PlantNode(SilNode):
    """See the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("epw_plant", **kwargs)
        cfg = declare_scenario(self, PlantConfig.from_file)
        specs = node_specs(cfg)
        values = declare(self, specs)
        self.apply_scheduling(values)
        self.commanders = name_list(values["commander"])
        self.scn = scn = plant_config_from(cfg, values)
        self.mode = values["mode"]
        self.rtf = values["rtf"]
        self.warn_period = values["warn_period"]
        self.others = values["wait_for_subscribers"]
        self.ack_timeout = values["ack_timeout"]
        self.timing_file = values["timing_file"]
        self.startup_timeout = values["startup_timeout"]
        self.peer_timeout = values["peer_timeout"]
        self.recorder_timeout = values["recorder_timeout"]
        self.dp = drive_params(values, scn.v_bus_limit)
        self.plant, self.sup = scn.build(self.dp)
        self.ts_ns = scn.ts_ns
        self.n = scn.n_steps
        try:
            self.auth = CommandAuth.from_env()
        except ContractError as err:
            raise StartupError(f"environment {err}") from err
        self._progress_window = Freshness()  # (a recorder's progress, verified with a key)
        self._stats_every = max(1, round(values["stats_period"] / scn.ts))
        self.recorder = RecorderWindow(
            values["recorder_window"] if self.others and self.mode == "lockstep" else 0,
            self.recorder_timeout)
        self.gate = CommandGate(self.sup.n, self.auth, self.ts_ns, c.DRIVE_COMMAND,
                                realtime=self.mode == "realtime")
        self.schedule = RealTimeSchedule()
        self.round_trips = RoundTrips()
        self.missed_at: list[int] = []  # the first 1000 samples run on a held command
        self.rt_health = RealTimeHealth(self.rtf)
        self.watch = PeerWatch(self.peer_timeout, self.startup_timeout)
        install_guard(self, specs, self._apply)

        # subscriptions first: a node seen publishing has its subscriptions already
        spec = c.TOPICS[c.DRIVE_COMMAND]
        self._cmd_sub = self.create_subscription(spec.msg_class, spec.name, self._on_cmd,
                                                 spec.qos, raw=True)
        if self.recorder.window:
            spec = c.topic(c.RECORDER_PROGRESS)
            self.create_subscription(spec.msg_class, spec.name, self._on_progress, spec.qos,
                                     raw=True)
        self.pubs = {t: self.create_publisher(c.TOPICS[t].msg_class, t, c.TOPICS[t].qos)
                     for t in (*_STATE_TOPICS, c.RIGHT_MOTOR_VOLTAGE, c.LEFT_MOTOR_VOLTAGE)}
        self.pubs[c.PLANT_STATS] = self.create_publisher(
            c.topic(c.PLANT_STATS).msg_class, c.PLANT_STATS, c.topic(c.PLANT_STATS).qos)
        scene = c.topic(c.SCENE_CHAIR)
        self.pubs[c.SCENE_CHAIR] = self.create_publisher(scene.msg_class, scene.name, scene.qos)
        self.scene = ChairScene(scn.params, scn.ts, c.ODOM_FRAME)
        self.scene_view = ViewSet([(0, self.pubs[c.SCENE_CHAIR])])
        p = self.pubs
        self._pub_control = (p[c.DRIVE_STATE].publish, p[c.CLOCK].publish)
        self.views = ViewSet([(i, p[_STATE_TOPICS[i]]) for i in _VIEWS])
        self.volt_views = ViewSet(list(enumerate(
            (p[c.RIGHT_MOTOR_VOLTAGE], p[c.LEFT_MOTOR_VOLTAGE]))))
        self.create_service(Trigger, c.RELEASE_BRAKE, self._on_release)
        self.create_service(Trigger, c.SAFE_STOP, self._on_safe_stop)
        self.k = 0
        self.started = False
        self.free_run = False  # lockstep in a safe stop: step without waiting for commands
        self.state_fault = ""
        self._s_fault = 0.0  # centre position at the fault (m)
        self._t_end = 0.0
        self._paced = False  # real time: the schedule runs
        self._rt_timer: Any = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._free_timer: Any = None  # made at a safe stop in lockstep (none on the hot path)
        self._probe: Any = None  # the reference probe (lockstep: made once a step is late)
        self.create_timer(0.05, self._watch, clock=self._steady)
        self.start_diagnostics(self._report, deferred=self.mode == "realtime")
        self.open_part(values["record_dir"], [*self.pubs, c.DRIVE_COMMAND])
        self.get_logger().info(
            f"{self.mode}: {self.n + 1} samples of {scn.ts * 1e3:g} ms "
            f"({scn.duration:g} s), controller input {c.DRIVE_STATE} ({c.PROTOCOL})"
            + (f", rtf {self.rtf:g}" if self.mode == "realtime" else "")
            + f"; inverter limit {self.dp.v_limit or 0:g} V, command timeout "
              f"{self.dp.command_timeout:g} s, commander {','.join(sorted(self.commanders))}")
        if self.auth is None:
            self.get_logger().warning(f"{KEY_ENV} is not set: commands are not authenticated; "
                                      f"any publisher on {c.DRIVE_COMMAND} can drive the chair")

    # --- parameters at run time ----------------------------------------------------------
    def _apply(self, changes: dict[str, Any]) -> str | None:
        if "warn_period" in changes:
            self.warn_period = changes["warn_period"]
        if "stats_period" in changes:
            self._stats_every = max(1, round(changes["stats_period"] / self.scn.ts))
        if "rtf" in changes:
            self.rtf = self.rt_health.rtf = changes["rtf"]
            if self._paced:
                self._start_timer()
        return None

    # --- start ---------------------------------------------------------------------------
    def start(self, stop: Any) -> None:
        # (topic -> (peer role, strict)): the controller must be subscribed to its input;
        # the node publishing references need only be up, checked on /clock's entry (a bag
        # replayer publishes references without reading the drive state; a reference node
        # late to the drive state's first samples joins, the state being transient local)
        needs: dict[str, tuple[str | None, bool]] = {
            c.CLOCK: (c.WHEEL_REFERENCE, False), c.DRIVE_STATE: (c.DRIVE_COMMAND, True)}
        pubs = [(pub, t, *needs.get(t, (None, False))) for t, pub in self.pubs.items()]
        # a blocking wait is right here: start() runs before the executor spins, and nothing
        # may be served before the subscribers of sample 0 are there
        ready, why = self.wait_subscribers(pubs, self.others, stop, self.startup_timeout)
        if not ready and why is None:
            return  # a signal
        self.watch.start(time.perf_counter())
        self.started = True
        if why is not None:
            self.get_logger().error(f"start-up: still missing after {self.startup_timeout:g} "
                                    f"s: {why}")
            self._fault(f"start-up timeout: {why}")
        else:
            self.get_logger().info("subscribers ready; step 0")
        self._publish_state()
        # real time: the clock starts with the first step, once sample 0's commands are in
        # (the loop is closed end to end); a drive already faulted at start-up runs on now

    def _start_timer(self) -> None:
        """(Re)start the real-time schedule: sample k is now.  The deadlines are a timer of
        the executor's own loop (rclpy's EventsExecutor), the cheapest wait measured here
        (``benchmarks/bench_wait.py``): the commands' callbacks need no return to Python
        between two events, as ``spin_once`` would (real time A/B, same run, 2 x 11,501
        samples: 10-16 late + missed with the timer against 34-74 with ``spin_once``)."""
        self.schedule.anchor(time.monotonic(), self.k, self.scn.ts, self.rtf)
        self._paced = True
        if self._rt_timer is not None:
            self.destroy_timer(self._rt_timer)
        self._rt_timer = self.create_timer(self.scn.ts / self.rtf, self._on_tick,
                                           clock=self._steady)

    def _on_tick(self) -> None:
        if self._paced and not self.finished:
            # a tick a tenth of a period before its deadline counts as on time (a timer
            # of the same clock never fires early; this only absorbs rounding)
            early = 0.1 * self.schedule.period
            self.schedule.tick(self.k, lambda: time.monotonic() + early, self._step_due)

    def _step_due(self) -> int | None:
        """One step of the real-time schedule: the new sample, None once the run is over."""
        self._advance()
        return None if self.finished else self.k

    # --- commands --------------------------------------------------------------------------
    def _on_cmd(self, data: bytes) -> None:
        if self.finished:
            return
        self.write_part(c.DRIVE_COMMAND, data, self.k * self.ts_ns)  # the drive's input log
        try:
            stamp, v_d, v_q, tags = codec.decode_drive_command(data)
        except ContractError as err:
            self.warn(*self.gate.malformed(err))
            return
        refusal = self.gate.check(self.k, stamp, v_d, v_q, tags)
        if refusal is not None:
            self.warn(*refusal)
            return
        sup = self.sup
        running = sup.state is DriveState.RUNNING
        both = sup.command_pair(self.k, v_d, v_q)
        if running and sup.state is not DriveState.RUNNING:
            self._on_fault()
            return
        if both:
            self.round_trips.answered(self.k, time.perf_counter())
            if self.mode == "lockstep" and not self.free_run:
                self._advance()
            elif self.mode == "realtime" and self.started and not self._paced:
                self._advance()  # sample 0, the first step: real time starts now
                self._start_timer()
            elif self.mode == "realtime":
                self.slack()  # the sample's commands are in: time to spare until its deadline

    # --- one sample ----------------------------------------------------------------------
    def _publish_state(self) -> None:
        out, stamp = self.plant.output(), self.k * self.ts_ns
        state, clock = self._pub_control
        first = codec.drive_state_payload(out, stamp, self.auth)  # (tagged)
        state(first)  # first: the controller waits for it
        self.round_trips.sent(self.k, time.perf_counter())
        data = (first, *codec.plant_rest_payloads(out, stamp))  # = codec.plant_payloads
        clock(data[1])
        for i, publish in self.views.due(self.k):
            publish(data[i])
        write = self.write_part
        for topic, payload in zip(_STATE_TOPICS, data):
            write(topic, payload, stamp)
        if self.scene.due(self.k):  # (~30 Hz of simulated time: a viewer's rate)
            markers = self.scene.payload(self.k, stamp, out.pose)
            for _i, publish in self.scene_view.due(self.k):
                publish(markers)
            write(c.SCENE_CHAIR, markers, stamp)

    def _advance(self) -> None:
        """Apply the actuation of sample k (the supervisor's) and go to k + 1."""
        k = self.k
        plant = self.plant
        sup = self.sup
        x = plant.stepper.x
        before = sup.state
        missed = sup.n.missed
        act = sup.actuate(k, (x[0], x[2]), (x[1], x[3]))
        if sup.n.missed != missed and len(self.missed_at) < 1000:
            self.missed_at.append(k)
        if act.state is not before:
            self._on_transition(before)
        if k < self.n:
            applied = plant.step(act.v_d, act.v_q, sup.brake.force if act.braking else None)
        else:
            applied = plant.preview(act.v_d, act.v_q)
        stamp = k * self.ts_ns
        watch = self.watch
        now = time.perf_counter()
        if not watch.has_stepped:
            self.get_logger().info(f"{FIRST_STEP}: the commands of sample 0 came "
                                   f"{now - watch.t_start:.3f} s after step 0 was served")
        watch.stepped(now)
        bad = check_state(plant.stepper.x, self.dp) if k < self.n else None
        if bad is not None:
            # nothing sensible follows an impossible state: end the run with what is recorded
            self.state_fault = str(bad)
            self.get_logger().error(f"t={(k + 1) * self.scn.ts:.3f} s: {bad}; the run ends "
                                    "(safe state)")
            sup.fault(k, str(bad))
            self._end()
            return
        if k < self.n:
            self.k = k + 1
            # the recorder behind: the state goes out once it catches up (or is given up)
            if not self.recorder.hold(self.k, time.monotonic()):
                self._publish_state()
        volts = codec.voltage_payloads(applied, stamp)
        for i, publish in self.volt_views.due(k):
            publish(volts[i])
        t = self.k * self.ts_ns  # (after the state of k + 1, as a recorder receives them)
        self.write_part(c.RIGHT_MOTOR_VOLTAGE, volts[0], t)
        self.write_part(c.LEFT_MOTOR_VOLTAGE, volts[1], t)
        if self._paced:
            n = sup.n
            warning = self.rt_health.update(k, n.late + n.missed)
            if warning is not None:
                self.get_logger().warning(f"t={k * self.scn.ts:.3f} s: {warning}")
        if k == self.n or k % self._stats_every == 0:
            self._publish_stats(stamp, k + 1)
        if k == self.n:
            self._end()

    def _end(self) -> None:
        self._t_end = time.perf_counter()
        self._stop_free_run()
        self.end_run()

    def _free_step(self) -> None:
        """Lockstep in a safe stop: the plant simulates on by itself."""
        for _ in range(FREE_RUN_BATCH):
            if self.finished or self.recorder.blocked or not self.free_run:
                return
            self._advance()

    def _stop_free_run(self) -> None:
        if self._free_timer is not None:
            self.destroy_timer(self._free_timer)
            self._free_timer = None

    def _publish_stats(self, stamp: int, steps: int) -> None:
        n = self.sup.n
        data = codec.plant_stats(stamp, n.late, n.missed, self.schedule.overruns, steps)
        self.pubs[c.PLANT_STATS].publish(data)
        self.write_part(c.PLANT_STATS, data, self.k * self.ts_ns)

    # --- faults ----------------------------------------------------------------------------
    def _fault(self, why: str) -> None:
        if self.sup.fault(self.k, why):
            self._on_fault()

    def _on_fault(self) -> None:
        """The supervisor just entered its safe stop."""
        x = self.plant.stepper.x
        self._s_fault = 0.5 * (x[0] + x[2])
        self.get_logger().error(
            f"SAFE STOP at t={self.k * self.scn.ts:.3f} s: {self.sup.fault_reason}; active "
            f"short circuit, parking brake below {self.dp.brake.engage_speed:g} m/s")
        if self.mode == "realtime" and self.started and not self._paced:
            self._start_timer()  # faulted before the first step: the run goes on without it
        if self.mode == "lockstep" and self.started and not self.free_run:
            self.free_run = True
            if self._free_timer is None:
                self._free_timer = self.create_timer(0.001, self._free_step,
                                                     clock=self._steady)

    def _on_transition(self, before: DriveState) -> None:
        st = self.sup.state
        if before is DriveState.RUNNING:
            self._on_fault()
        elif st is DriveState.HELD:
            x = self.plant.stepper.x
            fk = self.sup.fault_k or 0
            self.get_logger().warning(
                f"parking brake holding at t={self.k * self.scn.ts:.3f} s, "
                f"{(self.k - fk) * self.scn.ts:.3f} s and "
                f"{0.5 * (x[0] + x[2]) - self._s_fault:.3f} m after the safe stop began")

    def _probe_reference(self) -> None:
        """Subscribe to the reference (transient local: the newest reference the reference
        node sent arrives at once) for the rest of the run; see ``epw_plant.liveness``."""
        spec = c.TOPICS[c.WHEEL_REFERENCE]

        def on_ref(data: bytes) -> None:
            try:
                stamp: int | None = codec.stamp_ns(data)
            except Exception:  # noqa: BLE001 (a malformed reference says nothing)
                stamp = None
            self.watch.reference(stamp, time.perf_counter())

        def on_matched(status: Any) -> None:
            if status.current_count > 0:
                self.watch.probe_matched(time.perf_counter())
        self._probe = self.create_subscription(
            spec.msg_class, spec.name, on_ref, spec.qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(matched=on_matched))

    def _commanding(self) -> set[str]:
        """Names of the nodes publishing commands (from the ROS graph)."""
        return {n for _, n in self.role_nodes(c.DRIVE_COMMAND)}

    def _missing_peer(self) -> str:
        return self.watch.missing(self._commanding(), self.commanders,
                                  bool(self.role_nodes(c.WHEEL_REFERENCE)), self.k * self.ts_ns)

    def _watch(self) -> None:
        """Wall-clock liveness (every 50 ms): a lost peer, a stalled recorder."""
        if self.finished or not self.started:
            return
        rec = self.recorder
        if rec.expired(time.monotonic()):
            self.get_logger().error(
                f"recorder stalled: no progress past sample {rec.recorded_k} for "
                f"{rec.timeout:g} s; going on without it (samples it misses are "
                "lost from the bag; counted as unwatched)")
            self._publish_state()
            return
        watch = self.watch
        if self.mode == "realtime" and self.sup.state is DriveState.RUNNING:
            waited = watch.first_command_report(time.perf_counter(), self.sup.armed)
            if waited is not None:  # (what a user, or a drill, needs to see why it waits)
                self.get_logger().warning(
                    f"waiting {waited:.0f} s for the commands of sample 0: "
                    f"{self._cmd_sub.get_publisher_count()} {c.DRIVE_COMMAND} publisher(s) "
                    f"matched; {self._missing_peer()}")
        if (self.mode == "realtime" and self.sup.state is DriveState.RUNNING
                and watch.no_first_command(time.perf_counter(), self.sup.armed)):
            self._fault(f"no valid command within startup_timeout {self.startup_timeout:g} s "
                        f"of the start: {self._missing_peer()}")
        if self.mode != "lockstep" or self.free_run or rec.blocked:
            return
        now = time.perf_counter()
        if watch.wants_probe(now):
            self._probe_reference()
        elif watch.probing and watch.matched_at is None and self._probe.get_publisher_count():
            watch.probe_matched(now)  # (its matched event can precede the executor's callback)
        if watch.peer_lost(now, self.k * self.ts_ns):
            who = self._missing_peer()
            which = "peer_timeout" if watch.has_stepped else "startup_timeout"
            self.get_logger().error(f"lockstep: no command for t={self.k * self.scn.ts:.3f} "
                                    f"s within {which} {watch.timeout:g} s: {who}")
            self._fault(f"peer lost: {who}")

    def _on_progress(self, data: bytes) -> None:
        try:
            stamp = codec.decode_progress(data, self.auth)
        except AuthError as err:
            self.warn("progress_forged", f"{c.RECORDER_PROGRESS}: message refused: {err}")
            return
        except ContractError as err:
            self.warn("progress", f"{c.RECORDER_PROGRESS}: message rejected ({err})")
            return
        if self.auth is not None and not self._progress_window.take(stamp):
            self.warn("progress_replayed", f"{c.RECORDER_PROGRESS}: message refused: stamp "
                      f"{stamp} ns is not newer than the last taken: a replay")
            return
        recorded_k = stamp // self.ts_ns
        if self.recorder.progress(recorded_k, self.k):
            self._publish_state()

    # --- services --------------------------------------------------------------------------
    def _on_release(self, _req: Any, resp: Any) -> Any:
        alive = None
        if self.mode == "lockstep":
            cmd = self._commanding()
            alive = bool(cmd & self.commanders) if self.commanders else bool(cmd)
        ok, text = self.sup.release(self.k, alive)
        resp.success, resp.message = ok, text
        if ok:
            self.get_logger().warning(f"{c.RELEASE_BRAKE}: {text}")
        else:
            self.get_logger().info(f"{c.RELEASE_BRAKE}: refused: {text}")
        if ok and self.free_run:
            self.free_run = False
            self._stop_free_run()
            self.watch.stepped(time.perf_counter())
        return resp

    def _on_safe_stop(self, _req: Any, resp: Any) -> Any:
        if self.sup.state is not DriveState.RUNNING:
            resp.success, resp.message = True, f"already {self.sup.state.value}"
        else:
            self._fault("operator stop (service)")
            resp.success, resp.message = True, "safe stop: active short circuit, then brake"
        return resp

    # --- health ----------------------------------------------------------------------------
    def record_time_ns(self) -> int:
        return self.k * self.ts_ns

    def _report(self) -> tuple[int, str, dict[str, Any]]:
        level, text, values = self.sup.report()
        values.update(sample=self.k, t=f"{self.k * self.scn.ts:.3f}", mode=self.mode,
                      authenticated=self.auth is not None,
                      overrun_steps=self.schedule.overruns,
                      recorder="lost" if self.recorder.lost else "ok",
                      unwatched_samples=self.recorder.unwatched)
        progress = {f"refused_{k}": v for k, v in sorted(self.problems.items())
                    if k.startswith("progress")}  # (a recorder's progress refused)
        values.update(progress)
        if self.state_fault:
            return ERROR, self.state_fault, values
        if self.mode == "realtime":
            values.update(realtime_lost_share=f"{self.rt_health.share:.4f}",
                          round_trip_p99_ms=f"{self.round_trips.p99() * 1e3:.3f}")
        if level < WARN and self.rt_health.behind:
            return WARN, (f"running; real time not holding: {100 * self.rt_health.share:.1f} "
                          "% of the last samples late or missed (try a lower rtf)"), values
        if level < WARN and (self.auth is None or self.recorder.lost or progress):
            return WARN, "running; " + ("recorder lost" if self.recorder.lost
                                        else "commands not authenticated" if self.auth is None
                                        else "recorder progress refused (see values)"), values
        return level, text, values

    # --- end -----------------------------------------------------------------------------
    def _drive_outcome(self) -> dict[str, Any]:
        sup = self.sup
        ts = self.scn.ts
        return {"state": sup.state.value, "fault": sup.fault_reason or self.state_fault,
                "fault_t": None if sup.fault_k is None else sup.fault_k * ts,
                "held_t": None if sup.stopped_k is None else sup.stopped_k * ts,
                "counters": vars(sup.n), "unwatched": self.recorder.unwatched,
                "max_command_gap_s": sup.max_gap,
                "recorder_lost": self.recorder.lost}

    def finish(self, executor: Any) -> None:
        self._paced = False
        self._stop_free_run()
        log = self.get_logger()
        self.publish_diagnostics()
        if not self.finished:
            log.warning(f"stopped by a signal at sample {self.k} of {self.n}")
            self.exit_code = 3
            return
        wall = self._t_end - self.watch.t_start
        steps = self.k + 1
        rate = steps / wall if wall > 0 else math.inf
        rtf = steps * self.scn.ts / wall if wall > 0 else math.inf
        # bounded in all, and answering SIGINT: a dead subscriber never acknowledges
        deadline = time.monotonic() + self.ack_timeout
        pending = list(self.pubs.values())
        while pending and time.monotonic() < deadline and not stop_requested():
            pending = [p for p in pending
                       if not p.wait_for_all_acked(Duration(nanoseconds=50_000_000))]
        n = self.sup.n
        log.info(
            f"done: {steps} samples in {wall:.3f} s wall ({rate:.0f} steps/s, real-time "
            f"factor {rtf:.2f}); late commands {n.late}, missed samples {n.missed}, overrun "
            f"steps {self.schedule.overruns}, refused {n.refused}, clamped {n.clamped}; drive "
            f"{self.sup.state.value}"
            + ("" if not pending else f"; {len(pending)} topic(s) not acknowledged in time")
        )
        if self.sup.state is not DriveState.RUNNING or self.state_fault:
            log.error(f"the run ended in the safe state: {self.sup.fault_reason}")
            self.exit_code = EXIT_FAULT
        if self.timing_file:
            with open(self.timing_file, "w") as f:
                json.dump({"mode": self.mode, "steps": steps, "wall_s": wall,
                           "steps_per_s": rate, "real_time_factor": rtf, "ts_s": self.scn.ts,
                           "late": n.late, "missed": n.missed,
                           "overruns": self.schedule.overruns,
                           "round_trip_s": self.round_trips.summary(),
                           "missed_at": self.missed_at,
                           "drive": self._drive_outcome()}, f)


def main(argv: list[str] | None = None) -> int:
    """``python -m epw_plant [--ros-args ...]``; ``--help`` lists every parameter."""
    from epw_nodekit.params import help_specs

    return run_node("epw_plant", PlantNode, argv, specs=lambda: help_specs(param_specs),
                    about=__doc__ or "")
