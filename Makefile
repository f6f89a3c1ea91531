# unicycle -- the two commands a user needs:
#   make demo   set everything up on a fresh machine and run the main job
#   make test   set everything up on a fresh machine and run all the tests
# Other targets: build, wheel, ctest, bench, sanitize, valgrind, fuzz, neon-check, clean.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
CC     ?= gcc
CFLAGS_CORE := -std=c11 -O2 -g -ffp-contract=off -Wall -Wextra -pedantic -Wmissing-prototypes -Werror -Icsrc \
               -I/usr/include/suitesparse
LIBS_CORE := -lklu -lldl -lamd -lcolamd -lbtf -lsuitesparseconfig -lpthread -lm
CORE_SRC := $(wildcard csrc/*.c) $(wildcard csrc/gen/*.c)

.PHONY: demo test test-packaging test-training training-check build wheel ctest bench sanitize valgrind fuzz clean system-deps view-deps \
        rllib-check

system-deps:
	@if [ ! -f /usr/include/suitesparse/klu.h ] && ! pkg-config --exists KLU 2>/dev/null; then \
	  echo "installing SuiteSparse (libsuitesparse-dev)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update && $$SUDO apt-get install -y libsuitesparse-dev; \
	fi

# torch for the SB3 adapter's tests, the CPU build: PyPI's Linux torch is the CUDA build (GBs
# of GPU libraries), so ask for the "+cpu" local version, which only an index that holds CPU
# builds has (TORCH_INDEX=https://download.pytorch.org/whl/cpu; on the project's machine a local
# wheel directory provides it). When it cannot be had, torch and SB3 are not installed and the
# SB3 tests are skipped by name (tests/test_env_sb3.py; under CI or UNICYCLE_STRICT=1 that
# fails the run: tests/conftest.py).
TORCH_CPU   ?= torch==2.13.0+cpu
TORCH_INDEX ?=

# the interpreter, the build tools and NumPy: what every target below starts from
$(VENV)/.base: pyproject.toml setup.py | system-deps
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "setuptools>=77" wheel "numpy>=2.0"
	touch $@

# + torch's CPU build when it can be had (see TORCH_CPU)
$(VENV)/.ready: $(VENV)/.base
	$(PY) -m pip install -q "$(TORCH_CPU)" $(if $(TORCH_INDEX),--extra-index-url $(TORCH_INDEX)) \
	  || echo "make: $(TORCH_CPU) not found (set TORCH_INDEX): no torch, the SB3 tests are skipped"
	touch $@

# the package editable with what the tests need (+ the RL extras, SB3, torchrl, rl-zoo3, when
# torch is there: without it they would pull PyPI's CUDA torch)
build: $(VENV)/.ready
	UNICYCLE_STRICT=1 $(PY) -m pip install -q --no-build-isolation -e \
	  ".[$$($(PY) -c 'import torch' 2>/dev/null && echo test,rl,rl-clients || echo test)]"

# the main job needs NumPy and matplotlib only: the package with its `plot` extra
demo: $(VENV)/.base
	UNICYCLE_STRICT=1 $(PY) -m pip install -q --no-build-isolation -e ".[plot]"
	$(PY) -m unicycle reproduce --out out

# a binary wheel in wheelhouse/ with SuiteSparse and its licence texts inside (README.md)
wheel: $(VENV)/.base
	$(PY) -m pip install -q build auditwheel patchelf
	PYTHON=$(abspath $(PY)) scripts/build_wheel.sh wheelhouse

build/test_core: $(CORE_SRC) tests/c/test_core.c $(wildcard csrc/*.h csrc/lanes/*.inl csrc/gen/*.h)
	@mkdir -p build
	$(CC) $(CFLAGS_CORE) -o $@ $(CORE_SRC) tests/c/test_core.c $(LIBS_CORE)

# the optimizer's Newton step alone (benchmarks/bench_plan_kkt.c; docs/motion.md)
build/bench_plan_kkt: $(CORE_SRC) benchmarks/bench_plan_kkt.c csrc/unicycle.h
	@mkdir -p build
	$(CC) $(CFLAGS_CORE) -o $@ $(CORE_SRC) benchmarks/bench_plan_kkt.c $(LIBS_CORE)

# CPU time per env-step of the batch on one core, per SIMD path (docs/performance.md)
build/step_cost: $(CORE_SRC) benchmarks/simd/step_cost.c $(wildcard csrc/*.h csrc/lanes/*.inl csrc/gen/*.h)
	@mkdir -p build
	$(CC) $(CFLAGS_CORE) -O3 -fno-math-errno -o $@ $(CORE_SRC) benchmarks/simd/step_cost.c $(LIBS_CORE)

# fixed inputs for callgrind's instructions per env-step (benchmarks/simd/step_ir.c)
build/step_ir: $(CORE_SRC) benchmarks/simd/step_ir.c $(wildcard csrc/*.h csrc/lanes/*.inl csrc/gen/*.h)
	@mkdir -p build
	$(CC) $(CFLAGS_CORE) -O3 -fno-math-errno -o $@ $(CORE_SRC) benchmarks/simd/step_ir.c $(LIBS_CORE)

# CPU time of one exact step Jacobian against its 28 central-FD env-steps, per SIMD path
build/jacobian_cost: $(CORE_SRC) benchmarks/simd/jacobian_cost.c $(wildcard csrc/*.h csrc/lanes/*.inl csrc/gen/*.h)
	@mkdir -p build
	$(CC) $(CFLAGS_CORE) -O3 -fno-math-errno -o $@ $(CORE_SRC) benchmarks/simd/jacobian_cost.c $(LIBS_CORE)

# CPU time of the reverse mode (uc_batch_step_vjp, the 12-state entry points) against the step
build/vjp_cost: $(CORE_SRC) benchmarks/simd/vjp_cost.c $(wildcard csrc/*.h csrc/lanes/*.inl csrc/gen/*.h)
	@mkdir -p build
	$(CC) $(CFLAGS_CORE) -O3 -fno-math-errno -o $@ $(CORE_SRC) benchmarks/simd/vjp_cost.c $(LIBS_CORE)

ctest: build/test_core
	./build/test_core

# headless Chromium for the 3-D view's browser test (tests/test_view.py): Debian's package
# (about 80 s and 130 packages from nothing; the test is skipped by name without it, which
# fails the run under CI or UNICYCLE_STRICT=1: tests/conftest.py)
view-deps:
	@if ! command -v chromium >/dev/null && ! command -v chromium-browser >/dev/null; then \
	  echo "installing chromium (the 3-D view's browser test)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update && $$SUDO apt-get install -y chromium || \
	    echo "make: chromium could not be installed: the browser test is skipped"; \
	fi

# the suite on both cores (pytest-xdist; worksteal: test_generated's sympy derivations are
# 2 of its longest tests, so a test file per worker leaves one core idle for a minute), less
# the packaging checks: those build an sdist and a wheel in fresh venvs (3 min), `make
# test-packaging`, run by CI. UNICYCLE_CTEST_DONE: the C tests just ran (ctest), so
# test_generated does not build and run them a second time
PYTEST_JOBS ?= 2
test: build ctest view-deps
	UNICYCLE_CTEST_DONE=1 $(PY) -m pytest tests -q -n $(PYTEST_JOBS) --dist worksteal \
	  -m "not packaging and not training"

# the learners trained end to end (Brax's PPO and APG on the functional env, the JAX SHAC,
# `python -m unicycle.learn train`): a few updates each, their time XLA's compiles (4-5 min
# of CPU), so CI runs them next to the packaging checks, whose time is mostly pip's
TRAINING_TESTS = $(PY) -m pytest tests -q -m training -p no:cacheprovider -rs
test-training: build
	$(TRAINING_TESTS)

# the same after `make build` (.ci/run: after make test, next to test-packaging, whose own
# `build` a second pip install in the same venv at once would race)
training-check: $(VENV)/.ready
	$(TRAINING_TESTS)

# the sdist, the wheel (and with UNICYCLE_RLLIB=1 the RLlib venv, as CI does): each test is
# mostly one process building or installing, so they share the two cores
test-packaging: build
	$(PY) -m pytest tests -q -m packaging -n $(PYTEST_JOBS) --dist load -rs

# Ray RLlib in its own virtual environment (Ray pins its own gymnasium): examples/train_rllib.py
# from a checkout root with the package installed (tests/test_rllib_venv.py; 2-3 min here,
# 1 of them installing Ray). Runs after `make build` (.ci/run: after make test), which it does
# not repeat: a second editable install would rebuild the extension for nothing
rllib-check: $(VENV)/.ready
	UNICYCLE_RLLIB=1 $(PY) -m pytest tests/test_rllib_venv.py -q -rs

bench: build
	$(PY) -m pip install -q mujoco
	$(PY) -m benchmarks

# less the two interrupt tests that step 4096-env batches to and past a poll: 250 s of CPU
# under valgrind for the one, its lane code checked by the rest and the batch driver's
# stop path by `make sanitize` (ASan with leak checking); the planner's interrupted
# hand-off (threads, fork) stays in
valgrind: build/test_core
	UC_TEST_SKIP=interrupt,interrupt_differentiable \
	  valgrind --error-exitcode=1 --leak-check=full -q ./build/test_core

clean:
	rm -rf build dist wheelhouse *.egg-info unicycle/*.so

# ---- hardening (docs/reliability.md): sanitizers, valgrind, fuzzing, soak --------
FUZZ_SECONDS ?= 60
SOAK_STEPS   ?= 100000000

# the whole pytest suite (less packaging and slow) and the C tests under ASan + UBSan,
# built in build/asan so the normal build is untouched
sanitize: build
	PYTHON=$(abspath $(PY)) CC=$(CC) scripts/sanitize.sh

# the same after `make build` (.ci/run: beside test-packaging, whose own `build` would race)
sanitize-check: $(VENV)/.ready
	PYTHON=$(abspath $(PY)) CC=$(CC) scripts/sanitize.sh

# the fuzz corpus replayed by a gcc build under valgrind (the C tests: `valgrind` above)
build/fuzz/replay: tests/fuzz/fuzz_core.c $(CORE_SRC) $(wildcard csrc/*.h csrc/lanes/*.inl csrc/gen/*.h)
	@mkdir -p build/fuzz
	$(CC) $(CFLAGS_CORE) -O1 -o $@ tests/fuzz/fuzz_core.c $(CORE_SRC) $(LIBS_CORE)

valgrind-fuzz: build/fuzz/replay
	valgrind --error-exitcode=1 --leak-check=full -q ./build/fuzz/replay tests/fuzz/corpus

clang-deps:
	@if ! command -v clang >/dev/null; then \
	  echo "installing clang (libFuzzer)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update && $$SUDO apt-get install -y clang; \
	fi

# libFuzzer over the C core for FUZZ_SECONDS (crashes land in build/fuzz/)
FUZZ_FLAGS ?=
fuzz: clang-deps | system-deps
	tests/fuzz/run.sh $(FUZZ_SECONDS) $(FUZZ_FLAGS)

# property-based tests with hypothesis' per-test statistics (inputs tried)
properties: build
	$(PY) -m pytest tests/test_properties*.py -q --hypothesis-show-statistics

# >= 1e8 env-steps through the vector env; RSS and tracemalloc growth (minutes)
soak: build
	$(PY) scripts/soak.py --steps $(SOAK_STEPS)

.PHONY: valgrind-fuzz clang-deps properties soak sanitize-check

# ---- the NEON lanes (aarch64) from this x86-64 machine: a cross build under qemu-user --------
# (docs/performance.md "NEON"); Debian: the cross compiler, qemu and arm64 SuiteSparse (multiarch)
AARCH64_CC  ?= aarch64-linux-gnu-gcc
AARCH64_AR  ?= aarch64-linux-gnu-ar
AARCH64_LIB ?= /usr/lib/aarch64-linux-gnu

aarch64-deps:
	@if ! command -v $(AARCH64_CC) >/dev/null || ! command -v qemu-aarch64 >/dev/null \
	    || [ ! -e $(AARCH64_LIB)/libklu.so ]; then \
	  echo "installing the aarch64 cross compiler, qemu-user and SuiteSparse for arm64"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO dpkg --add-architecture arm64 && $$SUDO apt-get update && \
	  $$SUDO apt-get install -y --no-install-recommends gcc-aarch64-linux-gnu libc6-dev-arm64-cross \
	    qemu-user libsuitesparse-dev:arm64; \
	fi

# the core as the aarch64 wheel builds it: setup.py's sources for that target and its flags
build/aarch64/libunicycle_core.a: $(CORE_SRC) setup.py $(wildcard csrc/*.h csrc/lanes/*.inl csrc/gen/*.h) \
                                  | aarch64-deps $(VENV)/.base
	UNICYCLE_STRICT=1 _PYTHON_HOST_PLATFORM=linux-aarch64 CC=$(AARCH64_CC) AR=$(AARCH64_AR) \
	  $(PY) setup.py -q build_clib --build-temp build/aarch64/obj --build-clib build/aarch64

build/aarch64/test_core: build/aarch64/libunicycle_core.a tests/c/test_core.c
	$(AARCH64_CC) $(CFLAGS_CORE) -O3 -fno-math-errno -o $@ tests/c/test_core.c $< \
	  -L$(AARCH64_LIB) $(LIBS_CORE)

neon-check: build/aarch64/test_core build/test_core
	scripts/neon_check.sh

# the Python package on aarch64 under qemu: an unpacked arm64 CPython, NumPy's aarch64 wheel,
# build_info(), pytest and tests/test_lanes.py's paths (minutes; not in CI)
neon-python: build/aarch64/libunicycle_core.a build
	PYTHON=$(abspath $(PY)) AARCH64_CC=$(AARCH64_CC) scripts/neon_python.sh

.PHONY: aarch64-deps neon-check neon-python
