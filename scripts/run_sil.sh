#!/usr/bin/env bash
# The SIL on the paper scenario as four processes (plant, trajectory, controller, recorder):
#   scripts/run_sil.sh [--controller {fsmc,smc}] [--inertia-scale X] [--realtime [--rtf X]]
#                      [--out DIR] [--scenario FILE] [--teleop]
# Waits for the end, stops the nodes, prints the summary table and where the bag is.
# Creates the venv on first use. Process handling is in epw_msgs_py/runtime/launcher.py
# (shared with the tests and scripts/bench_sil.py).
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
exec "$EPW_PY" -m epw_msgs_py.runtime.launcher "$@"
