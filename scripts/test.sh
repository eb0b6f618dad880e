#!/usr/bin/env bash
# The project's tests: `scripts/test.sh [pytest args]` (ruff, mypy, pytest). Creates the venv
# on first use.
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
cd "$EPW_ROOT"
"$EPW_VENV/bin/ruff" check .
"$EPW_VENV/bin/mypy"  # the packages of pyproject.toml's [tool.mypy] files
exec "$EPW_PY" -m pytest "$@"
