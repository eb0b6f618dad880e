"""ROS domains for runs: the user's, or a free one per run (tests, the fault drill)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def domain_id() -> int:
    """``ROS_DOMAIN_ID`` for a run: the user's, else 10 + PID mod 200 (0..232 are valid)."""
    env = os.environ.get("ROS_DOMAIN_ID")
    return int(env) if env else 10 + os.getpid() % 200


_runs: dict[str, Any] = {"n": 0, "own": False, "avoid": set()}

DDS_PORT_BASE, DDS_DOMAIN_GAIN = 7400, 250
"""The RTPS port mapping (Fast DDS's defaults: port base 7400, domain gain 250): a participant
on domain d binds UDP ports in 7400 + 250 d .. 7649 + 250 d."""


def domain_in_use(domain: int, tables: Sequence[Path] = (Path("/proc/net/udp"),
                                                         Path("/proc/net/udp6"))) -> bool:
    """True if a UDP socket of this host (network namespace) is bound to a port of
    ``domain``'s RTPS range: a DDS participant (of any process, a lingering one too) is on it.
    Unreadable tables count as free."""
    lo = DDS_PORT_BASE + DDS_DOMAIN_GAIN * domain
    for table in tables:
        try:
            lines = table.read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ":" in fields[1]:
                port = int(fields[1].rsplit(":", 1)[1], 16)
                if lo <= port < lo + DDS_DOMAIN_GAIN:
                    return True
    return False


OWN_DOMAINS = range(210, 233)
"""The drill's domains (:func:`own_domains`): above the tests' 10..209, so a test started
meanwhile by someone else (which picks its domain without looking) never lands on a fault's
graph; 232 is the highest the default RTPS port mapping allows."""


def own_domains(avoid: int | None = None) -> None:
    """From now on :func:`next_domain` ignores the user's ``ROS_DOMAIN_ID`` (removed from
    this process' environment, so children do not inherit it), takes its domains from
    :data:`OWN_DOMAINS` and never returns ``avoid`` (the fault drill: each fault on a graph
    of its own whatever the user's shell says)."""
    os.environ.pop("ROS_DOMAIN_ID", None)
    _runs["own"] = True
    if avoid is not None:
        _runs["avoid"].add(avoid)


def next_domain() -> int:
    """A domain id for another run of this process (tests, the drill): the user's
    ROS_DOMAIN_ID if set (unless :func:`own_domains`), else a different one per call, the
    first of 10 + (PID + 37 n) mod 200 (n = 1, 2, ...; after :func:`own_domains` the next of
    :data:`OWN_DOMAINS` in turn) that no participant of this host uses
    (:func:`domain_in_use`) and that is not to be avoided."""
    env = os.environ.get("ROS_DOMAIN_ID")
    if env and not _runs["own"]:
        return int(env)
    own = OWN_DOMAINS
    for _ in range(200):
        _runs["n"] += 1
        n = _runs["n"]
        domain = own[n % len(own)] if _runs["own"] else 10 + (os.getpid() + 37 * n) % 200
        if domain not in _runs["avoid"] and not domain_in_use(domain):
            return domain
    return domain  # (every candidate busy: the last one; the run says what it meets)
