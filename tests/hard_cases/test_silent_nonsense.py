"""No silent nonsense (issue 13, class 7).

A tiny scene renders what a unit one does; an error measured over no pixel
is undefined (None), never perfect; planes a hair apart, duplicate light
names, ``report --frames 0`` and mesh paths that are not files are refused
with a message that says what is wrong; huge intensities leak no numpy
warning.
"""

from __future__ import annotations

import json
import os
import warnings

import numpy as np
import pytest
from PIL import Image

from vizlf.cli import main

SPHERE = """
name = "s"
background = [0.0, 0.0, 0.0]
[[objects]]
generator = "sphere"
params = {{ radius = {r}, resolution = 10 }}
[[parameterizations]]
facing = [0.0, 0.0, 1.0]
up = [0.0, 1.0, 0.0]
uv = {{ resolution = [3, 3] }}
st = {{ resolution = [6, 6] }}
[[lights]]
kind = "point"
role = "new"
position = [{p3}, {p4}, {p5}]
[camera_path]
size = [32, 32]
frames = 1
"""


# Two planes 1e-9 apart (issue 13: built an empty field silently).
PLANES_SCENE = """
[[objects]]
generator = "sphere"
[[parameterizations]]
name = "p"
uv = { centre = [0, 0, 5], normal = [0, 0, -1], up = [0, 1, 0], width = 4, height = 4, resolution = [3, 3] }
st = { centre = [0, 0, 4.999999999], normal = [0, 0, -1], up = [0, 1, 0], width = 4, height = 4, resolution = [6, 6] }
"""
# Keyframes whose interpolated view_up vanishes at frame 1.
KEYFRAMES_SCENE = """
[[objects]]
generator = "sphere"
[[parameterizations]]
facing = [0, 0, 1]
uv = { resolution = [2, 2] }
st = { resolution = [2, 2] }
[camera_path]
frames = 3
keyframes = [ { position = [0, 0, 5], focal_point = [0, 0, 0], view_up = [0, 1, 0] },
              { position = [0, 0, 5], focal_point = [0, 0, 0], view_up = [0, -1, 0] } ]
"""

def scene_at(tmp_path, scale: float):
    path = tmp_path / f"s{scale:g}.toml"
    path.write_text(SPHERE.format(r=0.5 * scale, p3=3 * scale, p4=4 * scale, p5=5 * scale))
    return path


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, [ln for ln in err.splitlines() if ln.strip()]


def test_a_tiny_scene_renders_as_a_unit_one(capsys, tmp_path):
    """At 1e-12 the default camera used to sit 1000 times too far (a floor
    of 1e-9 on the orbit radius): a black image with psnr 100."""
    images, stats = {}, {}
    for scale in (1.0, 1e-12):
        out, js = tmp_path / f"full{scale:g}.png", tmp_path / f"relight{scale:g}.json"
        assert run(capsys, "render", scene_at(tmp_path, scale), "--out", out)[0] == 0
        images[scale] = np.asarray(Image.open(out))
        code, _, err = run(capsys, "render", scene_at(tmp_path, scale), "--mode", "relight",
                           "--out", tmp_path / "r.png", "--json", js)
        assert code == 0, err
        stats[scale] = json.loads(js.read_text())
    lit = {s: int((im.max(axis=2) > 10).sum()) for s, im in images.items()}
    assert lit[1.0] > 100 and abs(lit[1e-12] - lit[1.0]) <= 0.02 * lit[1.0], lit
    for key in ("object_pixels", "uncovered_pct"):
        assert stats[1e-12][key] == stats[1.0][key]
    # float32 inside Embree: the same answer within 2 % at any scale.
    assert stats[1e-12]["deltaE_mean"] == pytest.approx(stats[1.0]["deltaE_mean"], rel=0.02)


