"""The lockstep SIL on two "hosts" (network namespaces joined by a veth pair) against the same
scenario in one namespace, side by side in one run.  Root only.

    sudo .venv/bin/epw-two-hosts [--duration 1.0] [--repeat 3]
        [--discovery static_peers,subnet] [--out DIR] [--json FILE]

Variants, run interleaved ``--repeat`` times:

- ``one_ns``: :class:`epw_sil.launcher.SilRun` as ``scripts/run_sil.sh`` starts it (root
  namespace, localhost discovery; Fast DDS then carries the samples over shared memory);
- ``veth_<discovery>``: plant and recorder in namespace a, controller and trajectory in b
  (:class:`epw_sil.two_hosts.TwoHostRun`); every sample crosses the veth as UDP.

Prints the plant's steps/s and real-time factor per run, the veth's packet counts, and the
medians.  The bags and logs (one folder per run) are kept under ``--out`` if given, else
removed (kept when a run fails: the message names the folder).
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from epw_sil import netns
from epw_sil.launcher import SilConfig, SilRun, next_domain, sil_env
from epw_sil.two_hosts import DISCOVERY, TwoHostRun


def one_run(variant: str, scenario: Path, work: Path, pair: netns.NetnsPair,
            timeout: float) -> dict[str, object]:
    logs = work / "logs"
    cfg = SilConfig(scenario=scenario, bag=work / "bag")
    env = sil_env(logs, next_domain())
    row: dict[str, object] = {"variant": variant}
    if variant == "one_ns":
        with SilRun(cfg, logs, env) as run:
            codes = run.wait(timeout)
    else:
        before = netns.link_stats(pair.a, pair.dev_a)
        with TwoHostRun(cfg, pair, logs, env, variant.removeprefix("veth_")) as run:
            codes = run.wait(timeout)
        after = netns.link_stats(pair.a, pair.dev_a)
        row["packets_a_to_b"] = after["tx_packets"] - before["tx_packets"]
        row["packets_b_to_a"] = after["rx_packets"] - before["rx_packets"]
    if any(c != 0 for c in codes.values()):
        raise SystemExit(f"two_hosts: {variant}: exit codes {codes}; logs in {logs}")
    timing = run.timing()
    row.update(steps=timing["steps"], steps_per_s=timing["steps_per_s"],
               rtf=timing["real_time_factor"])
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="epw-two-hosts", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--discovery", default="static_peers",
                    help=f"comma-separated, of {', '.join(DISCOVERY)}")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--out", type=Path, help="keep the bags and logs here")
    ap.add_argument("--json", type=Path, help="write the rows and medians there")
    args = ap.parse_args(argv)
    why = netns.unavailable()
    if why:
        print(f"two_hosts: {why}", file=sys.stderr)
        return 2
    variants = ["one_ns"] + [f"veth_{d.strip()}" for d in args.discovery.split(",")]
    base = args.out or Path(tempfile.mkdtemp(prefix="epw_two_hosts_"))
    scenario = base / "scenario.yaml"
    base.mkdir(parents=True, exist_ok=True)
    scenario.write_text(f"duration: {args.duration!r}\n")
    rows: list[dict[str, Any]] = []
    ok = False
    try:
        with netns.veth_pair() as pair:
            print(f"two_hosts: {pair.a} ({pair.addr_a}: plant, recorder) <-> {pair.b} "
                  f"({pair.addr_b}: controller, trajectory); {args.duration:g} s per run")
            for i in range(args.repeat):
                for v in variants:
                    row = one_run(v, scenario, base / f"{v}_{i}", pair, args.timeout)
                    rows.append(row)
                    extra = (f", veth packets a->b {row['packets_a_to_b']}, b->a "
                             f"{row['packets_b_to_a']}" if "packets_a_to_b" in row else "")
                    print(f"  {i} {v:<18} {row['steps_per_s']:7.0f} steps/s  RTF "
                          f"{row['rtf']:.2f}{extra}", flush=True)
        ok = True
    finally:
        if args.out is None and ok:
            shutil.rmtree(base, ignore_errors=True)
    med = {v: statistics.median(float(r["steps_per_s"]) for r in rows if r["variant"] == v)
           for v in variants}
    print("medians: " + ", ".join(f"{v} {s:.0f} steps/s" for v, s in med.items()))
    for v in variants[1:]:
        print(f"  {v} / one_ns = {med[v] / med['one_ns']:.2f}")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "median_steps_per_s": med}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
