#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer run of the C core, the binding and the tests
# that drive them.
#
# Copies the tree to build/asan/src (so the normal in-place build is left
# alone), builds the core and the extension there with UNICYCLE_SANITIZE=1,
# builds and runs the C tests with the same sanitizers, then runs pytest
# against the sanitized extension with the ASan runtime preloaded into the
# interpreter. Any report stops the run with a non-zero status: ASan errors
# abort, UBSan is made fatal (-fno-sanitize-recover, halt_on_error).
#
#   scripts/sanitize.sh [pytest args...]    (default: the suite's C-driving tests; PY_ONLY below)
# Environment: PYTHON (default python3), CC (default gcc), UNICYCLE_PROPERTY_SHARE (default 0.5).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PYTHON=${PYTHON:-python3}
CC=${CC:-gcc}
OUT=$ROOT/build/asan
SRC=$OUT/src

# each phase's wall and CPU seconds (its processes' user + sys) when it ends
TIMEFORMAT="sanitize: %0R s wall, %0U s user + %0S s sys: %P%% of one core"

rm -rf "$SRC"
mkdir -p "$SRC"
# tracked and new files, not build products
git ls-files -co --exclude-standard -z | tar --null -T - -cf - | tar -xf - -C "$SRC"

SAN="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g"
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1

echo "== sanitized extension"
time (cd "$SRC" && CC="$CC" UNICYCLE_SANITIZE=1 UNICYCLE_STRICT=1 CFLAGS="-fno-sanitize-recover=all" \
  "$PYTHON" setup.py -q build_clib build_ext --inplace >"$OUT/build.log" 2>&1) \
  || { cat "$OUT/build.log"; exit 1; }
EXT=$(ls "$SRC"/unicycle/_core*.so)
ldd "$EXT" | grep libasan >/dev/null || { echo "sanitize: $EXT is not linked against libasan"; exit 1; }

echo "== C tests under ASan+UBSan (leak checking on)"
# linked against the sanitized core the extension was just built with (setup.py's flags and
# -fsanitize=address,undefined): the same objects, compiled once
LIB=$(ls "$SRC"/build/temp*/libunicycle_core.a)
time "$CC" -std=c11 -O1 -ffp-contract=off $SAN -Wall -Wextra -pedantic -Werror -I"$SRC/csrc" \
  -I/usr/include/suitesparse -o "$OUT/test_core" "$SRC"/tests/c/test_*.c "$LIB" \
  -lklu -lldl -lamd -lcolamd -lbtf -lsuitesparseconfig -lpthread -lm
nm "$LIB" | grep __asan_report >/dev/null || { echo "sanitize: $LIB is not instrumented"; exit 1; }
time ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:allocator_may_return_null=1 "$OUT/test_core"

echo "== pytest against the sanitized extension"
# libstdc++ preloaded too: ASan's __cxa_throw interceptor needs it resolved at start-up,
# or the first C++ exception of a dependency (matplotlib's ft2font) aborts the process
ASAN_LIB="$("$CC" -print-file-name=libasan.so) $("$CC" -print-file-name=libstdc++.so)"
cd "$SRC"
# the import must resolve to the sanitized copy, not an installed unicycle
LD_PRELOAD="$ASAN_LIB" PYTHONMALLOC=malloc "$PYTHON" -c \
  "import unicycle, sys; f = unicycle._core.__file__; print(f); sys.exit(not f.startswith('$SRC'))"
# default: the tests that drive the C core and the binding. Left out are those whose C calls
# the kept ones already make and whose time goes to Python: sympy's derivations (their C
# build is the C-test run above), the docs' and examples' code blocks, notebooks, figures,
# the browser, the CLI, video, the RL clients (rl-zoo3, torchrl, SB3 policies: a committed
# policy's 100 scored episodes are its MLP's time, their steps test_env_commands'), and the
# trainers on the functional JAX env (Brax's, the JAX SHAC, the train command, the robust
# training wrapper: their C calls are test_jax_env's FFI handlers, their time XLA's compiles); about a third of the suite's
# time, and ASan slows Python's own allocations most. Also left out: the faces' interrupt
# latencies (torch, jax, Batch.step_vjp on 8192 x 200 substeps), whose C stop paths are
# test_interrupt.py's and the C tests' interrupt tests, run here; and the functional env's
# docs example (test_docs' kind), 3 of the run's 10 slowest minutes under ASan. And
# test_jacobians' comparisons with the complex-step reference (its module fixture builds the
# sympy derivation's equations, 155 s of a loaded run here, then NumPy's complex steps):
# their C calls, Model.step_jacobians and acceleration_jacobians, stay in through the same
# file's other tests (central differences, the end state bit for bit, the step limit, the
# refusals), the other actuations (PATTERN 1, all six torques) through Batch.step_jacobians
# in test_vjp and the ISA runs (the same C step Jacobian), and the Jacobians against
# differences through the C tests above
REFERENCE_TESTS="test_step_jacobians_match_complex_step test_patterns_and_substeps_match_complex_step
  test_acceleration_jacobians_match_complex_step"
PY_ONLY="test_generated test_docs test_examples test_jupyter test_reproduce test_view test_cli
  test_lint test_env_video test_env_clients test_env_sb3 test_rl_zoo test_ride_policy
  test_reference_selfcheck test_jax_brax test_jax_shac test_learn_cli test_view_notebook
  test_ci_skips test_interrupt_faces test_jax_interrupt test_jax_robust test_ride_commands_policy"
if [ $# -eq 0 ]; then
  set -- tests -q -n "${PYTEST_JOBS:-2}" --dist worksteal -m "not packaging and not slow and not training" \
    -p no:cacheprovider --deselect tests/test_jax_env.py::test_the_docs_example_runs
  for t in $PY_ONLY; do set -- "$@" --ignore="tests/$t.py"; done
  for t in $REFERENCE_TESTS; do set -- "$@" --deselect "tests/test_jacobians.py::$t"; done
fi
# half of each property's hypothesis inputs (tests/property_support.py): its drawing and
# shrinking are Python, every allocation through ASan's malloc; every property and every kind
# of input still runs here, the full counts in make test
export UNICYCLE_PROPERTY_SHARE=${UNICYCLE_PROPERTY_SHARE:-0.5}
start=$(date +%s)
time LD_PRELOAD="$ASAN_LIB" PYTHONMALLOC=malloc "$PYTHON" -m pytest "$@"
echo "sanitize: pytest under ASan+UBSan took $(( $(date +%s) - start )) s, no reports"
