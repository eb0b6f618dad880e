"""The plant node's ROS parameters: its scenario sections, Table 1, the drive's settings.

Defaults come from the node's ``PlantConfig`` (the scenario file); ``plant_config_from`` maps
the declared values back.  Ranges of Table 1 values are ``[default/1000, default*1000]`` of the
Table 1 value (``[0, 1000*default]`` for ``>= 0`` rules): wide enough for any physical
variant, narrow enough to catch a unit slip or a sign error.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

from epw_nodekit.params import (
    Spec,
    StartupError,
    common_specs,
    fitting,
    grid_from,
    runtime_specs,
    section,
)
from epw_plant.config import PlantConfig
from epw_plant.drive import BrakeParams, DriveParams
from epw_plant.params import EPWParams, ParameterError
from epw_plant.sensors import DELAY_MAX, OFFSET_MAX, SEED_MAX, SensorParams

MODES = ("lockstep", "realtime")
_TABLE1 = EPWParams()


def table1_specs(params: EPWParams, names: Iterable[str] | None = None) -> list[Spec]:
    """``params.<name>`` for Table 1 (all or ``names``), defaults from ``params``."""
    wanted = None if names is None else set(names)
    out = []
    for name, unit, meaning, rule in EPWParams.describe():
        if wanted is not None and name not in wanted:
            continue
        value = getattr(params, name)
        ref = getattr(_TABLE1, name)
        if rule == "integer >= 1":
            out.append(Spec(f"params.{name}", int(value), unit, meaning, 1, max(64, value)))
            continue
        lo = 0.0 if rule == ">= 0" else ref / 1000.0
        hi = ref * 1000.0 if ref > 0 else 1.0
        out.append(Spec(f"params.{name}", float(value), unit, meaning,
                        min(lo, value), max(hi, value)))
    return out


def table1_from(params: EPWParams, values: Mapping[str, Any]) -> EPWParams:
    """``params`` with the declared ``params.*`` values applied (the same object if none
    differs)."""
    table1 = section(values, "params")
    if table1 and any(getattr(params, k) != v for k, v in table1.items()):
        return params.replace(**table1)
    return params


def plant_specs(cfg: PlantConfig) -> list[Spec]:
    """The scenario's plant section."""
    return [
        Spec("plant.inertia_scale", float(cfg.inertia_scale), "1",
             "scale of Je (a and b) in the plant only", 0.01, 100.0),
        Spec("plant.v_bus_limit", float(cfg.v_bus_limit or 0.0), "V",
             "inverter |V| limit per motor, 0 = off", 0.0, 10000.0),
        Spec("plant.substeps", int(cfg.substeps), "1", "RK4 sub-steps per sample", 1, 1000),
    ]


def sensor_specs(sp: SensorParams) -> list[Spec]:
    """The scenario's sensors section (``epw_plant.sensors``; all off by default)."""
    offsets = [Spec(f"sensors.current_offset_{ph}", float(getattr(sp, f"current_offset_{ph}")),
                    "A", f"offset of the phase-{ph} current sensor (both motors)",
                    -OFFSET_MAX, OFFSET_MAX) for ph in "abc"]
    return [
        Spec("sensors.encoder_lines", int(sp.encoder_lines), "1", "incremental encoder lines "
             "per motor revolution, quadrature x4; speed = counts per sample / ts; 0 = exact "
             "angle and speed", 0, 10**7),
        Spec("sensors.current_noise", float(sp.current_noise), "A", "Gaussian sigma of each "
             "phase current sensor, 0 = none", 0.0, 100.0),
        *offsets,
        Spec("sensors.delay_samples", int(sp.delay_samples), "1", "computation delay: the "
             "command from sample k is applied at k + this", 0, DELAY_MAX),
        Spec("sensors.seed", int(sp.seed), "1", "seed of the sensor noise", 0, SEED_MAX),
    ]


