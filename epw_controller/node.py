"""The controller node: SMC / FSMC of both wheels from the measured state and the reference.

For each sample it pairs, by header stamp, ``/epw/drive/state`` (wheel angles and speeds,
both motors' i_d and i_q) with ``/epw/wheel_reference`` (the reference at t_k and t_k + Ts);
as soon as both messages of one stamp are there it runs ``SlidingModeController.update`` and
publishes ``/epw/drive/cmd_voltage`` (both motors' v_d, v_q and tags), stamped like its
inputs.  ``/epw/sliding_surface`` is a view (``epw_nodekit.views``): published only
while something subscribes.  Samples are taken in order: a complete
sample newer than the one awaited (possible in real-time mode) supersedes the older ones.

The grouping by stamp is ``epw_controller.grouping.StampGrouping``; this node decodes, checks
plausibility and runs the law.  Messages are refused with a throttled warning (and the node
goes on with what it has) when they break the contract (NaN/inf, wrong joint names or point
count), when their stamp is older than the sample awaited (stale), more than ``stamp_window``
samples ahead (future), off the sample grid, or a second message for the same stamp.

Behind the plant (joining a running SIL after a restart, or lagging in real time): the node
runs the law on every complete sample in order, so its memory (the differentiated speed
error) stays exact, but publishes commands only for the newest wheel state it has: the plant
would refuse the others as stale.  Until its first complete sample it takes inputs of any
stamp (they are transient local: it gets the last samples the plant and the reference node
sent).

Measurements the plant cannot have made and references no reference node would send (beyond
the drive's self-check bounds, ``epw_controller.inputs``) are refused; a second, different
message for a stamp is reported as a conflicting publisher.

With ``EPW_COMMAND_KEY`` set (``epw_msgs_py.auth``) commands carry its tags, and a drive
state or reference whose tag does not verify (not from the plant or the reference node:
forged, or recorded in another run) is refused before anything else, counted
(``refused_forged0`` / ``refused_forged1`` in ``/diagnostics``); without it inputs are taken
untagged and the node warns once.

``controller.*`` parameters may change while running (the differentiator history is kept).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from epw_controller.config import ControllerConfig
from epw_controller.grouping import StampGrouping
from epw_controller.inputs import DRIVE_STATE, REFERENCE, implausible
from epw_controller.node_params import controller_config_from, controller_params, node_specs
from epw_controller.smc import ControllerParams, Measurement, SlidingModeController
from epw_core.scenario_file import ScenarioFile
from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import KEY_ENV, AuthError, CommandAuth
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
from epw_plant.drive import DriveParams

_REF = 1  # input index of the reference
_TOPICS = (c.DRIVE_STATE, c.WHEEL_REFERENCE)
_KINDS = (DRIVE_STATE, REFERENCE)


def param_specs(scenario: ScenarioFile) -> list[Spec]:
    """Every parameter of the controller node for ``scenario`` (besides ``scenario``)."""
    return node_specs(ControllerConfig.from_file(scenario))


class ControllerNode(SilNode):
    """See the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("epw_controller", **kwargs)
        cfg = declare_scenario(self, ControllerConfig.from_file)
        specs = node_specs(cfg)
        values = declare(self, specs)
        self.apply_scheduling(values)
        self.commanders = name_list(values["commander"])
        self.scn = scn = controller_config_from(cfg, values)
        try:
            self.auth = CommandAuth.from_env()
        except ContractError as err:
            raise StartupError(f"environment {err}") from err
        self.startup_timeout = values["startup_timeout"]
        self.bounds = DriveParams()  # what the plant's own self-check calls impossible
        self.R = scn.params.R
        self.ctl: SlidingModeController = scn.build()
        self.ts_ns = scn.ts_ns
        self.n = scn.n_steps
        self.inputs = StampGrouping(self.ts_ns, values["stamp_window"], _TOPICS)
        self.warn_period = values["warn_period"]
        self.others = values["wait_for_subscribers"]
        install_guard(self, specs, self._apply)

        self._ready = False  # the subscribers of the commands are there
        self._held: list[int] | None = None  # complete samples (stamps) awaiting them
        self.n_behind = 0  # samples computed without publishing (behind the plant)
        auth = self.auth
        decoders: tuple[Callable[[bytes], Any], ...] = (
            lambda d: codec.decode_drive_state(d, auth),
            lambda d: codec.decode_wheel_reference(d, self.ts_ns, auth),
        )
        for i, topic in enumerate(_TOPICS):
            self.create_subscription(
                c.TOPICS[topic].msg_class, topic,
                functools.partial(self._on_input, i, decoders[i]),
                c.TOPICS[topic].qos, raw=True,
            )
        # publishers after the subscriptions: a node seen publishing commands (the plant's
        # test for "the controller is up") has its subscriptions already
        mk = self.create_publisher
        self.pubs = [mk(c.TOPICS[t].msg_class, t, c.TOPICS[t].qos)
                     for t in codec.COMMAND_PAYLOAD_TOPICS]
        self._publish_cmd = self.pubs[0].publish
        self.views = ViewSet([(1, self.pubs[1])])
        self.start_diagnostics(lambda: self.problem_report(
            "running" if self._ready else "waiting for inputs",
            {"next_sample": self.inputs.k, "authenticated": self.auth is not None,
             "samples_behind_plant": self.n_behind}), deferred=True)
        self.open_part(values["record_dir"], [c.SLIDING_SURFACE])
        self.get_logger().info(f"{scn.controller.kind}: k = ({scn.controller.k_right:g}, "
                               f"{scn.controller.k_left:g}) 1/s, Ts {scn.ts * 1e3:g} ms")
        if auth is None:
            self.get_logger().warning(f"{KEY_ENV} is not set: inputs are not authenticated "
                                      "and commands carry no tags")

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
        except AuthError as err:
            self.warn(f"forged{i}", f"{topic}: message refused: {err}")
            return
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
        refusal, slot = self.inputs.add(i, msg)
        if refusal is not None:
            self.warn(*refusal)
        elif slot is not None:
            if self._ready:
                self._compute(stamp, slot)
            else:
                self._hold(stamp)

    def _hold(self, stamp: int) -> None:
        """A complete sample before the commands' subscribers are known: keep it (and the
        ones completing meanwhile) until they are, without blocking the executor."""
        if self._held is not None:
            self._held.append(stamp)
            return
        self._held = [stamp]
        pubs = [(self.pubs[0], c.DRIVE_COMMAND, c.DRIVE_STATE, True),
                (self.pubs[1], c.SLIDING_SURFACE, None, False)]
        self.when_subscribers_ready(pubs, self.others, self._on_ready, self.startup_timeout)

    def _on_ready(self, why: str | None) -> None:
        if why is not None:
            self.get_logger().warning(f"start-up: going on after {self.startup_timeout:g} "
                                      f"s without: {why}")
        self._ready = True
        held, self._held = self._held or [], None
        for stamp in held:  # in the order they completed; those passed are gone
            slot = self.inputs.complete(stamp)
            if slot is not None:
                self._compute(stamp, slot)

    def _compute(self, stamp: int, slot: list[Any]) -> None:
        st, ref = slot
        meas = Measurement(st[1], st[2], st[3], st[4])
        cmd = self.ctl.update(meas, ref[2], ref[3])
        skipped, behind = self.inputs.take(stamp)
        if skipped:
            self.warn("skip", f"samples {skipped.start}..{skipped.stop - 1} never completed; "
                      f"went on with {skipped.stop}")
        if behind:
            # behind the plant (real time, or joining): the command would come too late;
            # the law ran to keep its memory exact, the plant needs the newest sample's
            self.n_behind += 1
            self.set_sim_time(stamp)
            return
        auth = self.auth
        tags = (0.0, 0.0) if auth is None else (
            auth.tag(0, stamp, cmd.v_d[0], cmd.v_q[0]), auth.tag(1, stamp, cmd.v_d[1], cmd.v_q[1]))
        data = codec.command_payloads(cmd, stamp, tags)
        self._publish_cmd(data[0])
        self.set_sim_time(stamp)  # (the node's clock: after the command, off its path)
        for i, publish in self.views.due(stamp // self.ts_ns):
            publish(data[i])
        self.write_part(c.SLIDING_SURFACE, data[1], stamp)  # (the plant logs the command)
        self.slack()  # the command is out: time to spare until the next sample


def main(argv: list[str] | None = None) -> int:
    """``python -m epw_controller [--ros-args ...]``; ``--help`` lists every parameter."""
    from epw_nodekit.params import help_specs

    return run_node("epw_controller", ControllerNode, argv, specs=lambda: help_specs(param_specs),
                    about=__doc__ or "")
