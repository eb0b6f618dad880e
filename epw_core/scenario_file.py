"""The scenario file: the nodes' parameter defaults, read below the cores.

A scenario is YAML; the paper's section-4 scenario, ``paper_scenario.yaml`` next to this
module, is the base every user file is merged over key by key (so it is the one place the
defaults are written: the cores' dataclasses take their field defaults from it through
``paper_default``).  This module reads and merges the mapping and checks its top-level
keys; each core parses and validates its own sections (``epw_plant.config``,
``epw_trajectory.config``, ``epw_controller.config``).  Every problem is a ``ScenarioError``
naming the key, the value and what is allowed.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from epw_core import validate
from epw_core.errors import EpwError

PAPER_SCENARIO = "paper_scenario.yaml"
TOP_LEVEL = frozenset({"ts", "duration", "trajectory", "steering", "grade", "plant",
                       "sensors", "controller"})
# mappings replaced as a whole, not merged (Table 1 overrides: plant.params, controller.model)
_WHOLE = frozenset({"params", "model"})


class ScenarioError(EpwError):
    """A scenario file that cannot be used as written."""


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` merged into ``base`` key by key (nested mappings too, except ``params`` and
    ``model``)."""
    out = dict(base)
    for key, val in over.items():
        if isinstance(val, dict) and isinstance(out.get(key), dict) and key not in _WHOLE:
            out[key] = merge(out[key], val)
        else:
            out[key] = val
    return out


def check_keys(where: str, data: Any, allowed: Iterable[str]) -> dict[str, Any]:
    """``data`` as a mapping (None = empty) whose keys are all in ``allowed``."""
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario {where}: must be a mapping, got {data!r}")
    allowed = set(allowed)
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ScenarioError(
            f"scenario {where}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}"
        )
    return data


@contextmanager
def parsing() -> Iterator[None]:
    """Re-raise a core's ValueError / TypeError while a section is parsed as ScenarioError."""
    try:
        yield
    except ScenarioError:
        raise
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"scenario: {exc}") from exc


@dataclass(frozen=True)
class SampleGrid:
    """The sample grid every part of a run shares: period ``ts`` and ``duration`` (s)."""

    ts: float
    duration: float

    @property
    def ts_ns(self) -> int:
        """Sample period in integer nanoseconds (stamps are k * ts_ns)."""
        return round(self.ts * 1e9)

    @property
    def n_steps(self) -> int:
        """Number of sample periods simulated."""
        return round(self.duration / self.ts)


@dataclass(frozen=True)
class ScenarioFile:
    """The merged mapping of a scenario and the folder its relative paths start from."""

    data: dict[str, Any]
    base_dir: Path | None = field(default=None, compare=False)

    def section(self, name: str, allowed: Iterable[str]) -> dict[str, Any]:
        """Section ``name`` (empty if absent); ScenarioError for a key not in ``allowed``."""
        return dict(check_keys(name, self.data.get(name), allowed))

    def grid(self) -> tuple[float, float]:
        """``ts`` and ``duration`` (s): the sample grid every part runs on."""
        ts = validate.positive("scenario ts", self.data.get("ts"), error=ScenarioError)
        duration = validate.positive("scenario duration", self.data.get("duration"),
                                     error=ScenarioError)
        if duration < ts:
            raise ScenarioError(f"scenario duration={duration} s: must be >= ts={ts} s")
        return ts, duration

    def path(self, name: str | Path) -> Path:
        """A path named in the file: a relative one starts at the file's folder."""
        p = Path(name)
        return self.base_dir / p if not p.is_absolute() and self.base_dir is not None else p

    def merged(self, over: Mapping[str, Any]) -> ScenarioFile:
        """This scenario with ``over`` merged over it (top-level keys checked)."""
        check_keys("top level", over, TOP_LEVEL)
        return ScenarioFile(merge(self.data, over), self.base_dir)


@functools.cache
def _paper() -> dict[str, Any]:
    """The packaged paper scenario, parsed once (never handed out: callers get copies)."""
    text = resources.files("epw_core").joinpath(PAPER_SCENARIO).read_text()
    return yaml.safe_load(text)


def paper_data() -> dict[str, Any]:
    """The packaged paper scenario as a mapping (a fresh copy the caller may change)."""
    return copy.deepcopy(_paper())


def paper_default(*keys: str) -> Any:
    """The paper scenario's value at ``keys``, e.g. ``paper_default("trajectory", "distance")``
    (17.8): what a core's dataclass field defaults to, so the YAML stays its one source."""
    val: Any = _paper()
    for i, key in enumerate(keys):
        if not isinstance(val, dict) or key not in val:
            raise ScenarioError(f"paper scenario: no key {'.'.join(keys[:i + 1])!r}")
        val = val[key]
    return copy.deepcopy(val)


def load_file(path: str | Path | None = None) -> ScenarioFile:
    """The paper scenario, with the file at ``path`` (if any) merged over it."""
    paper = ScenarioFile(check_keys("top level", paper_data(), TOP_LEVEL))
    if path is None:
        return paper
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"scenario file {path}: cannot read ({exc.strerror})") from exc
    try:
        user = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ScenarioError(f"scenario file {path}: not valid YAML ({exc})") from exc
    if not isinstance(user, dict):
        raise ScenarioError(f"scenario file {path}: must hold a mapping")
    check_keys(f"file {path}", user, TOP_LEVEL)
    return ScenarioFile(merge(paper.data, user), path.parent)
