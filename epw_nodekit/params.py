"""ROS parameters of the SIL nodes: declaration with descriptors, validation, --help.

The generic machinery only; each node's own parameters (its scenario sections, Table 1, its
settings) and their mapping back into the node's config live next to the node
(``epw_plant.node_params``, ``epw_trajectory.node_params``, ``epw_controller.node_params``).
Names follow the scenario YAML: ``ts``, ``duration``, ``plant.inertia_scale``, ``params.R_s``
(Table 1), ``trajectory.distance``, ``steering.rate_max``, ``controller.k_right`` ...; defaults
are the values of the scenario file named by the ``scenario`` parameter (empty = the paper's),
so a node started without parameters runs exactly ``epw_sim.offline.run`` of that file.

Every parameter has a descriptor: a description with its unit and a FloatingPointRange /
IntegerRange (or the allowed words).  Parameters marked ``dynamic`` may change while the node
runs; the others are read-only (set them at start-up with ``-p`` or ``--params-file``).  An
integer given for a double parameter is taken as the double.
"""

from __future__ import annotations

import difflib
import math
import re
import textwrap
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from epw_core.errors import EpwError
from epw_core.scenario_file import SampleGrid, ScenarioFile, load_file
from epw_msgs_py import contract as c

T = TypeVar("T")


class StartupError(EpwError):
    """A parameter (or the scenario) a node cannot start with; the message names it."""


@dataclass(frozen=True)
class Spec:
    """One ROS parameter: default, unit, meaning, allowed values, run-time changeable."""

    name: str
    default: Any
    unit: str
    meaning: str
    lo: float | int | None = None
    hi: float | int | None = None
    choices: tuple[str, ...] = ()
    dynamic: bool = False

    @property
    def kind(self) -> type:
        return type(self.default)

    def rule(self) -> str:
        """What is allowed, in words (for messages)."""
        unit = f" {self.unit}" if self.unit and self.unit != "1" else ""
        if self.choices:
            return f"one of {', '.join(self.choices)}"
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "a string"
        what = "an integer" if self.kind is int else "a number"
        if self.lo is not None and self.hi is not None:
            return f"{what} in [{self.lo:g}, {self.hi:g}]{unit}"
        return f"{what}{unit}"

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(
            name=self.name,
            description=f"{self.meaning} ({self.unit})" if self.unit else self.meaning,
            additional_constraints=f"{self.rule()}; "
            + ("may change at run time" if self.dynamic else "read-only at run time"),
            read_only=not self.dynamic,
        )
        if self.kind is float and self.lo is not None and self.hi is not None:
            d.floating_point_range = [
                FloatingPointRange(from_value=float(self.lo), to_value=float(self.hi), step=0.0)
            ]
        elif self.kind is int and self.lo is not None and self.hi is not None:
            d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi), step=1)]
        return d

    def check(self, value: Any) -> str | None:
        """None if ``value`` is allowed, else the reason."""
        kind = self.kind
        bad = f"parameter {self.name}={value!r}: must be {self.rule()} ({self.meaning})"
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return bad
            if not math.isfinite(value):
                return bad
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return bad
        elif not isinstance(value, kind):
            return bad
        if self.choices and value not in self.choices:
            return bad
        if (self.lo is not None and self.hi is not None
                and not _within(value, self.lo, self.hi)):
            return bad
        return None


def _within(v: float, lo: float, hi: float) -> bool:
    # rclpy accepts values within a relative 1e-6 of the ends; so do we
    return lo <= v <= hi or math.isclose(v, lo, rel_tol=1e-6) or math.isclose(v, hi, rel_tol=1e-6)


# --- the specs ----------------------------------------------------------------------------
def common_specs(grid: SampleGrid) -> list[Spec]:
    """``ts`` and ``duration``: every node needs the sample grid and the run length."""
    return [
        Spec("ts", float(grid.ts), "s", "sample period of plant, controller and reference",
             1e-5, 0.1),
        Spec("duration", float(grid.duration), "s", "simulated time of the run", 1e-3, 86400.0),
    ]


