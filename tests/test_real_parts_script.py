"""benchmarks/real_parts.py: its command line and its table rows (no meshing, no timing)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCH))

real_parts = pytest.importorskip("real_parts")

PART = {"name": "a.step", "faces": 10, "planar": [1, 2, 3], "h": 0.5}
CQ = {"ok": True, "time": 2.0, "cpu": 1.0, "quads": 120, "failed": 1, "sj_min": 0.61}


def cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip().strip("|").split("|")]


def test_help_runs():
    out = subprocess.run(
        [sys.executable, str(BENCH / "real_parts.py"), "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0
    assert "--div" in out.stdout and "--cold" in out.stdout


def test_row_of_two_meshes():
    gm = {"ok": True, "time": 0.5, "cpu": 0.5, "quads": 130, "triangles": 2, "failed": 0}
    gm["sj_min"] = 0.2
    row, ratio = real_parts.format_row(PART, [CQ], [gm], 120.0)
    c = cells(row)
    assert len(c) == real_parts.TABLE_HEAD.splitlines()[0].count("|") - 1
    assert c[:8] == ["a.step", "10 / 3", "0.5", "120", "130", "1", "0", "2"]
    assert c[8:] == ["0.610", "0.200", "2.00", "0.50", "4.00", "2.00"]
    assert ratio == 4.0


def test_row_of_a_gmsh_error_and_a_timeout():
    gm = {"ok": False, "error": "1D mesh cannot be divided by 2", "time": 0.25, "cpu": 0.25}
    row, ratio = real_parts.format_row(PART, [CQ], [gm], 120.0)
    c = cells(row)
    assert c[6] == "error" and c[-2] == "(8.00)" and ratio != ratio
    row, ratio = real_parts.format_row(PART, [{"ok": False, "timeout": True}], [gm], 120.0)
    c = cells(row)
    assert c[5] == "timeout" and c[10] == ">120" and c[-2] == "-" and ratio != ratio
