#!/usr/bin/env bash
# The project's tests: `scripts/test.sh [pytest args]`. Creates the venv on first use.
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
cd "$EPW_ROOT"
"$EPW_VENV/bin/ruff" check .
exec "$EPW_PY" -m pytest "$@"
