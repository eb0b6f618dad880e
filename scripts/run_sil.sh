#!/usr/bin/env bash
# The SIL on the paper scenario as three processes (plant, trajectory, controller), each
# recording its own bag part, merged into one bag at the end:
#   scripts/run_sil.sh [--controller {fsmc,smc} | --controller-cmd "CMD" [--commander NAME]]
#                      [--inertia-scale X] [--realtime [--rtf X]] [--out DIR] [--scenario FILE]
#                      [--teleop] [--live [--live-host H] [--live-port P] [--http-port P]]
# Waits for the end, stops the nodes, prints the summary table and where the bag is; the same
# as `epw-sil` (epw_sil/cli/sil.py). Creates the venv on first use.
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
exec "$EPW_PY" -m epw_sil.cli.sil "$@"
