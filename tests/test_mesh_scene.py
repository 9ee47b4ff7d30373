"""Opening a bare mesh: the scene built around it, ``vizlf scene``, the
bounding-box defaults of parameterizations and the coverage of object
pixels (vizlf.geometry.coverage)."""

import json
import re
import tomllib

import numpy as np
import pytest

import vizlf.cli as cli
from vizlf.errors import SceneError
from vizlf.geometry import mesh as meshlib
from vizlf.geometry.camera import Camera
from vizlf.geometry.coverage import object_coverage
from vizlf.geometry.raycast import RayCaster
from vizlf.geometry.twoplane import TwoPlane
from vizlf.scene import is_mesh_source, load_scene, mesh_grid, mesh_scene_data, scene_from_data

from tests._support import run_cli


def write_obj(path, mesh) -> None:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def ball_obj(tmp_path_factory):
    """A sphere of radius 1 at (3, 1, -2), as an OBJ file of its own."""
    path = tmp_path_factory.mktemp("meshes") / "ball.obj"
    write_obj(path, meshlib.transform(meshlib.sphere(radius=1.0, resolution=24),
                                      translate=[3.0, 1.0, -2.0]))
    return path


def test_mesh_sources_are_anything_but_toml():
    assert is_mesh_source("sample:bunny") and is_mesh_source("x/bunny.obj")
    assert is_mesh_source("scan.PLY") and not is_mesh_source("a/b.toml")
    assert not is_mesh_source("B.TOML")


def test_a_mesh_file_becomes_a_complete_scene(ball_obj):
    scene = load_scene(ball_obj)
    assert scene.name == "ball" and len(scene.objects) == 1
    assert scene.objects[0].mesh.n_triangles == meshlib.sphere(resolution=24).n_triangles
    assert set(scene.fields) == {"visibility", "lightfield"}
    assert [lt.role for lt in scene.lights] == ["capture", "new"]
    # Lights and cameras are placed around the mesh, wherever it is.
    centre = np.array([3.0, 1.0, -2.0])
    for lt in scene.lights:
        assert np.linalg.norm(lt.position - centre) == pytest.approx(2 * np.sqrt(12), rel=1e-3)
    for cam in scene.cameras():
        assert np.allclose(cam.focal_point, centre, atol=1e-2)
    # The parameterization's defaults cover every object pixel of the path.
    cov = object_coverage(RayCaster(scene.meshes), scene.parameterizations, scene.cameras())
    assert cov.object_pixels > 1000 and cov.outside == 0


@pytest.mark.slow
def test_the_pymeshlab_bunny_sample_is_covered():
    scene = load_scene("sample:bunny")
    assert scene.objects[0].grid == (14, 14, 14)
    cov = object_coverage(RayCaster(scene.meshes), scene.parameterizations, scene.cameras())
    assert cov.object_pixels > 10_000 and cov.outside == 0


def test_the_cell_grid_follows_the_triangle_count():
    assert mesh_grid(38_510) == [12, 12, 12]  # the thesis's turtle: ~22 triangles a cell
    assert mesh_grid(12) == [4, 4, 4] and mesh_grid(10**8) == [16, 16, 16]


def test_overrides_apply_to_a_mesh_scene(ball_obj):
    scene = load_scene(ball_obj, {"parameterizations[0].st.samples": 8,
                                  "objects[0].grid": [5, 5, 5]})
    assert max(scene.parameterizations[0].st.resolution) == 8
    assert scene.objects[0].grid == (5, 5, 5)


def test_missing_mesh_files_are_one_line_errors(tmp_path):
    with pytest.raises(SceneError, match=r"nope\.obj: file not found \(a scene \.toml"):
        load_scene(tmp_path / "nope.obj")
    with pytest.raises(SceneError, match=r": not a regular file"):
        load_scene(tmp_path)
    bad = tmp_path / "bad.obj"
    bad.write_text("this is no mesh\n")
    with pytest.raises(SceneError, match=r"bad\.obj: "):
        load_scene(bad)


def test_uv_distance_defaults_to_the_bounding_box_diagonal(tiny_scene_path):
    raw = tomllib.loads(tiny_scene_path.read_text())
    p = raw["parameterizations"][0]
    p.pop("uv", None)
    p.update({"facing": [0, 0, 1], "uv": {"resolution": [4, 4]}, "st": {"resolution": [4, 4]}})
    for k in ("name",):
        p.setdefault(k, "front")
    raw["parameterizations"] = [{k: v for k, v in p.items() if k in
                                 ("name", "facing", "uv", "st")}]
    scene = scene_from_data(raw, path=tiny_scene_path)
    tp = scene.parameterizations[0]
    diag = np.linalg.norm(scene.bounds[1] - scene.bounds[0])
    assert (tp.uv.centre - tp.st.centre) @ tp.st.normal == pytest.approx(diag)
    assert tp.uv.width == pytest.approx(10.0 * tp.st.width)  # uv.scale's default


