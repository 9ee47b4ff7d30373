"""Every render mode, from the bundled camera paths and from hard cameras
(on each plane, behind the uv plane, grazing the st plane), produces finite
images.

Bundled scenes are reduced with overrides (small meshes, 2x2 uv x 6x6 st,
16x12 images, 3 frames) so the sweep runs in seconds.  Modes: visibility
marks with each filter at 1:1 and 1:4, visibility tracing, the exact item
buffer, the z-buffer renders (full, culled, trace) and, for the light field,
A0 and every relighting method with filters ``none`` and ``uvst``, plus
the Embree reference; then each mode of ``vizlf render`` through the CLI.
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from vizlf import visibility as V
from vizlf.geometry.camera import Camera
from vizlf.scenes import bundled_scenes, scene_file
from vizlf.lightfield import build_lightfield, plan_from_scene
from vizlf.vocabulary import METHODS
from vizlf.geometry.raycast import RayCaster
from vizlf.relighting import Illumination, reference_render, relight
from vizlf.scene import load_scene

from tests._support import assert_one_line_error, finite, run_cli

SCENES = bundled_scenes()
COMMON = {"parameterizations[0].uv.resolution": [2, 2],
          "parameterizations[0].st.resolution": [6, 6],
          "camera_path.size": [16, 12], "camera_path.frames": 3,
          "fields.visibility.supersampling": [1, 1],
          "fields.lightfield.prefilter": 1}
SHRINK = {
    "turtles": {f"objects[{i}].decimate": 300 for i in range(6)},
    "bunny-hd": {"objects[0].decimate": 300, "objects[0].subdivide": 0},
    "turtles-hd": {**{f"objects[{i}].decimate": 100 for i in range(9)},
                   **{f"objects[{i}].subdivide": 0 for i in range(9)}},
    "city": {"objects[0].params.blocks": [3, 3]},
    "knot": {"objects[0].params.resolution": [48, 8]},
    "sphere": {"objects[0].params.resolution": 12},
    "default": {"objects[0].params.resolution": [48, 8]},
}


@functools.cache
def reduced(name):
    path = scene_file(name)
    overrides = dict(COMMON)
    overrides.update(SHRINK.get(name, {}))
    scene = load_scene(path, overrides)
    caster = RayCaster(scene.meshes, threads=2)
    cells = scene.build_cells()
    (field,) = V.build_visibility(caster, cells, scene.parameterizations[:1], nmax=2,
                                  sub_uv=1, sub_st=1)
    plan = plan_from_scene(scene, list(METHODS))
    lf = build_lightfield(plan, scene.meshes, caster=caster)
    return scene, caster, cells, field, lf


def hard_cameras(scene):
    tp = scene.parameterizations[0]
    st_c, uv_c, n = tp.st.centre, tp.uv.centre, tp.st.normal
    size = (16, 12)
    side = tp.st.axis_a * tp.st.width
    return {
        "on-st": Camera.create(st_c + 0.1 * side, st_c - n, tp.st.axis_b, size=size),
        "on-uv": Camera.create(uv_c, st_c, tp.st.axis_b, size=size),
        "behind-uv": Camera.create(uv_c + 0.2 * (uv_c - st_c), st_c, tp.st.axis_b,
                                   size=size),
        "grazing-st": Camera.create(st_c - 2 * side + 1e-9 * n, st_c + 1e-9 * n,
                                    tp.st.axis_b, size=size),
    }


def all_cameras(name):
    scene = reduced(name)[0]
    cams = {f"path{k}": c for k, c in enumerate(scene.cameras())}
    cams.update(hard_cameras(scene))
    return cams


CAMERA_NAMES = ["path0", "path1", "path2", "on-st", "on-uv", "behind-uv", "grazing-st"]


@pytest.mark.parametrize("name", SCENES)
@pytest.mark.parametrize("cam", CAMERA_NAMES)
def test_visibility_modes(name, cam):
    scene, caster, cells, field, _ = reduced(name)
    camera = all_cameras(name)[cam]
    for filt in V.FILTERS:
        for ratio in (1, 4):
            fm = V.mark_field([field], camera, cells.n_cells, ratio=ratio, filter=filt)
            assert fm.covered <= fm.rays
            assert not (fm.marks & ~cells.nonempty_mask).any()
    tm = V.trace_marks(caster, cells, camera, ratio=4)
    assert not (tm.marks & ~cells.nonempty_mask).any()
    ib = V.item_buffer(caster, cells, camera)
    assert ib.cell.shape == (12, 16)


@pytest.mark.parametrize("name", SCENES)
@pytest.mark.parametrize("cam", CAMERA_NAMES)
def test_light_field_modes(name, cam):
    scene, caster, _, _, lf = reduced(name)
    camera = all_cameras(name)[cam]
    illum = Illumination.from_scene(scene)
    lights = scene.new_lights() or scene.capture_lights()
    for method in METHODS:
        for filt in ("none", "uvst"):
            res = relight(method, lf, camera, lights, illum, filter=filt)
            assert res.image.shape == (12, 16, 3)
            assert finite(res.image)
            for extra in (res.point, res.normal):
                assert extra is None or finite(extra)
    ref = reference_render(caster, camera, illum, lights)
    assert finite(ref.image, ref.point, ref.normal)


@pytest.fixture(scope="module")
def renderers():
    from vizlf.viz.culling import CulledRenderer

    made = {}
    yield lambda name: made.setdefault(
        name, CulledRenderer(reduced(name)[0].meshes, reduced(name)[2], (16, 12)))
    for r in made.values():
        r.close()


@pytest.mark.parametrize("name", SCENES)
def test_zbuffer_modes(name, renderers):
    scene, caster, cells, field, _ = reduced(name)
    r = renderers(name)
    for cam, camera in all_cameras(name).items():
        full = r.frame(camera, None)
        culled = r.frame(camera, V.mark_field([field], camera, cells.n_cells,
                                              filter="uvst").marks)
        traced = r.frame(camera, V.trace_marks(caster, cells, camera, ratio=2).marks)
        for fr in (full, culled, traced):
            assert fr.image.shape == (12, 16, 3) and fr.image.dtype == np.uint8
        assert culled.triangles <= full.triangles and traced.triangles <= full.triangles


@pytest.mark.parametrize("mode", ["full", "culled", "trace", "lightfield", "relight"])
@pytest.mark.parametrize("cam", ["on-st", "grazing-st", "behind-uv"])
def test_cli_render_modes_from_hard_cameras(tmp_path, mode, cam):
    from PIL import Image

    from vizlf.cli import main
    from vizlf.cli.cmd_render import MODES

    assert mode in MODES
    camera = hard_cameras(reduced("default")[0])[cam]
    cam_file = tmp_path / "cam.json"
    cam_file.write_text(json.dumps(camera.to_dict()))
    out = tmp_path / "out.png"
    args = ["render", "default", "--mode", mode, "--camera", str(cam_file),
            "--out", str(out), "--json", str(tmp_path / "stats.json")]
    for k, v in {**COMMON, **SHRINK["default"]}.items():
        args += ["--set", f"{k}={json.dumps(v)}"]
    geometry = mode in ("full", "culled", "trace")
    if geometry:
        args += ["--side-out", str(tmp_path / "side.png"),
                 "--holes-out", str(tmp_path / "holes.png")]
    assert main(args) == 0
    for name in ("out.png",) + (("side.png", "holes.png") if geometry else ()):
        img = np.asarray(Image.open(tmp_path / name))
        # The hole map has its legend strip below the image.
        assert img.shape[:2] == ((12 + 74) if name == "holes.png" else 12, 16)
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["mode"] == mode


@pytest.mark.parametrize("extra, fragment", [
    (["--frame", "99"], "--frame: expected 0 .. 2, got 99"),
    (["--size", "0x3"], "--size: size: expected WIDTHxHEIGHT with positive integers"),
    (["--mode", "relight", "--method", "A9"], "--method: expected one of A0, A1.1, "),
    (["--mode", "relight", "--channel", "nope"], "--channel: expected one of radiance, "),
    (["--camera", "same"], "focal_point: must differ from the position"),
    (["--camera", "nan"], "position: expected finite numbers"),
    (["--camera", "text"], "position: expected 3 numbers"),
    (["--camera", "notjson"], "not a JSON camera file"),
    (["--camera", "missing"], "camera file not found"),
])
def test_cli_render_bad_arguments_are_one_line_errors(small_scene_path, tmp_path, capsys,
                                                      extra, fragment):
    from vizlf.cli import main

    cams = {"same": '{"position": [0, 0, 1], "focal_point": [0, 0, 1]}',
            "nan": '{"position": [0, 0, NaN], "focal_point": [0, 0, 0]}',
            "text": '{"position": "abc", "focal_point": [0, 0, 0]}',
            "notjson": "{position: 1"}
    if extra[0] == "--camera":
        path = tmp_path / f"{extra[1]}.json"
        if extra[1] in cams:
            path.write_text(cams[extra[1]])
        extra = ["--camera", str(path)]
    args = ["render", str(small_scene_path), "--out", str(tmp_path / "o.png")]
    if "--mode" not in extra:
        args += ["--mode", "full"]
    if "--size" not in extra:
        args += ["--size", "8x8"]
    assert main(args + extra) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert fragment in err[-1], err
    if extra[0] != "--size":
        # argparse's own usage errors print the usage line first.
        assert len(err) == 1 and err[0].startswith("vizlf: error: "), err
    assert "Traceback" not in "\n".join(err)
    assert not (tmp_path / "o.png").exists()


def scaled_small_scene(path, s):
    """SMALL_SCENE with every length times ``s`` (lights unattenuated, so
    that the images do not depend on the scale)."""
    over = {"objects[0].scale": s, "objects[0].translate": [0.3 * s, 0.0, 0.5 * s],
            "objects[1].scale": s, "objects[1].translate": [-0.4 * s, 0.0, -0.4 * s],
            "parameterizations[0].uv.distance": 8.0 * s,
            "camera_path.orbit.radius": 5.0 * s,
            "lights[0].position": [3.0 * s, 4.0 * s, 5.0 * s],
            "lights[1].position": [-3.0 * s, 1.0 * s, 4.0 * s],
            "lights[1].attenuation": [1.0, 0.0, 0.0]}
    return load_scene(path, over)


def test_scaled_scenes_render_the_same(small_scene_path):
    """Scenes scaled by 1e-4 and 1e4 against scale 1: the same cells are
    marked and traced, and the relit images agree (float64 reference: the
    unscaled scene)."""
    out = {}
    for s in (1e-4, 1.0, 1e4):
        scene = scaled_small_scene(small_scene_path, s)
        caster, cells = RayCaster(scene.meshes, threads=2), scene.build_cells()
        (field,) = V.build_visibility(caster, cells, scene.parameterizations, nmax=2,
                                      sub_uv=1, sub_st=1)
        lf = build_lightfield(plan_from_scene(scene, list(METHODS)), scene.meshes,
                              caster=caster)
        illum = Illumination.from_scene(scene)
        res = {}
        for k, cam in enumerate(scene.cameras()):
            res[("marks", k)] = V.mark_field([field], cam, cells.n_cells,
                                             filter="uvst").marks
            res[("trace", k)] = V.trace_marks(caster, cells, cam, ratio=1).marks
            for method in METHODS:
                r = relight(method, lf, cam, scene.new_lights(), illum, filter="uvst")
                assert finite(r.image)
                res[(method, k)] = r.image
        out[s] = res
    for s in (1e-4, 1e4):
        for key, ref in out[1.0].items():
            got = out[s][key]
            if key[0] in ("marks", "trace"):
                # Rounding may move a hit across a cell face: a cell or two.
                assert np.sum(got != ref) <= 2, key
            else:
                differs = np.any(np.abs(got - ref) > 1e-3, axis=-1)
                assert differs.mean() <= 0.02, (s, key)


# Bugs cli-1 .. cli-4 (fixed): options that were silently accepted, and an
# image size that aborted the process in VTK (kept in a child process).
@pytest.mark.parametrize("extra, fragment", [
    (["--mode", "culled", "--ratio", "0"], "ratio"),
    (["--mode", "culled", "--nmax", "0"], "nmax"),
    (["--mode", "relight", "--n-lights", "-1"], "n-lights"),
    (["--mode", "relight", "--depth-threshold", "nan"], "depth-threshold"),
])
def test_bad_render_options_are_refused(small_scene_path, tmp_path, extra, fragment):
    proc = run_cli(["render", small_scene_path, "--size", "8x8",
                    "--out", tmp_path / "o.png", *extra])
    assert_one_line_error(proc, fragment)


def test_huge_image_is_refused_not_a_crash(small_scene_path, tmp_path):
    proc = run_cli(["render", small_scene_path, "--mode", "full", "--size",
                    "100000x100000", "--out", tmp_path / "o.png"])
    assert_one_line_error(proc, "100000")
