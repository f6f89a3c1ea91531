"""`python -m build` makes an sdist and, from it, a wheel; the wheel installs in a fresh
virtual environment and the sdist's tests pass there. Slow (a venv and a build): marked
`packaging`."""

import subprocess
import tarfile
import venv

import pytest
from conftest import built_dists

pytestmark = pytest.mark.packaging

# what a test run from the installed sdist needs beyond numpy
TESTS = ["test_dynamics_physics.py", "test_model_input.py", "test_dynamics_reference.py"]


def run(*cmd, **kw):
    res = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert res.returncode == 0, f"{cmd}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


def test_sdist_and_wheel_build_and_install(tmp_path, tmp_path_factory, worker_id):
    pytest.importorskip("build")
    dists = built_dists(tmp_path_factory, worker_id)  # the wheel is built from the sdist
    with tarfile.open(dists["sdist"]) as tar:
        names = tar.getnames()
    for needed in ("csrc/unicycle.h", "csrc/internal.h", "csrc/lanes/all.inl",
                   "csrc/gen/dynamics_gen.c", "csrc/gen/derive.py", "csrc/python/binding.h",
                   "tests/conftest.py"):
        assert any(n.endswith(needed) for n in names), needed

    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    run(py, "-m", "pip", "install", "-q", dists["wheel"], "pytest")
    with tarfile.open(dists["sdist"]) as tar:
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
