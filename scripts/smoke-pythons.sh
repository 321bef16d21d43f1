#!/usr/bin/env bash
# Runs scripts/smoke-venv.sh on WHEEL with the oldest and the newest Python the package claims:
#   bash scripts/smoke-pythons.sh WHEEL
# oldest = requires-python's lower bound, newest = the highest "Programming Language :: Python ::
# 3.X" classifier (both read from pyproject.toml). Interpreters come from pyenv
# ($(pyenv root)/versions/3.X.*, the highest patch release), or from $DAGS_SMOKE_PYTHON_3_X
# (e.g. DAGS_SMOKE_PYTHON_3_9=/usr/bin/python3.9). A missing interpreter fails the run with a
# message saying how to install it: the claim "works on 3.X" is not skipped silently.
set -euo pipefail
cd "$(dirname "$0")/.."

[ "$#" -eq 1 ] || { echo "usage: $0 WHEEL" >&2; exit 2; }
WHEEL="$1"

oldest=$(sed -n 's/^requires-python *= *">= *\(3\.[0-9]*\)".*/\1/p' pyproject.toml)
newest=$(sed -n 's/.*"Programming Language :: Python :: \(3\.[0-9]*\)".*/\1/p' pyproject.toml |
  sort -V | tail -n 1)
if [ -z "$oldest" ] || [ -z "$newest" ]; then
  echo "smoke-pythons: cannot read requires-python / the newest 3.X classifier" >&2
  exit 1
fi

find_python() {
  local minor="$1" var path root
  var="DAGS_SMOKE_PYTHON_${minor//./_}"
  if [ -n "${!var:-}" ]; then
    echo "${!var}"
    return
  fi
  if command -v pyenv >/dev/null 2>&1; then
    root=$(pyenv root)
  else
    root="${PYENV_ROOT:-$HOME/.pyenv}"
  fi
  path=$(ls -d "$root"/versions/"$minor".*/bin/python 2>/dev/null | sort -V | tail -n 1 || true)
  if [ -z "$path" ] || [ ! -x "$path" ]; then
    echo "smoke-pythons: no Python $minor found (looked in $root/versions/$minor.*): install" \
      "it (pyenv install $minor) or set $var to an interpreter" >&2
    return 1
  fi
  echo "$path"
}

py_old=$(find_python "$oldest")
py_new=$(find_python "$newest")
echo "smoke-pythons: oldest $oldest ($py_old), newest $newest ($py_new)"
bash scripts/smoke-venv.sh "$py_old" "$WHEEL" "$oldest"
bash scripts/smoke-venv.sh "$py_new" "$WHEEL" "$newest"
