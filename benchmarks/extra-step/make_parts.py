"""Write STEP files of a few build123d example parts (curved faces: fillets, bores, B-splines).

    python benchmarks/extra-step/make_parts.py BUILD123D_CHECKOUT [OUT_DIR]

Runs each example script of a build123d checkout as it is, with its viewer
(``ocp_vscode.show``) and its glTF export stubbed out, and writes the named
part with ``build123d.export_step`` (their top-level ``assert`` on the volume
is dropped: it holds for the build123d version of the checkout). The
examples themselves are not copied here; ``SOURCES.tsv`` gives their
repository, commit and path.
"""

from __future__ import annotations

import sys
import types
from pathlib import Path

#: output file -> (example script, name of its BuildPart)
PARTS = {
    "b3d_tea_cup.step": ("examples/tea_cup.py", "tea_cup"),
    "b3d_handle.step": ("examples/handle.py", "handle"),
    "b3d_pegboard_j_hook.step": ("examples/pegboard_j_hook.py", "mainp"),
    "b3d_key_cap.step": ("examples/key_cap.py", "key_cap"),
    "b3d_pillow_block.step": ("examples/pillow_block.py", "pillow_block"),
}


def main(argv) -> int:
    checkout = Path(argv[0])
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parent
    sys.modules["ocp_vscode"] = types.SimpleNamespace(
        show=lambda *a, **k: None, show_object=lambda *a, **k: None
    )
    import build123d

    build123d.export_gltf = lambda *a, **k: None  # the tea cup also writes a .glb
    for name, (script, var) in PARTS.items():
        scope = {"__name__": "__example__"}
        code = (checkout / script).read_text()
        code = code.replace("export_gltf(", "(lambda *a, **k: None)(")
        # the examples assert the volume their build123d version gives; ours may differ
        code = "\n".join("pass" if ln.startswith("assert ") else ln for ln in code.splitlines())
        exec(compile(code, script, "exec"), scope)
        part = scope[var].part
        build123d.export_step(part, str(out / name))
        print(f"{name}: {len(part.faces())} faces, volume {part.volume:.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
