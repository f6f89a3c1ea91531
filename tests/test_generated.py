"""The committed generated C is what the sympy derivation produces, and the C tests pass."""

import os
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT


def test_generated_code_is_current(tmp_path):
    pytest.importorskip("sympy")
    out, lanes = tmp_path / "dynamics_gen.c", tmp_path / "lanes_gen.h"
    subprocess.run([sys.executable, str(ROOT / "csrc/gen/derive.py"), "--out", str(out),
                    "--lanes-out", str(lanes)], check=True, capture_output=True, cwd=ROOT)
    assert out.read_text() == (ROOT / "csrc/gen/dynamics_gen.c").read_text(), \
        "csrc/gen/dynamics_gen.c is stale: run python csrc/gen/derive.py"
    assert lanes.read_text() == (ROOT / "csrc/gen/lanes_gen.h").read_text(), \
        "csrc/gen/lanes_gen.h is stale: run python csrc/gen/derive.py"


def test_generated_jacobian_code_is_current(tmp_path):
    pytest.importorskip("sympy")
    lanes = tmp_path / "jacobian_lanes_gen.h"
    subprocess.run([sys.executable, str(ROOT / "csrc/gen/derive_jacobian.py"), "--out", str(lanes)],
                   check=True, capture_output=True, cwd=ROOT)
    assert lanes.read_text() == (ROOT / "csrc/gen/jacobian_lanes_gen.h").read_text(), \
        "csrc/gen/jacobian_lanes_gen.h is stale: run python csrc/gen/derive_jacobian.py"


def test_c_core_tests_pass(tmp_path):
    """The plain-C test binary (tests/c/test_core.c), built strict, without Python."""
    if os.environ.get("UNICYCLE_CTEST_DONE") == "1":
        pytest.skip("make test ran the C tests just before (make ctest)")
    cc = os.environ.get("CC", "cc")
    if not shutil.which(cc):
        pytest.skip("no C compiler")
    src = sorted(str(p) for p in (ROOT / "csrc").glob("*.c"))
    src += sorted(str(p) for p in (ROOT / "csrc/gen").glob("*.c"))
    exe = tmp_path / "test_core"
    flags = ["-std=c11", "-O2", "-Wall", "-Wextra", "-pedantic", "-Wmissing-prototypes",
             "-Werror", f"-I{ROOT / 'csrc'}", "-I/usr/include/suitesparse"]
    libs = ["-lklu", "-lldl", "-lamd", "-lcolamd", "-lbtf", "-lsuitesparseconfig", "-lpthread",
            "-lm"]
    subprocess.run([cc, *flags, "-o", str(exe), *src, str(ROOT / "tests/c/test_core.c"), *libs],
                   check=True)
    res = subprocess.run([str(exe)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout
    assert res.stdout.strip().endswith("0 failed")
