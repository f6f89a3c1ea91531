"""What a scientist meets in Jupyter: `traj.plot()` as a cell's last line shows the figure
once, and the progress bar without ipywidgets prints no TqdmWarning (a real kernel)."""

import os

import pytest
from conftest import ROOT

CELLS = [
    "%matplotlib inline\n"
    "import sys\n"
    "sys.modules['ipywidgets'] = None  # as on a machine without ipywidgets\n"
    "import unicycle",
    "tr = unicycle.simulate(unicycle.Pattern2(), t_final=0.2, progress=True)",
    "tr.plot()",
    "fig = tr.plot()\nfig.savefig('again.png')",  # assigned, not the cell's value: not shown
]


def test_plot_shows_once_and_progress_bar_warns_not(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbconvert = pytest.importorskip("nbconvert.preprocessors")
    pytest.importorskip("ipykernel")
    pytest.importorskip("tqdm")
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in CELLS])
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    nbconvert.ExecutePreprocessor(timeout=120).preprocess(nb, {"metadata": {"path": tmp_path}})
    outs = [c.get("outputs", []) for c in nb.cells]
    assert not [o for cell in outs for o in cell if o.output_type == "error"], outs
    text = "".join(o.get("text", "") for cell in outs for o in cell)
    assert "TqdmWarning" not in text and "IProgress" not in text, text
    images = [[o for o in cell if "image/png" in o.get("data", {})] for cell in outs]
    assert len(images[2]) == 1, outs[2]  # the six panels, once
    assert len(images[3]) == 0 and (tmp_path / "again.png").stat().st_size > 20_000
