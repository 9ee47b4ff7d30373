"""Culled z-buffer rendering, and the build / render / bench commands."""

from __future__ import annotations

import functools
import json
import os

import numpy as np
import pytest

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

from vizlf.geometry import mesh as M  # noqa: E402
from vizlf import visibility as V  # noqa: E402
from vizlf.geometry.camera import Camera  # noqa: E402
from vizlf.geometry.cellgrid import SceneCells  # noqa: E402
from vizlf.cli import main  # noqa: E402
from vizlf.geometry.raycast import RayCaster  # noqa: E402

CAMERA = Camera.create((0.5, 0.8, 6.0), (0.3, 0.0, -0.5), (0, 1, 0), 35.0, (96, 80))


@functools.cache
def scene():
    s = M.sphere(radius=1.0, resolution=20)
    meshes = [s, M.transform(M.box(size=1.2), translate=(1.3, 0.2, -1.6))]
    return meshes, SceneCells(meshes, [(4, 4, 4), (3, 3, 3)]), RayCaster(meshes)


@pytest.fixture(scope="module")
def renderer():
    from vizlf.viz.culling import CulledRenderer
    meshes, cells, _ = scene()
    with CulledRenderer(meshes, cells, CAMERA.size, background=(0, 0, 0)) as r:
        yield r


def test_triangles_of_marked_cells_match_the_cell_lists(renderer):
    meshes, cells, _ = scene()
    rng = np.random.default_rng(1)
    for _ in range(5):
        marks = rng.random(cells.n_cells) < 0.3
        got = renderer.triangles_of(marks)
        expect = cells.triangles_of_cells(np.flatnonzero(marks))
        assert all(np.array_equal(g, e) for g, e in zip(got, expect))


def test_culled_renderer_draws_exactly_the_marked_triangles_once(renderer):
    meshes, cells, _ = scene()
    marks = np.zeros(cells.n_cells, bool)
    marks[np.flatnonzero(cells.nonempty_mask)[::3]] = True
    fr = renderer.frame(CAMERA, marks)
    drawn = renderer.drawn_faces()
    expect = cells.triangles_of_cells(np.flatnonzero(marks))
    assert fr.triangles == sum(len(e) for e in expect) > 0
    for k, (d, e) in enumerate(zip(drawn, expect)):
        assert renderer.polydata[k].GetPolys().GetNumberOfCells() == len(e)
        assert np.array_equal(d, np.asarray(meshes[k].faces, np.int64)[e])
        assert len(np.unique(d, axis=0)) == len(d)  # each triangle sent once
    # Triangles shared by marked cells: the lists overlap, the drawing does not.
    listed = sum(int(np.diff(g.offsets)[np.flatnonzero(
        marks[cells.base[k]:cells.base[k + 1]])].sum()) for k, g in enumerate(cells.grids))
    assert listed > fr.triangles


def test_all_cells_marked_renders_the_brute_force_image(renderer):
    _, cells, _ = scene()
    brute = renderer.frame(CAMERA)
    culled = renderer.frame(CAMERA, np.ones(cells.n_cells, bool))
    assert culled.triangles == brute.triangles == renderer.n_triangles
    assert np.array_equal(culled.image, brute.image)
    none = renderer.frame(CAMERA, np.zeros(cells.n_cells, bool))
    assert none.triangles == 0 and not none.image.any()  # black background only


def test_render_matches_the_item_buffer_silhouette(renderer):
    _, cells, caster = scene()
    img = renderer.frame(CAMERA).image
    ib = V.item_buffer(caster, cells, CAMERA)
    drawn = img.any(axis=-1)
    assert drawn.shape == ib.cell.shape
    # Pixel-centre sampling on both sides: only edge pixels may disagree.
    assert np.count_nonzero(drawn != (ib.cell >= 0)) <= 0.01 * drawn.size


def test_side_view_shows_the_frustum_and_only_the_sent_triangles(renderer):
    _, cells, _ = scene()
    marks = np.zeros(cells.n_cells, bool)
    renderer.frame(CAMERA, marks)
    empty = renderer.side_view(CAMERA)
    red = (empty[..., 0] > 200) & (empty[..., 1] < 60) & (empty[..., 2] < 60)
    # With nothing marked only the frustum is drawn.
    assert red.any() and not (empty.any(axis=-1) & ~red).any()
    renderer.frame(CAMERA, cells.nonempty_mask)
    full = renderer.side_view(CAMERA)
    assert (full.any(axis=-1) & ~red).sum() > 50


