#!/usr/bin/env bash
# The three benchmarks of two checkouts, interleaved (A B B A per round), with this checkout's
# venv: `benchmarks/ab.sh OTHER_CHECKOUT [ROUNDS]`. The medians of the two sides give the
# ratio of one checkout to the other (one run of each is too noisy on a shared machine).
# A checkout whose benchmarks are still scripts/bench_*.py runs those.
set -euo pipefail
if [ $# -lt 1 ] || [ "${1:0:1}" = "-" ]; then
  echo "usage: benchmarks/ab.sh OTHER_CHECKOUT [ROUNDS]   (see the header of this file)" >&2
  exit 2
fi
source "$(dirname "$0")/../scripts/_venv.sh"
other="$(cd "$1" && pwd)"
rounds="${2:-2}"
here="$EPW_ROOT"
bench() {  # bench CHECKOUT NAME ARGS...: benchmarks/bench_NAME.py, or scripts/ in older ones
  local d="$1" name="$2"; shift 2
  local f="$d/benchmarks/bench_$name.py"
  [ -f "$f" ] || f="$d/scripts/bench_$name.py"
  (cd "$d" && "$EPW_PY" "$f" "$@")
}
for r in $(seq "$rounds"); do
  for d in "$other" "$here" "$here" "$other"; do
    echo "=== round $r $d"
    bench "$d" offline --repeat 3 | grep "core loop"
    bench "$d" sil --repeat 1 | grep -E "round trip, message|SIL lockstep"
    bench "$d" analysis | grep -E "^analysis  median|^ratio"
  done
done
