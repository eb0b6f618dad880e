"""The SIL on two "hosts": plant and recorder in one network namespace, controller and
trajectory in another, joined by a veth pair (:mod:`epw_sil.netns`); root only.

    with netns.veth_pair() as pair, TwoHostRun(cfg, pair, log_dir, env) as run:
        codes = run.wait()

Each node's command line is :func:`epw_sil.launcher.node_args`
behind ``ip netns exec NS``; its environment is the run's
(:func:`epw_sil.launcher.sil_env`: domain, Fast DDS profile,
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

Waiting and stopping are :class:`epw_sil.launcher.SilRun`'s: the plant exits after its
last sample; then trajectory and controller get SIGINT, then the recorder, which finishes the bag.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path

from epw_core.validate import choice
from epw_sil import netns
from epw_sil.launcher import SilConfig, SilRun, key_scoped

PLACEMENT = {"plant": "a", "recorder": "a", "controller": "b", "trajectory": "b"}
"""Node -> side of the pair: the plant (and the recorder beside it) on host a."""
DISCOVERY = ("static_peers", "subnet")


def host_env(env: Mapping[str, str], pair: netns.NetnsPair, side: str,
             discovery: str = "static_peers") -> dict[str, str]:
    """``env`` for the processes on ``side`` (``"a"`` or ``"b"``) of ``pair``, with discovery
    across the veth (see the module doc)."""
    choice("side", side, ("a", "b"))
    choice("discovery", discovery, DISCOVERY)
    out = dict(env)
    if discovery == "static_peers":
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        out["ROS_STATIC_PEERS"] = pair.addr_b if side == "a" else pair.addr_a
    else:
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        out.pop("ROS_STATIC_PEERS", None)
    return out


class TwoHostRun(SilRun):
    """A :class:`~epw_sil.launcher.SilRun` split over ``pair``: each node
    behind ``ip netns exec`` of its side, with its side's environment; waiting and stopping are
    SilRun's."""

    def __init__(self, cfg: SilConfig, pair: netns.NetnsPair, log_dir: Path,
                 env: Mapping[str, str], discovery: str = "static_peers",
                 python: str = sys.executable) -> None:
        self.pair = pair
        self.envs = {side: host_env(env, pair, side, discovery) for side in ("a", "b")}
        super().__init__(cfg, log_dir, env, python)

    def namespace(self, name: str) -> str:
        """The namespace node ``name`` runs in."""
        return self.pair.a if PLACEMENT[name] == "a" else self.pair.b

    def command(self, name: str) -> list[str]:
        """Node ``name``'s full command line (``ip netns exec NS python -m ...``)."""
        return [*self.pair.exec_prefix(self.namespace(name)), *super().command(name)]

    def node_env(self, name: str) -> Mapping[str, str]:
        return key_scoped(self.envs[PLACEMENT[name]], name)
