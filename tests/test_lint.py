"""The Python sources are ruff-clean (the configuration is in pyproject.toml)."""

import shutil
import subprocess

import pytest
from conftest import ROOT


def test_ruff_clean():
    ruff = shutil.which("ruff")
    if not ruff:
        pytest.skip("ruff is not installed (pip install ruff)")
    paths = [p for p in ("benchmarks", "unicycle", "tests", "csrc/gen", "examples")
             if (ROOT / p).exists()]
    res = subprocess.run([ruff, "check", "--output-format", "concise", *paths], cwd=ROOT,
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout
