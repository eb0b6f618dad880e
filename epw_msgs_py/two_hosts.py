"""The SIL on two "hosts": plant and recorder in one network namespace, controller and
trajectory in another, joined by a veth pair (:mod:`epw_msgs_py.netns`); root only.

    with netns.veth_pair() as pair, TwoHostRun(cfg, pair, log_dir, env) as run:
        codes = run.wait()

Each node's command line is :func:`epw_msgs_py.sil.node_args` behind ``ip netns exec NS``;
its environment is the run's (:func:`epw_msgs_py.sil.sil_env`: domain, Fast DDS profile,
publication mode, and whatever else the launcher puts there, e.g. ``EPW_COMMAND_KEY``),
with discovery opened to the veth (:func:`host_env`):

- ``static_peers`` (default): ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
  ``ROS_STATIC_PEERS=<the other end's address>``.  rmw_fastrtps (Jazzy) then drops the
  multicast locators, listens on unicast on every interface and sends its participant
  announcements to 127.0.0.1 and to the peer (each of the first 4 participant ports of the
  domain): unicast only, nothing leaves on other interfaces.
- ``subnet``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, Fast DDS's default multicast
  discovery (239.255.0.1, port 7400 + 250 domain).  Fast DDS 2.14 sends it out of every
  interface, so no multicast route is needed in the namespaces.

End as in :meth:`epw_msgs_py.sil.SilRun.wait`: the plant exits after its last sample; then
trajectory and controller get SIGINT, then the recorder, which finishes the bag.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from . import netns
from .sil import MODULES, ROOT, SilConfig, SilError, node_args

PLACEMENT = {"plant": "a", "recorder": "a", "controller": "b", "trajectory": "b"}
"""Node -> side of the pair: the plant (and the recorder beside it) on host a."""
START_ORDER = ("recorder", "controller", "trajectory", "plant")
DISCOVERY = ("static_peers", "subnet")


def host_env(env: Mapping[str, str], pair: netns.NetnsPair, side: str,
             discovery: str = "static_peers") -> dict[str, str]:
    """``env`` for the processes on ``side`` (``"a"`` or ``"b"``) of ``pair``, with discovery
    across the veth (see the module doc)."""
    if side not in ("a", "b"):
        raise ValueError(f"side {side!r}: 'a' or 'b'")
    out = dict(env)
    if discovery == "static_peers":
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        out["ROS_STATIC_PEERS"] = pair.addr_b if side == "a" else pair.addr_a
    elif discovery == "subnet":
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        out.pop("ROS_STATIC_PEERS", None)
    else:
        raise ValueError(f"discovery {discovery!r}: one of {', '.join(DISCOVERY)}")
    return out


class TwoHostRun:
    """The four processes of one run, split over ``pair`` (a context manager: leaving it
    stops what still runs; the namespaces are the caller's)."""

    def __init__(self, cfg: SilConfig, pair: netns.NetnsPair, log_dir: Path,
                 env: Mapping[str, str], discovery: str = "static_peers",
                 python: str = sys.executable) -> None:
        self.cfg = cfg
        self.pair = pair
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.timing_file = self.log_dir / "plant_timing.json"
        self.envs = {side: host_env(env, pair, side, discovery) for side in ("a", "b")}
        self.python = python
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.codes: dict[str, int | None] = {}
        try:
            for name in START_ORDER:
                if name != "recorder" or cfg.record:
                    self._start(name)
        except BaseException:
            self.stop()
            raise

    def namespace(self, name: str) -> str:
        """The namespace node ``name`` runs in."""
        return self.pair.a if PLACEMENT[name] == "a" else self.pair.b

    def command(self, name: str) -> list[str]:
        """Node ``name``'s full command line (``ip netns exec NS python -m ...``)."""
        return [*self.pair.exec_prefix(self.namespace(name)), self.python, "-m",
                MODULES[name], *node_args(name, self.cfg, self.timing_file)]

    def _start(self, name: str) -> None:
        with open(self.log_dir / f"{name}.log", "wb") as log:
            self.procs[name] = subprocess.Popen(
                self.command(name), stdout=log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, env=self.envs[PLACEMENT[name]], cwd=str(ROOT))

    def log(self, name: str) -> str:
        """What node ``name`` wrote so far."""
        try:
            return (self.log_dir / f"{name}.log").read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def wait(self, timeout: float = 120.0) -> dict[str, int | None]:
        """Wait for the plant to end (``timeout`` s), then stop the others in order."""
        plant = self.procs["plant"]
        deadline = time.monotonic() + timeout
        while plant.poll() is None:
            dead = [n for n, p in self.procs.items() if n != "plant" and p.poll() is not None]
            if dead or time.monotonic() > deadline:
                self.stop()
                why = f"{dead[0]} exited early" if dead else f"no end within {timeout:g} s"
                raise SilError(f"two-host run failed: {why}; logs in {self.log_dir}")
            time.sleep(0.02)
        self.codes["plant"] = plant.returncode
        self._stop(["trajectory", "controller"])
        self._stop(["recorder"])
        return self.codes

    def _stop(self, names: Sequence[str], grace: float = 20.0) -> None:
        live = [n for n in names if n in self.procs]
        for n in live:
            if self.procs[n].poll() is None:
                self.procs[n].send_signal(signal.SIGINT)
        for n in live:
            p = self.procs[n]
            try:
                p.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            self.codes[n] = p.returncode

    def stop(self) -> None:
        """SIGINT everything still running (plant first), SIGKILL what does not end."""
        self._stop([n for n in ("plant", "trajectory", "controller", "recorder")
                    if n in self.procs], grace=10.0)

    def timing(self) -> dict[str, float]:
        """The plant's timing file (steps, wall_s, steps_per_s, real_time_factor, ...)."""
        return json.loads(self.timing_file.read_text())

    def __enter__(self) -> TwoHostRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
