"""`python -m build` makes an sdist and a wheel; the sdist installs in a fresh virtual
environment and its tests pass there. Slow (a venv and a build): marked `packaging`."""

import subprocess
import sys
import tarfile
import venv

import pytest
from conftest import ROOT

pytestmark = pytest.mark.packaging

# what a test run from the installed sdist needs beyond numpy
TESTS = ["test_dynamics_physics.py", "test_model_input.py", "test_dynamics_reference.py"]


def run(*cmd, **kw):
    res = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert res.returncode == 0, f"{cmd}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


def test_sdist_and_wheel_build_and_install(tmp_path):
    pytest.importorskip("build")
    dist = tmp_path / "dist"
    # the wheel is built from the sdist, so a file missing from the sdist fails here
    run(sys.executable, "-m", "build", "--outdir", dist, ROOT)
    sdists, wheels = list(dist.glob("*.tar.gz")), list(dist.glob("*.whl"))
    assert len(sdists) == 1 and len(wheels) == 1
    with tarfile.open(sdists[0]) as tar:
        names = tar.getnames()
    for needed in ("csrc/unicycle.h", "csrc/internal.h", "csrc/lanes/all.inl",
                   "csrc/gen/dynamics_gen.c", "csrc/gen/derive.py", "csrc/python/binding.h",
                   "tests/conftest.py"):
        assert any(n.endswith(needed) for n in names), needed

    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    run(py, "-m", "pip", "install", "-q", sdists[0], "pytest")
    with tarfile.open(sdists[0]) as tar:
        tar.extractall(tmp_path / "src", filter="data")
    src = next((tmp_path / "src").iterdir())
    # from outside the source tree, so `import unicycle` is the installed package
    res = run(py, "-m", "pytest", "-q", "-p", "no:cacheprovider",
              *[src / "tests" / t for t in TESTS], cwd=tmp_path)
    assert " passed" in res.stdout and "failed" not in res.stdout
    # the main job after a plain install (no extras): one line naming the extra, status 2
    res = subprocess.run([str(py), "-m", "unicycle", "reproduce", "--out", str(tmp_path / "D")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.strip().count("\n") == 0 and 'pip install "unicycle[plot]"' in res.stderr
