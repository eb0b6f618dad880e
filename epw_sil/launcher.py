"""Start the SIL as separate processes (plant, trajectory, controller; a recorder process with
``SilConfig.recorder = "node"``), wait for the end, stop them cleanly; used by ``epw-sil``
(:mod:`epw_sil.cli.sil`, ``scripts/run_sil.sh``), the fault drill, the benchmarks and the
tests.

Isolation: every run gets ``ROS_DOMAIN_ID`` (unless set: 10 + PID mod 200; the tests and the
drill: :func:`next_domain`, a domain no participant of this host uses, the drill whatever the
user's ``ROS_DOMAIN_ID``) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so parallel runs
and tests never see each other.
Speed: ``RMW_FASTRTPS_PUBLICATION_MODE=SYNCHRONOUS`` (the publishing thread sends; about half
the latency of the asynchronous mode here) and a Fast DDS profile with a 100 ms heartbeat (the
plant's wait for the acknowledgement of its last messages is bounded by one heartbeat period,
3 s by default), a 10 ms NACK suppression (without it every sample sent to every reliable
reader restarts a timer and wakes Fast DDS's event thread), and participant announcements
every 100 ms for the first 3 s, then every 3 s: a participant that missed a peer's first
announcements (one that started later) hears it within 0.1 s during start-up, and the
steady announcements, each a burst of discovery work on every process's CPU, stay rare (real
time A/B, 4 x 11,501 samples interleaved: 2-20 late + missed with these, 2-44 with one every
0.5 s).  Scheduling: the plant on the first
CPU (alone in lockstep, with the controller in real time), the other nodes on the others
(:func:`cpu_plan`, ``pin=False`` to switch off); the trajectory, and the recorder process in
lockstep, run at SCHED_IDLE (the plant then paces itself on the recorder's progress so nothing
is lost).  Recording (``SilConfig.recorder``): by default each node writes its own bag part and
the run merges them at the end (:meth:`SilRun.merge`).  Each setting is left alone if already
set.

An outside controller (``SilConfig.controller_cmd``) takes the controller's place: its command
line as given, the run's environment with the command key, the venv's ``bin`` first on
``PATH``; the plant and the reference node get ``commander:=`` its node name.

``SilConfig.live`` adds a fifth process, the live bridge (:mod:`epw_live`:
Foxglove WebSocket and the dashboard; :func:`live_args`), which publishes nothing by itself.

End: the plant exits after its last sample once its messages are acknowledged; then the
trajectory and controller get SIGINT, then the recorder, which finishes the bag, then the
live bridge.

Failures: a signal to :meth:`SilRun.wait` (``interrupted``) is forwarded to every node (plant,
trajectory and controller first, then the recorder, which finishes the bag).  A node that
exits by itself with a nonzero code (a bad parameter: 2, a drive fault of the plant: 4), or
any node but the plant before the plant, fails the run: the others are stopped within one
poll (20 ms) and each failed node is named with its code and the last error line of its log
(:meth:`SilRun.failures`).  Children get SIGTERM should the launcher itself die
(``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from epw_core.errors import EpwError
from epw_msgs_py.auth import KEY_ENV, new_key
from epw_sil.domains import (  # noqa: F401 (the launcher API of the tests and the drill)
    domain_id,
    domain_in_use,
    next_domain,
    own_domains,
)

ROOT = Path(__file__).resolve().parents[1]
NODES = ("live", "recorder", "controller", "trajectory", "plant")
MODULES = {"plant": "epw_plant", "trajectory": "epw_trajectory",
           "controller": "epw_controller", "recorder": "epw_recorder",
           "live": "epw_live"}

FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="epw_sil_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count><period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>3</sec><nanosec>0</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="epw_sil_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      <nackSupressionDuration><sec>0</sec><nanosec>10000000</nanosec></nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
"""


RT_PRIORITY = 10
"""SCHED_RR priority of plant and controller in real time (``rt_priority``; where the
system refuses it they run on the normal scheduler, with a warning)."""
PARTS_DIR = "parts"
"""Folder of a run's log folder where the nodes write their bag parts."""
RECORDERS = ("parts", "node")
"""``SilConfig.recorder``: ``parts``, each node records in-process into its own bag part and
the launcher merges them into the run's bag at the end (default: nothing on the critical
path); ``node``, the recorder process (``epw-record``) takes every topic off the graph."""


def _part_order(parts: Sequence[Path]) -> list[Path]:
    """The parts in the merge's tie order: plant, controller, trajectory, then the rest."""
    rank = {"epw_plant": 0, "epw_controller": 1, "epw_trajectory": 2}
    return sorted(parts, key=lambda p: (rank.get(p.name, 3), p.name))