def runtime_specs(*, warn_period: float = 1.0) -> list[Spec]:
    """Parameters every SIL node has besides the scenario's."""
    return [
        Spec("wait_for_subscribers", 0, "1",
             "before its first message, wait until this many nodes besides the SIL's own "
             "(e.g. 1 for a recorder) subscribe to each of the node's topics", 0, 64),
        Spec("startup_timeout", 60.0, "s", "wall time to wait for the peers before the first "
             "message; then the plant goes to its safe state, the others go on without them",
             0.1, 86400.0),
        Spec("commander", c.COMMANDER, "", "comma-separated node names the drive obeys "
             "(cmd_voltage); the plant and the reference node wait only for them at start-up"),
        Spec("record_dir", "", "", "folder for this node's bag part: everything it sends, "
             "every sample of its views, and the inputs it logs, written in-process "
             "(epw-bag merge joins the parts into one bag); empty = not recorded"),
        Spec("warn_period", float(warn_period), "s",
             "a repeated warning (same problem) is logged at most once per this wall time",
             0.0, 3600.0, dynamic=True),
        affinity_spec(),
        Spec("rt_priority", 0, "", "SCHED_RR priority of every thread of this process "
             "(1-99; 0 = the normal scheduler), entered once the loop is closed (the first "
             "sample's command through): the real-time loop preempts whatever else runs on "
             "its CPU. Needs root or CAP_SYS_NICE; refused by the system, the node "
             "warns and runs on normally (the SIL sets 10 for plant and controller in real "
             "time)", 0, 99),
    ]


def name_list(text: str) -> frozenset[str]:
    """The node names of a comma-separated parameter value (blanks dropped)."""
    return frozenset(n.strip().lstrip("/") for n in text.split(",") if n.strip())


def idle_spec() -> Spec:
    """``idle_priority``: every thread of the node's process at SCHED_IDLE."""
    return Spec("idle_priority", False, "", "run every thread at SCHED_IDLE CPU priority, on "
                "what CPU the others leave (the SIL sets it for the recorder and, in "
                "lockstep, the reference node: plant and controller are the critical path)")


def affinity_spec() -> Spec:
    """``cpu_affinity``: the CPUs every thread of the node's process may run on."""
    return Spec("cpu_affinity", "", "", "comma-separated CPU numbers every thread of this "
                "process runs on (e.g. 0); empty = all the CPUs it was started with")


def parse_cpus(text: str, allowed: set[int]) -> set[int]:
    """The CPU set of a ``cpu_affinity`` value; empty text = ``allowed``.  StartupError
    naming the parameter, the value and the allowed CPUs if it is not a subset."""
    if not text.strip():
        return set(allowed)
    try:
        cpus = {int(x) for x in text.split(",") if x.strip()}
    except ValueError:
        cpus = set()
    if not cpus or not cpus <= allowed:
        raise StartupError(f"parameter cpu_affinity={text!r}: must be comma-separated CPU "
                           f"numbers among {sorted(allowed)}")
    return cpus


# --- declaring ---------------------------------------------------------------------------
def scenario_spec() -> Spec:
    """``scenario``: the scenario file every node but the recorder reads its defaults from."""
    return Spec("scenario", "", "", "scenario YAML merged over the paper's; empty = the paper's")


def declare_scenario(node: Node, parse: Callable[[ScenarioFile], T]) -> T:
    """Declare ``scenario`` (path; empty = paper), load it and ``parse`` the node's part
    (e.g. ``PlantConfig.from_file``); StartupError naming the parameter if either fails."""
    path = declare(node, [scenario_spec()])["scenario"]
    try:
        return parse(load_file(path or None))
    except ValueError as err:
        raise StartupError(f"parameter scenario={path!r}: {err}") from err


