#!/usr/bin/env bash
# A binary wheel with SuiteSparse inside: build, `auditwheel repair` (it copies every
# non-system shared library the extension links -- KLU, AMD, COLAMD, BTF,
# SuiteSparse_config, and whatever setup.py adds -- into unicycle.libs/ and picks the
# manylinux tag the wheel satisfies), then the licence texts of those libraries.
#   scripts/build_wheel.sh [WHEELHOUSE]      (default: wheelhouse/; PYTHON: the interpreter;
#                                             WHEEL: a wheel already built, repaired instead)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
OUT=${1:-wheelhouse}
# patchelf (needed by auditwheel) from pip lands next to the interpreter
PATH="$("$PYTHON" -c 'import os, sys; print(os.path.dirname(sys.executable))'):$PATH"
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
# no build isolation: the interpreter's setuptools and NumPy (>= 2.0, so the wheel runs
# with NumPy 1.x and 2.x) build it, with nothing downloaded
if [ -n "${WHEEL:-}" ]; then
  mkdir -p "$TMP/dist" && cp "$WHEEL" "$TMP/dist/"
else
  "$PYTHON" -m build --wheel --no-isolation --outdir "$TMP/dist" . >"$TMP/build.log" 2>&1 \
    || { cat "$TMP/build.log"; exit 1; }
fi
mkdir -p "$OUT"
rm -f "$OUT"/unicycle-*.whl
"$PYTHON" -m auditwheel repair --wheel-dir "$OUT" "$TMP"/dist/unicycle-*.whl
"$PYTHON" scripts/wheel_licenses.py "$OUT"/unicycle-*.whl
"$PYTHON" -m auditwheel show "$OUT"/unicycle-*.whl
