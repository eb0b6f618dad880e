# Sourced by the scripts: create the project's virtual environment on first use.
# EPW_VENV overrides its location; EPW_NO_ROS_WHEELS=1 skips the ROS wheels (sourced /opt/ros/jazzy).
EPW_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
EPW_VENV="${EPW_VENV:-$EPW_ROOT/.venv}"
_epw_stamp="$EPW_VENV/.epw-installed"
if [ ! -f "$_epw_stamp" ] || [ "$EPW_ROOT/pyproject.toml" -nt "$_epw_stamp" ]; then
  _py=""
  for c in python3.13 python3.12 python3.11 python3.10 python3; do
    if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(not ((3,10) <= sys.version_info[:2] <= (3,13)))'; then
      _py="$c"; break
    fi
  done
  if [ -z "$_py" ]; then
    echo "epw-sil: needs Python 3.10 to 3.13 on PATH" >&2; exit 1
  fi
  echo "epw-sil: setting up $EPW_VENV with $_py (first use) ..." >&2
  [ -x "$EPW_VENV/bin/python" ] || "$_py" -m venv "$EPW_VENV" || exit 1
  "$EPW_VENV/bin/python" -m pip install -q --upgrade pip >&2 || exit 1
  _extras="test"
  [ "${EPW_NO_ROS_WHEELS:-0}" = "1" ] || _extras="ros,test"
  "$EPW_VENV/bin/python" -m pip install -q -e "$EPW_ROOT[$_extras]" >&2 || exit 1
  touch "$_epw_stamp"
fi
EPW_PY="$EPW_VENV/bin/python"
