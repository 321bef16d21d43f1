#!/usr/bin/env bash
# Builds the release artefacts into dist/ and checks them:
#   bash scripts/release.sh [--build-sdist] [--no-smoke]
# 1. the manylinux_2_28 abi3 wheel for x86-64 (maturin + zig: links against glibc 2.28 symbols
#    whatever the build machine's glibc) and the sdist;
# 2. scripts/check_dist.py: `auditwheel show` (manylinux_2_28 or older, no external shared
#    library), the wheel's size and file list, no ../shared data / models / images in either;
# 3. scripts/smoke-pythons.sh: the wheel installed in clean venvs of the oldest and the newest
#    Python the package claims (import, --version, synth + track + eval);
# --build-sdist: 4. builds a wheel from the sdist alone (unpacked in a temporary folder, a full
#    Rust build: minutes) and checks it the same way (check_dist.py).
# The version is the Cargo workspace's (Cargo.toml); CHANGELOG.md says what each one holds.
# PYTHON picks the interpreter that runs maturin/auditwheel (default python3).
set -euo pipefail
cd "$(dirname "$0")/.."

build_from_sdist=0
smoke=1
for arg in "$@"; do
  case "$arg" in
    --build-sdist) build_from_sdist=1 ;;
    --no-smoke) smoke=0 ;;
    *) echo "usage: $0 [--build-sdist] [--no-smoke]" >&2; exit 2 ;;
  esac
done

PYTHON="${PYTHON:-python3}"
export PIP_DISABLE_PIP_VERSION_CHECK=1
export CARGO_TERM_COLOR=never

# shellcheck source=scripts/steps.sh
source scripts/steps.sh  # the working directory is the repository root (cd above)

install_tools() {
  "$PYTHON" -m pip install -q "maturin>=1.7,<2" ziglang auditwheel
}

build() {
  rm -f dist/dags_slam-*
  mkdir -p dist
  "$PYTHON" -m maturin build --release --quiet --zig --compatibility manylinux_2_28 -o dist
  "$PYTHON" -m maturin sdist -o dist
}

check() {
  local wheel sdist
  wheel=$(one_file dist/dags_slam-*-abi3-*manylinux_2_28_x86_64.whl)
  sdist=$(one_file dist/dags_slam-*.tar.gz)
  "$PYTHON" scripts/check_dist.py "$wheel" --sdist "$sdist"
}

# The one file a glob matches, else an error naming the pattern. Callers assign its output to a
# variable first (`x=$(one_file ...)` fails under set -e; inside an argument it would not).
one_file() {
  local files=()
  local f
  for f in "$@"; do
    if [ -e "$f" ]; then files+=("$f"); fi
  done
  if [ "${#files[@]}" -ne 1 ]; then
    echo "expected one file matching $*, found ${#files[@]}" >&2
    return 1
  fi
  echo "${files[0]}"
}

wheel_from_sdist() {
  local work sdist
  work=$(mktemp -d)
  sdist=$(one_file "$PWD"/dist/dags_slam-*.tar.gz)
  tar -xzf "$sdist" -C "$work"
  # Only the unpacked sdist: a file it misses fails this build. Own target dir: a cold build.
  (cd "$work"/dags_slam-* && CARGO_TARGET_DIR="$work/target" "$PYTHON" -m maturin build \
    --release --quiet --zig --compatibility manylinux_2_28 -o "$work/wheels")
  local rebuilt
  rebuilt=$(one_file "$work"/wheels/dags_slam-*-abi3-*manylinux_2_28_x86_64.whl)
  "$PYTHON" scripts/check_dist.py "$rebuilt"
  rm -rf "$work"
}

step "tools" install_tools
step "build wheel + sdist" build
step "check artefacts" check
if [ "$smoke" = 1 ]; then
  released=$(one_file dist/dags_slam-*-abi3-*manylinux_2_28_x86_64.whl)
  step "venv smoke" bash scripts/smoke-pythons.sh "$released"
fi
if [ "$build_from_sdist" = 1 ]; then
  step "wheel from sdist" wheel_from_sdist
fi

echo
ls -l dist/
print_timings
