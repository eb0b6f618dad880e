"""The result of analysing one bag: :class:`RunAnalysis`, and the analysis' error."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from epw_analysis.energy import ENERGY_METHOD
from epw_analysis.series import Envelope
from epw_analysis.topics import PROJECT_TOPICS
from epw_core.errors import EpwError


class AnalysisError(EpwError):
    """A bag or output location that cannot be analysed or written at all."""



@dataclass
class RunAnalysis:
    """Everything :func:`~epw_analysis.load.analyze_bag` found in one bag (JSON via
    :meth:`to_json`)."""

    path: Path
    label: str
    wheel_radius_m: float
    bag_topics: dict[str, tuple[str, int]] = field(default_factory=dict)
    """Every topic of the bag: name -> (type, message count)."""
    used_topics: list[str] = field(default_factory=list)
    missing: dict[str, str] = field(default_factory=dict)
    """Project topic -> why it could not be used (absent, empty, wrong type)."""
    warnings: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    """What the tolerant reader could not read (truncated or corrupt files)."""
    messages_read: int = 0
    samples: int = 0
    incomplete_samples: int = 0
    out_of_order_samples: int = 0
    decode_errors: dict[str, int] = field(default_factory=dict)
    ts_s: float | None = None
    gaps: int = 0
    t_start_s: float | None = None
    t_end_s: float | None = None
    wheels: dict[str, dict[str, float | None]] | None = None
    energy: dict[str, float | None] | None = None
    realtime: dict[str, Any] | None = None
    envelope: Envelope | None = None
    path_xy: np.ndarray | None = None
    """Decimated odometry path, rows (t s, x m, y m, yaw rad)."""
    ref_path_xy: np.ndarray | None = None
    """Decimated reference path (the pose the reference wheel speeds drive from the origin),
    rows (t s, x m, y m, yaw rad)."""
    slope_intervals: list[tuple[float, float]] = field(default_factory=list)
    slope_change_intervals: list[tuple[float, float]] = field(default_factory=list)
    steering_intervals: list[tuple[float, float]] = field(default_factory=list)
    steering_change_intervals: list[tuple[float, float]] = field(default_factory=list)
    final_grade: float | None = None
    final_delta: float | None = None
    diagnostics: dict[str, Any] | None = None
    """``DiagnosticsLog.result()`` of ``/diagnostics`` (:mod:`.diagnostics`); None without
    that topic."""
    recorder: dict[str, Any] | None = None
    """The recorder's ``epw_recorder`` metadata record (anomaly counters), if any."""
    elapsed_s: float = 0.0

    @property
    def has_project_topics(self) -> bool:
        """True if at least one project topic could be read."""
        return bool(self.used_topics)

    @property
    def no_topics_reason(self) -> str:
        """Why nothing could be analysed ('' if something could)."""
        if self.has_project_topics:
            return ""
        declared = [t for t in PROJECT_TOPICS if t in self.bag_topics]
        if declared:
            return ("the project's topics are declared in this bag but none can be read "
                    f"(empty or of another type: {', '.join(declared)})")
        return "none of the project's topics are in this bag"

    @property
    def has(self) -> set[str]:
        """The project topics that could be read."""
        return set(self.used_topics)

    def to_json(self) -> dict[str, Any]:
        """A JSON-able mapping (NaN written as null)."""
        return clean_json({
            "bag": str(self.path),
            "label": self.label,
            "wheel_radius_m": self.wheel_radius_m,
            "has_project_topics": self.has_project_topics,
            "bag_topics": {k: {"type": t, "message_count": n}
                           for k, (t, n) in self.bag_topics.items()},
            "used_topics": self.used_topics,
            "missing_topics": self.missing,
            "problems": self.problems,
            "warnings": self.warnings,
            "messages_read": self.messages_read,
            "samples": self.samples,
            "incomplete_samples_dropped": self.incomplete_samples,
            "out_of_order_samples_dropped": self.out_of_order_samples,
            "decode_errors": self.decode_errors,
            "sample_period_s": self.ts_s,
            "sample_gaps": self.gaps,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "wheels": self.wheels,
            "energy": self.energy,
            "energy_method": ENERGY_METHOD if self.energy else None,
            "realtime": self.realtime,
            "slope_intervals_s": self.slope_intervals,
            "slope_change_intervals_s": self.slope_change_intervals,
            "steering_intervals_s": self.steering_intervals,
            "steering_change_intervals_s": self.steering_change_intervals,
            "final_grade": self.final_grade,
            "final_steering_rad": self.final_delta,
            "diagnostics": self.diagnostics,
            "recorder": self.recorder,
            "analysis_time_s": self.elapsed_s,
        })


def clean_json(o: Any) -> Any:
    """``o`` with non-finite floats as None, numpy scalars as Python, keys as str."""
    if isinstance(o, float):
        return None if not math.isfinite(o) else o
    if isinstance(o, dict):
        return {str(k): clean_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [clean_json(v) for v in o]
    if isinstance(o, np.generic):
        return clean_json(o.item())
    return o

