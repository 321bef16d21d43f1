#!/usr/bin/env bash
# One-shot check of the wgpu rasteriser on a real (NVIDIA) GPU machine: unpacks the carried
# Vulkan loader debs from .gl/, runs the dags-raster-wgpu tests (GPU vs CPU agreement, sort,
# edge cases) and the criterion benchmarks, and writes everything to $OUT.
#
# Binaries: prebuilt ones from .gl/bin/ (made by benches/gpu_device_prepare.sh, for machines
# without network), else an x86-64 release build with cargo (--offline when no registry is
# reachable). DAGS_REQUIRE_GPU stays 1: no adapter is a failure, reported in $OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT="${OUT:-$PWD/target/gpu-check}"
mkdir -p "$OUT"
exec > >(tee "$OUT/log.txt") 2>&1
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
export DAGS_REQUIRE_GPU=1
status=0

echo "== machine"
date -u
uname -a
nvidia-smi > "$OUT/nvidia-smi.txt" 2>&1 && head -15 "$OUT/nvidia-smi.txt" || echo "nvidia-smi unavailable"

echo "== Vulkan loader"
if compgen -G ".gl/*.deb" > /dev/null; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
ldconfig -p | grep -E "libvulkan\.so" || echo "no libvulkan in the linker cache"
ls /usr/share/vulkan/icd.d /etc/vulkan/icd.d 2>/dev/null || echo "no Vulkan ICD json found"

echo "== binaries"
if [ -x .gl/bin/wgpu_tests ] && [ -x .gl/bin/wgpu_bench ]; then
  tests=(.gl/bin/wgpu_tests)
  bench=(.gl/bin/wgpu_bench --bench)
else
  export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
  offline=()
  cargo fetch >/dev/null 2>&1 || offline=(--offline)
  cargo build -p dags-raster-wgpu --release --lib --tests --benches "${offline[@]}" || status=1
  tests=(cargo test -p dags-raster-wgpu --release --lib "${offline[@]}" --)
  bench=(cargo bench -p dags-raster-wgpu --bench wgpu_raster "${offline[@]}" --)
fi

echo "== tests (GPU vs CPU agreement, sort, edge cases)"
"${tests[@]}" --test-threads=1 > "$OUT/tests.txt" 2>&1 || status=1
grep -E "^test |test result" "$OUT/tests.txt"
# The adapter the tests ran on.
"${tests[@]}" adapter_is_described --nocapture 2>&1 | grep "adapter:" | tee "$OUT/adapter.txt"

echo "== benchmarks (640x480, SLAM-like 20k / 100k / 300k)"
DAGS_BENCH_SECONDS="${DAGS_BENCH_SECONDS:-3}" "${bench[@]}" > "$OUT/bench.txt" 2>&1 || status=1
grep -E "^wgpu_raster|time:|scene|adapter" "$OUT/bench.txt" | tee "$OUT/bench_summary.txt"

echo "== exit status $status"
exit "$status"
