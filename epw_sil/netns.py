"""Two network namespaces joined by a veth pair: two "hosts" on one machine, for the SIL.

    with veth_pair() as pair:            # root only; see unavailable()
        cmd = pair.exec_prefix(pair.a) + [sys.executable, "-m", "epw_plant", ...]

Namespace ``a`` holds one end of the veth (``addr_a``, e.g. 10.203.x.1/24), namespace ``b``
the other (``addr_b``, .2/24); loopback is up in both; no other route (no default route: Fast
DDS 2.14 sends its multicast discovery out of every interface by name, so it needs none).
:func:`link_stats` reads an end's packet counters (did the traffic cross the veth, or take
shared memory?).  The processes started under
:meth:`NetnsPair.exec_prefix` (``ip netns exec NS``) share the machine's file system, CPUs and
``/dev/shm`` with everyone else: only the network stack is their own.

Names are unique per call (``epw<pid>x<n>a`` / ``...b``; interface names stay within the
kernel's 15 characters), so parallel runs never meet.  :func:`destroy` removes whatever part
was created (deleting a namespace deletes its end of the veth, and the other end with it).
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from epw_core.errors import EpwError
from epw_core.validate import choice, integer

IP = "ip"
_count = itertools.count(1)


class NetnsError(RuntimeError):
    """An ``ip`` command failed (the message has its command line and stderr)."""


@dataclass(frozen=True)
class NetnsPair:
    """Namespaces ``a`` and ``b``; veth ends ``dev_a`` (in a) and ``dev_b`` (in b)."""

    a: str
    b: str
    dev_a: str
    dev_b: str
    addr_a: str  # without the prefix length
    addr_b: str
    prefix_len: int = 24

    def exec_prefix(self, ns: str) -> list[str]:
        """Command prefix running a program in namespace ``ns`` (``a`` or ``b`` of this pair,
        by name): ``ip netns exec NS``, which then execs the program (same PID)."""
        return exec_prefix(choice("namespace", ns, (self.a, self.b)))


def exec_prefix(ns: str) -> list[str]:
    """``["ip", "netns", "exec", ns]``."""
    return [IP, "netns", "exec", ns]


def _ip(*args: str) -> None:
    r = subprocess.run([IP, *args], capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        raise NetnsError(f"{IP} {' '.join(args)}: exit {r.returncode}: {r.stderr.strip()}")


def names(tag: str | None = None) -> tuple[str, str, str, str]:
    """Fresh (namespace a, namespace b, device a, device b) names."""
    tag = tag or f"{os.getpid() % 100000}x{next(_count)}"
    base = f"epw{tag}"
    if len(base) + 1 > 15:
        raise EpwError(f"tag {tag!r} too long for an interface name")
    return base + "a", base + "b", base + "a", base + "b"


def subnet_addresses(subnet: int) -> tuple[str, str]:
    """The two ends' addresses in 10.203.``subnet``.0/24 (subnet 0..255)."""
    integer("subnet", subnet, lo=0, hi=255)
    return f"10.203.{subnet}.1", f"10.203.{subnet}.2"


def create(tag: str | None = None, subnet: int | None = None) -> NetnsPair:
    """Create the two namespaces and the veth between them, addresses set, links up.  On a
    failure whatever was created is removed again and :class:`NetnsError` raised."""
    ns_a, ns_b, dev_a, dev_b = names(tag)
    addr_a, addr_b = subnet_addresses(os.getpid() % 256 if subnet is None else subnet)
    pair = NetnsPair(ns_a, ns_b, dev_a, dev_b, addr_a, addr_b)
    try:
        _ip("netns", "add", ns_a)
        _ip("netns", "add", ns_b)
        _ip("link", "add", dev_a, "netns", ns_a, "type", "veth", "peer", "name", dev_b,
            "netns", ns_b)
        for ns, dev, addr in ((ns_a, dev_a, addr_a), (ns_b, dev_b, addr_b)):
            _ip("-n", ns, "addr", "add", f"{addr}/{pair.prefix_len}", "dev", dev)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
        _wait_carrier(pair)
    except BaseException:
        destroy(pair)
        raise
    return pair


def _wait_carrier(pair: NetnsPair, timeout: float = 5.0) -> None:
    """Return once both veth ends are operationally up.  A DDS participant lists the host's
    interfaces when it starts: one started while its end had no carrier yet announced only
    127.0.0.1, so the other side never reached it (the flaky first run after ``create``)."""
    deadline = time.monotonic() + timeout
    while True:
        states = [_operstate(ns, dev) for ns, dev in ((pair.a, pair.dev_a), (pair.b, pair.dev_b))]
        if states == ["UP", "UP"]:
            return
        if time.monotonic() > deadline:
            raise NetnsError(f"veth {pair.dev_a}/{pair.dev_b} not up after {timeout:g} s "
                             f"(operstate {states[0]} / {states[1]})")
        time.sleep(0.02)  # the kernel offers no wait for a link state here


def _operstate(ns: str, dev: str) -> str:
    r = subprocess.run([IP, "-n", ns, "-j", "link", "show", "dev", dev], capture_output=True,
                       text=True, timeout=30)
    try:
        return str(json.loads(r.stdout)[0].get("operstate", "?"))
    except (ValueError, IndexError, KeyError):
        return "?"


def existing() -> set[str]:
    """Names of the network namespaces ``ip netns list`` shows."""
    r = subprocess.run([IP, "netns", "list"], capture_output=True, text=True, timeout=30)
    return {line.split()[0] for line in r.stdout.splitlines() if line.strip()}


def destroy(pair: NetnsPair) -> None:
    """Delete both namespaces (and so the veth); quiet about parts that do not exist."""
    for ns in (pair.a, pair.b):
        subprocess.run([IP, "netns", "delete", ns], capture_output=True, timeout=30)
    # a veth created in the root namespace but not yet moved (a failure in between)
    subprocess.run([IP, "link", "delete", pair.dev_a], capture_output=True, timeout=30)


@contextmanager
def veth_pair(tag: str | None = None, subnet: int | None = None) -> Iterator[NetnsPair]:
    """:func:`create`, then :func:`destroy` on leaving, also on an exception."""
    pair = create(tag, subnet)
    try:
        yield pair
    finally:
        destroy(pair)


def unavailable() -> str | None:
    """Why network namespaces cannot be used here (``None`` if they can): not root, no
    ``ip``, or creating a trial pair fails (e.g. in a container without CAP_SYS_ADMIN)."""
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    if shutil.which(IP) is None:
        return "no `ip` command (iproute2) on PATH"
    try:
        with veth_pair(tag=f"{os.getpid() % 100000}t{next(_count)}"):
            pass
    except (NetnsError, OSError, subprocess.SubprocessError) as err:
        return f"cannot create a network namespace pair: {err}"
    return None


def link_stats(ns: str, dev: str) -> dict[str, int]:
    """Counters of ``dev`` in ``ns``: ``rx_packets``, ``tx_packets``, ``rx_bytes``,
    ``tx_bytes`` (from ``ip -s -j link show``)."""
    r = subprocess.run([IP, "-n", ns, "-s", "-j", "link", "show", "dev", dev],
                       capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        raise NetnsError(f"ip -n {ns} link show {dev}: {r.stderr.strip()}")
    st = json.loads(r.stdout)[0]["stats64"]
    return {f"{d}_{k}": int(st[d][k]) for d in ("rx", "tx") for k in ("packets", "bytes")}
