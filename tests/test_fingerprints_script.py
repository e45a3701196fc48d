"""benchmarks/fingerprints.py: the hashes tell meshes apart, and the comparison says so."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely

import cadquad

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCH))

fingerprints = pytest.importorskip("fingerprints")


def _mesh():
    return cadquad.mesh(shapely.box(0, 0, 2, 1).difference(shapely.Point(1, 0.5).buffer(0.3)), 0.2)


def test_same_mesh_same_fingerprint_and_any_change_shows():
    a, b = _mesh(), _mesh()
    fa = fingerprints.fingerprint(a)
    assert fa == fingerprints.fingerprint(b)
    assert fa["nodes"] == len(a.points) and fa["quads"] == len(a.quads)
    moved = a.points.copy()
    moved[-1, 0] += 1e-6  # one node, far below any tolerance a mesher would use

    def geometry(**change):
        return fingerprints.fingerprint(dataclasses.replace(a, **change))["geometry"]

    assert geometry(points=moved) != fa["geometry"]
    assert geometry(quads=np.roll(a.quads, 1, axis=1)) != fa["geometry"]


def test_compare_exit_status(tmp_path, capsys):
    fa = fingerprints.fingerprint(_mesh())
    one, two = tmp_path / "a.json", tmp_path / "b.json"
    one.write_text(json.dumps({"m": fa}))
    two.write_text(json.dumps({"m": fa}))
    assert fingerprints.compare(one, two) == 0
    two.write_text(json.dumps({"m": {**fa, "quads": fa["quads"] + 1}}))
    assert fingerprints.compare(one, two) == 1
    assert "DIFFERS m" in capsys.readouterr().out
