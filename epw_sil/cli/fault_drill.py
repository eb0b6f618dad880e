"""Fault drill: inject each fault into a fresh SIL and judge the outcome against its expectation.

    epw-fault-drill [--only NAME ...] [--out DIR] [--quick] [--list]
                    [--controller-cmd CMD [--commander NAME]]

Every fault runs in its own SIL on a graph of its own: a ``ROS_DOMAIN_ID`` the drill chooses
(``next_domain()``: one of 210..232, above the tests' domains, that no DDS participant of this
host uses, a new one for every run of a fault), whatever the user's environment says: a
``ROS_DOMAIN_ID`` set in the shell is ignored (the drill says so, and never uses that
domain), so a fault never meets the nodes of the fault before it, of another SIL, or of the
user's graph.  The drill's own outside nodes
use the SIL's Fast DDS profile (``launcher.FASTDDS_PROFILE``: a lost sample repaired within
100 ms, not 3 s).  Its work goes under
``DIR/<fault>/`` (bag, node logs, plant timing).  Recording: the SIL's default, each node's
bag part merged at the end (``SilConfig.recorder = "parts"``); the faults about the recorder
process itself run with ``recorder = "node"`` (``epw_sil/drill.py``).
Prints a Markdown table (fault | time to detect | outcome | messages lost | exit code |
verdict) and the failed checks, and writes ``DIR/drill.md`` and ``DIR/drill.json`` (raw
figures and every check per fault).  ``--quick``: a subset that runs in about 1.5 min.
Faults, expectations and verdicts: ``epw_sil/drill.py`` (``--list`` prints them).
Exit code 0 when every verdict is PASS, 1 otherwise, 2 for bad options.

``--controller-cmd``: drill a controller you bring (``docs/protocol.md``) in every fault's SIL
instead of the project's.  The faults that compare the run with the offline FSMC bit for bit
judge the project's controller: another one fails those checks by design.

"messages lost": over the per-sample topics (one message per sample k = 0..n, stamp k Ts)
of the nodes that ran to the end, the samples missing from the bag; outside nodes' messages
(in a parts bag only the commands the plant and the operator inputs the reference node
received) are told from the SIL's by their exact bytes.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import tempfile
import time
import traceback
from pathlib import Path

from epw_sil import drill
from epw_sil.faults import drive_cases, hostile, probe, process_cases
from epw_sil.launcher import FASTDDS_PROFILE, own_domains

RUNNERS = {name[2:]: fn for mod in (drive_cases, process_cases, hostile)
           for name, fn in vars(mod).items() if name.startswith("f_")}
assert set(RUNNERS) == set(drill.BY_NAME), set(RUNNERS) ^ set(drill.BY_NAME)


# --- main ------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="epw-fault-drill", description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these faults")
    ap.add_argument("--out", type=Path, help="report folder (default: a new temp folder)")
    ap.add_argument("--quick", action="store_true", help="a subset that runs in ~1.5 min")
    ap.add_argument("--list", action="store_true", help="list the faults and expectations")
    ap.add_argument("--controller-cmd", metavar="CMD",
                    help="drill an outside controller: its command line, run in each fault's "
                         "SIL in the controller's place (see docs/protocol.md)")
    ap.add_argument("--commander", metavar="NAME",
                    help="the outside controller's node name (default epw_controller)")
    args = ap.parse_args(argv)
    if args.commander is not None and args.controller_cmd is None:
        ap.error("--commander names the node of --controller-cmd: give both")
    probe.CONTROLLER["cmd"] = shlex.split(args.controller_cmd) if args.controller_cmd else None
    probe.CONTROLLER["commander"] = args.commander
    try:
        faults = drill.select(args.only, args.quick)
    except ValueError as err:
        ap.error(str(err))
    if args.list:
        for f in faults:
            print(f"{f.name}{' (quick)' if f.quick else ''}: {f.expectation}")
        return 0
    out = args.out or Path(tempfile.mkdtemp(prefix="epw_fault_drill_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"fault drill: {len(faults)} fault(s), report in {out}", file=sys.stderr, flush=True)
    user = os.environ.get("ROS_DOMAIN_ID")
    own_domains(int(user) if user and user.isdigit() else None)
    if "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ:  # (the outside nodes: as the SIL's)
        (out / "fastdds_profile.xml").write_text(FASTDDS_PROFILE)
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(out / "fastdds_profile.xml")
    if user:
        print(f"fault drill: ROS_DOMAIN_ID={user} of your environment is ignored: every "
              "fault runs on a free domain of its own (never yours)", file=sys.stderr,
              flush=True)
    t_all = time.monotonic()
    rows, raw = [], {}
    for f in faults:
        d = out / f.name
        if d.exists():
            import shutil

            shutil.rmtree(d)
        t0 = time.monotonic()
        try:
            fig = RUNNERS[f.name](d, args.quick)
        except Exception as err:  # noqa: BLE001 (the drill goes on; the row says why)
            fig = {"error": f"{type(err).__name__}: {err}",
                   "traceback": traceback.format_exc()}
        fig["wall_s"] = fig.get("wall_s", time.monotonic() - t0)
        fig["drill_wall_s"] = time.monotonic() - t0
        row = drill.judge(f.name, fig)
        rows.append(row)
        raw[f.name] = {"expectation": f.expectation, "verdict": row.verdict,
                       "checks": [{"ok": ok, "check": t} for ok, t in row.checks],
                       "figures": fig}
        print(f"  {f.name}: {row.verdict} ({fig['drill_wall_s']:.1f} s)", file=sys.stderr,
              flush=True)
    total = time.monotonic() - t_all
    table = drill.format_table(rows)
    fails = drill.format_failures(rows)
    text = (table + f"\n\nDrill runtime: {total:.1f} s ({len(rows)} faults"
            + (", --quick" if args.quick else "") + "); each fault on a free ROS domain of its "
            "own" + (f" (ROS_DOMAIN_ID={user} of the environment ignored)" if user else "")
            + "\n"
            + (f"\nFailed checks:\n{fails}\n" if fails else ""))
    print(text)
    (out / "drill.md").write_text(text)
    (out / "drill.json").write_text(json.dumps(
        drill.jsonable({"runtime_s": total, "quick": args.quick, "faults": raw}), indent=1))
    print(f"report: {out / 'drill.md'}, raw figures: {out / 'drill.json'}", file=sys.stderr)
    return 0 if all(r.passed for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
