"""Shared fixtures: offline runs of the paper scenario are cached per session (they are pure)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from testdata import ROSBAG2_FIXTURES

from epw_sim.offline import StepRecord, run
from epw_sim.scenario import Scenario, load_scenario


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Skip the tests marked ``rosbag2_fixtures`` when those bags are not at hand."""
    if ROSBAG2_FIXTURES.is_dir():
        return
    skip = pytest.mark.skip(reason=f"rosbag2 fixtures not found at {ROSBAG2_FIXTURES} (set "
                            "EPW_SHARED_DIR to the folder holding fixtures/rosbag2)")
    for item in items:
        if item.get_closest_marker("rosbag2_fixtures"):
            item.add_marker(skip)


@functools.lru_cache(maxsize=8)
def _cached_run(kind: str, inertia_scale: float) -> tuple[Scenario, list[StepRecord], object]:
    scn = load_scenario().with_overrides(controller=kind, inertia_scale=inertia_scale)
    recs: list[StepRecord] = []
    res = run(scn, recs.append)
    return scn, recs, res


class RunArrays:
    """Arrays of a run's records (rows = samples, columns = right, left)."""

    def __init__(self, scn: Scenario, recs: list[StepRecord], res: object) -> None:
        R = scn.params.R
        self.scn = scn
        self.res = res
        self.recs = recs
        self.t = np.array([r.out.t for r in recs])
        self.pos = np.array([r.out.wheel_angle for r in recs]) * R
        self.ref = np.array([r.ref0[0] for r in recs]) * R
        self.vel = np.array([r.out.wheel_speed for r in recs]) * R
        self.ref_vel = np.array([r.ref0[1] for r in recs]) * R
        self.v_q = np.array([r.applied.v_q for r in recs])
        self.v_d = np.array([r.applied.v_d for r in recs])
        self.v_mag = np.array([r.applied.magnitude for r in recs])
        self.i_d = np.array([r.out.i_d for r in recs])
        self.i_q = np.array([r.out.i_q for r in recs])
        self.cem = np.array([r.out.cem for r in recs])

    @property
    def err(self) -> np.ndarray:
        return self.pos - self.ref

    def tv_vq_per_s(self) -> np.ndarray:
        return np.abs(np.diff(self.v_q, axis=0)).sum(axis=0) / (self.t[-1] - self.t[0])


@pytest.fixture(scope="session")
def paper_run():
    """``paper_run(kind='fsmc', inertia_scale=1.0) -> RunArrays`` on the paper scenario."""

    def get(kind: str = "fsmc", inertia_scale: float = 1.0) -> RunArrays:
        return RunArrays(*_cached_run(kind, inertia_scale))

    return get
