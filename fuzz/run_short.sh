#!/usr/bin/env bash
# Builds symflow's libFuzzer targets (clang, AddressSanitizer + UndefinedBehaviorSanitizer) in
# their own build folder and runs each one for a short time from its seed corpus (docs/fuzzing.md).
#
#   fuzz/run_short.sh                 # 60 s per target, build folder build-fuzz-short
#   fuzz/run_short.sh 600 build-x     # 10 min per target, another build folder
#   SYMFLOW_FUZZ_TARGETS="safetensors config" fuzz/run_short.sh
#
# Needs the Debian packages clang, libfuzzer-14-dev and libclang-rt-14-dev besides the project's
# own (scripts/install_deps.sh). Exits 1 if a target reports a crash, an uncaught exception, a
# hang (one input over 60 s), a leak, an out-of-memory or a sanitizer error; the input that
# caused it is kept in <build>/fuzz-findings/<target>/ and can be replayed with
#   <build>/fuzz/fuzz_<target> <build>/fuzz-findings/<target>/crash-...
# New inputs found during the run go to <build>/fuzz-corpus/<target>/ (fuzz/corpus/ is only read).
set -euo pipefail
cd "$(dirname "$0")/.."

SECONDS_PER_TARGET=${1:-60}
BUILD=${2:-build-fuzz-short}
TARGETS=${SYMFLOW_FUZZ_TARGETS:-safetensors config rep_syntax rep_json dataset}
JOBS=${SYMFLOW_FUZZ_BUILD_JOBS:-$(nproc)}

for tool in clang clang++; do
  if ! command -v "$tool" > /dev/null; then
    echo "fuzz/run_short.sh: $tool not found (apt-get install clang libfuzzer-14-dev libclang-rt-14-dev)" >&2
    exit 2
  fi
done

mkdir -p "$BUILD"
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_COMPILER=clang \
  -DCMAKE_CXX_COMPILER=clang++ -DSYMFLOW_BUILD_FUZZ=ON -DSYMFLOW_BUILD_TESTS=OFF \
  -DSYMFLOW_BUILD_BENCH=OFF > "$BUILD/configure.log" 2>&1 ||
  { cat "$BUILD/configure.log" >&2; exit 2; }
build_targets=()
for t in $TARGETS; do build_targets+=("fuzz_$t"); done
cmake --build "$BUILD" --target "${build_targets[@]}" -j"$JOBS"

status=0
summary=""
for t in $TARGETS; do
  corpus="$BUILD/fuzz-corpus/$t"
  findings="$BUILD/fuzz-findings/$t"
  log="$BUILD/fuzz-$t.log"
  mkdir -p "$corpus" "$findings"
  dict=()
  if [ -f "fuzz/dict/$t.dict" ]; then dict=("-dict=fuzz/dict/$t.dict"); fi
  echo "== fuzz_$t: ${SECONDS_PER_TARGET} s"
  rc=0
  "$BUILD/fuzz/fuzz_$t" -max_total_time="$SECONDS_PER_TARGET" -timeout=60 -rss_limit_mb=2048 \
    "${dict[@]}" -print_final_stats=1 -artifact_prefix="$findings/" \
    "$corpus" "fuzz/corpus/$t" > "$log" 2>&1 || rc=$?
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log")
  units=$(find "$corpus" -type f | wc -l)
  if [ "$rc" -ne 0 ]; then
    status=1
    echo "fuzz_$t FAILED (exit $rc); log $log, input in $findings/" >&2
    grep -E "ERROR|SUMMARY|finding|runtime error|terminate called" "$log" | head -20 >&2 || true
    summary+=$(printf '%-12s FAILED  runs %s, see %s' "$t" "${runs:-?}" "$log")$'\n'
  else
    summary+=$(printf '%-12s ok      %s runs, %s exec/s, %s new corpus units' "$t" "${runs:-?}" \
      "${rate:-?}" "$units")$'\n'
  fi
done
echo
echo "fuzz/run_short.sh: ${SECONDS_PER_TARGET} s per target"
printf '%s' "$summary"
exit $status