# --- coverage -------------------------------------------------------------

def _unit_box_slab(uv_scale=10.0):
    bounds = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    return TwoPlane.facing(bounds, [0, 0, 1], uv_distance=4.0, uv_scale=uv_scale,
                           uv_resolution=(4, 4), st_resolution=(4, 4), margin=0.0)


@pytest.fixture(scope="module")
def box_caster():
    return RayCaster([meshlib.box(size=2.0)])


def test_coverage_head_on_is_complete(box_caster):
    cam = Camera.create([0, 0, 8], [0, 0, 0], [0, 1, 0], 30.0, (64, 64))
    cov = object_coverage(box_caster, [_unit_box_slab()], [cam], ratio=2)
    assert cov.object_pixels > 100 and cov.outside == 0 and cov.share_outside == 0.0
    assert cov.warning(["parameterizations[0]"]) is None


def test_coverage_from_the_side_names_the_missing_slab(box_caster):
    # Looking along -x: the lines are (nearly) parallel to the st plane
    # (z = 1); the few that cross it inside pass far beside the uv rectangle.
    cam = Camera.create([8, 0, 0], [0, 0, 0], [0, 1, 0], 30.0, (64, 64))
    cov = object_coverage(box_caster, [_unit_box_slab()], [cam], ratio=2)
    assert cov.object_pixels > 100 and cov.outside == cov.object_pixels
    assert cov.miss_st + cov.miss_uv == cov.outside and cov.miss_st > 5 * cov.miss_uv
    assert cov.side.tolist() == [1.0, 0.0, 0.0]
    msg = cov.warning(["parameterizations[0]"], "this view")
    assert msg.startswith("100.0% of the object pixels of this view are outside every "
                          "parameterization")
    assert "add a parameterization with facing = [1, 0, 0]" in msg


def test_coverage_with_a_small_uv_rectangle_says_raise_uv_scale(box_caster):
    # An off-axis camera whose lines cross st but pass beside a uv plane
    # barely larger than st.
    cam = Camera.create([6, 0, 8], [0, 0, 0], [0, 1, 0], 20.0, (64, 64))
    cov = object_coverage(box_caster, [_unit_box_slab(uv_scale=1.0)], [cam], ratio=2)
    assert cov.outside > 0 and cov.miss_uv > cov.miss_st
    assert "raise parameterizations[0].uv.scale" in cov.warning(["parameterizations[0]"])


def test_coverage_of_an_empty_view_is_zero_not_nan(box_caster):
    cam = Camera.create([0, 0, 8], [0, 0, 16], [0, 1, 0], 30.0, (16, 16))
    cov = object_coverage(box_caster, [_unit_box_slab()], [cam])
    assert cov.object_pixels == 0 and cov.share_outside == 0.0
    assert cov.side.tolist() == [0.0, 0.0, 0.0]


# --- commands -------------------------------------------------------------

def test_info_on_a_mesh_file(ball_obj, capsys):
    assert cli.main(["info", str(ball_obj)]) == 0
    out, err = capsys.readouterr()
    assert "objects: 1, " in out and "object pixels inside a parameterization: 100.0%" in out
    assert "warning" not in err


