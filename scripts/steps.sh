# Sourced by run-tests.sh and release.sh: `step NAME CMD...` runs CMD, prints its duration and
# records it; `print_timings` lists them at the end.
timings=()
step() {
  local name="$1"; shift
  echo "==> ${name}"
  local start=$SECONDS
  "$@"
  local took=$((SECONDS - start))
  timings+=("$(printf '%-28s %5ds' "$name" "$took")")
  echo "<== ${name}: ${took}s"
}

print_timings() {
  echo
  echo "Step timings:"
  printf '  %s\n' "${timings[@]}"
  echo "total: ${SECONDS}s"
}
