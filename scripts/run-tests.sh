#!/usr/bin/env bash
# Installs everything the test suite needs on a fresh Debian machine, then runs every check:
# cargo fmt, clippy, Rust tests, the wheel build, ruff, pytest, and the wheel's auditwheel and
# clean-venv smoke checks (oldest and newest Python). Prints each step's duration.
set -euo pipefail
cd "$(dirname "$0")/.."

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
export CARGO_TERM_COLOR=never
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
export PIP_DISABLE_PIP_VERSION_CHECK=1
PYTHON="${PYTHON:-python3}"

# shellcheck source=scripts/steps.sh
source scripts/steps.sh  # the working directory is the repository root (cd above)

install_system_packages() {
  # lavapipe (Mesa's CPU Vulkan driver) for the wgpu rasteriser tests; libusb-1.0-0 for the
  # open3d-cpu wheel (the baselines extra, tests/baselines).
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers libvulkan1 \
      libusb-1.0-0 >/dev/null
  else
    echo "not root or no apt-get: assuming mesa-vulkan-drivers, libvulkan1 and libusb-1.0-0" \
      "are installed"
  fi
}

install_rust_components() {
  rustup component add rustfmt clippy >/dev/null 2>&1 || true
}

build_and_install_wheel() {
  # The release wheel itself (scripts/release.sh): manylinux_2_28 abi3, linked by zig.
  "$PYTHON" -m pip install -q "maturin>=1.7,<2" ziglang
  rm -rf target/wheels-test
  "$PYTHON" -m maturin build --release --quiet --zig --compatibility manylinux_2_28 \
    -o target/wheels-test
  local wheel
  wheel=$(ls target/wheels-test/dags_slam-*.whl)
  "$PYTHON" -m pip install -q --force-reinstall --no-deps "$wheel"
  # sweep: Ray for tests/sweep (its cluster tests need it; they fail rather than skip without).
  # baselines: open3d-cpu for tests/baselines (they fail without it too).
  "$PYTHON" -m pip install -q "${wheel}[test,sweep,baselines]"
}

run_torch_tests() {
  # dags_slam.torch and examples/quickstart.ipynb (docs/torch.md): PyPI's torch with its CUDA
  # libraries (~90 s, ~5 GB here), then the torch tests and the notebook under nbclient; the
  # durations line shows the notebook's time.
  local wheel
  wheel=$(ls target/wheels-test/dags_slam-*.whl)
  "$PYTHON" -m pip install -q "${wheel}[torch,notebook]"
  set +e
  DAGS_REQUIRE_TORCH=1 "$PYTHON" -m pytest -q tests/torch_interop --durations=5
  local rc=$?
  set -e
  if [ "$rc" -eq 5 ]; then
    echo "pytest collected no torch tests: failing (tests/torch_interop is never empty)"
    return 1
  fi
  return "$rc"
}

check_wheel_and_smoke() {
  # The wheel pytest ran on: auditwheel show (manylinux_2_28 or older, no external library),
  # size and contents, the sdist's contents; then clean venvs of the oldest and newest Python
  # the package claims (pyenv interpreters; a missing one fails with a message).
  "$PYTHON" -m pip install -q auditwheel
  rm -f target/wheels-test/dags_slam-*.tar.gz
  "$PYTHON" -m maturin sdist -o target/wheels-test >/dev/null
  local wheel
  wheel=$(ls target/wheels-test/dags_slam-*.whl)
  local sdist
  sdist=$(ls target/wheels-test/dags_slam-*.tar.gz)
  "$PYTHON" scripts/check_dist.py "$wheel" --sdist "$sdist"
  bash scripts/smoke-pythons.sh "$wheel"
}

run_pytest() {
  # pytest exits 5 when it collects no test: for this suite that means a broken collection, so
  # it fails the run with a message instead of passing silently.
  set +e
  # tests/torch_interop needs torch: it runs in its own step, after this one has shown that
  # the rest of the suite does not.
  DAGS_BLOCK_TORCH=1 "$PYTHON" -m pytest -q tests --ignore=tests/torch_interop
  local rc=$?
  set -e
  if [ "$rc" -eq 5 ]; then
    echo "pytest collected no tests: failing (the suite is never empty)"
    return 1
  fi
  return "$rc"
}

step "apt: lavapipe, libusb" install_system_packages
step "rustup components" install_rust_components
step "cargo fmt --check" cargo fmt --all -- --check
step "cargo clippy" cargo clippy --workspace --all-targets --release -- -D warnings
# Also builds dags-slam-edge (crates/dags-cli; cargo builds a package's binaries for its
# integration tests) into target/release: tests/edge runs that binary against `dags-slam run`
# on generated sequences and against onnxruntime on the shared photos. A separate
# `cargo build -p dags-cli` would resolve features for that package alone and rebuild the
# engine and tract (~8 min here) for the same code.
step "cargo test" cargo test --workspace --release
step "edge binary (built by cargo test)" test -x "$CARGO_TARGET_DIR/release/dags-slam-edge"
step "wheel build + pip install" build_and_install_wheel
step "ruff check" "$PYTHON" -m ruff check python tests benches examples scripts
step "pytest" run_pytest
step "torch + notebook" run_torch_tests
step "wheel check + venv smoke" check_wheel_and_smoke

print_timings
