"""The layout's rules, read from the source (ast): the package graph, the module graph, where
ROS may be used, module and package size.

The units of the package graph are the top-level packages.  A package may import only
packages of a lower layer (and itself):

    epw_core <- epw_msgs_py <- epw_bag <- epw_nodekit
        <- {epw_plant, epw_recorder, epw_replay, epw_teleop, epw_live}
        <- {epw_trajectory, epw_controller} <- epw_sim <- {epw_campaign, epw_analysis}
        <- epw_sil

so the package graph is acyclic by construction, the interface never depends on the physics
and nothing but scripts, benchmarks and tests imports the composition layer.  Inside the
packages no two files import each other, directly or round a circle.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYER = {
    "epw_core": 0,
    "epw_msgs_py": 1,
    "epw_bag": 2,
    "epw_nodekit": 3,
    "epw_plant": 4,
    "epw_recorder": 4,
    "epw_replay": 4,
    "epw_teleop": 4,
    "epw_live": 4,
    "epw_trajectory": 5,
    "epw_controller": 5,
    "epw_sim": 6,
    "epw_campaign": 7,
    "epw_analysis": 7,
    "epw_sil": 8,
}
PACKAGES = tuple(LAYER)
MAX_LINES = 600
MAX_PACKAGE_SHARE = 0.30  # of the product's lines

# The interface and the bag layer speak ROS's wire vocabulary (QoS profiles, CDR
# serialization, message classes) but never make nodes; node code lives in the node kit, the
# node modules and the packages that are nodes, and the composition starts them.
INTERFACE_RCLPY = {"rclpy.qos", "rclpy.duration", "rclpy.serialization"}
NODE_MODULES = {"node.py", "node_params.py", "__main__.py"}
ROS_UNITS = {"epw_nodekit", "epw_recorder", "epw_replay", "epw_teleop", "epw_live", "epw_sil"}


def _modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _unit(module: str) -> str | None:
    """The graph unit of a dotted module name (None outside the project)."""
    top = module.split(".")[0]
    return top if top in PACKAGES else None


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports (at any depth: function-level imports count), dotted;
    ``from pkg import name`` gives ``pkg.name`` too (a name may be a submodule)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    here = _module_name(path).split(".")
    if path.name != "__init__.py":
        here = here[:-1]  # the package a relative import starts from
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = here[: len(here) - node.level + 1]
                base = ".".join([*pkg, base] if base else pkg)
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
    return out


def _edges() -> dict[tuple[str, str], list[str]]:
    """(importing unit, imported unit) -> the files that make the edge."""
    edges: dict[tuple[str, str], list[str]] = {}
    for path in _modules():
        src = _unit(_module_name(path))
        for mod in _imports(path):
            dst = _unit(mod)
            if dst is not None and dst != src:
                edges.setdefault((src, dst), []).append(_rel(path))
    return {k: sorted(set(v)) for k, v in edges.items()}


def _is_ros(module: str) -> bool:
    top = module.split(".")[0]
    return top in ("rclpy", "rcl_interfaces", "builtin_interfaces") or top.endswith(
        ("_msgs", "_srvs", "_interfaces"))


def test_units_are_the_packages_on_disk():
    units = {_unit(_module_name(p)) for p in _modules()}
    assert units == set(LAYER)


def test_every_import_goes_down_the_layers():
    wrong = {f"{a} -> {b}": files for (a, b), files in _edges().items()
             if LAYER[b] >= LAYER[a]}
    assert not wrong, wrong


def test_the_package_graph_is_acyclic():
    graph: dict[str, set[str]] = {u: set() for u in LAYER}
    for a, b in _edges():
        graph[a].add(b)
    assert (cycle := _cycle(graph)) is None, " -> ".join(cycle)


def test_only_the_node_packages_and_the_node_modules_use_rclpy():
    wrong = []
    for path in _modules():
        unit = _unit(_module_name(path))
        if unit in ROS_UNITS or path.name in NODE_MODULES:
            continue
        for mod in sorted(_imports(path)):
            if not _is_ros(mod):
                continue
            interface = unit in ("epw_msgs_py", "epw_bag")
            if interface and (not mod.startswith("rclpy") or mod in INTERFACE_RCLPY
                              or any(mod.startswith(m + ".") for m in INTERFACE_RCLPY)):
                continue
            wrong.append(f"{_rel(path)}: {mod}")
    assert not wrong, wrong


def test_the_cores_config_modules_are_pure():
    """(the nodes' part configs: readable without a ROS installation)"""
    for pkg in ("epw_plant", "epw_trajectory", "epw_controller"):
        imports = _imports(ROOT / pkg / "config.py")
        assert not [m for m in imports if _is_ros(m) or _unit(m) == "epw_nodekit"], pkg


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def test_no_module_is_over_600_lines():
    long = {_rel(p): n for p in _modules() if (n := _lines(p)) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_package_holds_more_than_30_percent_of_the_lines():
    per: dict[str | None, int] = {}
    for p in _modules():
        unit = _unit(_module_name(p))
        per[unit] = per.get(unit, 0) + _lines(p)
    total = sum(per.values())
    big = {u: f"{n / total:.0%}" for u, n in per.items() if n > MAX_PACKAGE_SHARE * total}
    assert not big, big


def _module_edges() -> dict[str, set[str]]:
    """Module -> the project's modules it imports.  ``from pkg import name`` counts as an
    import of the submodule ``pkg.name`` when there is one, and of ``pkg`` (its
    ``__init__``) only when some name taken is not a submodule."""
    files = {_module_name(p): p for p in _modules()}
    graph: dict[str, set[str]] = {}
    for mod, path in files.items():
        out: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names if a.name in files)
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                subs = [f"{node.module}.{a.name}" for a in node.names]
                out.update(s for s in subs if s in files)
                if node.module in files and any(s not in files for s in subs):
                    out.add(node.module)
        graph[mod] = out - {mod}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 = on the path, 2 = done

    def visit(u: str, path: list[str]) -> list[str] | None:
        state[u] = 1
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                return [*path, u, v]
            if v not in state and (cycle := visit(v, [*path, u])):
                return cycle
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state and (cycle := visit(u, [])):
            return cycle
    return None


def test_no_import_circle_between_modules():
    assert (cycle := _cycle(_module_edges())) is None, " -> ".join(cycle)


def test_a_module_circle_would_be_seen():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize("text, unit", [
    ("epw_nodekit.params", "epw_nodekit"),
    ("epw_bag.reader", "epw_bag"),
    ("epw_msgs_py.codec", "epw_msgs_py"),
    ("epw_plant.config", "epw_plant"),
    ("numpy", None),
])
def test_unit_of_a_module(text, unit):
    assert _unit(text) == unit


def test_a_wrong_way_import_would_be_seen(tmp_path, monkeypatch):
    """(the checks can fail: a plant module importing the composition is an upward edge)"""
    fake = tmp_path / "epw_plant"
    fake.mkdir()
    (fake / "bad.py").write_text("from epw_sim.scenario import Scenario\n"
                                 "def f():\n    from . import node\n    import rclpy\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert ("epw_plant", "epw_sim") in _edges()
    assert {"epw_sim.scenario", "epw_plant.node", "rclpy"} <= _imports(fake / "bad.py")