# --- commands ----------------------------------------------------------------

SCENE_TOML = """
name = "tiny"
[[objects]]
name = "ball"
generator = "sphere"
params = {{ radius = 1.0, resolution = 16 }}
grid = [4, 4, 4]
[[objects]]
name = "block"
generator = "box"
params = {{ size = 1.0 }}
translate = [1.2, 0.0, -1.5]
grid = [3, 3, 3]
[[parameterizations]]
name = "front"
facing = [0.0, 0.0, 1.0]
uv = {{ resolution = [4, 4], distance = 12.0, scale = 8.0 }}
st = {{ resolution = [8, 8] }}
[[lights]]
name = "key"
kind = "point"
position = [3.0, 4.0, 5.0]
[camera_path]
size = [64, 48]
view_angle = 30.0
frames = 4
orbit = {{ radius = 6.0, elevation = [0.0, 10.0], azimuth = [-10.0, 10.0] }}
[fields.visibility]
nmax = {nmax}
supersampling = [2, 2]
filters = ["none", "uvst"]
ratio = 2
memory_limit_mib = {limit}
"""


@pytest.fixture
def tiny(tmp_path, monkeypatch):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "tiny.toml"
    path.write_text(SCENE_TOML.format(nmax=2, limit=64))
    return path


def test_build_command_builds_then_reuses(tiny, tmp_path, capsys):
    out = tmp_path / "f.zarr"
    assert main(["build", str(tiny), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "built in" in text and "rays/s" in text and "compression" in text
    assert main(["build", str(tiny), "--out", str(out)]) == 0
    assert "reused" in capsys.readouterr().out
    assert main(["build", str(tiny), "--out", str(out), "--rebuild"]) == 0
    assert "built in" in capsys.readouterr().out


def test_build_command_refuses_above_the_memory_limit(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "big.toml"
    path.write_text(SCENE_TOML.format(nmax=2, limit=0.001))
    assert main(["build", str(path), "--out", str(tmp_path / "x.zarr")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vizlf: error: visibility build needs about") and "limit" in err


@pytest.mark.parametrize("mode", ["full", "culled", "trace"])
def test_render_command_modes(tiny, tmp_path, mode):
    from PIL import Image
    out, stats = tmp_path / f"{mode}.png", tmp_path / f"{mode}.json"
    side, holes = tmp_path / "side.png", tmp_path / "holes.png"
    args = ["render", str(tiny), "--mode", mode, "--frame", "1", "--out", str(out),
            "--json", str(stats), "--side-out", str(side), "--holes-out", str(holes)]
    assert main(args) == 0
    img = np.asarray(Image.open(out))
    assert img.shape[:2] == (48, 64) and img.any()
    data = json.loads(stats.read_text())
    assert data["mode"] == mode and data["triangles"] > 0
    assert 0.0 <= data["holes_pct"] <= 100.0
    if mode == "full":
        assert data["holes_pct"] == 0.0 and data["missed_cells"] == 0
    assert np.asarray(Image.open(side)).any() and np.asarray(Image.open(holes)).any()


def test_render_holes_by_cause_and_the_complete_variant(tiny, tmp_path):
    from PIL import Image

    from vizlf.cli.cmd_render import CAUSE_COLOURS
    stats, holes = tmp_path / "s.json", tmp_path / "h.png"
    base = ["render", str(tiny), "--mode", "culled", "--frame", "1", "--nmax", "1",
            "--out", str(tmp_path / "o.png"), "--json", str(stats), "--holes-out", str(holes)]
    assert main(base) == 0
    thesis = json.loads(stats.read_text())
    split = [thesis[f"holes_{c}_pct"] for c in CAUSE_COLOURS]
    assert thesis["variant"] == "thesis" and thesis["holes_pct"] > 0
    assert abs(sum(split) - thesis["holes_pct"]) < 1e-9
    assert thesis["pixel_holes_pct"] <= thesis["holes_pct"]
    img = np.asarray(Image.open(holes))[:48]
    # Every pixel hole is painted in its cause's colour.
    painted = {tuple(c) for c in img.reshape(-1, 3)} & set(CAUSE_COLOURS.values())
    assert painted and thesis["pixel_holes_pct"] > 0
    uncapped = base[:6] + base[8:]  # without --nmax 1
    assert main(uncapped + ["--variant", "complete", "--set", "parameterizations=auto",
                            "--set", "fields.visibility.memory_limit_mib=1024"]) == 0
    complete = json.loads(stats.read_text())
    assert complete["variant"] == "complete" and complete["nmax"] is None
    assert complete["pixel_holes_pct"] < thesis["pixel_holes_pct"]
    assert complete["holes_outside_pct"] == 0.0


def test_render_command_camera_file_and_errors(tiny, tmp_path, capsys):
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"position": [0, 0, 6], "focal_point": [0, 0, 0],
                               "view_up": [0, 1, 0], "view_angle": 30}))
    out = tmp_path / "c.png"
    assert main(["render", str(tiny), "--mode", "culled", "--camera", str(cam),
                 "--size", "40x30", "--out", str(out)]) == 0
    from PIL import Image
    assert np.asarray(Image.open(out)).shape[:2] == (30, 40)
    assert main(["render", str(tiny), "--frame", "9", "--out", str(out)]) == 2
    assert "--frame: expected 0 .. 3, got 9" in capsys.readouterr().err
    assert main(["render", str(tiny), "--camera", str(tmp_path / "nope.json"),
                 "--out", str(out)]) == 2
    assert "camera file not found" in capsys.readouterr().err


def test_bench_command_json_schema(tiny, tmp_path, capsys):
    js, png = tmp_path / "b.json", tmp_path / "b.png"
    assert main(["bench", "visibility", str(tiny), "--frames", "2", "--nmax", "1,2",
                 "--trace-ratios", "1,4", "--json", str(js), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "% time" in text and "brute" in text
    data = json.loads(js.read_text())
    for key in ("scene", "triangles", "cells_nonempty", "frames", "rows"):
        assert key in data
    assert data["frames"] == 2 and data["scene"] == "tiny"
    methods = [(r["method"], r["filter"], r["nmax"], r["ratio"]) for r in data["rows"]]
    assert methods == [("brute", None, None, None),
                       ("field", "none", 1, 2), ("field", "uvst", 1, 2),
                       ("field", "none", 2, 2), ("field", "uvst", 2, 2),
                       ("trace", None, None, 1), ("trace", None, None, 4)]
    keys = {"method", "filter", "ratio", "nmax", "temporal", "cells", "cells_pct",
            "triangles", "missed_cells", "holes_pct", "ms_lookup", "ms_render", "ms_total",
            "time_pct"}
    for r in data["rows"]:
        assert keys <= set(r)
        assert np.isfinite([r[k] for k in keys if isinstance(r[k], float)]).all()
    brute, exact = data["rows"][0], data["rows"][5]
    assert brute["time_pct"] == 100.0 and brute["cells_pct"] == 100.0
    assert exact["holes_pct"] == 0.0 and exact["missed_cells"] == 0.0
    assert png.stat().st_size > 1000


def test_bench_variants_side_by_side_with_the_new_keys(tiny, tmp_path, capsys):
    js = tmp_path / "v.json"
    assert main(["bench", "visibility", str(tiny), "--frames", "2", "--nmax", "1",
                 "--filters", "none,uvst", "--trace-ratios", "1,3",
                 "--variants", "thesis,complete", "--explain", "--json", str(js),
                 "--set", "fields.visibility.memory_limit_mib=1024",
                 "--profile-build", "32"]) == 0
    text = capsys.readouterr().out
    assert "hole pixels by cause" in text and "complete field:" in text
    data = json.loads(js.read_text())
    rows = [(r["method"], r["variant"], r["filter"], r["nmax"]) for r in data["rows"]]
    assert rows == [("brute", None, None, None),
                    ("field", "thesis", "none", 1), ("field", "thesis", "uvst", 1),
                    ("field", "complete", "none", None), ("field", "complete", "uvst", None),
                    ("trace", None, None, None), ("trace", None, None, None)]
    new = {"variant", "pixel_holes_pct", "outside_pct", "fallback_pct", "lines_per_sample"}
    for r in data["rows"]:
        assert new <= set(r)
        # Pixel holes are cell holes whose triangle is not drawn: never more.
        assert r["pixel_holes_pct"] <= r["holes_pct"] + 1e-9
    thesis, complete = data["rows"][1], data["rows"][4]
    assert thesis["lines_per_sample"] == 16 and complete["lines_per_sample"] > 16  # 2x2 x 2x2
    # Fitted slabs cover every line from the path's cameras through the
    # bounding box: no object pixel is outside, no ray is left to the fallback.
    assert complete["outside_pct"] == 0.0 and complete["fallback_pct"] == 0.0
    assert complete["pixel_holes_pct"] <= thesis["pixel_holes_pct"]
    for r in data["rows"][1:]:
        split = r["causes"]["cells"]
        assert abs(sum(split.values()) - r["holes_pct"]) < 1e-6
    assert data["rows"][5]["causes"]["cells"]["resampling"] == 0.0  # tracing at 1:1
    f = data["fields"]["complete"]
    assert f["variant"] == "complete" and f["new_cells_per_round"][0] > 0
    assert f["entries"] > 0 and f["fixed_layout_bytes"] > 0
    assert data["field"] == data["fields"]["thesis"]
    prof = data["build_profile"]
    assert prof["samples"] == 32 and prof["lines"] == 32 * 16 and "build profile" in text
    stages = ("lines", "cast (wrapper)", "cells of hits", "ranking")
    assert abs(sum(prof["seconds"][k] for k in stages) - prof["seconds"]["build total"]) < 1e-9
    assert prof["overhead"] > prof["cast_overhead"] > 0


def test_bench_rejects_unknown_variants(tiny, capsys):
    assert main(["bench", "visibility", str(tiny), "--variants", "thesis,best"]) == 2
    assert "expected distinct variants among thesis, complete" in capsys.readouterr().err
    assert main(["bench", "visibility", str(tiny), "--fit-samples", "4"]) == 2
    assert "--fit-samples: expected two numbers ST,UV, got 4" in capsys.readouterr().err
    assert main(["bench", "visibility", str(tiny), "--frames", "1", "--profile-build", "0"]) == 2
    assert "--profile-build: expected a positive number, got 0" in capsys.readouterr().err


def test_bench_command_needs_qualifying_frames(tiny, capsys):
    # Looking from far to the side, the st rectangle is never inside uv.
    args = ["bench", "visibility", str(tiny), "--set", "camera_path.orbit.azimuth=[80, 85]"]
    assert main(args) == 2
    assert "use --all-frames" in capsys.readouterr().err
    assert main(args + ["--all-frames", "--frames", "1"]) == 0


@pytest.mark.parametrize("flag, match", [
    (["--temporal", "0"], "--temporal: expected a positive number of frames, got 0"),
    (["--repeats", "0"], "--repeats: expected a positive number, got 0"),
    (["--frames", "0"], "--frames: expected a positive number, got 0"),
])
def test_bench_command_rejects_bad_counts(tiny, capsys, flag, match):
    assert main(["bench", "visibility", str(tiny)] + flag) == 2
    assert match in capsys.readouterr().err


def test_bench_temporal_keeps_more_cells(tiny, tmp_path):
    rows = {}
    for n in (1, 3):
        js = tmp_path / f"t{n}.json"
        assert main(["bench", "visibility", str(tiny), "--temporal", str(n), "--repeats",
                     "2", "--filters", "none", "--json", str(js)]) == 0
        rows[n] = json.loads(js.read_text())["rows"]
    for a, b in zip(rows[1][1:], rows[3][1:]):
        assert b["temporal"] == 3
        # The union of the last 3 frames holds each frame's own cells.
        assert all(x <= y for x, y in zip(a["per_frame"]["cells"], b["per_frame"]["cells"]))
        assert b["holes_pct"] <= a["holes_pct"]


def test_render_command_bad_camera_files(tiny, tmp_path, capsys):
    out = tmp_path / "c.png"
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["render", str(tiny), "--camera", str(bad), "--out", str(out)]) == 2
    assert "not a JSON camera file" in capsys.readouterr().err
    bad.write_text("[1, 2]")
    assert main(["render", str(tiny), "--camera", str(bad), "--out", str(out)]) == 2
    assert "expected a JSON object" in capsys.readouterr().err


def test_render_side_view_needs_a_geometry_mode(tiny, tmp_path, capsys, monkeypatch):
    from vizlf.cli import cmd_render

    def flat(job):
        return cmd_render.RenderOutput(np.zeros((48, 64, 3), np.uint8), {})
    # Modes are looked up at parse time: register the stand-in before main().
    monkeypatch.setitem(cmd_render.MODES, "flat", flat)
    out = tmp_path / "f.png"
    assert main(["render", str(tiny), "--mode", "flat", "--out", str(out)]) == 0
    assert main(["render", str(tiny), "--mode", "flat", "--out", str(out),
                 "--side-out", str(tmp_path / "s.png")]) == 2
    assert "only for geometry modes, not flat" in capsys.readouterr().err
