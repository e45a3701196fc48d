"""Second-order quads in CalculiX (issue 15): LE1 against gmsh, the cantilever, the hole.

Three tables, every number solved by ``ccx`` in this run:

1. NAFEMS LE1 (sigma_yy at D, target 92.7 MPa): cadquad's 8-node meshes
   (``order=2``) as CPS8R, and gmsh's second-order quads
   (``Mesh.ElementOrder = 2``, ``Mesh.SecondOrderIncomplete = 1``, its own
   pipeline of ``gmsh_peer.QUAD_OPTIONS`` on the OCC ellipses, so its
   mid-side nodes are on the true ellipses) at about the same element
   count (gmsh's size is adjusted until its count is within 10 %); cadquad's
   corner mesh as CPS4 beside them.
2. The cantilever L / h = 10 against Timoshenko's beam theory: CPS4, CPS8,
   CPS8R on the same meshes.
3. The plate with a hole (Kt against Howland's 3.03): CPS4 and CPS8R over the
   size field of ``tests/test_calculix.py`` scaled by a factor.

Usage: ``python benchmarks/calculix_order2.py [--quick]``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import _common  # noqa: F401  (puts tests/ on the path)
import numpy as np
from fe_cases import (
    BEAM_H,
    BEAM_L,
    LE1_INNER,
    LE1_OUTER,
    LE1_TARGET,
    cantilever_tip,
    le1_domain,
    le1_sigma_yy,
    quadmesh_from_arrays,
    timoshenko_tip,
)
from gmsh_peer import QUAD_OPTIONS
from shapely.geometry import box

import cadquad


def gmsh_le1(h: float):
    """gmsh's 8-node quad mesh of LE1 at size ``h``: (QuadMesh, triangles left)."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        occ = gmsh.model.occ
        outer = occ.addDisk(0, 0, 0, *LE1_OUTER)
        inner = occ.addDisk(0, 0, 0, *LE1_INNER)
        ring, _ = occ.cut([(2, outer)], [(2, inner)])
        occ.intersect(ring, [(2, occ.addRectangle(0, 0, 0, 4, 4))])
        occ.synchronize()
        for name, value in QUAD_OPTIONS.items():
            gmsh.option.setNumber(name, value)
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.ElementOrder", 2)
        gmsh.option.setNumber("Mesh.SecondOrderIncomplete", 1)
        gmsh.model.mesh.generate(2)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        index = np.full(int(tags.max()) + 1, -1)
        index[tags.astype(int)] = np.arange(len(tags))
        _, conn = gmsh.model.mesh.getElementsByType(16)
        tris = sum(len(gmsh.model.mesh.getElementsByType(t)[0]) for t in (2, 9))
        elements = index[np.asarray(conn, dtype=int).reshape(-1, 8)]
        return quadmesh_from_arrays(xyz.reshape(-1, 3), elements), tris
    finally:
        gmsh.finalize()


def gmsh_at_count(target: int, h0: float):
    h, best = h0, None
    for _ in range(8):
        mesh, tris = gmsh_le1(h)
        if best is None or abs(mesh.n_quads - target) < abs(best[0].n_quads - target):
            best = (mesh, tris)
        if abs(mesh.n_quads / target - 1) <= 0.1:
            break
        h *= np.sqrt(mesh.n_quads / target)
    return best


def pct(x: float, ref: float) -> str:
    return f"{100 * (x / ref - 1):+.2f} %"


def le1_table(work: Path, sizes) -> list[str]:
    rows = [
        "| h | cadquad quads | CPS8R σyy(D) | error | CPS4 σyy(D) | error "
        "| gmsh quads | gmsh CPS8R σyy(D) | error |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    print("\n".join(rows), flush=True)
    dom = le1_domain()
    for h in sizes:
        m = cadquad.mesh(dom, size=h, order=2)
        s8 = le1_sigma_yy(m, work, "CPS8R")
        s4 = le1_sigma_yy(m.with_order(1), work, "CPS4")
        g, tris = gmsh_at_count(m.n_quads, h)
        sg = le1_sigma_yy(g, work, "CPS8R") if not tris else float("nan")
        gq = f"{g.n_quads}" + (f" (+{tris} tris)" if tris else "")
        rows.append(
            f"| {h:g} | {m.n_quads} | {s8:.2f} | {pct(s8, LE1_TARGET)} | {s4:.2f} "
            f"| {pct(s4, LE1_TARGET)} | {gq} | {sg:.2f} | {pct(sg, LE1_TARGET)} |"
        )
        print(rows[-1], flush=True)
    return rows


def beam_table(work: Path, sizes) -> list[str]:
    ref = timoshenko_tip()
    rows = [
        "| h | quads | CPS4 | CPS8 | CPS8R |",
        "|---:|---:|---:|---:|---:|",
    ]
    print("\n".join(rows), flush=True)
    for h in sizes:
        m = cadquad.mesh(box(0, 0, BEAM_L, BEAM_H), size=h, order=2)
        d4 = cantilever_tip(m.with_order(1), work, "CPS4")
        d8 = cantilever_tip(m, work, "CPS8")
        d8r = cantilever_tip(m, work, "CPS8R")
        rows.append(f"| {h:g} | {m.n_quads} | {pct(d4, ref)} | {pct(d8, ref)} | {pct(d8r, ref)} |")
        print(rows[-1], flush=True)
    return rows


def hole_table(work: Path, factors) -> list[str]:
    import test_calculix as tc

    rows = [
        "| size factor | CPS4 quads | CPS4 Kt | error | CPS8R quads | CPS8R Kt | error |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    print("\n".join(rows), flush=True)
    for f in factors:

        def size(p, f=f):
            return f * tc.hole_size(p)

        r4 = tc.solve_plate(work, size, "CPS4")
        r8 = tc.solve_plate(work, size, "CPS8R")
        k4, k8 = tc.peak_kt(r4), tc.peak_kt(r8)
        rows.append(
            f"| {f:g} | {r4['mesh'].n_quads} | {k4:.3f} | {pct(k4, tc.KT_HOWLAND)} "
            f"| {r8['mesh'].n_quads} | {k8:.3f} | {pct(k8, tc.KT_HOWLAND)} |"
        )
        print(rows[-1], flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two rows per table")
    args = ap.parse_args(argv)
    print(_common.machine_header())
    le1_sizes = (0.4, 0.2) if args.quick else (0.6, 0.4, 0.3, 0.2, 0.12, 0.08)
    beam_sizes = (0.5, 0.25) if args.quick else (0.5, 0.25, 0.1)
    factors = (1, 2) if args.quick else (1, 1.5, 2, 3)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        print("\nNAFEMS LE1, σyy at D (target 92.7 MPa)\n")
        le1_table(work, le1_sizes)
        print(f"\ncantilever L/h = 10, tip deflection vs Timoshenko ({timoshenko_tip():.6g})\n")
        beam_table(work, beam_sizes)
        print("\nplate with a hole, Kt vs Howland 3.03\n")
        hole_table(work, factors)


if __name__ == "__main__":
    main()