class SilError(EpwError):
    """A run that could not be started or did not end as it should."""


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Signals the launcher forwards to every node (the nodes end cleanly on each of them)."""
STOPPED_CODES: dict[str, tuple[int, ...]] = {"plant": (3,)}
"""Exit codes besides 0 by which a node says it was stopped by a signal (the plant: 3)."""
ERROR_MARKS = (": error: ", "[ERROR]", "[FATAL]", "Error:", "Exception:")


def signal_exit_code(signum: int) -> int:
    """The launcher's exit code after signal ``signum``: 128 + signum (SIGINT: 130)."""
    return 128 + int(signum)


def last_error_line(text: str) -> str | None:
    """The last line of a node's log that reports an error (``prog: error: ...``, an rclpy
    ``[ERROR]``/``[FATAL]`` line, the exception line closing a traceback), else None."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if any(m in ln for m in ERROR_MARKS):
            return ln
    if any(ln.startswith("Traceback") for ln in lines):
        return lines[-1]
    return None


def failed_nodes(codes: Mapping[str, int | None], stopped: Mapping[str, int]) -> list[str]:
    """Names (in ``codes`` order) of the nodes that failed: a nonzero exit code that is not
    how the node answers the signal ``stopped[name]`` it got (0, :data:`STOPPED_CODES`, or
    death by that signal before its handlers were in place).  None = still running."""
    out = []
    for name, code in codes.items():
        if code is None or code == 0:
            continue
        sig = stopped.get(name)
        if sig is not None and (code == -sig or code in STOPPED_CODES.get(name, ())):
            continue
        out.append(name)
    return out


def failure_text(name: str, code: int | None, line: str | None) -> str:
    """One line on a failed node: its exit code (or the signal that killed it) and the last
    error line of its log."""
    if code is None:
        how = "did not end"
    elif code < 0:
        try:
            how = f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            how = f"was killed by signal {-code}"
    else:
        how = f"exited with code {code}"
    return f"{name} {how}: {line}" if line else f"{name} {how} (no error line in its log)"


def bag_samples(path: Path) -> int | None:
    """Messages on the contract's data topics in the bag at ``path`` (not ``/diagnostics``,
    which nodes publish before any sample); None if there is no such folder, -1 if it cannot
    be read at all."""
    if not path.exists():
        return None
    from epw_bag.errors import BagError
    from epw_bag.opener import open_bag
    from epw_msgs_py import contract as c

    try:
        with open_bag(path, tolerant=True) as bag:
            return sum(t.message_count for n, t in bag.topics.items() if n in c.TOPICS)
    except BagError:
        files = [f for f in path.rglob("*") if f.is_file()]
        return 0 if all(f.stat().st_size == 0 for f in files) else -1


def die_with_parent() -> None:
    """In a child before exec: get SIGTERM when the launcher dies (Linux; else nothing)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def schedule_child(cpus: set[int], priority: int) -> None:
    """In a child before exec: pin it to ``cpus`` (empty: leave it) and, with ``priority``
    > 0, run it at that SCHED_RR priority (``epw_nodekit.nodebase.rt_priority``); what the
    system refuses is left as it was (the child then runs on the normal scheduler)."""
    try:
        if cpus:
            os.sched_setaffinity(0, cpus)
        if priority:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority))
    except (OSError, AttributeError):
        pass


def ros_context(domain: int) -> Any:
    """An initialised rclpy Context on ``domain``, localhost discovery (test nodes)."""
    import rclpy

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    return ctx


def sil_env(work_dir: Path, domain: int | None = None,
            base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of the SIL processes (see the module doc); ``work_dir`` gets the profile."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id() if domain is None else domain)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS")
    if "FASTRTPS_DEFAULT_PROFILES_FILE" not in env:
        Path(work_dir).mkdir(parents=True, exist_ok=True)
        prof = Path(work_dir) / "fastdds_profile.xml"
        prof.write_text(FASTDDS_PROFILE)
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(prof)
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    env.setdefault("PYTHONUNBUFFERED", "1")
    # the plant obeys only commands tagged with this run's key (epw_msgs_py.auth)
    env.setdefault(KEY_ENV, new_key())
    return env


