"""The binary wheel (`make wheel` = scripts/build_wheel.sh): built and repaired by auditwheel
(here the session's wheel, `conftest.built_dists`, is the one repaired),
installed in a fresh virtual environment (no extras), it steps a `Batch` with SuiteSparse's KLU
solver and the SuiteSparse libraries mapped into the process are the wheel's own copies
(`unicycle.libs/`), not the system's; their licence texts are installed with them. The same
bare environment then shows the main job's one-line hint without matplotlib, and, with
gymnasium 0.29.1 added, that `import unicycle` works and warns once.
Slow (a build, a venv, one PyPI download): marked `packaging`, run by `make test-packaging`
and CI."""

import json
import os
import subprocess
import sys
import venv
import zipfile

import pytest
from conftest import ROOT, built_dists

pytestmark = [pytest.mark.packaging,
              pytest.mark.skipif(not sys.platform.startswith("linux"),
                                 reason="auditwheel repairs Linux wheels")]

PROBE = r"""
import json, numpy as np, unicycle
b = unicycle.Batch(8, solver="klu")
for _ in range(10):
    b.step(np.zeros((b.n, b.nu)))
assert (b.status == 0).all() and np.isfinite(b.state).all()
maps = [line.split()[-1] for line in open("/proc/self/maps") if "/" in line]
print(json.dumps({"maps": sorted(set(maps)), "package": unicycle.__file__}))
"""
SUITESPARSE = ("libklu", "libldl", "libamd", "libcolamd", "libbtf", "libsuitesparseconfig",
               "libcholmod", "libumfpack", "libcamd", "libccolamd")


def run(*cmd, **kw):
    res = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert res.returncode == 0, f"{cmd}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory, worker_id):
    """(wheel, its repair output, a fresh venv's python with only the wheel installed): the
    session's wheel (conftest.built_dists) repaired by scripts/build_wheel.sh."""
    pytest.importorskip("auditwheel")
    pytest.importorskip("build")
    dists = built_dists(tmp_path_factory, worker_id)
    tmp_path = tmp_path_factory.mktemp("wheel")
    house = tmp_path / "wheelhouse"
    out = run("bash", ROOT / "scripts" / "build_wheel.sh", house, cwd=ROOT,
              env=dict(os.environ, PYTHON=sys.executable, WHEEL=dists["wheel"])).stdout
    (whl,) = house.glob("unicycle-*.whl")
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    run(py, "-m", "pip", "install", "-q", whl)
    return whl, out, py


def bare_env():
    """The environment minus library and module paths: only the installed wheel counts."""
    return {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "PYTHONPATH")}


def test_wheel_bundles_suitesparse_and_its_licences(wheel_venv, tmp_path):
    whl, out, py = wheel_venv
    env_dir = py.parents[1]
    tag = whl.name.split("-")[-1].removesuffix(".whl")
    assert tag.startswith("manylinux_") and f'platform tag: "{tag}"' in out.replace("\n", " ")
    with zipfile.ZipFile(whl) as z:
        names = z.namelist()
        index = z.read("unicycle/_vendor_licenses/README.txt").decode()
    bundled = sorted(os.path.basename(n) for n in names if n.startswith("unicycle.libs/"))
    stems = {b.split("-")[0] for b in bundled}
    assert {"libklu", "libldl", "libamd", "libcolamd", "libbtf", "libsuitesparseconfig"} <= stems
    for b in bundled:  # every bundled library has its source and licence in the index
        assert b in index
    assert any(n.startswith("unicycle/_vendor_licenses/") and not n.endswith("README.txt")
               for n in names)  # the licence texts themselves
    # from outside the source tree, with no library path: the installed wheel alone
    probe = json.loads(run(py, "-c", PROBE, cwd=tmp_path, env=bare_env()).stdout)
    pkg = os.path.dirname(probe["package"])
    assert pkg.startswith(str(env_dir)), probe["package"]
    libs_dir = os.path.join(os.path.dirname(pkg), "unicycle.libs")
    loaded = [p for p in probe["maps"] if os.path.basename(p).startswith(SUITESPARSE)]
    assert loaded, probe["maps"]
    foreign = [p for p in loaded if os.path.dirname(p) != libs_dir]
    assert not foreign, f"SuiteSparse loaded from outside the wheel: {foreign}"
    assert sorted(os.path.basename(p) for p in loaded) == bundled
    assert os.path.isfile(os.path.join(pkg, "_vendor_licenses", "README.txt"))


def test_main_job_without_matplotlib_prints_the_install_hint(wheel_venv, tmp_path):
    _, _, py = wheel_venv
    res = subprocess.run([str(py), "-m", "unicycle", "reproduce", "--out", str(tmp_path / "D")],
                         capture_output=True, text=True, cwd=tmp_path, env=bare_env())
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and res.stdout == ""
    assert res.stderr.count("\n") == 1 and 'pip install "unicycle[plot]"' in res.stderr
    assert not (tmp_path / "D").exists()


OLD_GYM = r"""
import warnings
warnings.simplefilter("default")
with warnings.catch_warnings(record=True) as caught:
    import unicycle
    import unicycle  # noqa: a second import does not warn again
import numpy as np
import gymnasium
from unicycle._compat import GymnasiumVersionWarning
ours = [w for w in caught if issubclass(w.category, GymnasiumVersionWarning)]
assert len(ours) == 1, [str(w.message) for w in caught]
assert "0.29.1" in str(ours[0].message) and ">= 1.1" in str(ours[0].message)
assert not any(k.startswith("unicycle/") for k in gymnasium.registry), "envs registered"
m = unicycle.Model()
q = m.assemble(alpha=0.01, beta=0.01, gamma=0.01)
qd = m.consistent_velocity(q, psid=1.0)
q1, qd1 = m.step(q, qd, np.zeros(11), 1e-3)
assert np.isfinite(q1).all() and abs(m.residuals(q1, qd1)[0]).max() < 1e-9
b = unicycle.Batch(4)
b.step(np.zeros((b.n, b.nu)))
assert (b.status == 0).all() and b.time[0] > 0
try:
    import unicycle.envs  # noqa: F401
except ImportError as e:
    assert "gymnasium >= 1.1" in str(e)
else:
    raise AssertionError("unicycle.envs imported with gymnasium 0.29.1")
print("ok", gymnasium.__version__)
"""


def test_import_with_gymnasium_0_29_1_warns_once_and_core_works(wheel_venv, tmp_path):
    _, _, py = wheel_venv
    run(py, "-m", "pip", "install", "-q", "gymnasium==0.29.1")
    res = run(py, "-c", OLD_GYM, cwd=tmp_path, env=bare_env())
    assert res.stdout.split() == ["ok", "0.29.1"]
