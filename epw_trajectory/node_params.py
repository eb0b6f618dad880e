"""The reference node's ROS parameters: its scenario sections, geometry, free-drive limits.

Defaults come from the node's ``TrajectoryConfig`` (the scenario file);
``trajectory_config_from`` maps the declared values back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from epw_nodekit.params import (
    Spec,
    common_specs,
    fitting,
    grid_from,
    idle_spec,
    runtime_specs,
    section,
)
from epw_plant.node_params import table1_from, table1_specs
from epw_trajectory.config import TrajectoryConfig
from epw_trajectory.freedrive import FreeDriveParams

MODES = ("scenario", "cmd_vel")
GEOMETRY = ("L", "l", "R")  # the Table 1 values the reference node uses
_FD_UNITS = {"v_max": "m/s", "accel_max": "m/s^2", "jerk_max": "m/s^3", "omega_max": "rad/s",
             "yaw_accel_max": "rad/s^2", "yaw_jerk_max": "rad/s^3", "wheel_speed_max": "m/s",
             "timeout": "s"}


def trajectory_specs(cfg: TrajectoryConfig) -> list[Spec]:
    """The scenario's trajectory and steering sections."""
    tr, st = cfg.trajectory, cfg.steering_shaper
    return [
        Spec("trajectory.distance", float(tr.distance), "m", "distance of the centre profile",
             1e-3, 1e4),
        Spec("trajectory.duration", float(tr.duration), "s", "duration of the centre profile",
             1e-3, 86400.0),
        Spec("trajectory.cruise_speed", float(tr.cruise_speed), "m/s", "cruise speed",
             1e-3, 20.0),
        Spec("steering.rate_max", float(st.rate_max), "rad/s", "steering rate limit",
             1e-3, 100.0),
        Spec("steering.delta_max", float(st.delta_max), "rad",
             "steering angle limit (also the range accepted on /epw/steering_angle)",
             1e-3, 1.5),
        Spec("steering.omega_n", float(st.omega_n), "rad/s", "steering smoother bandwidth",
             0.1, 1e4),
    ]


def own_specs() -> list[Spec]:
    """The reference node's own parameters."""
    fd = FreeDriveParams()
    return [
        Spec("mode", "scenario", "", "scenario: the scenario's profile and steering (teleop "
             "steering overrides); cmd_vel: free driving from /epw/cmd_vel", choices=MODES),
        idle_spec(),
        Spec("clock_jump_max", 1.0, "s", "without EPW_COMMAND_KEY: a time base (the plant's "
             "drive state) further ahead of the last one is ignored (counted) as forged; a "
             "verified one is taken however far it jumps", 0.01, 86400.0),
        Spec("lead", 25, "1", "samples the reference is published ahead of the plant: the "
             "controller never waits for it; a teleop steering command acts this many "
             "samples later (keep it within the controller's stamp_window)", 1, 1000),
    ] + [
        Spec(f"freedrive.{f.name}", float(getattr(fd, f.name)), _FD_UNITS[f.name],
             f"free-drive limit {f.name} (mode cmd_vel)",
             getattr(fd, f.name) / 1000.0, getattr(fd, f.name) * 1000.0)
        for f in dataclasses.fields(FreeDriveParams)
    ]


def node_specs(cfg: TrajectoryConfig) -> list[Spec]:
    """Every parameter of the reference node for ``cfg`` (besides ``scenario``)."""
    return (common_specs(cfg) + trajectory_specs(cfg) + table1_specs(cfg.params, GEOMETRY)
            + own_specs() + runtime_specs())


def trajectory_config_from(cfg: TrajectoryConfig, values: Mapping[str, Any]) -> TrajectoryConfig:
    """``cfg`` with the declared parameter ``values`` applied (only those present).

    Raises StartupError with the core's message (which names the field and its rule).
    """
    with fitting():
        ts, duration = grid_from(cfg, values)
        traj, steer = section(values, "trajectory"), section(values, "steering")
        return dataclasses.replace(
            cfg, ts=ts, duration=duration,
            trajectory=dataclasses.replace(cfg.trajectory, **traj) if traj else cfg.trajectory,
            steering_shaper=dataclasses.replace(cfg.steering_shaper, **steer) if steer
            else cfg.steering_shaper,
            params=table1_from(cfg.params, values),
        )