@dataclass
class SilConfig:
    """What to run.  ``params``: extra ROS parameters per node name (``plant`` ...)."""

    scenario: Path | None = None
    controller: str | None = None
    inertia_scale: float | None = None
    realtime: bool = False
    rtf: float = 1.0
    record: bool = True
    recorder: str = "parts"  # "parts": each node records in-process; "node": the recorder
    bag: Path | None = None
    pin: bool = True
    params: dict[str, dict[str, object]] = field(default_factory=dict)
    controller_cmd: Sequence[str] | None = None  # an outside controller's command line
    commander: str | None = None  # node name the plant obeys (parameter commander)
    live: bool = False  # also start the live bridge (epw_live)
    live_args: Sequence[str] = ()  # its options (--host, --port, --http-port ...)


def cpu_plan(cpus: set[int] | None = None, realtime: bool = False) -> dict[str, str]:
    """``cpu_affinity`` per node.  Lockstep: the plant has the first CPU to itself,
    controller, trajectory and recorder the others, so the plant's work after a state went
    out (clock, views, bag part) overlaps the controller's law (2 x 11,501 samples side by
    side here: 2965-2988 steps/s against 2083-2117 with plant and controller together).
    Real time: plant and controller share the first CPU, the others the rest: a wake-up
    within one CPU is more regular, and the tail is what misses deadlines (10-16 late +
    missed in 11,501 samples against 38-78 split).  Empty with one CPU."""
    order = sorted(os.sched_getaffinity(0) if cpus is None else cpus)
    if len(order) < 2:
        return {}
    first, rest = str(order[0]), ",".join(map(str, order[1:]))
    return {"plant": first, "controller": first if realtime else rest, "trajectory": rest,
            "recorder": rest}


def _value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def node_args(name: str, cfg: SilConfig, timing: Path | None,
              parts: Path | None = None) -> list[str]:
    """``--ros-args`` of node ``name`` for ``cfg``; ``parts``: the folder of the bag parts
    (recorder ``parts``)."""
    p: dict[str, object] = {}
    if name != "recorder" and cfg.scenario is not None:
        p["scenario"] = str(cfg.scenario)
    if name != "plant":
        p["use_sim_time"] = True
    if name != "recorder" and cfg.record and cfg.recorder == "node":
        p["wait_for_subscribers"] = 1
    if name != "recorder" and cfg.record and cfg.recorder == "parts" and parts is not None:
        p["record_dir"] = str(parts)
    if name == "controller" and cfg.controller:
        p["controller.kind"] = cfg.controller
    if name in ("plant", "trajectory") and cfg.commander:
        p["commander"] = cfg.commander
    if name == "plant":
        if cfg.inertia_scale is not None:
            p["plant.inertia_scale"] = float(cfg.inertia_scale)
        if cfg.realtime:
            p["mode"] = "realtime"
            p["rtf"] = float(cfg.rtf)
        if timing is not None:
            p["timing_file"] = str(timing)
    if name == "recorder":
        p["out"] = str(cfg.bag)
        # in lockstep the plant waits for its progress; in real time nothing does, and a
        # recorder starved at idle priority would overflow its queues and lose samples
        p["idle_priority"] = not cfg.realtime
    if name == "trajectory" and not cfg.realtime:
        p["idle_priority"] = True  # `lead` samples ahead: it runs while the critical path waits
    if name in ("plant", "controller") and cfg.realtime and cfg.pin:
        p["rt_priority"] = RT_PRIORITY
    # (in real time the trajectory keeps the normal scheduler: it is `lead` samples ahead but
    # on the real-time path, and at SCHED_IDLE a browser on its CPU starves it; at real-time
    # priority its own DDS threads, at its priority on its CPU, wait behind its start-up polling)
    if cfg.pin and name in (plan := cpu_plan(realtime=cfg.realtime)):
        p["cpu_affinity"] = plan[name]
    p.update(cfg.params.get(name, {}))
    out = ["--ros-args"]
    for k, v in p.items():
        out += ["-p", f"{k}:={_value(v)}"]
    return out


def live_args(cfg: SilConfig) -> list[str]:
    """Command-line options of the live bridge for ``cfg``: off the critical path like the
    recorder (SCHED_IDLE in lockstep, the CPUs beside plant and controller), then
    ``cfg.live_args``."""
    out = [] if cfg.realtime else ["--idle-priority"]
    if cfg.pin and "recorder" in (plan := cpu_plan(realtime=cfg.realtime)):
        out += ["--cpu-affinity", plan["recorder"]]
    return [*out, *cfg.live_args]


KEYED = frozenset({"plant", "controller", "trajectory", "recorder", "live"})
"""The processes that get the run key (:mod:`epw_msgs_py.auth`): those that tag or verify
inputs (the plant, the controller, the reference node), the recorder (its progress) and the
live bridge (the operator inputs it publishes)."""
KEY_FILE = "command.key"
"""Name of the run key's file (mode 0600) in ``epw-sil``'s log folder, for operator
front-ends started by hand (``--key-file``)."""


