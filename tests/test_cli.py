"""The ``cadquad`` command line: inputs, outputs, exit codes, messages."""

from __future__ import annotations

import io
import json
import re
import subprocess
import sys
import time

import numpy as np
import pytest

import cadquad._cli as cli
from cadquad._cli import Progress, main, read_polygons, read_size_field

PLATE = {"type": "Polygon", "coordinates": [[[0, 0], [2, 0], [2, 1], [0, 1], [0, 0]]]}


def write_json(path, obj):
    path.write_text(json.dumps(obj))
    return path


@pytest.fixture
def plate_json(tmp_path):
    return write_json(tmp_path / "plate.geojson", PLATE)


def read_inp_counts(path):
    text = path.read_text()
    types = {line.split("TYPE=")[1].split(",")[0] for line in text.splitlines() if "TYPE=" in line}
    n_el, inside = 0, False
    for line in text.splitlines():
        if line.startswith("*"):
            inside = line.startswith("*ELEMENT")
        elif inside and line.strip():
            n_el += 1
    return types, n_el, text


# -- mesh ---------------------------------------------------------------------------


def test_mesh_geojson_to_inp_png_and_report(plate_json, tmp_path, capsys):
    out, png = tmp_path / "plate.inp", tmp_path / "plate.png"
    code = main(
        ["mesh", str(plate_json), "--size", "0.25", "-o", str(out), "--png", str(png), "--report"]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    types, n_el, text = read_inp_counts(out)
    assert types == {"CPS4"}
    assert n_el == 32  # 8 x 4 squares of 0.25
    assert "ELSET=FACE1" in text and "NSET=EDGE1" in text and "NSET=VERTEX1" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = captured.out.splitlines()
    assert table[0].split()[:2] == ["face", "quads"]
    total = [line for line in table if line.split()[0] == "total"][0].split()
    assert total[1] == "32" and float(total[2]) == pytest.approx(1.0)
    assert "32 quads" in captured.err and str(out) in captured.err


def test_mesh_element_type_and_msh_version(plate_json, tmp_path):
    assert (
        main(
            [
                "mesh",
                str(plate_json),
                "--size",
                "0.5",
                "-o",
                str(tmp_path / "a.inp"),
                "--element-type",
                "cpe4",
                "-q",
            ]
        )
        == 0
    )
    assert read_inp_counts(tmp_path / "a.inp")[0] == {"CPE4"}
    assert (
        main(
            [
                "mesh",
                str(plate_json),
                "--size",
                "0.5",
                "-o",
                str(tmp_path / "a.msh"),
                "--msh-version",
                "2.2",
                "-q",
            ]
        )
        == 0
    )
    assert (tmp_path / "a.msh").read_text().splitlines()[1] == "2.2 0 8"


@pytest.mark.parametrize("ext", ["msh", "vtu", "stl", "glb"])
def test_mesh_other_formats(plate_json, tmp_path, ext):
    out = tmp_path / f"plate.{ext}"
    assert main(["mesh", str(plate_json), "--size", "0.5", "-o", str(out), "-q"]) == 0
    assert out.stat().st_size > 0


def test_mesh_feature_collection_of_two_polygons(tmp_path, capsys):
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {}, "geometry": PLATE},
            {
                "type": "Feature",
                "properties": {"name": "square"},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [[[3, 0], [4, 0], [4, 1], [3, 1], [3, 0]]],
                },
            },
        ],
    }
    src = write_json(tmp_path / "two.json", fc)
    assert read_polygons(src).geom_type == "MultiPolygon"
    assert main(["mesh", str(src), "--size", "0.5", "-o", str(tmp_path / "two.vtu")]) == 0
    assert "12 quads" in capsys.readouterr().err  # 8 + 4
    assert main(["info", str(src), "--size", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "2 face(s)" in out and "about 12 quads" in out


def test_mesh_feature_and_wkt(tmp_path):
    feat = write_json(
        tmp_path / "f.geojson", {"type": "Feature", "properties": {}, "geometry": PLATE}
    )
    assert read_polygons(feat).area == pytest.approx(2.0)
    wkt = tmp_path / "p.wkt"
    wkt.write_text("POLYGON ((0 0, 3 0, 3 1, 0 1, 0 0), (1 0.25, 1 0.75, 2 0.75, 2 0.25, 1 0.25))")
    assert read_polygons(wkt).area == pytest.approx(2.5)
    assert main(["mesh", str(wkt), "--size", "0.25", "-o", str(tmp_path / "p.inp"), "-q"]) == 0
    _, n_el, _ = read_inp_counts(tmp_path / "p.inp")
    assert 0.5 * 2.5 / 0.25**2 < n_el < 2 * 2.5 / 0.25**2


def test_size_field_csv_and_npz(plate_json, tmp_path, capsys):
    csv = tmp_path / "sizes.csv"
    csv.write_text(
        "x, y, h\n# fine on the left, coarse on the right\n0,0,0.1\n0,1,0.1\n2,0,0.4\n2,1,0.4\n"
    )
    bs = read_size_field(csv)
    assert bs(np.array([[0.0, 0.0], [2.0, 1.0]])).tolist() == [0.1, 0.4]
    assert (
        main(["mesh", str(plate_json), "--size-field", str(csv), "-o", str(tmp_path / "a.vtu")])
        == 0
    )
    n_graded = int(capsys.readouterr().err.splitlines()[-1].split()[0])
    npz = tmp_path / "bg.npz"
    np.savez(
        npz,
        points=[[0, 0], [2, 0], [2, 1], [0, 1]],
        triangles=[[0, 1, 2], [0, 2, 3]],
        sizes=[0.1, 0.4, 0.4, 0.1],
    )
    bg = read_size_field(npz)
    assert bg(np.array([[1.0, 0.5]]))[0] == pytest.approx(0.25)
    assert (
        main(["mesh", str(plate_json), "--size-field", str(npz), "-o", str(tmp_path / "b.vtu")])
        == 0
    )
    n_bg = int(capsys.readouterr().err.splitlines()[-1].split()[0])
    # graded from 0.1 to 0.4: more quads than a uniform 0.4, fewer than a uniform 0.1
    assert 2 / 0.4**2 < n_graded < 2 / 0.1**2
    assert 2 / 0.4**2 < n_bg < 2 / 0.1**2


def test_bad_size_field_files(plate_json, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("1,2\n3,4\n")
    assert main(["mesh", str(plate_json), "--size-field", str(bad), "-o", "x.vtu"]) == 1
    assert "x, y, h" in capsys.readouterr().err
    npz = tmp_path / "bad.npz"
    np.savez(npz, points=[[0, 0]])
    assert main(["mesh", str(plate_json), "--size-field", str(npz), "-o", "x.vtu"]) == 1
    assert "triangles, sizes" in capsys.readouterr().err


# -- info -----------------------------------------------------------------------------


def test_info_polygon(plate_json, capsys):
    assert main(["info", str(plate_json), "--size", "0.25"]) == 0
    out = capsys.readouterr().out.splitlines()
    row = out[2].split()
    assert row[:6] == ["1", "plane", "yes", "2", "4", "plane"]  # 4 edges between the corners
    assert row[6] == "~32"
    assert out[-1].startswith("1 face(s), 1 planar")


# -- exit codes and messages --------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["frobnicate"],
        ["mesh"],
        ["mesh", "{src}", "-o", "x.inp"],  # neither --size nor --size-field
        ["mesh", "{src}", "--size", "0.5"],  # nothing to do
        ["mesh", "{src}", "--size", "0", "-o", "x.inp"],
        ["mesh", "{src}", "--size", "abc", "-o", "x.inp"],
        ["mesh", "{src}", "--size", "0.5", "-o", "x.inp", "--element-type", "C3D8"],
        ["mesh", "{src}", "--size", "0.5", "-o", "x.vtu", "--element-type", "S4"],
        ["mesh", "{src}", "--size", "0.5", "-o", "x.inp", "--workers", "0"],
        ["info"],
    ],
)
def test_bad_usage_exits_2(plate_json, tmp_path, capsys, argv, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [a.replace("{src}", str(plate_json)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "usage:" in err and "error:" in err
    assert not list(tmp_path.glob("x.*"))


def test_help_and_version_exit_0(capsys):
    assert main(["--help"]) == 0
    assert "mesh" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("cadquad ")


@pytest.mark.parametrize(
    ("content", "name", "message"),
    [
        (None, "missing.geojson", "no such file"),
        (
            {"type": "LineString", "coordinates": [[0, 0], [1, 1]]},
            "line.geojson",
            "expected polygons, got a LineString",
        ),
        ("{not json", "broken.json", "not valid JSON"),
        ({"type": "Polygon", "coordinates": [[[0, 0], [1, 1], [0, 0]]]}, "flat.geojson", ""),
        (PLATE, "plate.txt", "cannot tell what plate.txt is"),
    ],
)
def test_errors_exit_1_with_one_line(tmp_path, capsys, content, name, message):
    src = tmp_path / name
    if isinstance(content, dict):
        write_json(src, content)
    elif content is not None:
        src.write_text(content)
    assert main(["mesh", str(src), "--size", "0.5", "-o", str(tmp_path / "out.inp")]) == 1
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cadquad: error: "), err
    assert message in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "out.inp").exists()


def test_meshing_errors_exit_1(plate_json, tmp_path, capsys):
    out = str(tmp_path / "out.inp")
    assert (
        main(["mesh", str(plate_json), "--size", "0.001", "--max-elements", "1000", "-o", out]) == 1
    )
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("cadquad: error: ") and "--max-elements 1,000" in err[-1]
    assert main(["mesh", str(plate_json), "--size", "0.5", "-o", str(tmp_path / "o.xyz")]) == 1
    assert "known formats" in capsys.readouterr().err


def test_missing_output_directory_fails_before_meshing(plate_json, tmp_path, capsys):
    out = tmp_path / "missing" / "p.inp"
    assert main(["mesh", str(plate_json), "--size", "0.5", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("cadquad: error: ") and "directory does not exist" in err
    assert "quads" not in err  # nothing was meshed


def test_debug_shows_the_traceback(tmp_path, capsys):
    src = write_json(
        tmp_path / "line.geojson", {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}
    )
    assert main(["mesh", str(src), "--size", "0.5", "-o", "x.inp", "--debug"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "GeometryError" in err
    assert err.strip().splitlines()[-1].startswith("cadquad: error: ")


def test_exit_codes_of_a_real_process(plate_json, tmp_path):
    run = [sys.executable, "-c", "import sys; from cadquad._cli import main; sys.exit(main())"]
    ok = subprocess.run(
        run + ["mesh", str(plate_json), "--size", "0.5", "-o", str(tmp_path / "p.inp")],
        capture_output=True,
        text=True,
    )
    assert ok.returncode == 0, ok.stderr
    usage = subprocess.run(run + ["mesh", str(plate_json)], capture_output=True, text=True)
    assert usage.returncode == 2
    fail = subprocess.run(
        run + ["mesh", str(tmp_path / "nope.json"), "--size", "1", "-o", "x.inp"],
        capture_output=True,
        text=True,
    )
    assert fail.returncode == 1
    assert fail.stderr.strip() == f"cadquad: error: no such file: {tmp_path / 'nope.json'}"


# -- progress ------------------------------------------------------------------------


class FakeBar:
    def __init__(self):
        self.n = 0
        self.total = None

    def update(self, k):
        self.n += k

    def close(self):
        pass


def progress_lines(err):
    """(done, total, unit) of each plain progress line."""
    return [
        (int(m.group(1)), int(m.group(2)), m.group(3))
        for m in re.finditer(r"^cadquad: meshed (\d+)/(\d+) (\w+), \d+ s$", err, re.M)
    ]


def test_estimate_is_printed_before_meshing(plate_json, tmp_path, capsys, monkeypatch):
    import cadquad

    seen = []
    real_mesh = cadquad.mesh

    def spy(*a, **k):
        seen.append(capsys.readouterr().err)  # what was printed before meshing began
        return real_mesh(*a, **k)

    monkeypatch.setattr(cadquad, "mesh", spy)
    assert main(["mesh", str(plate_json), "--size", "0.25", "-o", str(tmp_path / "p.vtu")]) == 0
    assert seen == ["cadquad: plate.geojson: 1 polygon, 2 x 1; about 32 quads at size 0.25\n"]
    assert capsys.readouterr().err.startswith("32 quads, 45 nodes")  # the summary, after
    assert main(["mesh", str(plate_json), "--size", "0.25", "--report", "-q"]) == 0
    assert seen[1] == "" and capsys.readouterr().err == ""  # -q: no estimate, no summary


def test_units_trap_stops_before_meshing(plate_json, tmp_path, capsys, monkeypatch):
    """A size in the wrong units (2,000,000 quads) stops at once, saying how to go on."""

    def no_meshing(*a, **k):
        raise AssertionError("cadquad.mesh was called")

    monkeypatch.setattr("cadquad.mesh", no_meshing)
    out = tmp_path / "p.inp"
    assert main(["mesh", str(plate_json), "--size", "0.001", "-o", str(out)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "cadquad: plate.geojson: 1 polygon, 2 x 1; about 2,000,000 quads at size 0.001"
    assert err[1].startswith("cadquad: error: about 2,000,000 quads estimated at size 0.001")
    assert "more than 500,000" in err[1] and "--max-elements 2000000 or more" in err[1]
    assert len(err) == 2 and not out.exists()


def test_max_elements_lets_a_large_mesh_through(plate_json, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "CLI_MAX_ELEMENTS", 20)  # 32 quads is "large" here
    argv = ["mesh", str(plate_json), "--size", "0.25", "-o", str(tmp_path / "p.inp")]
    assert main(argv) == 1
    assert "give --max-elements 32 or more" in capsys.readouterr().err
    assert main(argv + ["--max-elements", "31"]) == 1
    assert "more than --max-elements 31; use a larger size" in capsys.readouterr().err
    assert main(argv + ["--max-elements", "32"]) == 0
    assert read_inp_counts(tmp_path / "p.inp")[1] == 32


def test_no_progress_bar_when_stderr_is_not_a_terminal(plate_json, tmp_path, capsys):
    assert main(["mesh", str(plate_json), "--size", "0.5", "-o", str(tmp_path / "p.vtu")]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err and "meshing:" not in err  # no tqdm bar
    assert progress_lines(err) == []  # a quick run prints no progress lines


def test_progress_lines_without_a_terminal(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "PROGRESS_EVERY", 0.0)  # a line at every step
    two = {
        "type": "MultiPolygon",
        "coordinates": [PLATE["coordinates"], [[[3, 0], [4, 0], [4, 1], [3, 0]]]],
    }
    path = write_json(tmp_path / "two.geojson", two)
    assert main(["mesh", str(path), "--size", "0.25", "-o", str(tmp_path / "t.vtu")]) == 0
    lines = progress_lines(capsys.readouterr().err)
    assert {(d, t) for d, t, _ in lines} >= {(0, 2), (1, 2), (2, 2)}
    assert {u for *_, u in lines} == {"polygons"}
    assert [d for d, *_ in lines] == sorted(d for d, *_ in lines)


def test_progress_heartbeat_while_one_step_takes_long():
    out = io.StringIO()
    p = Progress("faces", every=0.05, stream=out)
    try:
        time.sleep(0.4)  # no step finishes, as when one large face takes minutes
        p(0, 3)
        time.sleep(0.4)
    finally:
        p.close()
    text = out.getvalue()
    assert "cadquad: preparing the faces, 0 s" in text
    assert (0, 3, "faces") in progress_lines(text)
    n = text.count("\n")
    time.sleep(0.2)
    assert out.getvalue().count("\n") == n  # closed: the heartbeat has stopped


def test_progress_moves_a_bar_on_a_terminal():
    bar = FakeBar()
    out = io.StringIO()
    p = Progress("faces", bar, every=0.0, stream=out)
    for k in range(4):
        p(k, 3)
    p.close()
    assert (bar.n, bar.total) == (3, 3) and out.getvalue() == ""


def test_real_process_prints_estimate_and_stops_on_the_units_trap(plate_json, tmp_path):
    run = [sys.executable, "-m", "cadquad._cli", "mesh", str(plate_json), "-o", "p.inp"]
    ok = subprocess.run(run + ["--size", "0.25"], capture_output=True, text=True, cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert ok.stderr.splitlines()[0].endswith("about 32 quads at size 0.25")
    t0 = time.monotonic()
    big = subprocess.run(run + ["--size", "0.0001"], capture_output=True, text=True, cwd=tmp_path)
    assert big.returncode == 1
    assert big.stderr.splitlines()[-1].startswith(
        "cadquad: error: about 200,000,000 quads estimated"
    )
    assert "Traceback" not in big.stderr
    assert time.monotonic() - t0 < 60  # stopped before meshing (meshing would take hours)


# -- CAD files ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def box_step(tmp_path_factory):
    """A 10 x 6 x 4 box with a through hole of diameter 2: six planar faces, one cylinder.

    Made with CadQuery, or with build123d where there is no CadQuery (build123d 0.13 on
    OCP 8), so the CLI's CAD path is tested on both kernels.
    """
    path = tmp_path_factory.mktemp("cad") / "box.step"
    try:
        import cadquery as cq
    except ImportError:
        bd = pytest.importorskip("build123d")
        bd.export_step(bd.Box(10, 6, 4) - bd.Cylinder(1, 4), str(path))
    else:
        cq.exporters.export(cq.Workplane().box(10, 6, 4).faces(">Z").workplane().hole(2), str(path))
    return path


def test_mesh_step_file(box_step, tmp_path, capsys):
    ocp = pytest.importorskip("cadquad.adapters.ocp")
    if not hasattr(ocp, "mesh_shape"):
        pytest.skip("cadquad.adapters.ocp.mesh_shape is not there yet")
    out = tmp_path / "box.inp"
    argv = ["mesh", str(box_step), "--size", "1", "-o", str(out), "--report", "--planar-only"]
    assert main(argv) == 0
    types, n_el, text = read_inp_counts(out)
    assert types == {"S4"}  # several faces in 3-D: shells
    assert {f"ELSET=FACE{k}" for k in range(1, 7)} <= {
        line.split(", ")[-1] for line in text.splitlines() if line.startswith("*ELEMENT")
    }
    captured = capsys.readouterr()
    assert "total" in captured.out and "skipped" in captured.out  # the cylinder
    assert f"{n_el} quads" in captured.err and "(1 skipped)" in captured.err
    # the library's warning about the skipped face comes as one line, not a warning dump
    assert "UserWarning" not in captured.err


def test_info_step_file(box_step, capsys):
    ocp = pytest.importorskip("cadquad.adapters.ocp")
    if not hasattr(ocp, "describe"):
        pytest.skip(
            "cadquad.adapters.ocp.describe(path_or_shape) -> list of dict(id, surface, "
            "planar, area, n_edges) is missing; `cadquad info` needs it for CAD files"
        )
    assert main(["info", str(box_step), "--size", "1"]) == 0
    out = capsys.readouterr().out
    assert "7 face(s), 6 planar" in out
    # planar area: 2 (10 x 6) - hole on top and bottom + 2 (10 x 4) + 2 (6 x 4)
    area = 2 * 60 - 2 * np.pi + 80 + 48
    assert f"planar area {area:.6g}" in out
    # the bore is meshed too (unrolled), and counted
    assert "7 to mesh" in out and "strip" in out


@pytest.mark.parametrize("workers", [None, 2])
def test_progress_bar_ticks_once_per_cad_face(box_step, tmp_path, monkeypatch, workers):
    ocp = pytest.importorskip("cadquad.adapters.ocp")
    if not hasattr(ocp, "mesh_shape"):
        pytest.skip("cadquad.adapters.ocp.mesh_shape is not there yet")
    import cadquad._cli as cli

    bars = []

    def fake_bar(enabled, unit):
        bars.append(FakeBar() if enabled else None)
        return bars[-1]

    monkeypatch.setattr(cli, "_progress_bar", fake_bar)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    argv = ["mesh", str(box_step), "--size", "1", "-o", str(tmp_path / "b.vtu")]
    assert main(argv + (["--workers", str(workers)] if workers else [])) == 0
    assert bars[0] is not None and bars[0].n == 7  # six planar faces and the bore
    assert bars[0].total == 7


def test_cad_progress_lines_and_estimate(box_step, tmp_path, capsys, monkeypatch):
    pytest.importorskip("cadquad.adapters.ocp")
    monkeypatch.setattr(cli, "PROGRESS_EVERY", 0.0)
    assert main(["mesh", str(box_step), "--size", "1", "-o", str(tmp_path / "b.vtu")]) == 0
    err = capsys.readouterr().err
    assert err.splitlines()[0] == (
        "cadquad: box.step: 7 faces, 10 x 6 x 4; about 267 quads at size 1"
    )
    lines = progress_lines(err)
    assert {(d, t) for d, t, _ in lines} >= {(k, 7) for k in range(8)}
    assert {u for *_, u in lines} == {"faces"}


def test_console_script(plate_json, tmp_path):
    import shutil

    exe = shutil.which("cadquad")
    if exe is None:
        pytest.skip("the cadquad console script is not installed (pip install -e .)")
    res = subprocess.run([exe, "--version"], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.startswith("cadquad ")
    res = subprocess.run(
        [exe, "mesh", str(plate_json), "--size", "0.5", "-o", str(tmp_path / "p.msh")],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "p.msh").read_text().startswith("$MeshFormat\n4.1 0 8\n")


def test_mesh_order_2_writes_cps8(plate_json, tmp_path):
    out = tmp_path / "p.inp"
    assert (
        main(["mesh", str(plate_json), "--size", "0.25", "--order", "2", "-o", str(out), "-q"]) == 0
    )
    text = out.read_text()
    assert "TYPE=CPS8," in text
    rows = [ln for ln in text.splitlines() if ln[:1].isdigit() and ln.count(",") == 8]
    assert rows
