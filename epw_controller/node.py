"""The controller node: SMC / FSMC of both wheels from the measured state and the reference.

For each sample it collects, by header stamp, ``/epw/wheel_states`` (wheel angles, speeds),
both ``/epw/<side>_motor/current`` (i_d, i_q) and ``/epw/wheel_reference`` (the reference at
t_k and t_k + Ts); as soon as the four messages of one stamp are there it runs
``SlidingModeController.update`` and publishes both ``cmd_voltage`` messages, then
``/epw/sliding_surface``, stamped like its inputs.  Samples are taken in order: a complete
sample newer than the one awaited (possible in real-time mode) supersedes the older ones.

Messages are refused with a throttled warning (and the node goes on with what it has) when
they break the contract (NaN/inf, wrong joint names or point count), when their stamp is older
than the sample awaited (stale), more than ``stamp_window`` samples ahead (future), off the
sample grid, or a second message for the same stamp.

Behind the plant (joining a running SIL after a restart, or lagging in real time): the node
runs the law on every complete sample in order, so its memory (the differentiated speed
error) stays exact, but publishes commands only for the newest wheel state it has: the plant
would refuse the others as stale.  Until its first complete sample it takes inputs of any
stamp (they are transient local: it gets the last samples the plant and the reference node
sent).

Measurements the plant cannot have made and references no reference node would send (beyond
the drive's self-check bounds, ``epw_controller.inputs``) are refused; a second, different
message for a stamp is reported as a conflicting publisher.

Commands carry the tag of ``EPW_COMMAND_KEY`` (``epw_msgs_py.auth``) when it is set.

``controller.*`` parameters may change while running (the differentiator history is kept).
"""

from __future__ import annotations

from typing import Any

from epw_controller.inputs import CURRENT, REFERENCE, WHEEL_STATES, implausible
from epw_controller.smc import ControllerParams, Measurement, SlidingModeController
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import CommandAuth
from epw_msgs_py.errors import ContractError
from epw_msgs_py.runtime.nodebase import SilNode, run_node, stop_requested
from epw_msgs_py.runtime.params import (
    Spec,
    StartupError,
    common_specs,
    controller_params,
    controller_specs,
    declare,
    declare_scenario,
    install_guard,
    name_list,
    runtime_specs,
    scenario_from,
    table1_specs,
)
from epw_plant.drive import DriveParams
from epw_sil.offline import make_parts
from epw_sil.scenario import Scenario

_WS, _CR, _CL, _REF = range(4)
_TOPICS = (c.WHEEL_STATES, c.RIGHT_MOTOR_CURRENT, c.LEFT_MOTOR_CURRENT, c.WHEEL_REFERENCE)
_KINDS = (WHEEL_STATES, CURRENT, CURRENT, REFERENCE)


def own_specs() -> list[Spec]:
    """The controller node's own parameters."""
    return [
        Spec("stamp_window", 1000, "1", "how many samples ahead of the awaited one an input "
             "may be stamped (further ahead: rejected as future)", 1, 100000),
    ]


def param_specs(scn: Scenario) -> list[Spec]:
    """Every parameter of the controller node for scenario ``scn`` (besides ``scenario``)."""
    return (common_specs(scn) + controller_specs(scn) + table1_specs(scn.params)
            + own_specs() + runtime_specs())


