"""PNGs of real parts meshed whole, curved faces included (issue 14, bar 4).

    MPLBACKEND=Agg python benchmarks/real_curved_pictures.py          # docs/real_curved_*.png
    MPLBACKEND=Agg python benchmarks/real_curved_pictures.py --only b3d_tea_cup

Each part is meshed as in ``real_parts_all.py`` (``h = bbox diagonal / 60``,
``errors="skip"``) and drawn with ``cadquad.plot`` in 3-D, quads coloured by
their scaled Jacobian (signed by the surface normal), from a view that shows
its curved faces; the worst quad is ringed in red, and a second panel shows the
quads of its face within 4 h of it (key cap: its largest sphere face laid out around
a pole), seen along their mean normal.
"""

from __future__ import annotations

import argparse
import math
import sys

import _common  # noqa: F401  (puts tests/ on sys.path)
from _common import ROOT, bbox_diagonal
from real_parts import DEFAULT_DIR
from real_parts_all import EXTRA_DIR

#: part file -> (folder, elevation, azimuth of the view, what the close-up shows:
#: "worst", the worst quad, or "polar", the largest face laid out around a pole)
PARTS = {
    "as_socket_bearing.stp": (DEFAULT_DIR, 35, -60, "worst"),
    "as_nist_ctc_01.stp": (DEFAULT_DIR, 40, -65, "worst"),
    "b3d_tea_cup.step": (EXTRA_DIR, 25, -50, "worst"),
    "b3d_M6_screw.step": (DEFAULT_DIR, 20, -60, "worst"),  # the worst SJ of the table
    "b3d_key_cap.step": (EXTRA_DIR, 30, -60, "polar"),  # the only sphere caps meshed
}


def picture(path, elev: float, azim: float, focus: str, out, div: float = 60.0) -> str:
    """Mesh ``path`` whole and save its picture at ``out``; returns a one-line summary."""
    import numpy as np
    from matplotlib.figure import Figure

    import cadquad
    from cadquad._export._cells import cell_quality

    h = bbox_diagonal(path) / div
    mesh = cadquad.mesh(str(path), size=h, errors="skip")
    sj = np.asarray(cell_quality(mesh)["scaled_jacobian"])
    curved = sum(len(fm.quads) for fm in mesh.faces.values() if fm.surface != "plane")
    worst = int(np.argmin(sj))
    corners = mesh.points[mesh.quads[worst]]
    c = corners.mean(axis=0)
    fig = Figure(figsize=(13.0, 6.0))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.view_init(elev=elev, azim=azim)  # before plot: its light follows the eye
    cadquad.plot(mesh, color_by="scaled_jacobian", ax=ax, colorbar=False)
    ax.scatter(*c, s=200, facecolors="none", edgecolors="red", linewidths=1.5, depthshade=False)
    ax.set_title(
        f"{path.name}: {mesh.n_quads} quads, {100 * curved / max(mesh.n_quads, 1):.0f} % on "
        f"curved faces\nh = {h:.3g}; red ring: the worst quad (SJ {sj.min():.3f})",
        fontsize=10,
    )
    # close-up: the quads of the worst one's face within 4 h of it (or a whole polar face),
    # seen along their mean normal
    fids = np.asarray(mesh.face_ids)
    if focus == "polar":
        polar = [fm for fm in mesh.faces.values() if fm.flattening == "polar"]
        fid = max(polar, key=lambda fm: len(fm.quads)).face_id
        near = fids == fid
        c = mesh.points[mesh.quads[near][np.argmin(sj[near])]].mean(axis=0)
        what = f"face {fid}, laid out around its pole; ring: its worst quad"
    else:
        fid = int(fids[worst])
        dist = np.linalg.norm(mesh.points[mesh.quads].mean(axis=1) - c, axis=1)
        near = (dist < 4 * h) & (fids == fid)
        what = f"face {fid} within 4 h of the worst quad"
    q = mesh.points[mesh.quads[near]]
    n = np.cross(q[:, 2] - q[:, 0], q[:, 3] - q[:, 1]).sum(axis=0)  # their mean normal
    n /= np.linalg.norm(n) or 1.0
    zoom = fig.add_subplot(1, 2, 2, projection="3d", computed_zorder=False)
    zoom.view_init(elev=math.degrees(math.asin(n[2])), azim=math.degrees(math.atan2(n[1], n[0])))
    sub = cadquad.QuadMesh(mesh.points, mesh.quads[near], mesh.face_ids[near])
    cadquad.plot(sub, color_by=sj[near], ax=zoom, cmap="RdYlGn", clim=(0.0, 1.0))
    zoom.scatter(*c, s=300, facecolors="none", edgecolors="red", linewidths=2, zorder=10)
    zoom.set_title(f"{what}, seen along their mean normal")
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    fm = mesh.faces[fid]
    return (
        f"{path.name}: {mesh.n_quads} quads, SJ min {sj.min():.3f}, quads with SJ < 0.3: "
        f"{int((sj < 0.3).sum())}; close-up: face {fm.face_id} ({fm.surface}"
        f"{', ' + fm.flattening if fm.flattening else ''}, distortion {fm.distortion:.3g}, "
        f"SJ min {sj[near].min():.3f}) at ({c[0]:.4g}, {c[1]:.4g}, {c[2]:.4g})"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="file names or stems")
    ap.add_argument("--div", type=float, default=60.0)
    args = ap.parse_args(argv)
    for name, (folder, elev, azim, focus) in PARTS.items():
        stem = name.rsplit(".", 1)[0]
        if args.only and name not in args.only and stem not in args.only:
            continue
        out = ROOT / "docs" / f"real_curved_{stem}.png"
        print(picture(folder / name, elev, azim, focus, out, args.div), "->", out.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
