"""The Python sources are ruff-clean (the configuration is in pyproject.toml)."""

import os
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT


def test_ruff_clean():
    # the test environment's own ruff first (`make test` installs it in .venv/bin, which is not
    # on PATH), then PATH
    ruff = shutil.which("ruff", path=os.path.dirname(sys.executable)) or shutil.which("ruff")
    if not ruff:
        pytest.skip("ruff is not installed (pip install ruff)")
    paths = [p for p in ("benchmarks", "unicycle", "tests", "csrc/gen", "examples", "scripts")
             if (ROOT / p).exists()]
    res = subprocess.run([ruff, "check", "--output-format", "concise", *paths], cwd=ROOT,
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout
