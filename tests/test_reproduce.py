"""python -m unicycle reproduce / fall: files, table, the paper's claims."""

import json

from unicycle.__main__ import main
from unicycle.reproduce import SUMMARY_KEYS


def test_reproduce_writes_figures_and_summary(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--no-progress"]) == 0
    for f in ("fig7_pattern1.png", "fig8_pattern2.png"):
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