def own_specs() -> list[Spec]:
    """The plant node's own parameters (besides the scenario's)."""
    dp, bp = DriveParams(), BrakeParams()
    return [
        Spec("mode", "lockstep", "", "lockstep: wait for every command; realtime: pace to the "
             "wall clock", choices=MODES),
        Spec("rtf", 1.0, "1", "real-time factor of realtime mode (2 = twice as fast as real "
             "time)", 0.01, 100.0, dynamic=True),
        Spec("stats_period", 0.1, "s", "simulated time between /epw/plant/stats messages",
             1e-3, 3600.0, dynamic=True),
        Spec("ack_timeout", 10.0, "s", "at the end, how long to wait in all for subscribers "
             "to acknowledge the last messages", 0.0, 600.0),
        Spec("timing_file", "", "", "if set, write the run's wall time, step rate and drive "
             "outcome there as JSON at the end"),
        Spec("recorder_window", 300, "1", "lockstep with wait_for_subscribers > 0: stay at "
             "most this many samples ahead of the recorder's progress (0 = off); keeps its "
             "queues (depth 1000) from overflowing", 0, 900),
        Spec("recorder_timeout", 5.0, "s", "wall time the plant waits for a recorder that "
             "stopped taking messages before it goes on without it", 0.1, 3600.0),
        Spec("command_timeout", dp.command_timeout, "s", "real time: no valid command for "
             "this long (simulated time) -> safe stop", 0.002, 10.0),
        Spec("peer_timeout", 5.0, "s", "lockstep: wall time without the commands of a sample "
             "before the controller (or its input) counts as lost -> safe stop (sample 0, "
             "which waits for the whole graph's discovery: startup_timeout)", 0.1, 3600.0),
        Spec("drive.v_fault", dp.v_fault, "V", "a command with |v_dq| above this is a "
             "controller fault -> safe stop (between plant.v_bus_limit and this it is "
             "clamped and counted)", 1.0, 1e5),
        Spec("brake.torque", bp.torque, "N*m", "parking brake holding torque per wheel, at "
             "the wheel", 0.1, 1e4),
        Spec("brake.engage_speed", bp.engage_speed, "m/s", "in a safe stop the brake is "
             "commanded on once both wheels are slower than this", 1e-3, 5.0),
        Spec("brake.engage_after", bp.engage_after, "s", "in a safe stop the brake is "
             "commanded on after this long at the latest", 0.01, 60.0),
        Spec("brake.delay", bp.delay, "s", "from the brake command to holding", 0.0, 1.0),
    ]


def node_specs(cfg: PlantConfig) -> list[Spec]:
    """Every parameter of the plant node for ``cfg`` (besides ``scenario``)."""
    return (common_specs(cfg) + plant_specs(cfg) + sensor_specs(cfg.sensors)
            + table1_specs(cfg.params) + own_specs() + runtime_specs())


def plant_config_from(cfg: PlantConfig, values: Mapping[str, Any]) -> PlantConfig:
    """``cfg`` with the declared parameter ``values`` applied (only those present).

    Raises StartupError with the core's message (which names the field and its rule).
    """
    with fitting():
        ts, duration = grid_from(cfg, values)
        plant = section(values, "plant")
        v_lim = plant.get("v_bus_limit", cfg.v_bus_limit)
        sensors = section(values, "sensors")
        return dataclasses.replace(
            cfg, ts=ts, duration=duration,
            inertia_scale=plant.get("inertia_scale", cfg.inertia_scale),
            v_bus_limit=v_lim or None, substeps=plant.get("substeps", cfg.substeps),
            params=table1_from(cfg.params, values),
            sensors=dataclasses.replace(cfg.sensors, **sensors) if sensors else cfg.sensors,
        )


def drive_params(values: Mapping[str, Any], v_limit: float | None) -> DriveParams:
    """The drive's parameters from the declared values (StartupError naming the field)."""
    try:
        brake = BrakeParams(**section(values, "brake"))
        return DriveParams(command_timeout=values["command_timeout"], v_limit=v_limit,
                           v_fault=values["drive.v_fault"], brake=brake)
    except ParameterError as err:
        raise StartupError(f"parameters drive.*/brake.*: {err}") from err
