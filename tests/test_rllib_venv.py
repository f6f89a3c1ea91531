"""Ray RLlib trains on the ids, run as docs/rl.md says: `python examples/train_rllib.py` from a
checkout's root whose `unicycle/` is the unbuilt source tree, with the package itself
installed (a wheel of this checkout). Ray pins its own gymnasium (ray 2.61: gymnasium==1.2.2),
so it gets its own virtual environment, like the gymnasium 0.29 test of test_wheel.py.

Cost: Ray is big. The venv shares the test interpreter's site-packages through a .pth line
(torch's CPU build, NumPy, SciPy, pandas... are not installed again; pip installs only what is
missing or pinned differently: ray, gymnasium 1.2.2, pyarrow and a few more): about 65 s of
pip here, the whole test 2-3 min. Opt-in: runs with UNICYCLE_RLLIB=1 (`make rllib-check`, which
.ci/run calls), otherwise skipped by name."""

import os
import shutil
import subprocess
import sysconfig
import time
import venv

import pytest
from conftest import ROOT, built_dists

pytestmark = [
    pytest.mark.packaging,
    pytest.mark.skipif(os.environ.get("UNICYCLE_RLLIB") != "1",
                       reason="RLlib venv test: set UNICYCLE_RLLIB=1 (make rllib-check)"),
]

RAY = os.environ.get("UNICYCLE_RAY", "ray[rllib]==2.61.0")


def run(*cmd, **kw):
    res = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert res.returncode == 0, f"{cmd}\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}"
    return res


def bare_env():
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LD_LIBRARY_PATH")}


@pytest.fixture(scope="module")
def ray_venv(tmp_path_factory, worker_id):
    pytest.importorskip("torch", reason="RLlib venv test: torch (CPU build) is not installed")
    pytest.importorskip("build")
    tmp = tmp_path_factory.mktemp("rllib")
    times = {}
    t = time.perf_counter()
    whl = built_dists(tmp_path_factory, worker_id)["wheel"]  # the session's wheel
    times["wheel"] = time.perf_counter() - t
    t = time.perf_counter()
    env_dir = tmp / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    child = run(py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])").stdout
    parent = sysconfig.get_paths()["purelib"]
    # after the venv's own site-packages: what the venv installs itself comes first. Not the
    # parent's unicycle: `make build` installs it editable there, and its import finder would
    # hand an unbuilt checkout the parent's built extension (unicycle._core)
    with open(os.path.join(child.strip(), "_parent_site.pth"), "w") as f:
        f.write(f"import site, sys; site.addsitedir({parent!r}); sys.meta_path[:] = "
                "[f for f in sys.meta_path if '__editable___unicycle' not in repr(f)]\n")
    times["venv"] = time.perf_counter() - t
    t = time.perf_counter()
    run(py, "-m", "pip", "install", "-q", RAY, env=bare_env(), timeout=1800)
    # into the venv itself even where the shared site-packages has unicycle (make build's
    # editable install): pip leaves that one alone ("outside environment")
    run(py, "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", whl, env=bare_env())
    times["pip install"] = time.perf_counter() - t
    versions = run(py, "-c", "import ray, gymnasium, torch, unicycle; print(ray.__version__, "
                   "gymnasium.__version__, torch.__version__, unicycle.__file__)",
                   cwd=tmp, env=bare_env()).stdout.split()
    print(f"\nRLlib venv: {RAY} -> ray {versions[0]}, gymnasium {versions[1]}, torch "
          f"{versions[2]}; " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items()))
    assert versions[3].startswith(str(env_dir)), versions  # the wheel, not the checkout
    return py, tmp, versions


def test_rllib_example_from_a_checkout_root_with_the_package_installed(ray_venv):
    py, tmp, versions = ray_venv
    # a checkout's root as a user has it: the source tree, not built (no _core extension)
    checkout = tmp / "checkout"
    shutil.copytree(ROOT / "unicycle", checkout / "unicycle",
                    ignore=shutil.ignore_patterns("*.so", "__pycache__"))
    shutil.copytree(ROOT / "examples", checkout / "examples",
                    ignore=shutil.ignore_patterns("*.ipynb", "policies"))
    res = subprocess.run([str(py), "-c", "import unicycle"], cwd=checkout, capture_output=True,
                         text=True, env=bare_env())
    # from there, Python itself imports the unbuilt tree: a clear error, not a circular import
    assert res.returncode == 1 and "C extension (_core) is not built" in res.stderr
    t = time.perf_counter()
    res = run(py, "examples/train_rllib.py", "--iters", "2", "--actuation", "pattern1",
              cwd=checkout, env=dict(bare_env(), OMP_NUM_THREADS="1"), timeout=900)
    out = res.stdout
    print(f"train_rllib.py --iters 2: {time.perf_counter() - t:.1f} s (ray {versions[0]})")
    assert "shadows the unicycle" in out  # the example saw the unbuilt tree and avoided it
    # the runner's env, built by RLlib from the id with env_config, as asked
    assert "'env': 'UnicycleEnv', 'actuation': 'pattern1', 'normalized_actions': True" in out
    assert "Box(-1.0, 1.0, (3,), float32)" in out
    assert "iter 1:" in out and "iter 2:" in out
    line = next(ln for ln in out.splitlines() if ln.startswith("iter 2:"))
    steps = int(line.split("env_steps")[1].split()[0])
    assert steps >= 4000  # train_batch_size_per_learner of env steps sampled per iteration
