"""The 3-D view in a notebook (docs/api.md, "The interactive view"): a Trajectory as a cell's
value and `Trajectory.show()` under a kernel each display one bundle with plotly's JSON and a
self-contained HTML fallback, and nbconvert's HTML keeps the view (before, show() emitted only
plotly's JSON, which nbconvert's HTML drops, and the cell's value was a 3 kB dataclass repr)."""

import os

import pytest
from conftest import ROOT

CELLS = [
    "import unicycle\n"
    "tr = unicycle.simulate(unicycle.Pattern2(), t_final=0.2, progress=False)",
    "tr",
    "tr.show()",
]


def test_trajectory_displays_the_view_and_nbconvert_html_keeps_it(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbconvert = pytest.importorskip("nbconvert")
    pytest.importorskip("ipykernel")
    pytest.importorskip("plotly")
    from nbconvert.preprocessors import ExecutePreprocessor

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in CELLS])
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    ExecutePreprocessor(timeout=180).preprocess(nb, {"metadata": {"path": tmp_path}})
    outs = [c.get("outputs", []) for c in nb.cells]
    assert not [o for cell in outs for o in cell if o.output_type == "error"], outs
    for cell in outs[1:]:
        assert len(cell) == 1, cell                                   # shown once
        data = cell[0]["data"]
        assert {"application/vnd.plotly.v1+json", "text/html", "text/plain"} <= set(data)
        assert "Plotly.newPlot(" in data["text/html"]
    assert outs[1][0]["data"]["text/plain"].startswith("Trajectory('pattern2', 201 samples")
    html, _ = nbconvert.HTMLExporter().from_notebook_node(nb)
    # the view's script, twice (the value and show()), with plotly.js inside the page
    assert html.count("Plotly.addFrames(") >= 2 and len(html) > 6_000_000
