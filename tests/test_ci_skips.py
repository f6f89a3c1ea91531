"""Under CI a skip fails unless tests/conftest.py's ALLOWED_SKIPS names its reason: a
dependency that CI's set-up installs, gone missing, or a broken import of the package, must
fail the run instead of skipping quietly."""

import os
import subprocess
import sys

from conftest import ROOT, strict_skips

PROBE = '''
import pytest

def test_runs():
    assert True

def test_needs_what_ci_installs():
    pytest.importorskip("a_module_that_is_not_installed")

def test_in_its_own_step():
    pytest.skip("RLlib venv test: set UNICYCLE_RLLIB=1 (make rllib-check)")

@pytest.mark.xfail(reason="an expected failure is not a skip", strict=True)
def test_expected_to_fail():
    assert False
'''


def _run(tmp_path, files, **env):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    clean = {k: v for k, v in os.environ.items() if k not in ("CI", "UNICYCLE_STRICT")}
    clean["PYTHONPATH"] = os.pathsep.join([str(ROOT / "tests"), str(ROOT)])
    res = subprocess.run([sys.executable, "-m", "pytest", "-p", "conftest", "-q", "-rfs",
                          "-p", "no:cacheprovider", *files],
                         capture_output=True, text=True, cwd=tmp_path, env={**clean, **env},
                         timeout=300)
    return res.returncode, res.stdout.splitlines()[-1], res.stdout


def test_a_skip_fails_under_ci_unless_its_reason_is_allowed(tmp_path):
    rc, summary, _ = _run(tmp_path, {"test_probe.py": PROBE})
    assert rc == 0 and "1 passed, 2 skipped, 1 xfailed" in summary
    for env in ({"UNICYCLE_STRICT": "1"}, {"CI": "true"}):
        rc, summary, out = _run(tmp_path, {"test_probe.py": PROBE}, **env)
        assert rc == 1 and "1 failed, 1 passed, 1 skipped, 1 xfailed" in summary, out
        assert "FAILED test_probe.py::test_needs_what_ci_installs" in out
        assert "a_module_that_is_not_installed" in out


def test_a_module_skipped_at_import_fails_under_ci(tmp_path):
    files = {"test_module.py": 'import pytest\npytest.importorskip("not_installed_either")\n',
             "test_other.py": "def test_runs():\n    assert True\n"}
    rc, summary, _ = _run(tmp_path, files)
    assert rc == 0 and "1 passed, 1 skipped" in summary
    rc, summary, out = _run(tmp_path, files, UNICYCLE_STRICT="1")
    assert rc != 0 and "1 error" in summary and "not_installed_either" in out, out


def test_strict_mode_is_ci_or_unicycle_strict():
    assert not strict_skips({}) and not strict_skips({"CI": "0", "UNICYCLE_STRICT": "0"})
    assert strict_skips({"CI": "1"}) and strict_skips({"UNICYCLE_STRICT": "1"})
    assert not strict_skips({"CI": "false"})