def declare(node: Node, specs: Iterable[Spec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` (overrides from ``--ros-args`` apply) and validate them.

    Returns name -> value. Raises StartupError naming the first bad parameter and its range.
    """
    values: dict[str, Any] = {}
    for spec in specs:
        try:
            p = node.declare_parameter(spec.name, spec.default, spec.descriptor())
            value = p.value
        except InvalidParameterTypeException as err:
            value = _coerced(node, spec, err)
        except InvalidParameterValueException as err:
            given = _override(node, spec.name)
            raise StartupError(
                f"parameter {spec.name}={given!r}: must be {spec.rule()} ({spec.meaning})"
            ) from err
        reason = spec.check(value)
        if reason:
            raise StartupError(reason)
        values[spec.name] = value
    return values


def _override(node: Node, name: str) -> Any:
    """The value given on the command line for ``name`` (rclpy keeps it privately)."""
    p = getattr(node, "_parameter_overrides", {}).get(name)
    return "?" if p is None else p.value


def _coerced(node: Node, spec: Spec, err: Exception) -> Any:
    given = _override(node, spec.name)
    as_number = isinstance(given, int) and not isinstance(given, bool)
    # (a YAML integer where a float or a string is declared: -p rtf:=2, -p cpu_affinity:=0)
    if (spec.kind is float or spec.kind is str) and as_number:
        try:
            return node.declare_parameter(spec.name, spec.kind(given), spec.descriptor(),
                                          ignore_override=True).value
        except InvalidParameterValueException as err2:
            raise StartupError(f"parameter {spec.name}={given!r}: must be {spec.rule()} "
                               f"({spec.meaning})") from err2
    raise StartupError(
        f"parameter {spec.name}={given!r}: must be {spec.rule()} ({spec.meaning})"
    ) from err


def install_guard(
    node: Node, specs: Iterable[Spec], apply: Callable[[dict[str, Any]], str | None]
) -> None:
    """Validate run-time changes: out-of-range or mistyped values are refused with the rule,
    read-only ones by rclpy; ``apply(changes)`` gets the accepted ones and may refuse them
    (return a reason) before they are stored.  Refused values leave the old ones in place."""
    table = {s.name: s for s in specs}

    def callback(params: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for p in params:
            spec = table.get(p.name)
            if spec is None:
                continue  # rclpy's own (use_sim_time, ...)
            value = p.value
            if spec.kind is float and p.type_ == Parameter.Type.INTEGER:
                value = float(value)
            reason = spec.check(value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changes[p.name] = value
        if changes:
            reason = apply(changes)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)


# --- values -> core objects --------------------------------------------------------------
def section(values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """The values named ``prefix.<name>``, keyed by ``<name>``."""
    n = len(prefix) + 1
    return {k[n:]: v for k, v in values.items() if k.startswith(prefix + ".")}


def grid_from(grid: SampleGrid, values: Mapping[str, Any]) -> tuple[float, float]:
    """``ts`` and ``duration`` of ``grid`` with the declared ``values`` applied."""
    ts = values.get("ts", grid.ts)
    duration = values.get("duration", grid.duration)
    if "duration" in values and duration < ts:
        raise StartupError(f"parameter duration={duration!r} s: must be >= ts")
    return ts, duration


@contextmanager
def fitting() -> Iterator[None]:
    """Re-raise a core's ValueError (naming the field and its rule) as StartupError, for
    declared values that are each in range but do not fit together."""
    try:
        yield
    except StartupError:
        raise
    except ValueError as err:
        raise StartupError(f"parameters do not fit together: {err}") from err


# --- the command line: unknown names, --help ------------------------------------------------
ROS_OWN_PARAMETERS = ("use_sim_time", "start_type_description_service")
"""Parameters rclpy declares on every node (allowed on any node's command line)."""


def closest_name(name: str, known: Iterable[str]) -> str | None:
    """The known name most like ``name`` (difflib), None if none is close."""
    names = sorted(set(known))
    hits = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    if not hits:  # a name given without its section (-p R_s:=2.7) or with the wrong one
        tail = name.rsplit(".", 1)[-1]
        hits = [n for n in names if n.rsplit(".", 1)[-1] == tail][:1] or \
            difflib.get_close_matches(tail, names, n=1, cutoff=0.6)
    return hits[0] if hits else None


def unknown_parameters(given: Iterable[str], known: Iterable[str]) -> list[str]:
    """The names of ``given`` (command-line overrides) that are not in ``known``, in order."""
    table = set(known)
    return [n for n in given if n not in table]


def check_overrides(given: Iterable[str], known: Iterable[str]) -> None:
    """StartupError naming the first override in ``given`` that is not a parameter of the
    node (``known``: every declared name, rclpy's own included) and the closest known name."""
    table = sorted(set(known))
    unknown = unknown_parameters(given, table)
    if not unknown:
        return
    name = unknown[0]
    close = closest_name(name, table)
    hint = f"did you mean {close}?" if close else "--help lists them"
    more = f" (and {len(unknown) - 1} more unknown)" if len(unknown) > 1 else ""
    raise StartupError(f"parameter {name}: not a parameter of this node; {hint}{more}")


def wants_help(args: Sequence[str]) -> bool:
    """True if ``-h`` or ``--help`` is among ``args`` outside a ``--ros-args`` section."""
    return "-h" in non_ros_args(args) or "--help" in non_ros_args(args)


def non_ros_args(args: Sequence[str]) -> list[str]:
    """``args`` without the ``--ros-args ... [--]`` sections (what rclpy does not parse)."""
    out: list[str] = []
    inside = False
    for a in args:
        if a == "--ros-args":
            inside = True
        elif inside and a == "--":
            inside = False
        elif not inside:
            out.append(a)
    return out


def params_files(args: Sequence[str]) -> list[str]:
    """The files named by ``--params-file FILE`` inside ``--ros-args`` sections of ``args``."""
    out: list[str] = []
    inside = False
    for i, a in enumerate(args):
        if a == "--ros-args":
            inside = True
        elif inside and a == "--":
            inside = False
        elif inside and a == "--params-file" and i + 1 < len(args):
            out.append(args[i + 1])
    return out


def params_file_problem(path: str) -> str | None:
    """None if ``path`` is a readable YAML file whose top level maps node names to
    ``ros__parameters`` (rcl's layout), else one line saying what is wrong."""
    import yaml

    where = f"--params-file {path}"
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return f"{where}: no such file"
    except (OSError, UnicodeDecodeError) as err:
        return f"{where}: cannot read ({getattr(err, 'strerror', None) or err})"
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        why = getattr(err, "problem", None) or str(err).splitlines()[0]
        return f"{where}: not valid YAML{at} ({why})"
    if not isinstance(doc, dict) or not doc:
        return (f"{where}: must map node names to {{ros__parameters: {{name: value}}}}, "
                f"got {type(doc).__name__}")
    for node, body in doc.items():
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters"), dict):
            return (f"{where}: entry {node!r} must be {{ros__parameters: {{name: value}}}}, "
                    f"got {body!r}"[:200])
    return None


def rcl_error_text(message: str) -> str:
    """rcl's init error in one line, without its prefix and source locations."""
    text = " ".join(message.split())
    text = re.sub(r"^failed to initialize rcl:\s*", "", text)
    return re.sub(r",? at \S+\.c:\d+", "", text).strip()


def help_specs(param_specs: Callable[[ScenarioFile], list[Spec]]) -> list[Spec]:
    """What ``--help`` lists for a node with a scenario: ``scenario`` and ``param_specs`` of
    the paper scenario (the defaults a node started without parameters runs with)."""
    return [scenario_spec(), *param_specs(load_file(None))]


def _default_text(spec: Spec) -> str:
    v = spec.default
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return repr(v)
    return repr(v)  # (floats: the shortest text that reads back exactly)


def spec_help(spec: Spec, width: int = 100) -> str:
    """A parameter for ``--help``: ``name [unit]  default D; allowed; read-only`` and its
    meaning below, wrapped to ``width``."""
    unit = f" [{spec.unit}]" if spec.unit and spec.unit != "1" else ""
    when = "may change at run time" if spec.dynamic else "read-only at run time"
    head = f"  {spec.name}{unit}  default {_default_text(spec)}; {spec.rule()}; {when}"
    body = textwrap.fill(spec.meaning, width, initial_indent=" " * 6,
                         subsequent_indent=" " * 6)
    return f"{head}\n{body}"


def format_help(command: str, about: str, specs: Iterable[Spec], *,
                scenario: bool = True) -> str:
    """The ``--help`` text of ``python -m command``: usage, ``about`` (its first paragraph)
    and every parameter of ``specs`` (:func:`spec_help`); ``scenario``: the defaults come
    from the paper scenario (a node with a ``scenario`` parameter)."""
    head = about.strip().split("\n\n")[0].strip() if about else ""
    lines = [
        f"usage: python -m {command} [-h] [--ros-args [-p NAME:=VALUE ...] "
        "[--params-file FILE] [-r FROM:=TO ...]]",
        "",
        *([head, ""] if head else []),
        "parameters (-p NAME:=VALUE or --params-file FILE; an unknown name is refused)"
        + (";\ndefaults from the paper scenario (-p scenario:=FILE changes them):" if scenario
           else ":"),
    ]
    lines += [spec_help(s) for s in specs]
    lines += ["", "rclpy's own parameters (use_sim_time, ...) are accepted as well."]
    return "\n".join(lines)


__all__ = [
    "Spec", "StartupError", "declare", "declare_scenario", "install_guard", "common_specs",
    "runtime_specs", "scenario_spec", "section", "grid_from", "fitting", "ROS_OWN_PARAMETERS",
    "closest_name", "unknown_parameters", "check_overrides", "wants_help", "non_ros_args",
    "spec_help", "format_help", "params_files", "params_file_problem", "rcl_error_text",
    "help_specs",
]