def key_scoped(env: Mapping[str, str], name: str) -> dict[str, str]:
    """``env`` for node ``name``: the run key only for the :data:`KEYED` processes."""
    return {k: v for k, v in env.items() if k != KEY_ENV or name in KEYED}


class SilRun:
    """The four processes of one run (a context manager: leaving it stops what still runs).

    ``codes``: exit code per node, in the order the ends were seen; ``stopped``: the signal
    each node got from the run while it ran; ``interrupted``: the signal that ended
    :meth:`wait`, 0 if none."""

    def __init__(self, cfg: SilConfig, log_dir: Path, env: Mapping[str, str] | None = None,
                 python: str = sys.executable, start_plant: bool = True) -> None:
        self.cfg = cfg
        self.python = python
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(env) if env is not None else sil_env(self.log_dir)
        self.timing_file = self.log_dir / "plant_timing.json"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.codes: dict[str, int | None] = {}
        self.stopped: dict[str, int] = {}
        self._lost: set[str] = set()  # peers that died mid-run (reported once)
        self.interrupted = 0
        if cfg.recorder not in RECORDERS:
            raise SilError(f"recorder={cfg.recorder!r}: must be one of {list(RECORDERS)}")
        self.merge_report: Any = None  # the parts' merge (recorder "parts"), once done
        self._merged = False
        names = [n for n in NODES if (cfg.record and cfg.recorder == "node" or n != "recorder")
                 and (start_plant or n != "plant") and (cfg.live or n != "live")]
        try:
            for name in names:
                self._start(name)
        except BaseException:
            self.stop()
            raise

    def command(self, name: str) -> list[str]:
        """Node ``name``'s command line (a subclass may put it behind a prefix)."""
        if name == "controller" and self.cfg.controller_cmd:
            return list(self.cfg.controller_cmd)
        if name == "live":
            return [self.python, "-m", MODULES[name], *live_args(self.cfg)]
        return [self.python, "-m", MODULES[name], *node_args(name, self.cfg, self.timing_file,
                                                             self.parts_dir)]

    def node_env(self, name: str) -> Mapping[str, str]:
        """Node ``name``'s environment: the run's, the command key only for the
        :data:`KEYED` processes (a subclass may vary it further); an outside controller also finds
        this venv's ``python`` first on ``PATH``."""
        env = key_scoped(self.env, name)
        if name == "controller" and self.cfg.controller_cmd:
            path = env.get("PATH", os.defpath)
            env["PATH"] = os.pathsep.join((str(Path(self.python).parent), path))
        return env

    def _start(self, name: str) -> None:
        cmd = self.command(name)
        # an outside controller's command is relative to where the run was started
        cwd = None if name == "controller" and self.cfg.controller_cmd else str(ROOT)
        prepare = die_with_parent
        if name == "controller" and self.cfg.controller_cmd:
            # an outside controller has none of the nodes' scheduling parameters: it gets
            # the built-in controller's CPU and, in real time, its priority at its start
            plan = cpu_plan(realtime=self.cfg.realtime) if self.cfg.pin else {}
            cpus = {int(x) for x in plan.get("controller", "").split(",") if x}
            priority = RT_PRIORITY if self.cfg.realtime and self.cfg.pin else 0

            def prepare() -> None:
                die_with_parent()
                schedule_child(cpus, priority)
        with open(self.log_dir / f"{name}.log", "ab") as log:  # (a restart appends)
            self.procs[name] = subprocess.Popen(
                cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                env=self.node_env(name), cwd=cwd, preexec_fn=prepare,
            )

    def restart(self, name: str) -> None:
        """Start node ``name`` again (it died or was killed): it rejoins the running SIL."""
        p = self.procs.get(name)
        if p is not None and p.poll() is None:
            raise SilError(f"restart {name}: it is still running (pid {p.pid})")
        self.codes.pop(name, None)
        self._lost.discard(name)
        self._start(name)

    def plant_started(self) -> bool:
        """True once the plant has begun stepping (after that the plant itself handles a
        lost peer: safe state, then on to the end)."""
        text = self.log("plant")
        return "step 0" in text or "start-up: still missing" in text

    def start_plant(self) -> None:
        """Start the plant of a run made with ``start_plant=False``."""
        if "plant" not in self.procs:
            self._start("plant")

    def log(self, name: str) -> str:
        """What node ``name`` wrote so far."""
        try:
            return (self.log_dir / f"{name}.log").read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def _poll(self) -> None:
        for n, p in self.procs.items():
            if n not in self.codes and p.poll() is not None:
                self.codes[n] = p.returncode

    def wait(self, timeout: float = 600.0,
             interrupted: Callable[[], int] | None = None) -> dict[str, int | None]:
        """Wait for the plant to end (``timeout`` s), then stop the others in order.

        ``interrupted()`` (polled every 20 ms): a signal number to forward to every node
        (then :attr:`interrupted` is set and the codes returned), 0 to go on.  SilError,
        after stopping the others, if a node other than the plant ends first (its code and
        error line in the message) or on the timeout."""
        deadline = time.monotonic() + timeout
        while True:
            sig = interrupted() if interrupted is not None else 0
            if sig:
                self.interrupted = sig
                for n in self.procs:  # (a terminal's Ctrl-C may have reached them first)
                    if n not in self.codes:
                        self.stopped[n] = sig
                self.stop(sig)
                return self.codes
            self._poll()
            if "plant" in self.codes:
                break
            dead = [n for n in self.codes if n != "plant" and n not in self._lost]
            if dead and self.plant_started():
                for n in dead:  # mid-run: the plant's watchdog and liveness act on it
                    self._lost.add(n)
                    why = failure_text(n, self.codes[n], None).split(" (no error")[0]
                    print(f"run_sil: {why} during the run; the plant handles its loss",
                          file=sys.stderr, flush=True)
                dead = []
            if dead or time.monotonic() > deadline:
                self.stop()
                if dead:
                    n, code = dead[0], self.codes[dead[0]]
                    why = f"{n} exited early with code 0" if code == 0 else \
                        failure_text(n, code, last_error_line(self.log(n)))
                else:
                    why = f"no end within {timeout:g} s"
                raise SilError(f"run failed: {why}; logs in {self.log_dir}")
            time.sleep(0.02)
        self._stop(["trajectory", "controller"])
        self._stop(["recorder"])
        self._stop(["live"])
        self.merge()
        return self.codes

    @property
    def parts_dir(self) -> Path:
        """Where the nodes write their bag parts (recorder ``parts``)."""
        return self.log_dir / PARTS_DIR

    def merge(self) -> None:
        """Recorder ``parts``: merge the nodes' bag parts into the run's bag (once, after
        the nodes ended), then remove the parts.  SilError, parts kept, if it fails."""
        if self._merged or not (self.cfg.record and self.cfg.recorder == "parts"):
            return
        self._merged = True
        from epw_bag.merge import merge_parts

        parts = sorted(p for p in self.parts_dir.glob("*") if p.is_dir())
        if not parts:
            return  # nothing started recording (a start-up failure): no empty bag
        try:
            self.merge_report = merge_parts(_part_order(parts), Path(str(self.cfg.bag)))
        except EpwError as err:
            raise SilError(f"the bag parts in {self.parts_dir} could not be merged into "
                           f"{self.cfg.bag}: {err}; merge them with `epw-bag merge`") from err
        for p in parts:
            shutil.rmtree(p, ignore_errors=True)

    def failures(self) -> list[tuple[str, int | None, str | None]]:
        """(name, exit code, last error line) of every failed node (:func:`failed_nodes`)."""
        return [(n, self.codes[n], last_error_line(self.log(n)))
                for n in failed_nodes(self.codes, self.stopped)]

    def _stop(self, names: Sequence[str], grace: float = 20.0,
              sig: int = signal.SIGINT) -> None:
        live = [n for n in names if n in self.procs]
        for n in live:
            if self.procs[n].poll() is None:
                self.stopped.setdefault(n, sig)
                self.procs[n].send_signal(sig)
        for n in live:
            p = self.procs[n]
            try:
                p.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            self.codes[n] = p.returncode

    def stop(self, sig: int = signal.SIGINT) -> None:
        """Send ``sig`` to everything still running (plant, trajectory and controller, then
        the recorder, so it records their last messages), SIGKILL what does not end within
        10 s, and reap every process."""
        self._stop([n for n in ("plant", "trajectory", "controller") if n in self.procs],
                   grace=10.0, sig=sig)
        self._stop([n for n in ("recorder",) if n in self.procs], grace=10.0, sig=sig)
        self._stop([n for n in ("live",) if n in self.procs], grace=10.0, sig=sig)
        try:
            self.merge()  # a failed run leaves its readable bag too
        except SilError as err:
            print(f"run_sil: {err}", file=sys.stderr, flush=True)

    def timing(self) -> dict[str, float]:
        """The plant's timing file (steps, wall_s, steps_per_s, real_time_factor, ...)."""
        return json.loads(self.timing_file.read_text())

    def __enter__(self) -> SilRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
