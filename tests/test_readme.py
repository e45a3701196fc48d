"""Every ```python block of README.md runs as pasted.

A new user copies a block into a fresh interpreter; a block that needs a name
from an earlier block, or lacks an import, fails there. So each block runs
alone, in its own interpreter (no state shared with the test process or the
other blocks), in an empty working directory, headless. The files a block
says it writes (``path="mesh.png"``, ``.write("part.inp")``) must be there
afterwards.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[tuple[int, str]]:
    """(line number, code) of each fenced block opened by exactly ```python."""
    blocks, current, start = [], None, 0
    for k, line in enumerate(text.splitlines(), start=1):
        fence = line.strip()
        if current is None:
            if fence == "```python":
                current, start = [], k
        elif fence == "```":
            blocks.append((start, "\n".join(current) + "\n"))
            current = None
        else:
            current.append(line)
    assert current is None, f"README.md: the ```python block of line {start} is never closed"
    return blocks


BLOCKS = python_blocks(README.read_text(encoding="utf-8"))

#: optional packages a block needs without importing them itself
IMPLIED = {".glb": "trimesh", "to_trimesh": "trimesh", "to_meshio": "meshio", "plot(": "matplotlib"}


def _needs(code: str) -> list[str]:
    mods = set()
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Import):
            mods |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            mods.add(node.module.split(".")[0])
    mods |= {mod for key, mod in IMPLIED.items() if key in code}
    return sorted(mods)


def _written(code: str) -> list[str]:
    """The files a block writes, by the literal paths it passes."""
    ext = r"\.(?:inp|msh|vtu|vtk|stl|ply|glb|obj|png)"
    return sorted(set(re.findall(rf"[\"']([\w./-]+{ext})[\"']", code)))


def test_python_blocks_are_found():
    # the test must not pass by finding nothing: the quick start, two CAD blocks,
    # export, pictures and the adaptive loop
    assert len(BLOCKS) >= 6, [line for line, _ in BLOCKS]
    assert python_blocks("```python\nx = 1\n```\n```bash\nls\n```\n") == [(1, "x = 1\n")]


@pytest.mark.parametrize("code", [c for _, c in BLOCKS], ids=[f"line{n}" for n, _ in BLOCKS])
def test_readme_block_runs_as_pasted(code, tmp_path):
    for mod in _needs(code):
        if importlib.util.find_spec(mod) is None:
            pytest.skip(f"this README block needs {mod}")
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    run = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, f"--- block ---\n{code}--- stderr ---\n{run.stderr[-3000:]}"
    for name in _written(code):
        path = tmp_path / name
        assert path.is_file() and path.stat().st_size > 0, f"the block did not write {name}"
