"""The command line's polish: bad --t-final is a usage error, the usage text names the way it
was run, and `linearize` counts uncontrollable modes once (PBH on distinct eigenvalues)."""

import os
import subprocess
import sys

import pytest
from conftest import ROOT

from unicycle.__main__ import main, program_name


def test_bad_t_final_is_a_usage_error_not_a_traceback(tmp_path):
    """A negative --t-final, as a user types it."""
    res = subprocess.run([sys.executable, "-m", "unicycle", "reproduce", "--t-final", "-1"],
                         capture_output=True, text=True, cwd=tmp_path,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert ("python -m unicycle reproduce: error: argument --t-final: expected a positive "
            "number of seconds, got '-1'") in res.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("cmd", ["reproduce", "fall", "compare"])
@pytest.mark.parametrize("bad", ["-1", "0", "nan", "inf", "ten"])
def test_every_t_final_is_checked(cmd, bad, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/src/unicycle/__main__.py"])
    with pytest.raises(SystemExit) as e:
        main([cmd, "--t-final", bad])
    assert e.value.code == 2
    assert (f"python -m unicycle {cmd}: error: argument --t-final: expected a positive number "
            f"of seconds, got {bad!r}") in capsys.readouterr().err


def test_usage_text_names_the_console_script_or_python_m():
    assert program_name("/venv/bin/unicycle") == "unicycle"
    assert program_name("/src/unicycle/__main__.py") == "python -m unicycle"


def test_linearize_reports_one_uncontrollable_mode_at_zero():
    import unicycle
    from unicycle.linearize import equilibrium, linearize
    from unicycle.reproduce import linear_report

    m = unicycle.Model()
    z0, u0 = equilibrium(m, "pattern2", psid=0.0)
    lin = linearize(m, "pattern2", z0, u0)
    assert sum(abs(e) < 1e-9 for e in lin.eigenvalues) == 2  # 0 is a double eigenvalue
    unc = lin.uncontrollable_modes()
    assert len(unc) == 10 - lin.controllability_rank() == 1 and abs(unc[0]) < 1e-9
    lines = []
    out = linear_report(echo=lines.append)
    ranks = [ln for ln in lines if "controllability rank" in ln]
    assert len(ranks) == len(out) == 6  # three actuations, at rest and riding
    assert all("rank 9 of 10: 1 uncontrollable mode, eigenvalue 0 (PBH)" in ln for ln in ranks)