def test_info_warns_with_the_share_and_what_to_change(ball_obj, capsys):
    # A fitted slab follows the camera path; one facing +z cannot.
    assert cli.main(["info", str(ball_obj), "--set", "camera_path.orbit.azimuth=[60.0, 90.0]",
                     "--set", "parameterizations[0]={facing = [0, 0, 1], uv = {resolution "
                     "= [4, 4]}, st = {resolution = [8, 8]}}"]) == 0
    err = capsys.readouterr().err
    assert "vizlf: warning: " in err and "% of the object pixels of the camera path are " \
        "outside every parameterization" in err
    assert "add a parameterization with facing = [1, 0, 0]" in err
    assert cli.main(["info", str(ball_obj), "--set",
                     "camera_path.orbit.azimuth=[60.0, 90.0]"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_info_json_to_stdout(ball_obj):
    proc = run_cli(["info", ball_obj, "--json"])
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["scene"] == "ball" and data["coverage"]["outside"] == 0
    assert data["objects"][0]["grid"] == mesh_grid(data["triangles"])
    assert set(data["fields"]) == {"visibility", "lightfield"}
    same = json.loads(run_cli(["info", ball_obj, "--json", "-"]).stdout)
    assert same == data


def test_info_json_to_a_file(ball_obj, tmp_path, capsys):
    out = tmp_path / "info.json"
    assert cli.main(["info", str(ball_obj), "--json", str(out)]) == 0
    assert capsys.readouterr().out == ""
    assert json.loads(out.read_text())["parameterizations"][0]["name"] == "front"


def test_scene_command_writes_an_editable_equivalent_scene(ball_obj, tmp_path):
    out = tmp_path / "sub" / "ball.toml"
    out.parent.mkdir()
    assert cli.main(["scene", str(ball_obj), "--out", str(out), "--set",
                     "camera_path.frames=4"]) == 0
    text = out.read_text()
    assert text.startswith("# The scene vizlf builds around")
    raw = tomllib.loads(text)
    assert raw["objects"][0]["mesh"] == "../../" + ball_obj.parent.name + "/ball.obj"
    written, direct = load_scene(out), load_scene(ball_obj, {"camera_path.frames": 4})
    assert len(written.cameras()) == 4
    for a, b in zip(written.parameterizations, direct.parameterizations):
        assert np.allclose(a.st.corners(), b.st.corners()) and a.shape == b.shape
    assert np.array_equal(written.meshes[0].vertices, direct.meshes[0].vertices)


def test_scene_command_to_stdout_and_its_errors(ball_obj, tmp_path, capsys):
    assert cli.main(["scene", "sample:bunny", "--out", "-"]) == 0
    assert tomllib.loads(capsys.readouterr().out)["objects"][0]["mesh"] == "sample:bunny"
    assert cli.main(["scene", str(tmp_path / "none.obj"), "--out", "x.toml"]) == 2
    assert "none.obj: mesh file not found" in capsys.readouterr().err
    assert cli.main(["scene", str(ball_obj), "--out", str(tmp_path / "x.obj")]) == 2
    assert "x.obj: expected a .toml file name" in capsys.readouterr().err
    assert cli.main(["scene", str(ball_obj), "--out", str(tmp_path / "x.toml"),
                     "--set", "objects[0].grid=[0, 1, 1]"]) == 2
    assert "objects[0].grid: expected 3 positive integers" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()


def test_mesh_scene_data_is_valid_toml_data(ball_obj):
    import tomlkit

    data = mesh_scene_data("ball.obj", meshlib.load_mesh(ball_obj))
    assert tomllib.loads(tomlkit.dumps(data)) == data


def test_the_file_dialog_suffixes_are_all_read_as_meshes():
    from vizlf.scene import MESH_SUFFIXES

    assert ".obj" in MESH_SUFFIXES and ".ply" in MESH_SUFFIXES and ".stl" in MESH_SUFFIXES
    assert all(is_mesh_source(f"x{s}") for s in MESH_SUFFIXES)


FACING_Z = ("parameterizations[0]={facing = [0, 0, 1], uv = {resolution = [4, 4]}, "
            "st = {resolution = [8, 8]}}")


def test_render_and_snapshot_warn_for_their_view(ball_obj, tmp_path, capsys):
    from vizlf.cli import cmd_snapshot

    assert cli.main(["render", str(ball_obj), "--mode", "full", "--frame", "1",
                     "--size", "64x64", "--out", str(tmp_path / "x.png"), "--set",
                     "camera_path.orbit.azimuth=[70.0, 90.0]", "--set", FACING_Z]) == 0
    out, err = capsys.readouterr()
    share = float(re.search(r" outside_pct=([\d.]+)", out).group(1))
    assert share > 50.0
    assert f"vizlf: warning: {share:.1f}% of the object pixels of this view are outside" in err
    scene = load_scene(ball_obj, {"camera_path.orbit.azimuth": [70.0, 90.0],
                                  "parameterizations[0]": tomllib.loads(
                                      "p = " + FACING_Z.split("=", 1)[1])["p"]})
    cmd_snapshot._warn_outside(scene, None, 1)
    assert "% of the object pixels of this view are outside" in capsys.readouterr().err
    cmd_snapshot._warn_outside(load_scene(ball_obj), None, 1)
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_build_on_a_mesh_builds_both_fields_and_reuses_them(ball_obj, capsys):
    for field in ("visibility", "lightfield"):
        assert cli.main(["build", str(ball_obj), "--field", field]) == 0
        assert "built in " in capsys.readouterr().out
        assert cli.main(["build", str(ball_obj), "--field", field]) == 0
        assert "reused" in capsys.readouterr().out


def test_the_path_estimate_stays_within_its_ray_budget():
    from vizlf.geometry.coverage import RAY_BUDGET, path_ratio

    small = [Camera.create([0, 0, 8], [0, 0, 0], [0, 1, 0], 30.0, (96, 80))] * 3
    assert path_ratio(small) == 4
    big = [Camera.create([0, 0, 8], [0, 0, 0], [0, 1, 0], 30.0, (512, 512))] * 60
    r = path_ratio(big)
    assert 60 * (512 // r + 1) ** 2 <= 1.1 * RAY_BUDGET and path_ratio(big, 10**9) == 4
