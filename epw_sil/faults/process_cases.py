"""The faults of the processes: SIGTERM to the launcher, start-up failures, bad command
lines."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

from epw_msgs_py import contract as c
from epw_sil.faults.probe import CONTROLLER, PY, _scenario
from epw_sil.launcher import next_domain, sil_env


# --- 7. SIGTERM to the launcher --------------------------------------------------------------
def _mentioning(texts: list[str]) -> list[int]:
    """PIDs of processes whose command line contains one of ``texts`` (from /proc)."""
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit() and int(p.name) != os.getpid():
            try:
                cmd = (p / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if any(t in cmd for t in texts):
                out.append(int(p.name))
    return out


def _launcher(d: Path, args: list[str], stderr: Any) -> subprocess.Popen[bytes]:
    env = dict(os.environ, TMPDIR=str(d), ROS_DOMAIN_ID=str(next_domain()))
    cmd = CONTROLLER["cmd"]
    if cmd:
        args = [*args, "--controller-cmd", shlex.join(cmd)]
        if CONTROLLER["commander"]:
            args += ["--commander", CONTROLLER["commander"]]
    return subprocess.Popen([PY, "-m", "epw_sil.cli.sil", *args], env=env, cwd=d,
                            stdout=subprocess.DEVNULL, stderr=stderr)


def f_sigterm_launcher(d: Path, quick: bool) -> dict[str, Any]:
    scn = _scenario(d, "duration: 60.0\n")
    bag = d / "bag"
    err_file = d / "launcher_stderr.txt"
    fig: dict[str, Any] = {}
    with open(err_file, "wb") as err_out:
        p = _launcher(d, ["--out", str(bag), "--scenario", str(scn)], err_out)
        try:
            deadline = time.monotonic() + 90
            while not _recording(err_file, bag, 50_000):
                if p.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("the run did not get going: "
                                       + err_file.read_text()[-500:])
                time.sleep(0.05)
            time.sleep(1.0)
            t_term = time.monotonic()
            p.send_signal(signal.SIGTERM)
            p.wait(timeout=60)
            fig["exit_after_s"] = time.monotonic() - t_term
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
    fig["launcher_exit"] = p.returncode
    err = err_file.read_text()
    fig["stderr_tail"] = err[-600:]
    pids_line = next((ln for ln in err.splitlines() if ln.startswith("run_sil: pids ")), "")
    pids = {nm: int(pid) for nm, pid in re.findall(r"(\w+)=(\d+)", pids_line)}
    fig["pids"] = pids
    m = re.search(r"logs in (\S+)", err)
    texts = [str(bag)] + ([m.group(1)] if m else [])
    # the launcher merged the parts into the bag and removed them (its run folder stays)
    fig["parts_left"] = sorted(str(q) for q in Path(m.group(1)).glob("parts/*")) if m else None

    def left() -> list[str]:
        alive = [f"{nm} {pid}" for nm, pid in pids.items() if Path(f"/proc/{pid}").exists()
                 and _mentioning_pid(pid, texts)]
        return alive + [f"pid {q}" for q in _mentioning(texts)
                        if q not in pids.values()]

    while left() and time.monotonic() < t_term + 15:
        time.sleep(0.2)
    fig["left_after_15s"] = left()
    fig["gone_after_s"] = time.monotonic() - t_term
    from epw_bag.opener import open_bag

    try:
        with open_bag(bag) as b:
            fig["bag_messages"] = b.message_count
            fig["wheel_states"] = b.topics[c.WHEEL_STATES].message_count
        fig["bag_finished"] = (bag / "metadata.yaml").is_file()
    except Exception as err:  # noqa: BLE001
        fig["bag_finished"] = False
        fig["bag_error"] = str(err)
    logs = bag / "logs"
    fig["logs_traceback"] = [f.stem for f in logs.glob("*.log")
                             if "Traceback" in f.read_text(errors="replace")]
    return fig


def _recording(err_file: Path, bag: Path, size: int) -> bool:
    """True once the run's recording holds more than ``size`` bytes: the bag part of a node
    (recorder "parts", in the run folder the launcher names on stderr) or the bag itself
    (recorder "node")."""
    m = re.search(r"logs in (\S+)", err_file.read_text(errors="replace"))
    files = list(bag.glob("*.mcap")) + (list(Path(m.group(1)).glob("parts/*/*.mcap"))
                                        if m else [])
    for f in files:
        try:
            if f.stat().st_size > size:
                return True
        except OSError:  # (merged and removed meanwhile)
            continue
    return False


def _mentioning_pid(pid: int, texts: list[str]) -> bool:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(
            errors="replace")
    except OSError:
        return False
    return "epw_" in cmd or any(t in cmd for t in texts)


# --- 8. start-up failures --------------------------------------------------------------------
def f_startup_failure(d: Path, quick: bool) -> dict[str, Any]:
    cases: dict[str, Any] = {}
    bad = _scenario(d / "bad_key", "durration: 0.5\n")
    ok = _scenario(d / "inertia", "duration: 0.5\n")
    runs = {
        "bad_key": (["--scenario", str(bad), "--out", str(d / "bad_key" / "bag")],
                    r"run_sil: error: \w+ exited with code 2: epw_\w+: error: parameter "
                    r"scenario=.*unknown key 'durration'", d / "bad_key" / "bag"),
        "inertia_-1": (["--scenario", str(ok), "--inertia-scale", "-1", "--out",
                        str(d / "inertia" / "bag")],
                       r"run_sil: error: plant exited with code 2: epw_plant: error: parameter "
                       r"plant.inertia_scale=-1.0: must be a number in \[0.01, 100\]",
                       d / "inertia" / "bag"),
    }
    for name, (args, pattern, bag) in runs.items():
        t0 = time.monotonic()
        p = _launcher(bag.parent, args, subprocess.PIPE)
        _, err_b = p.communicate(timeout=120)
        err = err_b.decode(errors="replace")
        (bag.parent / "launcher_stderr.txt").write_text(err)
        cases[name] = {"exit": p.returncode, "wall_s": time.monotonic() - t0,
                       "error_line": re.search(pattern, err) is not None,
                       "bag_left": bag.exists(), "stderr_tail": err[-400:]}
    return {"cases": cases}


# --- 9. command line -------------------------------------------------------------------------
def f_cli(d: Path, quick: bool) -> dict[str, Any]:
    d.mkdir(parents=True, exist_ok=True)
    env = sil_env(d, next_domain())

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([PY, "-m", "epw_plant", *args], env=env, cwd=d,
                              capture_output=True, text=True, timeout=120)

    h = run("--help")
    t = run("--ros-args", "-p", "params.Rs:=2.7")
    p = run("--ros-args", "--params-file", "/nonexistent.yaml")
    return {"cases": {
        "help": {"exit": h.returncode, "lists_R_s": "  params.R_s [ohm]" in h.stdout},
        "typo": {"exit": t.returncode, "names_R_s": "did you mean params.R_s?" in t.stderr,
                 "stderr": t.stderr.strip()},
        "params_file": {"exit": p.returncode, "lines": len(p.stderr.strip().splitlines()),
                        "stderr": p.stderr.strip()},
    }}
