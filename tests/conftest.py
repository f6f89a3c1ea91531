import importlib.util
import pathlib

import numpy as np
import pytest

import unicycle

ROOT = pathlib.Path(__file__).resolve().parents[1]


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long-running, not in the default suite")
    config.addinivalue_line("markers", "packaging: builds the sdist/wheel in a fresh venv")


def load_reference():
    """The independent NumPy formulation, loaded by path so it shares nothing with the core."""
    path = ROOT / "unicycle" / "reference.py"
    spec = importlib.util.spec_from_file_location("uc_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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
