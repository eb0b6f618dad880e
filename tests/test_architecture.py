"""The layout's rules, read from the source (ast): the package graph, where ROS may be used,
module size.

Units of the import graph are the top-level packages and the subpackages
``epw_msgs_py.storage`` and ``epw_msgs_py.runtime``.  A unit may import only units of a lower
layer (and itself):

    epw_msgs_py <- epw_msgs_py.storage <- epw_msgs_py.runtime <- epw_plant
        <- {epw_trajectory, epw_controller} <- epw_sil

so the graph is acyclic by construction, the interface never depends on the physics and
nothing but scripts and tests imports the composition layer.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("epw_msgs_py", "epw_plant", "epw_trajectory", "epw_controller", "epw_sil")
LAYER = {
    "epw_msgs_py": 0,
    "epw_msgs_py.storage": 1,
    "epw_msgs_py.runtime": 2,
    "epw_plant": 3,
    "epw_trajectory": 4,
    "epw_controller": 4,
    "epw_sil": 5,
}
MAX_LINES = 600

# Temporary: files other helpers are changing right now (the lead removes these after the
# merge).  The launcher's end-of-run summary imports the analysis (moving out); the others are
# being split.
EDGE_ALLOWLIST: set[tuple[str, str]] = set()
SIZE_ALLOWLIST = {
    # issue #9 asks for ONE codec module (the three it replaced overlapped); its parts
    # (layouts, encoders, readers, contract decoders, lengths by a type's structure) share
    # the private layout builder, and a split would bring back a second CDR module; the
    # drive protocol's two messages and the diagnostics encoder (#16) live there too
    "epw_msgs_py/codec.py": 850,
}

# The interface and storage speak ROS's wire vocabulary (QoS profiles, CDR serialization,
# message classes) but never make nodes; node code lives in the runtime and the node modules.
INTERFACE_RCLPY = {"rclpy.qos", "rclpy.duration", "rclpy.serialization"}
NODE_MODULES = {"node.py", "node_params.py", "__main__.py"}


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
    if top not in PACKAGES:
        return None
    for sub in ("epw_msgs_py.storage", "epw_msgs_py.runtime"):
        if module == sub or module.startswith(sub + "."):
            return sub
    return top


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
            if dst is not None and dst != src and (_rel(path), dst) not in EDGE_ALLOWLIST:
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
    state: dict[str, int] = {}  # 1 = on the path, 2 = done

    def visit(u: str, path: list[str]) -> list[str] | None:
        state[u] = 1
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                return [*path, u, v]
            if v not in state and (cycle := visit(v, [*path, u])):
                return cycle
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state:
            assert (cycle := visit(u, [])) is None, " -> ".join(cycle)


def test_only_the_runtime_and_the_node_modules_use_rclpy():
    wrong = []
    for path in _modules():
        unit = _unit(_module_name(path))
        if unit == "epw_msgs_py.runtime" or path.name in NODE_MODULES:
            continue
        if _rel(path).startswith("epw_sil/cli/"):  # the command lines start nodes and runs
            continue
        for mod in sorted(_imports(path)):
            if not _is_ros(mod):
                continue
            interface = unit in ("epw_msgs_py", "epw_msgs_py.storage")
            if interface and (not mod.startswith("rclpy") or mod in INTERFACE_RCLPY
                              or any(mod.startswith(m + ".") for m in INTERFACE_RCLPY)):
                continue
            wrong.append(f"{_rel(path)}: {mod}")
    assert not wrong, wrong


def test_the_cores_config_modules_are_pure():
    """(the nodes' part configs: readable without a ROS installation)"""
    for pkg in ("epw_plant", "epw_trajectory", "epw_controller"):
        imports = _imports(ROOT / pkg / "config.py")
        assert not [m for m in imports if _is_ros(m) or _unit(m) == "epw_msgs_py.runtime"], pkg


def test_no_module_is_over_600_lines():
    long = {_rel(p): n for p in _modules()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    offenders = {f: n for f, n in long.items() if n > SIZE_ALLOWLIST.get(f, MAX_LINES)}
    assert not offenders, f"modules over {MAX_LINES} lines: {offenders}"


@pytest.mark.parametrize("text, unit", [
    ("epw_msgs_py.runtime.params", "epw_msgs_py.runtime"),
    ("epw_msgs_py.storage", "epw_msgs_py.storage"),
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
    (fake / "bad.py").write_text("from epw_sil.scenario import Scenario\n"
                                 "def f():\n    from . import node\n    import rclpy\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert ("epw_plant", "epw_sil") in _edges()
    assert {"epw_sil.scenario", "epw_plant.node", "rclpy"} <= _imports(fake / "bad.py")
