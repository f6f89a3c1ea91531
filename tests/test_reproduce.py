"""python -m unicycle reproduce / fall: files, table, the paper's claims."""

import json

from unicycle.__main__ import main
from unicycle.reproduce import SUMMARY_KEYS


def test_reproduce_writes_figures_and_summary(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--no-progress"]) == 0
    for f in ("fig7_pattern1.png", "fig8_pattern2.png", "phase_pitch.png"):
        assert (tmp_path / f).stat().st_size > 20_000
    rows = json.loads((tmp_path / "summary.json").read_text())
    assert [r["pattern"] for r in rows] == ["pattern1", "pattern2"]
    for r in rows:
        assert set(SUMMARY_KEYS) <= set(r)
        assert r["upright"] is True
        assert r["roll_settle_s"] < 1.0
    p1, p2 = rows
    assert p2["beta_max"] - p2["beta_min"] < p1["beta_max"] - p1["beta_min"]
    assert p2["tau_leg_peak"] < p1["tau_leg_peak"]
    out = capsys.readouterr().out
    assert "pattern1" in out and "roll_settle_s" in out and "tau_eta" in out


def test_fall_reports_time_energy_residuals(capsys):
    assert main(["fall", "--t-final", "3"]) == 0
    out = capsys.readouterr().out
    assert "fell" in out and "balance defect" in out and "max |c|" in out


def test_figure_panels_zoom_and_merge_equal_torques():
    import matplotlib

    matplotlib.use("Agg")
    import unicycle

    tr = unicycle.simulate(unicycle.Pattern2(), t_final=3.0, label="p2")
    fig = tr.plot()
    axes = [ax for ax in fig.axes if ax.get_subplotspec() is not None]
    assert len(axes) == 6
    # insets on (b) roll, (c) yaw, (f) turntable, spanning the first ZOOM_S seconds
    from unicycle.plot import ZOOM_S

    for k in (1, 2, 5):
        (ins,) = axes[k].child_axes
        assert ins.get_xlim() == (0.0, ZOOM_S)
    assert not axes[0].child_axes and not axes[3].child_axes
    # (e): tau_th2 == tau_th4 under PATTERN 2, one curve with both names, and the wheel
    labels = [line.get_label() for line in axes[4].get_lines()]
    assert len(labels) == 2 and "= $\\tau_{\\theta 4}$" in labels[0], labels
    ph = tr.plot_phase()
    (ax,) = ph.axes
    assert len(ax.get_lines()) == 3  # the whole run, the last second, the start


def test_compare_reports_progress_and_help_shows_defaults(capsys):
    import pytest

    from unicycle.reproduce import compare

    lines = []
    rows = compare(None, t_final=0.05, echo=lines.append)
    assert len(rows) == 3
    # one line per controller before its runs, so a long compare is not silent
    assert lines[0].startswith("[1/3] pattern1")
    assert sum(ln.startswith(("[1/3]", "[2/3]", "[3/3]")) for ln in lines) == 3
    for cmd in ("reproduce", "compare", "fall"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "(default: 10.0)" in capsys.readouterr().out
