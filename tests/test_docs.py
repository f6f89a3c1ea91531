"""Every fenced ```python block of README.md and docs/*.md runs as written.

The blocks of one file run in order in one namespace (as a reader pastes them into one
session), with `__name__ == "__main__"`, in a fresh temporary working directory (the files
they write land there), under matplotlib's Agg backend. A block directly preceded by the line
`<!-- doctest: skip (reason) -->` is skipped, by name and with its reason (it needs Ray, or
trains for minutes)."""

import re

import pytest
from conftest import ROOT

FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SKIP = re.compile(r"^<!--\s*doctest:\s*skip\s*\((.+)\)\s*-->\s*$")
FENCE = re.compile(r"^```python\s*$")


def blocks(path):
    """[(line of the opening fence, code, skip reason or None)] of one Markdown file."""
    lines = path.read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        if FENCE.match(lines[i]):
            start = i
            m = SKIP.match(lines[i - 1]) if i > 0 else None
            i += 1
            body = []
            while i < len(lines) and not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            out.append((start + 1, "\n".join(body) + "\n", m.group(1) if m else None))
        i += 1
    return out


CASES = [(p, line, code, skip) for p in FILES for line, code, skip in blocks(p)]
_namespaces = {}


def test_the_doc_files_have_python_blocks():
    assert len(CASES) >= 8 and any(c[0].name == "README.md" for c in CASES)


def test_skip_marker_is_parsed(tmp_path):
    md = tmp_path / "x.md"
    md.write_text("a\n<!-- doctest: skip (needs Ray) -->\n```python\nimport ray\n```\n"
                  "```python\nx = 1\n```\n")
    assert blocks(md) == [(3, "import ray\n", "needs Ray"), (6, "x = 1\n", None)]


@pytest.mark.parametrize(("path", "line", "code", "skip"), CASES,
                         ids=[f"{c[0].relative_to(ROOT)}:{c[1]}" for c in CASES])
def test_doc_block_runs(path, line, code, skip, tmp_path_factory, monkeypatch):
    if skip:
        pytest.skip(f"{path.relative_to(ROOT)}:{line}: {skip}")
    import matplotlib

    matplotlib.use("Agg")
    ns = _namespaces.setdefault(path, {"__name__": "__main__", "_cwd": None})
    if ns["_cwd"] is None:  # one working directory per file
        ns["_cwd"] = tmp_path_factory.mktemp(path.stem)
    monkeypatch.chdir(ns["_cwd"])
    exec(compile(code, f"{path.relative_to(ROOT)}:{line}", "exec"), ns)
