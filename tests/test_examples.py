"""The example notebook runs top to bottom in a Jupyter kernel and shows what it promises."""

import os

import pytest
from conftest import ROOT


def test_pattern2_notebook_executes(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbconvert = pytest.importorskip("nbconvert.preprocessors")
    pytest.importorskip("ipykernel")
    nb = nbformat.read(ROOT / "examples" / "pattern2_experiment.ipynb", as_version=4)
    # the kernel is a new process: it must import this checkout's unicycle
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    nbconvert.ExecutePreprocessor(timeout=300).preprocess(nb, {"metadata": {"path": tmp_path}})
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "terminated=False" in text  # the paper's PATTERN 2 stays upright
    kinds = {k for o in outputs for k in o.get("data", {})}
    assert {"image/png", "text/html"} <= kinds  # the plot and the inline animation
