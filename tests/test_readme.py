"""The README's and the tour's Python examples run as written.

Each document's ```python blocks are joined in order into one script (later blocks use what
earlier ones defined) and run in a fresh interpreter, in an empty temporary working folder: the
examples may use only what an installed tetheropt offers (`import tetheropt` and the shipped
problems, solvers and studies by name), not files of the source tree.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def python_blocks(path: Path) -> list[str]:
    """The ```python blocks of a Markdown file, in order."""
    return BLOCK.findall(path.read_text(encoding="utf-8"))


def run_blocks(doc: Path, folder: Path) -> subprocess.CompletedProcess:
    blocks = python_blocks(doc)
    assert blocks, f"{doc.name} has no python block"
    script = folder / f"{doc.stem}_blocks.py"
    script.write_text("\n\n".join(f"# --- block {i + 1} of {doc.name}\n{b}" for i, b in enumerate(blocks)),
                      encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([sys.executable, str(script)], cwd=folder, env=env, capture_output=True, text=True,
                          timeout=900)


def test_the_block_extractor_finds_only_python_blocks(tmp_path):
    md = tmp_path / "x.md"
    md.write_text("text\n```python\na = 1\n```\n```\nnot python\n```\n```python\nb = a + 1\n```\n")
    assert python_blocks(md) == ["a = 1\n", "b = a + 1\n"]


@pytest.mark.parametrize("doc", [
    pytest.param("README.md", id="readme"),
    pytest.param("docs/tour.md", id="tour", marks=pytest.mark.slow),
])
def test_every_python_block_runs_from_an_empty_folder(doc, tmp_path):
    proc = run_blocks(ROOT / doc, tmp_path)
    assert proc.returncode == 0, f"{doc}'s python blocks failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
