#!/usr/bin/env bash
# The Python package on aarch64 from this x86-64 machine, under qemu-user:
# Debian's arm64 CPython 3.11 unpacked into build/aarch64/py/root (not
# installed: multiarch would replace the host's own python3.11), NumPy's
# aarch64 wheel and pytest installed there by pip (--platform), the extension
# cross-compiled with setup.py's flags against build/aarch64/libunicycle_core.a
# (setup.py's aarch64 core, `make neon-check`). `make neon-python` runs this.
#
#   1. unicycle.build_info() on aarch64: NEON, 2 lanes
#   2. pytest on aarch64: the in-process tests of tests/test_lanes.py and the
#      physics, input and batch suites
#   3. tests/test_lanes.py's forcing script once per path (qemu-user has no
#      binfmt_misc here, so a test cannot start an aarch64 child itself): the
#      NEON run must give the scalar run's bits (states, statuses, times at
#      n = 1, 5, 37, 517, 1 and 2 threads, per-env parameters, resets, a NaN
#      env and a failing env); the x86-64 paths' bits are compared and reported
# Minutes, not seconds: CPython under qemu runs some 20x slower than native.
set -euo pipefail
cd "$(dirname "$0")/.."
SRC=$PWD
PY=${PYTHON:-$SRC/.venv/bin/python}
CC=${AARCH64_CC:-aarch64-linux-gnu-gcc}
OUT=$SRC/build/aarch64/py
ROOT=$OUT/root
LIB=$SRC/build/aarch64/libunicycle_core.a
[ -f "$LIB" ] || { echo "$LIB missing: make neon-check builds it"; exit 1; }

echo "== the aarch64 interpreter, NumPy and pytest (in $OUT)"
mkdir -p "$OUT/debs" "$ROOT"
if [ ! -x "$ROOT/usr/bin/python3.11" ]; then
  (cd "$OUT/debs" && apt-get download -q python3.11-minimal:arm64 libpython3.11-minimal:arm64 \
     libpython3.11-stdlib:arm64 libpython3.11-dev:arm64 libexpat1:arm64 zlib1g:arm64 \
     libffi8:arm64 libbz2-1.0:arm64 liblzma5:arm64 libssl3:arm64 libuuid1:arm64 \
     libsqlite3-0:arm64 libncursesw6:arm64 libtinfo6:arm64 libreadline8:arm64 libcrypt1:arm64 \
     libnsl2:arm64 libtirpc3:arm64 libdb5.3:arm64 2>&1 | grep -v "unsandboxed" || true)
  for d in "$OUT"/debs/*.deb; do dpkg -x "$d" "$ROOT"; done
fi
NUMPY=$("$PY" -c "import numpy; print(numpy.__version__)")
if [ ! -d "$OUT/site/numpy" ]; then
  "$PY" -m pip install -q --target "$OUT/site" --only-binary=:all: --python-version 3.11 \
    --implementation cp --platform manylinux_2_28_aarch64 --platform manylinux_2_17_aarch64 \
    "numpy==$NUMPY" pytest
fi

echo "== the extension for aarch64"
rm -rf "$OUT/tree" && mkdir -p "$OUT/tree/csrc"
cp -r tests scripts pyproject.toml unicycle "$OUT/tree/"
cp -r csrc/gen "$OUT/tree/csrc/"
find "$OUT/tree" -name "*.so" -delete
"$CC" -shared -std=c11 -O3 -fno-math-errno -ffp-contract=off -fPIC -Wall -Wextra \
  -Wmissing-prototypes -Wno-unused-parameter -Werror -DNPY_TARGET_VERSION=NPY_1_22_API_VERSION \
  -I"$OUT/site/numpy/_core/include" -Icsrc -I/usr/include/suitesparse \
  -I"$ROOT/usr/include/python3.11" -I"$ROOT/usr/include" \
  -o "$OUT/tree/unicycle/_core.cpython-311-aarch64-linux-gnu.so" csrc/python/*.c "$LIB" \
  -L/usr/lib/aarch64-linux-gnu -lklu -lldl -lamd -lcolamd -lbtf -lsuitesparseconfig -lm -lpthread

arm() { # aarch64 python3.11 in the tree, under qemu
  (cd "$OUT/tree" && qemu-aarch64 -L "$ROOT" \
     -E LD_LIBRARY_PATH="$ROOT/usr/lib/aarch64-linux-gnu:$ROOT/lib/aarch64-linux-gnu" \
     -E PYTHONPATH="$OUT/tree:$OUT/site" -E PYTHONDONTWRITEBYTECODE=1 \
     "$ROOT/usr/bin/python3.11" "$@")
}

echo "== 1. build_info() on aarch64"
info=$(arm -c "import platform, unicycle; print(platform.machine(), unicycle.build_info())")
echo "   $info"
grep -q "^aarch64 {'isa': 'neon', 'lanes': 2, 'available': \['scalar', 'neon'\]}" <<<"$info"

echo "== 2. pytest on aarch64"
arm -m pytest -q -p no:cacheprovider tests/test_lanes.py -k "build_info or model_step or generated" \
  2>&1 | tail -1
arm -m pytest -q -p no:cacheprovider tests/test_dynamics_physics.py tests/test_model_input.py \
  tests/test_batch.py 2>&1 | tail -1

echo "== 3. tests/test_lanes.py's script on every path"
"$PY" - "$OUT/lanes_script.py" <<'PYEOF'
import ast, sys
src = open("tests/test_lanes.py").read()
node = next(n for n in ast.parse(src).body if isinstance(n, ast.Assign) and n.targets[0].id == "SCRIPT")
open(sys.argv[1], "w").write(node.value.value)
PYEOF
for isa in neon scalar; do
  UNICYCLE_ISA=$isa arm "$OUT/lanes_script.py" > "$OUT/lanes_aarch64_$isa.json"
done
for isa in $("$PY" -c "import unicycle; print(*unicycle.build_info()['available'])"); do
  UNICYCLE_ISA=$isa "$PY" "$OUT/lanes_script.py" > "$OUT/lanes_x86_64_$isa.json"
done
"$PY" - "$OUT" <<'PYEOF'
import glob, json, os, sys
runs = {os.path.basename(f)[6:-5]: json.load(open(f))
        for f in sorted(glob.glob(os.path.join(sys.argv[1], "lanes_*.json")))}
ref = runs["aarch64_scalar"]
def diff(r):
    return [k for k in ref if k != "isa" and r[k] != ref[k]]
for name, r in runs.items():
    d = diff(r)
    print(f"   {name:18s} ran {r['isa']:7s}", "the bits of aarch64 scalar" if not d else f"DIFFERS in {d}")
assert runs["aarch64_neon"]["isa"] == "neon" and not diff(runs["aarch64_neon"]), "NEON != scalar"
assert runs["aarch64_neon"]["poison_others_equal"] and runs["aarch64_neon"]["poison_status"][13] == 1
PYEOF
echo "neon-python: passed"
