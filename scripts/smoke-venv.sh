#!/usr/bin/env bash
# Smoke test of a built wheel in a clean virtual environment:
#   bash scripts/smoke-venv.sh PYTHON WHEEL [EXPECTED_3.X]
# creates a fresh venv with the interpreter PYTHON in a temporary folder, pip installs WHEEL
# with its runtime dependencies (from PyPI, or whatever pip is configured to use), then, from
# a folder outside the checkout (so nothing of the source tree is imported), checks:
#   import dags_slam, dags_slam._core; dags-slam --version == the wheel's version;
#   dags-slam synth (12 frames 160x120) -> track --gt-masks -> eval, each exit 0 with its files.
# Prints one line per stage with its duration and a final "smoke ok" line with the total.
# Command output goes to log files in the temporary folder, printed only when a stage fails.
# KEEP_SMOKE=1 keeps the temporary folder.
set -euo pipefail

if [ "$#" -lt 2 ] || [ "$#" -gt 3 ]; then
  echo "usage: $0 PYTHON WHEEL [EXPECTED_3.X]" >&2
  exit 2
fi
PY="$1"
EXPECTED_MINOR="${3:-}"
WHEEL="$(cd "$(dirname "$2")" && pwd)/$(basename "$2")"
[ -f "$WHEEL" ] || { echo "smoke-venv: no wheel at $2" >&2; exit 2; }
command -v "$PY" >/dev/null 2>&1 || { echo "smoke-venv: no interpreter $PY" >&2; exit 2; }

# The wheel's version from its file name: dags_slam-<version>-<tags>.whl
WHEEL_VERSION="$(basename "$WHEEL" | cut -d- -f2)"

WORK="$(mktemp -d "${TMPDIR:-/tmp}/dags-smoke.XXXXXX")"
if [ "${KEEP_SMOKE:-0}" != 1 ]; then
  trap 'rm -rf "$WORK"' EXIT
fi
export PIP_DISABLE_PIP_VERSION_CHECK=1
# Nothing from the caller's environment or the checkout (no fixtures: synth's camera path is
# procedural unless a TUM file happens to lie in the temporary folder's parent).
unset PYTHONPATH VIRTUAL_ENV DAGS_SHARED DAGS_TUM_GT

total_start=$SECONDS
stage() {
  local name="$1"; shift
  local log="$WORK/$name.log"
  local start=$SECONDS
  if ! "$@" >"$log" 2>&1; then
    echo "smoke-venv: '$name' failed ($PY); its output:" >&2
    tail -n 40 "$log" >&2
    exit 1
  fi
  printf '  %-10s %4ds\n' "$name" "$((SECONDS - start))"
}

echo "smoke-venv: $("$PY" -c 'import sys; print(sys.version.split()[0])') ($PY), $(basename "$WHEEL")"
if [ -n "$EXPECTED_MINOR" ]; then
  got="$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
  [ "$got" = "$EXPECTED_MINOR" ] || {
    echo "smoke-venv: $PY is Python $got, not the $EXPECTED_MINOR it stands for" >&2; exit 1; }
fi
stage venv "$PY" -m venv "$WORK/venv"
VPY="$WORK/venv/bin/python"
stage install "$VPY" -m pip install -q "$WHEEL"

cd "$WORK"  # outside the checkout: imports resolve to the installed wheel only
check_import() {
  "$VPY" - <<'EOF'
import pathlib
import sys

import dags_slam
import dags_slam._core as core

site = pathlib.Path(sys.prefix)
for module in (dags_slam, core):
    path = pathlib.Path(module.__file__).resolve()
    if site.resolve() not in path.parents:
        sys.exit(f"{module.__name__} imported from {path}, not from the venv {site}")
if dags_slam.__version__ != core.__version__:
    sys.exit(f"__version__ {dags_slam.__version__} != _core.__version__ {core.__version__}")
print(dags_slam.__version__, core.__file__)
EOF
}
stage import check_import
check_no_torch() {
  # The core wheel does not pull torch in; dags_slam.torch then says how to get it.
  "$VPY" - <<'EOF'
import importlib.util
import sys

if importlib.util.find_spec("torch") is not None:
    sys.exit("installing the wheel installed torch: it must stay an extra (dags-slam[torch])")
try:
    import dags_slam.torch  # noqa: F401
except ImportError as exc:
    if "pip install 'dags-slam[torch]'" not in str(exc):
        sys.exit(f"unexpected message: {exc}")
    print("dags_slam.torch without torch:", exc)
else:
    sys.exit("dags_slam.torch imported without torch")
EOF
}
stage no-torch check_no_torch
check_version() {
  local out
  out="$("$WORK/venv/bin/dags-slam" --version)" || return 1
  echo "$out"
  [ "$out" = "dags-slam $WHEEL_VERSION" ] || {
    echo "expected 'dags-slam $WHEEL_VERSION', got '$out'"; return 1; }
}
stage version check_version
DS="$WORK/venv/bin/dags-slam"
# Each check chains its commands with &&: inside `stage`'s `if !`, bash ignores set -e, so a
# failing command would otherwise pass as long as the check's last line did.
check_synth() {
  "$DS" synth --preset walking_xyz --frames 12 --size 160x120 --out seq --quiet &&
    test -s seq/groundtruth.txt && test -s seq/rgb.txt && test -s seq/depth.txt &&
    [ "$(ls seq/rgb | wc -l)" -eq 12 ]
}
stage synth check_synth
check_track() {
  "$DS" track seq --gt-masks --out track/trajectory.txt &&
    test -s track/trajectory.txt && test -s track/frames.tsv
}
stage track check_track
check_eval() {
  "$DS" eval --gt seq/groundtruth.txt --est track/trajectory.txt --out report &&
    test -s report/ate.json && test -s report/rpe.json
}
stage eval check_eval
check_no_vulkan() {
  # The core does not link the Vulkan loader (check_dist.py reads its NEEDED entries); here the
  # loader is hidden (bind-mounted /dev/null in a private mount namespace) and the wheel must
  # still render and track on the CPU backend.
  local libs
  libs=$(ldconfig -p | sed -n 's/.*libvulkan\.so\.1 .*=> \(.*\)$/\1/p' | sort -u | tr '\n' ' ')
  # shellcheck disable=SC2016
  unshare -m sh -ec '
    for lib in '"$libs"'; do mount --bind /dev/null "$lib"; done
    "$0" -c "
from dags_slam import raster
assert raster.backend_name(\"auto\") == \"cpu\", raster.backend_name(\"auto\")
print(\"auto backend without a Vulkan loader: cpu\")
"
    "$1" track seq --gt-masks --out novulkan/trajectory.txt
    test -s novulkan/trajectory.txt
  ' "$VPY" "$DS"
}
if [ "$(id -u)" = 0 ] && command -v unshare >/dev/null 2>&1 && unshare -m true 2>/dev/null; then
  stage no-vulkan check_no_vulkan
else
  echo "  no-vulkan  not run: hiding the Vulkan loader needs root and unshare -m (the core's" \
    "NEEDED entries, checked by check_dist.py, hold no Vulkan library)"
fi
echo "smoke ok: Python $("$VPY" -c 'import sys; print(sys.version.split()[0])'), $((SECONDS - total_start))s"
