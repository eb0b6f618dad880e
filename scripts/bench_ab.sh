#!/usr/bin/env bash
# The three benchmarks of two checkouts, interleaved (A B B A per round), with this checkout's
# venv: `scripts/bench_ab.sh OTHER_CHECKOUT [ROUNDS]`. The medians of the two sides are the
# before/after ratios a change reports (this VM is too noisy for one run of each).
set -euo pipefail
if [ $# -lt 1 ] || [ "${1:0:1}" = "-" ]; then
  echo "usage: scripts/bench_ab.sh OTHER_CHECKOUT [ROUNDS]   (see the header of this file)" >&2
  exit 2
fi
source "$(dirname "$0")/_venv.sh"
other="$(cd "$1" && pwd)"
rounds="${2:-2}"
here="$EPW_ROOT"
for r in $(seq "$rounds"); do
  for d in "$other" "$here" "$here" "$other"; do
    echo "=== round $r $d"
    (cd "$d" && "$EPW_PY" scripts/bench_offline.py --repeat 3 | grep "core loop")
    (cd "$d" && "$EPW_PY" scripts/bench_sil.py --repeat 1 | grep -E "round trip, message|SIL lockstep")
    (cd "$d" && "$EPW_PY" scripts/bench_analysis.py | grep -E "^analysis  median|^ratio")
  done
done
