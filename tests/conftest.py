import importlib.util
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

# XLA's compiled programs kept on disk for every process of the suite (the xdist workers, the
# training tests' subprocesses, later runs in this checkout): the train command's runs, the
# SHAC fixture and the jax tests compile many of the same programs, and a train run whose
# programs are cached spends half the CPU time. Set before anything imports jax.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / "build" / "jax-cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

import unicycle  # noqa: E402

#: The skips a CI machine meets by design (each test says why it cannot run there). Under CI
#: (`CI` set, or `UNICYCLE_STRICT=1` as .ci/run exports it) any other skip is a failure: CI's
#: set-up (`make test`) installs every optional dependency the tests import, so a skip there
#: means a dependency went missing or an import broke, and must not pass quietly.
ALLOWED_SKIPS = (
    r"^(README\.md|docs/[\w.]+\.md):\d+: ",  # a docs block marked `<!-- doctest: skip (why) -->`
    r"^RLlib venv test: set UNICYCLE_RLLIB=1",  # runs in its own step (make rllib-check)
    r"^Ray RLlib is not installed here",  # Ray pins its own gymnasium: only in its own venv
    r"^make test ran the C tests just before",  # UNICYCLE_CTEST_DONE: make ctest ran them
    r"^AddressSanitizer reserves its shadow memory",  # make sanitize
    r"^AddressSanitizer keeps freed memory in its quarantine",  # make sanitize: RSS bounds
    r"^only part of the module was selected",  # -k, a node id, or xdist splitting the file
    r"^(RLIMIT_AS and /proc: Linux|auditwheel repairs Linux wheels)$",  # not Linux
)


def strict_skips(environ=os.environ):
    """True when a skip outside ALLOWED_SKIPS fails the test (CI, or UNICYCLE_STRICT=1)."""
    return (environ.get("CI", "").lower() not in ("", "0", "false")
            or environ.get("UNICYCLE_STRICT") == "1")


def disallowed_skip(report):
    """The reason of a skip that strict mode refuses, or None (not a skip, or allowed)."""
    if not report.skipped or hasattr(report, "wasxfail"):
        return None
    longrepr = report.longrepr
    reason = str(longrepr[2] if isinstance(longrepr, tuple) else longrepr)
    reason = reason.removeprefix("Skipped: ")
    return None if any(re.search(p, reason) for p in ALLOWED_SKIPS) else reason


def _refuse_skip(report):
    reason = disallowed_skip(report)
    if reason is not None:
        report.outcome = "failed"
        report.longrepr = (f"skipped under CI (CI or UNICYCLE_STRICT=1), and the reason is not "
                           f"in tests/conftest.py's ALLOWED_SKIPS: {reason}")


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if strict_skips():
        _refuse_skip(report)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector):
    report = yield  # a module-level importorskip skips the whole file here
    if strict_skips():
        _refuse_skip(report)
    return report


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long-running, not in the default suite")
    config.addinivalue_line("markers", "packaging: builds the sdist/wheel in a fresh venv")
    config.addinivalue_line("markers", "training: trains a learner end to end (Brax's PPO and "
                            "APG, the JAX SHAC, the train command): minutes of XLA compiles, "
                            "run by `make test-training` and CI, not by `make test`")


def computed_once(tmp_path_factory, worker_id, name, compute):
    """compute() (JSON) once per session even when pytest-xdist spreads a module's tests over
    workers (each would build a module fixture of its own): the first worker to get here
    computes it under a file lock in the session's shared temporary directory, the others
    read what it wrote (pytest-xdist's documented pattern)"""
    import json

    if worker_id == "master":
        return compute()
    from filelock import FileLock

    path = tmp_path_factory.getbasetemp().parent / f"{name}.json"
    with FileLock(str(path) + ".lock"):
        if path.is_file():
            return json.loads(path.read_text())
        data = compute()
        path.write_text(json.dumps(data))
        return data


def built_dists(tmp_path_factory, worker_id):
    """{"sdist": path, "wheel": path}: `python -m build` of this checkout, once per session.
    The wheel is built from the sdist in an isolated environment, as pip installs an sdist,
    so the packaging tests share one compile of the core (about 80 s of CPU) instead of each
    building its own."""
    def compute():
        base = tmp_path_factory.getbasetemp()
        out = (base if worker_id == "master" else base.parent) / "dists"
        res = subprocess.run([sys.executable, "-m", "build", "--outdir", str(out), str(ROOT)],
                             capture_output=True, text=True)
        assert res.returncode == 0, f"python -m build\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
        (sdist,), (wheel,) = out.glob("unicycle-*.tar.gz"), out.glob("unicycle-*.whl")
        return {"sdist": str(sdist), "wheel": str(wheel)}

    return computed_once(tmp_path_factory, worker_id, "dists", compute)


def load_reference():
    """The independent NumPy formulation (unicycle/reference.py), loaded by path so it shares
    nothing with the core (not even `unicycle/__init__`); one module object per session."""
    name = "uc_reference"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "unicycle" / "reference.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


FRICTIONLESS = dict(f_psi=0.0, f_alpha=0.0, f_beta=0.0, f_th1=0.0, f_th2=0.0, f_th3=0.0,
                    f_th4=0.0, f_eta=0.0)


def random_state(model, rng, tilt=0.6, rate=2.0):
    """A consistent state: random free coordinates and rates, loops closed, rates completed."""
    q = model.assemble(psi=rng.uniform(-6, 6), beta=rng.uniform(-tilt, tilt),
                       alpha=rng.uniform(-3, 3), gamma=rng.uniform(-tilt, tilt),
                       eta=rng.uniform(-3, 3), x0=rng.normal(), y0=rng.normal())
    qd = model.consistent_velocity(q, *(rng.normal(size=5) * rate))
    return q, qd


@pytest.fixture
def model():
    return unicycle.Model()


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
