"""The README's commands run as written: every console entry point of pyproject.toml resolves
and answers ``--help``, and so does every ``scripts/*.py``, executable, through its shebang."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
BENCHMARKS = ROOT / "benchmarks"
PROJECT = (*sorted(p.parent.name for p in ROOT.glob("epw_*/__init__.py")), "rclpy")


def entry_points() -> dict[str, str]:
    """``[project.scripts]`` of pyproject.toml: name -> ``module:function``."""
    text = (ROOT / "pyproject.toml").read_text()
    section = re.search(r"^\[project\.scripts\]\n(.*?)(?=^\[)", text, re.M | re.S)
    assert section, "pyproject.toml has no [project.scripts]"
    return dict(re.findall(r'^([\w-]+) = "([\w.:]+)"$', section.group(1), re.M))


def _helps(commands: dict[str, list[str]], env: dict[str, str] | None = None) -> None:
    """Run every command with ``--help`` side by side; each must exit 0 with a usage."""
    procs = {name: subprocess.Popen([*cmd, "--help"], stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=env)
             for name, cmd in commands.items()}
    for name, p in procs.items():
        out, _ = p.communicate(timeout=120)
        assert p.returncode == 0 and "usage" in out.lower(), (name, p.returncode, out[-2000:])


def test_every_command_of_the_readme_is_an_entry_point():
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("| command | what it does |"):]
    table = table[:table.index("\n\n")]
    named = set(re.findall(r"`(?:sudo \S+/)?(epw-[a-z-]+)", table))
    assert named and named <= set(entry_points()), named - set(entry_points())
    # and every script the table names is there and executable
    for script in re.findall(r"scripts/\w+\.(?:py|sh)", table):
        assert os.access(ROOT / script, os.X_OK), script


def _installed() -> dict[str, str]:
    """The console scripts installed for epw-sil in this Python's environment."""
    try:
        dist = metadata.distribution("epw-sil")
    except metadata.PackageNotFoundError:
        return {}
    return {e.name: e.value for e in dist.entry_points if e.group == "console_scripts"}


def test_every_entry_point_resolves_and_answers_help():
    # the installed console script where there is one, else its module:function directly
    bindir, installed = Path(sys.executable).parent, _installed()
    _helps({name: [str(bindir / name)] if installed.get(name) == target
                  and (bindir / name).exists()
            else [sys.executable, "-c", f"import sys; from {target.split(':')[0]} import "
                  f"{target.split(':')[1]} as f; sys.exit(f(['--help']))"]
            for name, target in entry_points().items()})


def test_the_installed_console_scripts_are_those_of_pyproject():
    installed = _installed()
    if not installed:
        pytest.skip("epw-sil is not installed here with its entry points: scripts/_venv.sh "
                    "(re)installs it when pyproject.toml is newer than the venv")
    assert installed == entry_points()


def _scripts() -> list[Path]:
    return sorted(p for p in SCRIPTS.iterdir() if p.suffix in (".py", ".sh")
                  and not p.name.startswith("_"))


def test_every_script_is_executable_with_one_kind_of_shebang():
    tracked = subprocess.run(["git", "ls-files", "-s", "scripts"], cwd=ROOT, text=True,
                             capture_output=True).stdout
    modes = {Path(ln.split("\t")[1]).name: ln.split()[0] for ln in tracked.splitlines()}
    for p in _scripts():
        assert os.access(p, os.X_OK), f"{p.name} is not executable"
        if modes:  # (a checkout without git metadata has only the file modes)
            assert modes.get(p.name) == "100755", f"{p.name}: git mode {modes.get(p.name)}"
        first, *rest = p.read_text().splitlines()
        if p.suffix == ".sh":
            assert first == "#!/usr/bin/env bash" and any(
                ln.startswith('source "$(dirname "$0")/_venv.sh"') for ln in rest), p.name
        else:  # the venv first: re-executed under scripts/_venv.sh's venv when needed
            assert first == "#!/usr/bin/env python3", p.name
            imports = [ln.split()[1] for ln in rest if ln.startswith(("import ", "from "))]
            first_party = [m for m in imports if m.split(".")[0] in PROJECT]
            assert "_epw_venv" in imports and (
                not first_party or imports.index("_epw_venv") < imports.index(first_party[0])
            ), p.name


def _benchmarks() -> list[Path]:
    return sorted(BENCHMARKS.glob("bench_*.py"))


def test_every_benchmark_is_a_script_that_sets_up_the_checkout_first():
    tracked = subprocess.run(["git", "ls-files", "-s", "benchmarks"], cwd=ROOT, text=True,
                             capture_output=True).stdout
    modes = {Path(ln.split("\t")[1]).name: ln.split()[0] for ln in tracked.splitlines()}
    assert len(_benchmarks()) >= 9
    for p in _benchmarks():
        if modes:
            assert modes.get(p.name) == "100755", f"{p.name}: git mode {modes.get(p.name)}"
        first, *rest = p.read_text().splitlines()
        assert first == "#!/usr/bin/env python3", p.name
        imports = [ln.split()[1] for ln in rest if ln.startswith(("import ", "from "))]
        first_party = [m for m in imports if m.split(".")[0] in (*PROJECT, "benchmarks")]
        assert "_bench_setup" in imports and (
            not first_party or imports.index("_bench_setup") < imports.index(first_party[0])
        ), p.name


def test_no_benchmark_is_installed():
    assert not [n for n in entry_points() if "bench" in n]
    text = (ROOT / "pyproject.toml").read_text()
    packages = text[text.index("packages = ["):]
    assert "benchmarks" not in packages[:packages.index("]")]


def test_every_benchmark_answers_help():
    _helps({p.name: [sys.executable, str(p)] for p in _benchmarks()})


def test_every_script_answers_help():
    _helps({p.name: [sys.executable, str(p)] for p in _scripts() if p.suffix == ".py"}
           | {"run_sil.sh": [str(SCRIPTS / "run_sil.sh")]},
           env=dict(os.environ, EPW_VENV=sys.prefix))


def test_a_script_run_by_a_python_without_the_project_re_executes_under_the_venv(tmp_path):
    stamp = Path(sys.prefix) / ".epw-installed"
    if not stamp.exists() or stamp.stat().st_mtime < (ROOT / "pyproject.toml").stat().st_mtime:
        pytest.skip(f"{sys.prefix} was not set up by scripts/_venv.sh (or is older than "
                    "pyproject.toml): the script would install it")
    bare = shutil.which("python3", path="/usr/bin:/bin")
    if bare is None or subprocess.run([bare, "-c", "import rclpy"],
                                      capture_output=True).returncode == 0:
        pytest.skip("no system python3 without rclpy here")
    # through the shebang, as the README writes it: /usr/bin/env finds the bare python3
    env = dict(os.environ, EPW_VENV=sys.prefix, PATH=f"{Path(bare).parent}:/usr/bin:/bin")
    p = subprocess.run([str(SCRIPTS / "bag_tool.py"), "info", str(tmp_path / "none")],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "no such bag" in p.stderr, p.stderr