def test_errors_over_no_object_pixel_are_undefined(capsys, tmp_path):
    camera = tmp_path / "away.json"
    camera.write_text('{"position": [0, 0, 5], "focal_point": [0, 0, 10]}')
    js = tmp_path / "stats.json"
    code, _, err = run(capsys, "render", scene_at(tmp_path, 1.0), "--mode", "relight",
                       "--camera", camera, "--size", "16x16", "--out", tmp_path / "r.png",
                       "--json", js)
    assert code == 0
    assert any("no object pixel in this view" in ln and "undefined" in ln for ln in err), err
    stats = json.loads(js.read_text())
    assert stats["object_pixels"] == 0
    assert "psnr" not in stats and "deltaE_mean" not in stats  # not 100 and 0


def test_compare_to_reference_gives_none_for_empty_masks():
    from vizlf.evaluation.frames import compare_to_reference
    from vizlf.relighting.methods import RelightResult

    empty = np.zeros((4, 4), bool)
    img = np.zeros((4, 4, 3))
    normal = np.zeros((4, 4, 3))
    res = RelightResult(img, empty, normal, normal, empty)
    out = compare_to_reference(res, res, 1.0)
    assert out["psnr"] is None and out["deltaE_mean"] is None
    assert out["normal_err_mean"] is None and out["deltaE_mean_band"] is None
    assert all(v is None for v in out["deltaE_by_distance"].values())
    assert out["object_pixels"] == 0


def test_planes_a_hair_apart_are_refused(capsys, tmp_path):
    scene = tmp_path / "planes.toml"
    scene.write_text(PLANES_SCENE)
    code, _, err = run(capsys, "build", scene, "--out", tmp_path / "f.zarr")
    assert code == 2 and len(err) == 1, err
    assert "p: the uv and st planes are 1e-09 apart" in err[0] and "move them apart" in err[0]
    assert not (tmp_path / "f.zarr").exists()


def test_duplicate_light_names_are_refused(capsys, small_scene_path):
    code, _, err = run(capsys, "info", small_scene_path, "--set", 'lights[1].name="key"')
    assert code == 2 and "lights[1].name: two lights are named 'key'" in err[0], err


def test_report_frames_0_is_refused(capsys, small_scene_path, tmp_path):
    code, _, err = run(capsys, "report", small_scene_path, "--frames", "0",
                       "--out", tmp_path / "r")
    assert code == 2 and "--frames: expected a positive integer, got 0" in err[0], err
    assert not (tmp_path / "r").exists()


def test_huge_intensity_leaks_no_numpy_warning(capsys, tmp_path):
    scene = scene_at(tmp_path, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code, _, err = run(capsys, "render", scene, "--mode", "relight", "--size", "16x16",
                           "--set", "lights[0].intensity=1e308", "--out", tmp_path / "r.png")
    assert code == 0, err


@pytest.mark.parametrize("what", ["directory", "fifo"])
def test_a_mesh_path_that_is_not_a_file_says_what_it_is(capsys, tmp_path, what):
    target = tmp_path / "m.obj"
    if what == "directory":
        target.mkdir()
    else:
        os.mkfifo(target)
    scene = tmp_path / "s.toml"
    scene.write_text('[[objects]]\nmesh = "m.obj"\n[[parameterizations]]\nfacing = [0, 0, 1]\n'
                     'uv = { resolution = [2, 2] }\nst = { resolution = [2, 2] }\n')
    code, _, err = run(capsys, "info", scene)
    word = {"directory": "is a directory", "fifo": "is a FIFO"}[what]
    assert code == 2 and f"m.obj: {word}, not a regular file" in err[0], err
    assert "not found" not in err[0]


def test_a_degenerate_interpolated_keyframe_names_file_and_keys(capsys, tmp_path):
    scene = tmp_path / "kf.toml"
    scene.write_text(KEYFRAMES_SCENE)
    code, _, err = run(capsys, "info", scene)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("vizlf: error: kf.toml: camera_path frame 1 (between "
                             "keyframes[0] and keyframes[1]).view_up: expected a non-zero"), err
