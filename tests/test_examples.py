"""The example notebook runs top to bottom in a Jupyter kernel and shows what it promises."""

import os

import pytest
from conftest import ROOT


def execute_notebook(name, tmp_path, monkeypatch, timeout):
    """Runs examples/<name> in a Jupyter kernel; (its outputs, its printed text), no errors."""
    nbformat = pytest.importorskip("nbformat")
    nbconvert = pytest.importorskip("nbconvert.preprocessors")
    pytest.importorskip("ipykernel")
    nb = nbformat.read(ROOT / "examples" / name, as_version=4)
    # the kernel is a new process: it must import this checkout's unicycle
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    nbconvert.ExecutePreprocessor(timeout=timeout).preprocess(nb, {"metadata": {"path": tmp_path}})
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    return outputs, "".join(o.get("text", "") for o in outputs if o.output_type == "stream")


def test_pattern2_notebook_executes(tmp_path, monkeypatch):
    outputs, text = execute_notebook("pattern2_experiment.ipynb", tmp_path, monkeypatch, 300)
    assert "terminated=False" in text  # the paper's PATTERN 2 stays upright
    # from the paper's state, it is the paper's experiment: the same run as simulate()
    import re

    diffs = [float(x) for x in re.findall(r"_simulate\| = ([0-9.e+-]+) rad", text)]
    assert len(diffs) == 2 and max(diffs) < 1e-6, text
    assert "peak |torque| [10.   15.   15.   12.19] N m" in text, text
    kinds = {k for o in outputs for k in o.get("data", {})}
    assert {"image/png", "text/html"} <= kinds  # the plot and the inline animation
    _no_object_reprs(outputs)


def test_rllib_example_trains_on_the_env_made_by_id():
    """examples/train_rllib.py: RLlib's env runners build the env from its id and kwargs and
    PPO iterates. Ray is an optional, heavy dependency that pins its own gymnasium, so this runs
    only where it is installed (docs/rl.md records a run)."""
    pytest.importorskip("ray.rllib", reason="Ray RLlib is not installed here: it runs in its own "
                        "venv (tests/test_rllib_venv.py, make rllib-check)")
    import subprocess
    import sys

    res = subprocess.run([sys.executable, str(ROOT / "examples" / "train_rllib.py"), "--iters",
                          "2", "--actuation", "pattern1"], capture_output=True, text=True,
                         timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)}, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "'actuation': 'pattern1'" in res.stdout and "(3,)" in res.stdout
    assert "iter 2:" in res.stdout


def test_rllib_example_keeps_ray_workers_off_an_unbuilt_tree(tmp_path, monkeypatch):
    """train_rllib.ray_runtime_env (no Ray needed): an empty working_dir for Ray's workers
    exactly when the working directory holds a unicycle/ other than the imported one (the
    full run, in Ray's own venv: tests/test_rllib_venv.py)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("train_rllib",
                                                  ROOT / "examples" / "train_rllib.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.chdir(tmp_path)
    assert mod.ray_runtime_env() == ({}, None)  # nothing to shadow here
    (tmp_path / "unicycle").mkdir()
    (tmp_path / "unicycle" / "__init__.py").write_text("")
    env, reason = mod.ray_runtime_env()
    assert set(env) == {"working_dir"} and os.listdir(env["working_dir"]) == []
    assert "shadows the unicycle" in reason
    import unicycle

    monkeypatch.chdir(os.path.dirname(os.path.dirname(unicycle.__file__)))
    assert mod.ray_runtime_env() == ({}, None)  # the imported package is the one here


def test_motion_turn_notebook_plans_and_rides_the_turn(tmp_path, monkeypatch):
    """examples/motion_turn.ipynb: a plan, the MPC in closed loop, planned vs executed."""
    import re

    outputs, text = execute_notebook("motion_turn.ipynb", tmp_path, monkeypatch, 600)
    assert "'converged': True" in text and "terminated=False" in text
    v, a = map(float, re.search(r"max \|v - 0.5\| = ([\d.]+) m/s, max \|alpha - 0.5\| = ([\d.]+)",
                                text).groups())
    assert v <= 0.05 and a <= 0.05
    kinds = [k for o in outputs for k in o.get("data", {})]
    assert kinds.count("image/png") >= 3 and "text/html" in kinds
    # the 3-D view of the executed ride with the planned path (plotly's notebook output)
    assert any(k in kinds for k in ("application/vnd.plotly.v1+json",)) or \
        any("Plotly.newPlot" in o.get("data", {}).get("text/html", "") for o in outputs)
    assert "solves over 10 ms" in text and text.count("steps [") <= 1  # no list of hundreds
    _no_object_reprs(outputs)


def _no_object_reprs(outputs):
    """No cell prints a matplotlib object's repr (a Legend, a Text) as its value."""
    plain = [o["data"].get("text/plain", "") for o in outputs if "data" in o]
    bad = [p for p in plain if "<matplotlib." in p or p.startswith(("Text(", "[<matplotlib"))]
    assert not bad, bad