class ControllerNode(SilNode):
    """See the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("epw_controller", **kwargs)
        scn = declare_scenario(self)
        specs = param_specs(scn)
        values = declare(self, specs)
        self.apply_scheduling(values)
        self.commanders = name_list(values["commander"])
        self.scn = scn = scenario_from(scn, values)
        try:
            self.auth = CommandAuth.from_env()
        except ContractError as err:
            raise StartupError(f"environment {err}") from err
        self.startup_timeout = values["startup_timeout"]
        self.bounds = DriveParams()  # what the plant's own self-check calls impossible
        self.R = scn.params.R
        self.ctl: SlidingModeController = make_parts(scn)[2]
        self.ts_ns = scn.ts_ns
        self.n = scn.n_steps
        self.window = values["stamp_window"] * self.ts_ns
        self.warn_period = values["warn_period"]
        self.others = values["wait_for_subscribers"]
        install_guard(self, specs, self._apply)

        self._ready = False
        self.k = 0  # next sample to compute
        self._newest_state = -1  # newest wheel_states stamp taken (ns)
        self.n_behind = 0  # samples computed without publishing (behind the plant)
        # stamp -> [wheel_states, current right, current left, reference] (decoded)
        self._pending: dict[int, list[Any]] = {}
        decoders = (
            lambda d: codec.decode_wheel_states(d),
            lambda d: codec.decode_vector3_stamped(d),
            lambda d: codec.decode_vector3_stamped(d),
            lambda d: codec.decode_wheel_reference(d, self.ts_ns),
        )
        for i, topic in enumerate(_TOPICS):
            self.create_subscription(
                c.TOPICS[topic].msg_class, topic,
                lambda data, i=i, dec=decoders[i]: self._on_input(i, dec, data),
                c.TOPICS[topic].qos, raw=True,
            )
        # publishers after the subscriptions: a node seen publishing commands (the plant's
        # test for "the controller is up") has its subscriptions already
        mk = self.create_publisher
        self.pubs = [mk(c.TOPICS[t].msg_class, t, c.TOPICS[t].qos) for t in (
            c.RIGHT_MOTOR_CMD_VOLTAGE, c.LEFT_MOTOR_CMD_VOLTAGE, c.SLIDING_SURFACE)]
        self._publish = [p.publish for p in self.pubs]
        self.start_diagnostics(lambda: self.problem_report(
            "running" if self._ready else "waiting for inputs",
            {"next_sample": self.k, "authenticated": self.auth is not None,
             "samples_behind_plant": self.n_behind}))
        self.get_logger().info(f"{scn.controller.kind}: k = ({scn.controller.k_right:g}, "
                               f"{scn.controller.k_left:g}) 1/s, Ts {scn.ts * 1e3:g} ms")

    def _apply(self, changes: dict[str, Any]) -> str | None:
        if "warn_period" in changes:
            self.warn_period = changes["warn_period"]
        if any(k.startswith("controller.") for k in changes):
            try:
                new: ControllerParams = controller_params(self.ctl.params, changes)
                self.ctl.retune(new)
            except ValueError as err:
                return str(err)
            self.get_logger().info(f"controller parameters now {new}")
        return None

    def _on_input(self, i: int, decode: Any, data: bytes) -> None:
        topic = _TOPICS[i]
        try:
            msg = decode(data)
        except ContractError as err:
            self.warn(f"bad{i}", f"{topic}: message rejected ({err}); waiting for a valid one")
            return
        stamp = msg[0]
        bad = implausible(_KINDS[i], msg, self.bounds, self.R)
        if bad:
            self.warn(f"range{i}", f"{topic}: message rejected: {bad}")
            return
        if i == _REF and msg[1] != self.ts_ns:
            self.warn(f"dt{i}", f"{topic}: message rejected: point 1 is {msg[1]} ns ahead, "
                      f"the sample period is {self.ts_ns} ns")
            return
        if stamp % self.ts_ns:
            self.warn(f"grid{i}", f"{topic}: message rejected: stamp t={stamp * 1e-9:.9f} s "
                      f"is not on the {self.ts_ns} ns sample grid")
            return
        expected = self.k * self.ts_ns
        if not self._ready:
            pass  # joining: any stamp (see the module doc)
        elif stamp < expected:
            self.warn(f"stale{i}", f"{topic}: message rejected: stale stamp "
                      f"t={stamp * 1e-9:.6f} s, awaiting t={expected * 1e-9:.6f} s")
            return
        if stamp > expected + self.window:
            self.warn(f"future{i}", f"{topic}: message rejected: future stamp "
                      f"t={stamp * 1e-9:.6f} s, awaiting t={expected * 1e-9:.6f} s")
            return
        slot = self._pending.get(stamp)
        if slot is None:
            slot = self._pending[stamp] = [None, None, None, None]
        elif slot[i] is not None:
            if slot[i] != msg:  # not a redelivery: another node publishes this input
                self.warn(f"conflict{i}", f"{topic}: a different message for "
                          f"t={stamp * 1e-9:.6f} s: another publisher sends this input "
                          "(inputs are not authenticated); keeping the first")
            else:
                self.warn(f"dup{i}", f"{topic}: second message for t={stamp * 1e-9:.6f} s "
                          "ignored (keeping the first)")
            return
        slot[i] = msg
        if i == _WS and stamp > self._newest_state:
            self._newest_state = stamp
        if None not in slot:
            self._compute(stamp, slot)

    def _compute(self, stamp: int, slot: list[Any]) -> None:
        if not self._ready:
            pubs = [(self.pubs[0], c.RIGHT_MOTOR_CMD_VOLTAGE, c.WHEEL_STATES, True),
                    (self.pubs[1], c.LEFT_MOTOR_CMD_VOLTAGE, c.WHEEL_STATES, True),
                    (self.pubs[2], c.SLIDING_SURFACE, None, False)]
            ready, why = self.wait_subscribers(pubs, self.others, stop_requested,
                                               self.startup_timeout)
            if not ready and why is None:
                return
            if why is not None:
                self.get_logger().warning(f"start-up: going on after {self.startup_timeout:g} "
                                          f"s without: {why}")
            self._ready = True
        self.set_sim_time(stamp)
        ws, cr, cl, ref = slot
        meas = Measurement(ws[1], ws[2], (cr[1], cl[1]), (cr[2], cl[2]))
        cmd = self.ctl.update(meas, ref[2], ref[3])
        k = stamp // self.ts_ns
        if k != self.k and self.k:
            self.warn("skip", f"samples {self.k}..{k - 1} never completed; went on with {k}")
        self.k = k + 1
        pending = self._pending
        for s in [s for s in pending if s <= stamp]:
            del pending[s]
        if stamp < self._newest_state:
            # behind the plant (real time, or joining): the command would come too late;
            # the law ran to keep its memory exact, the plant needs the newest sample's
            self.n_behind += 1
            return
        auth = self.auth
        tags = (0.0, 0.0) if auth is None else (
            auth.tag(0, stamp, cmd.v_d[0], cmd.v_q[0]), auth.tag(1, stamp, cmd.v_d[1], cmd.v_q[1]))
        for publish, data in zip(self._publish, codec.command_payloads(cmd, stamp, tags)):
            publish(data)


def main(argv: list[str] | None = None) -> int:
    """``python -m epw_controller [--ros-args ...]``; ``--help`` lists every parameter."""
    from epw_msgs_py.runtime.params import help_specs

    return run_node("epw_controller", ControllerNode, argv, specs=lambda: help_specs(param_specs),
                    about=__doc__ or "")
