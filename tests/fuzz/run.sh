#!/usr/bin/env bash
# Builds the libFuzzer harness of the C core and runs it for a bounded time.
#
#   tests/fuzz/run.sh [seconds] [extra libFuzzer flags...]    (default 60 s)
#
# Needs clang (apt-get install clang); the harness is built with
# -fsanitize=fuzzer,address,undefined, so a memory error, undefined behaviour
# or a broken contract of the core (see fuzz_core.c) stops the run with the
# offending input saved under build/fuzz/. New coverage-increasing inputs go
# to build/fuzz/corpus (the committed seeds in tests/fuzz/corpus stay as they
# are; copy an input there to keep it). Prints the executions and the result.
set -euo pipefail
cd "$(dirname "$0")/../.."
SECONDS_TO_RUN=${1:-60}
shift || true
CLANG=${CLANG:-clang}
OUT=build/fuzz
mkdir -p "$OUT/corpus"
command -v "$CLANG" >/dev/null || { echo "fuzz: $CLANG not found (apt-get install clang)"; exit 2; }

# FUZZ_CFLAGS: extra compiler flags, e.g. "-O2 -fno-sanitize-coverage=trace-cmp" for a
# throughput run (about twice the executions per second on the core's numeric loops,
# with less guidance through comparisons)
# (each file compiled on its own, on every core -- the instrumented lane files take most of
# a minute each -- then linked)
FLAGS="-std=c11 -g -O1 -ffp-contract=off -DUC_LIBFUZZER -fsanitize=fuzzer,address,undefined
  -fno-sanitize-recover=all ${FUZZ_CFLAGS:-} -Icsrc -I/usr/include/suitesparse"
rm -rf "$OUT/obj" && mkdir -p "$OUT/obj"
ls -S tests/fuzz/fuzz_core.c csrc/*.c csrc/gen/*.c |
  xargs -P "$(nproc)" -I{} sh -c '"$0" $1 -c "$2" -o "$3/$(echo "$2" | tr / _).o"' \
    "$CLANG" "$FLAGS" {} "$OUT/obj"
"$CLANG" $FLAGS -o "$OUT/fuzz_core" "$OUT"/obj/*.o -lklu -lldl -lamd -lcolamd -lbtf \
  -lsuitesparseconfig -lpthread -lm

export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
# one worker: the machine has two cores and CI runs other things
status=0
"$OUT/fuzz_core" -max_total_time="$SECONDS_TO_RUN" -timeout=10 -rss_limit_mb=2048 \
  -artifact_prefix="$OUT/" -print_final_stats=1 "$@" "$OUT/corpus" tests/fuzz/corpus \
  >"$OUT/last.log" 2>&1 || status=$?
grep -E "^#[0-9]+ +(INITED|DONE)|ERROR|SUMMARY|contract broken|runtime error|Test unit" \
  "$OUT/last.log" || true
execs=$(awk '/^stat::number_of_executed_units/ {print $2}' "$OUT/last.log")
if [ "$status" -ne 0 ]; then
  echo "fuzz: FAILED (status $status) after ${execs:-?} executions; see $OUT/last.log"
  # the offending inputs, so a run on another machine (CI's) can be replayed here:
  # base64 -d > crash && build/fuzz/fuzz_core crash
  for f in "$OUT"/crash-* "$OUT"/leak-* "$OUT"/timeout-* "$OUT"/oom-*; do
    [ -f "$f" ] && echo "fuzz: $(basename "$f") (base64): $(base64 -w0 "$f")"
  done
  exit 1
fi
echo "fuzz: ${execs:-?} executions in ${SECONDS_TO_RUN} s, 0 crashes," \
  "corpus $(ls "$OUT/corpus" | wc -l) + $(ls tests/fuzz/corpus | wc -l) seeds"
