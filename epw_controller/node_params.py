"""The controller node's ROS parameters: its scenario section, its Table 1 model, own settings.

Defaults come from the node's ``ControllerConfig`` (the scenario file); ``controller_config_from``
maps the declared values back, ``controller_params`` applies run-time changes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from epw_controller.config import ControllerConfig
from epw_controller.smc import KINDS, MAX_DELAY_COMPENSATION, ControllerParams
from epw_nodekit.params import Spec, common_specs, fitting, grid_from, runtime_specs, section
from epw_plant.node_params import table1_from, table1_specs


def controller_specs(cfg: ControllerConfig) -> list[Spec]:
    """The scenario's controller section (all of it may change at run time)."""
    cp = cfg.controller
    return [
        Spec("controller.kind", cp.kind, "", "robust term: fsmc (fuzzy), smc (sign) or "
             "ifsmc (fuzzy + integral of the surface)",
             choices=KINDS, dynamic=True),
        Spec("controller.k_right", float(cp.k_right), "1/s", "surface gain k1, right wheel",
             1e-3, 1e4, dynamic=True),
        Spec("controller.k_left", float(cp.k_left), "1/s", "surface gain k2, left wheel",
             1e-3, 1e4, dynamic=True),
        Spec("controller.smc_gain", float(cp.smc_gain), "V", "SMC switching gain U",
             1e-3, 1000.0, dynamic=True),
        Spec("controller.fuzzy_sigma_max", float(cp.fuzzy_sigma_max), "m/s^2",
             "fuzzy input universe half-width", 1e-3, 1e4, dynamic=True),
        Spec("controller.fuzzy_u_max", float(cp.fuzzy_u_max), "V",
             "fuzzy output universe half-width", 1e-3, 1000.0, dynamic=True),
        Spec("controller.accel_filter_tau", float(cp.accel_filter_tau), "s",
             "low-pass on the differentiated speed error, 0 = none", 0.0, 10.0, dynamic=True),
        Spec("controller.delay_compensation", int(cp.delay_compensation), "1",
             "samples of the drive's computation delay the law predicts the currents over "
             "(set to the plant's sensors.delay_samples), 0 = none", 0,
             MAX_DELAY_COMPENSATION, dynamic=True),
        Spec("controller.ifsmc_id_gain", float(cp.ifsmc_id_gain), "V/A",
             "ifsmc: d-axis current feedback gain on top of eq. (31), 0 = none", 0.0, 1000.0,
             dynamic=True),
        Spec("controller.delay_correction", float(cp.delay_correction), "1",
             "share of the current predictor's last one-sample error it adds per sample "
             "ahead, 0 = none", 0.0, 1.0, dynamic=True),
        Spec("controller.observer_bandwidth", float(cp.observer_bandwidth), "rad/s",
             "wheel observer's triple pole (speed and acceleration from encoder position and "
             "q current), 0 = differentiate the measured speed", 0.0, 1e5, dynamic=True),
        Spec("controller.integral_gain", float(cp.integral_gain), "V/(m/s^2)/s",
             "ifsmc: integral gain K_i on the surface", 0.0, 1e6, dynamic=True),
        Spec("controller.integral_limit", float(cp.integral_limit), "V",
             "ifsmc: bound of the integral voltage", 1e-3, 1000.0, dynamic=True),
        Spec("controller.v_inverter", float(cp.v_inverter), "V",
             "ifsmc: inverter |v_dq| limit the integral holds at (anti-windup)", 1e-3, 1000.0,
             dynamic=True),
        Spec("controller.ifsmc_u_max", float(cp.ifsmc_u_max), "V",
             "ifsmc: fuzzy output universe half-width", 1e-3, 1000.0, dynamic=True),
        Spec("controller.ifsmc_decoupling", float(cp.ifsmc_decoupling), "1",
             "ifsmc: share of eq. (31)'s d-axis decoupling feed-forward applied (1 = all)",
             0.0, 1.0, dynamic=True),
    ]


def own_specs() -> list[Spec]:
    """The controller node's own parameters."""
    return [
        Spec("stamp_window", 1000, "1", "how many samples ahead of the awaited one an input "
             "may be stamped (further ahead: rejected as future)", 1, 100000),
    ]


def node_specs(cfg: ControllerConfig) -> list[Spec]:
    """Every parameter of the controller node for ``cfg`` (besides ``scenario``)."""
    return (common_specs(cfg) + controller_specs(cfg) + table1_specs(cfg.params)
            + own_specs() + runtime_specs())


def controller_params(current: ControllerParams, changes: Mapping[str, Any]) -> ControllerParams:
    """``current`` with ``controller.*`` changes (ControllerError if they do not fit)."""
    return dataclasses.replace(current, **section(changes, "controller"))


def controller_config_from(cfg: ControllerConfig, values: Mapping[str, Any]) -> ControllerConfig:
    """``cfg`` with the declared parameter ``values`` applied (only those present).

    Raises StartupError with the core's message (which names the field and its rule).
    """
    with fitting():
        ts, duration = grid_from(cfg, values)
        return dataclasses.replace(cfg, ts=ts, duration=duration,
                                   controller=controller_params(cfg.controller, values),
                                   params=table1_from(cfg.params, values))
