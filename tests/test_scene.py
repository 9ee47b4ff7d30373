"""Scene files: building, overrides, the hash, and one test per kind of
validation error (message format ``file.toml: key.path: expected ..., got ...``)."""

import math

import numpy as np
import pytest

from vizlf.geometry import mesh as M
from vizlf.errors import SceneError
from vizlf.scenes import bundled_scenes
from vizlf.scene import apply_overrides, kelvin_to_rgb, load_scene, parse_key
from vizlf.geometry.twoplane import TwoPlane

MINIMAL = """
[[objects]]
generator = "box"
params = { size = 1.0 }
grid = [2, 2, 2]

[[parameterizations]]
facing = [0, 0, 1]
uv = { resolution = [4, 4], distance = 10.0 }
st = { resolution = [8, 8] }
"""


def scene_file(tmp_path, text=MINIMAL, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def load_text(tmp_path, text, overrides=None):
    return load_scene(scene_file(tmp_path, text), overrides)


# ---------------------------------------------------------------- building

def test_minimal_scene_defaults(tmp_path):
    s = load_text(tmp_path, MINIMAL)
    assert s.name == "s" and len(s.objects) == 1 and s.objects[0].name == "box"
    assert s.n_triangles == 12 and s.objects[0].grid == (2, 2, 2)
    assert s.cell_grid == "object" and s.lights == () and dict(s.fields) == {}
    assert np.allclose(s.objects[0].material.color, 0.8)
    tp = s.parameterizations[0]
    ref = TwoPlane.facing(s.bounds, [0, 0, 1], uv_distance=10.0, uv_scale=10.0,
                          uv_resolution=(4, 4), st_resolution=(8, 8), margin=0.05)
    assert tp.shape == (4, 4, 8, 8)
    assert np.allclose(tp.st.centre, ref.st.centre) and np.isclose(tp.uv.width, ref.uv.width)
    assert np.allclose(tp.st.centre, [0, 0, 0.5])  # touches the box's +z face


def test_object_transform_and_centre(tmp_path):
    s = load_text(tmp_path, MINIMAL.replace('grid = [2, 2, 2]', '''grid = [2, 2, 2]
translate = [1.0, 2.0, 3.0]
rotate = [0.0, 90.0, 0.0]
scale = 2.0
name = "moved"'''))
    o = s.objects[0]
    assert o.name == "moved"
    assert np.allclose(o.mesh.bounds, [[0, 1, 2], [2, 3, 4]])
    bunny = M.load_mesh("sample:cow")
    s = load_text(tmp_path, MINIMAL.replace('generator = "box"\nparams = { size = 1.0 }',
                                            'mesh = "sample:cow"\ncentre = true'))
    assert np.allclose(s.bounds.mean(axis=0), 0.0)
    assert np.allclose(np.ptp(s.bounds, axis=0), np.ptp(bunny.bounds, axis=0))


def test_mesh_path_is_relative_to_the_scene_file(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    s = load_text(tmp_path, MINIMAL.replace('generator = "box"\nparams = { size = 1.0 }',
                                            'mesh = "meshes/tri.obj"'))
    assert s.objects[0].name == "tri" and s.n_triangles == 1


def test_explicit_rectangles(tmp_path):
    text = MINIMAL.replace('''facing = [0, 0, 1]
uv = { resolution = [4, 4], distance = 10.0 }
st = { resolution = [8, 8] }''', '''name = "explicit"
uv = { centre = [0, 0, 20], normal = [0, 0, 1], up = [0, 1, 0], width = 40, height = 30, resolution = [5, 6] }
st = { centre = [0, 0, 1], normal = [0, 0, 1], up = [0, 1, 0], width = 2, height = 3, resolution = [7, 8] }''')
    tp = load_text(tmp_path, text).parameterizations[0]
    assert tp.name == "explicit" and tp.shape == (5, 6, 7, 8)
    assert np.allclose(tp.uv.centre, [0, 0, 20]) and tp.uv.width == 40 and tp.st.height == 3


def test_materials_lights_and_kelvin(tmp_path):
    text = MINIMAL.replace('grid = [2, 2, 2]', '''grid = [2, 2, 2]
material = { kelvin = 2700, ka = 0.2, kd = 0.5, ks = 0.3, e = 12 }''') + """
ambient = [0.1, 0.2, 0.3]
[[lights]]
kind = "point"
position = [1, 2, 3]
color = [1.0, 0.5, 0.0]
intensity = 2.0
role = "capture"
attenuation = [0.0, 0.0, 1.0]

[[lights]]
kind = "spot"
position = [0, 5, 0]
direction = [0, -2, 0]
kelvin = 10000
cutoff = 20
exponent = 4
ambient = [0.01, 0.01, 0.01]

[[lights]]
kind = "directional"
direction = [0, 0, -3]
"""
    text = text.replace('ambient = [0.1, 0.2, 0.3]\n', '')
    text = 'ambient = [0.1, 0.2, 0.3]\n' + text
    s = load_text(tmp_path, text)
    m = s.objects[0].material
    assert (m.ka, m.kd, m.ks, m.e) == (0.2, 0.5, 0.3, 12.0)
    assert m.color.max() == 1.0 and m.color[0] > m.color[1] > m.color[2]  # warm
    point, spot, sun = s.lights
    assert np.allclose(point.color, [2.0, 1.0, 0.0]) and point.role == "capture"
    assert point.attenuation == (0.0, 0.0, 1.0) and np.array_equal(point.direction, [0, 0, 0])
    assert spot.role == "new" and spot.cutoff == 20 and spot.spot_exponent == 4
    assert np.allclose(spot.direction, [0, -1, 0])
    assert spot.color[2] == 1.0 and spot.color[0] < spot.color[2]  # cool
    assert np.allclose(sun.direction, [0, 0, -1]) and sun.cutoff == 180.0
    assert np.allclose(s.ambient, [0.1, 0.2, 0.3])
    assert [lt.name for lt in s.capture_lights()] == ["light0"]
    assert len(s.new_lights()) == 2


def test_specular_exponent_zero_is_a_constant_highlight(tmp_path):
    # The API and shade() take e = 0 (ks everywhere N.L > 0); scene files did not.
    s = load_text(tmp_path, MINIMAL, {"objects[0].material.e": 0})
    assert s.objects[0].material.e == 0.0


def test_depth_reconstruction_plans_the_depth_channel(tmp_path):
    from vizlf.lightfield import plan_from_scene

    s = load_text(tmp_path, MINIMAL, {"fields.lightfield": {"methods": ["A0"],
                                                            "reconstruction": "depth"}})
    assert s.fields["lightfield"]["reconstruction"] == "depth"
    assert plan_from_scene(s).channels == ("radiance", "depth", "silhouette")
    assert plan_from_scene(s, reconstruction="thesis").channels == ("radiance",)
    # The silhouette distances can be turned off (the render-time estimate).
    off = load_text(tmp_path, MINIMAL, {"fields.lightfield": {
        "methods": ["A0"], "reconstruction": "depth", "silhouette": False}})
    assert plan_from_scene(off).channels == ("radiance", "depth")
    with pytest.raises(SceneError, match=r"fields\.lightfield\.silhouette: expected true or false, got 1"):
        load_text(tmp_path, MINIMAL, {"fields.lightfield": {"silhouette": 1}})


def test_the_scene_names_its_a2_normal_fit(tmp_path):
    from vizlf.lightfield.plan import scene_normal_fit

    s = load_text(tmp_path, MINIMAL, {"fields.lightfield": {"methods": ["A2.2"],
                                                            "normal_fit": "cloud"}})
    assert s.fields["lightfield"]["normal_fit"] == "cloud" and scene_normal_fit(s) == "cloud"
    assert scene_normal_fit(load_text(tmp_path, MINIMAL)) == "diagonal"


def test_the_scene_names_its_st_kernel(tmp_path):
    from vizlf.lightfield.plan import scene_st_kernel

    s = load_text(tmp_path, MINIMAL, {"fields.lightfield": {"st_kernel": "cubic"}})
    assert scene_st_kernel(s) == "cubic"
    assert scene_st_kernel(load_text(tmp_path, MINIMAL)) == "bilinear"


def test_kelvin_follows_the_planckian_locus():
    d65 = kelvin_to_rgb(6504)
    assert np.allclose(d65, 1.0, atol=0.06)  # close to the sRGB white point
    assert kelvin_to_rgb(1900)[2] < 0.2 < kelvin_to_rgb(4000)[2]
    for k in (1700, 3000, 6500, 15000):
        rgb = kelvin_to_rgb(k)
        assert rgb.max() == 1.0 and rgb.min() >= 0.0


def test_orbit_cameras(tmp_path):
    s = load_text(tmp_path, MINIMAL + """
[camera_path]
size = [64, 48]
view_angle = 40
frames = 5
orbit = { centre = [1, 0, 0], radius = 4, elevation = [0, 40], azimuth = [0, 90] }
""")
    cams = s.cameras()
    assert len(cams) == 5 and cams[0].size == (64, 48) and cams[0].view_angle == 40
    assert np.allclose(cams[0].position, [1, 0, 4])  # azimuth 0: on +z, looking down -z
    last = cams[-1].position - [1, 0, 0]
    assert np.allclose(last, 4 * np.array([math.cos(math.radians(40)), math.sin(math.radians(40)),
                                           0.0]))
    for c in cams:
        assert np.isclose(np.linalg.norm(c.position - [1, 0, 0]), 4)
        assert np.allclose(c.focal_point, [1, 0, 0])


def test_full_turn_orbit_does_not_repeat_the_first_view(tmp_path):
    s = load_text(tmp_path, MINIMAL + "[camera_path]\nframes = 4\norbit = { radius = 3 }\n")
    pos = np.array([c.position for c in s.cameras()])
    assert len({tuple(np.round(p, 9)) for p in pos}) == 4


def test_keyframes_interpolate(tmp_path):
    s = load_text(tmp_path, MINIMAL + """
[camera_path]
frames = 3
[[camera_path.keyframes]]
position = [0, 0, 10]
focal_point = [0, 0, 0]
[[camera_path.keyframes]]
position = [4, 0, 10]
focal_point = [2, 0, 0]
view_angle = 50
""")
    cams = s.cameras()
    assert np.allclose(cams[1].position, [2, 0, 10]) and np.allclose(cams[1].focal_point, [1, 0, 0])
    assert cams[1].view_angle == 40 and cams[2].view_angle == 50
    two = load_text(tmp_path, MINIMAL + """
[[camera_path.keyframes]]
position = [0, 0, 10]
focal_point = [0, 0, 0]
[[camera_path.keyframes]]
position = [1, 0, 10]
focal_point = [0, 0, 0]
""")
    assert len(two.cameras()) == 2 and np.allclose(two.cameras()[1].position, [1, 0, 10])


def test_fields_mapping(tmp_path):
    s = load_text(tmp_path, MINIMAL + """
[fields.visibility]
nmax = 3
filters = ["uv", "uvst"]
[fields.lightfield]
methods = ["A0", "A2.2"]
hdr = true
extra_channels = ["normal"]
depth_tolerance = 0.02
neutral = { color = [0.5, 0.5, 0.5], ks = 0.6 }
""")
    vis, lf = s.fields["visibility"], s.fields["lightfield"]
    assert vis["nmax"] == 3 and vis["supersampling"] == (3, 3) and vis["ratio"] == 1
    assert vis["filters"] == ("uv", "uvst") and vis["memory_limit_mib"] == 2048
    assert lf["methods"] == ("A0", "A2.2") and lf["hdr"] is True and lf["prefilter"] == 1
    assert lf["parameterization"] == 0 and lf["extra_channels"] == ("normal",)
    assert dict(lf["neutral"]) == {"color": [0.5, 0.5, 0.5], "ks": 0.6}
    with pytest.raises(TypeError):
        s.fields["lightfield"]["hdr"] = False


def test_scene_cells_modes(tmp_path):
    s = load_text(tmp_path, MINIMAL)
    cells = s.build_cells()
    assert cells.n_cells == 8 and cells.n_nonempty == 8
    whole = load_text(tmp_path, MINIMAL, {"cell_grid": "scene", "scene_grid": [3, 3, 3]})
    cells = whole.build_cells()
    assert cells.n_cells == 27 and cells.n_nonempty == 26  # all but the centre cell


# ---------------------------------------------------------------- overrides and hash

def test_overrides():
    data = {"objects": [{"a": 1}, {"a": 2}], "p": {"q": 1}}
    out = apply_overrides(data, {"objects[1].a": 5, "p.r.s": [1, 2], "new": "x"})
    assert out["objects"][1]["a"] == 5 and out["p"]["r"] == {"s": [1, 2]} and out["new"] == "x"
    assert data["objects"][1]["a"] == 2 and "r" not in data["p"]  # input untouched
    assert parse_key("parameterizations[0].uv.resolution") == [
        "parameterizations", 0, "uv", "resolution"]
    with pytest.raises(SceneError, match=r"s\.toml: objects\[7\]: index out of range "
                                         r"\(the list has 2 entries\)"):
        apply_overrides(data, {"objects[7].a": 1}, "s.toml")
    with pytest.raises(SceneError, match=r"s\.toml: p\[0\]: cannot index a table"):
        apply_overrides(data, {"p[0]": 1}, "s.toml")
    with pytest.raises(SceneError, match=r"s\.toml: objects\[0\]\.a\.b: cannot set a key in a "
                                         r"integer"):
        apply_overrides(data, {"objects[0].a.b": 1}, "s.toml")
    with pytest.raises(SceneError, match=r"objects\[x\]: not a dotted key"):
        parse_key("objects[x]")


def test_override_applies_before_validation(tmp_path):
    s = load_text(tmp_path, MINIMAL, {"parameterizations[0].uv.resolution": [2, 3],
                                      "objects[0].params.size": 2.0})
    assert s.parameterizations[0].shape[:2] == (2, 3)
    assert np.allclose(s.bounds, [[-1] * 3, [1] * 3])


def test_hash_is_stable_and_follows_inputs(tmp_path):
    mesh_dir = tmp_path / "m"
    mesh_dir.mkdir()
    tri = mesh_dir / "tri.obj"
    tri.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    text = MINIMAL + '\n[[objects]]\nmesh = "m/tri.obj"\n'
    a = load_text(tmp_path, text).hash
    assert load_text(tmp_path, text).hash == a
    assert len(a) == 64
    assert load_text(tmp_path, text, {"objects[0].grid": [2, 2, 3]}).hash != a
    assert load_text(tmp_path, text, {"ambient": [0.1, 0, 0]}).hash != a
    tri.write_text("v 0 0 0\nv 1 0 0\nv 0 1.5 0\nf 1 2 3\n")
    assert load_text(tmp_path, text).hash != a


# ---------------------------------------------------------------- errors

ERRORS = [
    # unknown keys
    ({"colour": 1}, r"s\.toml: colour: unknown key \(expected one of: name, cell_grid"),
    ({"objects[0].colour": [1, 0, 0]}, r"s\.toml: objects\[0\]\.colour: unknown key"),
    ({"objects[0].material": {"shine": 3}}, r"objects\[0\]\.material\.shine: unknown key"),
    ({"objects[0].params.radius": 1}, r"objects\[0\]\.params\.radius: unknown key "
                                       r"\(expected one of: size\)"),
    ({"fields.visibility": {"n_max": 2}}, r"fields\.visibility\.n_max: unknown key"),
    ({"camera_path.orbit": {"distance": 3}}, r"camera_path\.orbit\.distance: unknown key"),
    # wrong types
    ({"objects[0].grid": [12, 0, 12]},
     r"^s\.toml: objects\[0\]\.grid: expected 3 positive integers, got \[12, 0, 12\]$"),
    ({"objects[0].grid": "big"}, r"objects\[0\]\.grid: expected 3 positive integers, got 'big'"),
    ({"objects[0].scale": "2"}, r"objects\[0\]\.scale: expected a finite positive number, "
                                r"got '2'"),
    ({"objects[0].translate": [1, 2]}, r"objects\[0\]\.translate: expected 3 numbers, "
                                       r"got \[1, 2\]"),
    ({"objects[0].centre": 1}, r"objects\[0\]\.centre: expected true or false, got 1"),
    ({"objects[0].material": 3}, r"objects\[0\]\.material: expected a table, got 3"),
    ({"objects": {"a": 1}}, r"objects: expected an array of tables"),
    ({"objects[0].generator": 5}, r"objects\[0\]\.generator: expected a non-empty string"),
    ({"fields.lightfield.hdr": "yes"}, r"fields\.lightfield\.hdr: expected true or false"),
    ({"fields.lightfield.reconstruction": "sharp"}, r"fields\.lightfield\.reconstruction: "
                                                    r"expected one of thesis, focal, depth"),
    ({"fields.lightfield.normal_fit": "cubic"}, r"fields\.lightfield\.normal_fit: expected "
                                                r"one of diagonal, plane, quadratic, cloud"),
    ({"fields.lightfield.st_kernel": "lanczos"}, r"fields\.lightfield\.st_kernel: expected "
                                                 r"one of bilinear, cubic"),
    ({"camera_path.orbit.elevation": 10}, r"camera_path\.orbit\.elevation: expected "
                                          r"\[min, max\], got 10"),
    # out of range
    ({"objects[0].decimate": 0}, r"objects\[0\]\.decimate: expected an integer >= 1, got 0"),
    ({"objects[0].subdivide": -1}, r"objects\[0\]\.subdivide: expected an integer >= 0"),
    ({"objects[0].params.size": -1}, r"^s\.toml: objects\[0\]\.params\.size: expected a "
                                     r"finite positive number"),
    ({"objects[0].material.kelvin": 500}, r"objects\[0\]\.material\.kelvin: expected a number "
                                          r"in \[1667, 25000\], got 500"),
    ({"objects[0].material.ka": -0.1}, r"objects\[0\]\.material\.ka: expected a finite "
                                       r"non-negative number"),
    ({"objects[0].material.e": -1}, r"objects\[0\]\.material\.e: expected a finite "
                                     r"non-negative number, got -1"),
    ({"ambient": [0.1, -1, 0]}, r"ambient: expected 3 non-negative numbers"),
    ({"cell_grid": "world"}, r"cell_grid: expected one of object, scene, got 'world'"),
    ({"scene_grid": [4, 4]}, r"scene_grid: expected 3 positive integers"),
    ({"camera_path.view_angle": 180}, r"camera_path\.view_angle: expected a number in "
                                      r"\(0, 180\), got 180"),
    ({"camera_path.view_angle": "wide"}, r"camera_path\.view_angle: expected a finite number, "
                                         r"got 'wide'"),
    ({"camera_path.frames": 0}, r"camera_path\.frames: expected an integer >= 1"),
    ({"camera_path.frames": 10**18}, r"^s\.toml: camera_path\.frames: expected at most "
                                     r"100,000, got 1000000000000000000$"),
    ({"objects[0].params.size": 10**30}, r"^s\.toml: objects\[0\]\.params: the mesh reaches "
                                         r"5e\+29, beyond the coordinate limit 1e\+15$"),
    ({"objects[0].scale": 1e308}, r"^s\.toml: objects\[0\]\.scale: scaled by 1e\+308, the "
                                  r"mesh would reach 8\.66e\+307, beyond the coordinate limit"),
    ({"objects[0].translate": [0, -1e308, 0]}, r"^s\.toml: objects\[0\]\.translate: the mesh "
                                               r"would reach 1e\+308, beyond the coordinate"),
    ({"camera_path.orbit.radius": 1e308}, r"^s\.toml: camera_path\.orbit\.radius: expected "
                                          r"at most 1e\+15 in magnitude \(the coordinate "
                                          r"limit\), got 1e\+308$"),
    ({"camera_path.orbit.centre": [0, 2e15, 0]}, r"^s\.toml: camera_path\.orbit\.centre: "
                                                 r"expected at most 1e\+15 in magnitude"),
    ({"lights": [{"kind": "point", "position": [1e308, 0, 0]}]},
     r"^s\.toml: lights\[0\]\.position: expected at most 1e\+15 in magnitude"),
    ({"parameterizations[0].uv.distance": 1e16}, r"parameterizations\[0\]\.uv\.distance: "
                                                 r"expected at most 1e\+15 in magnitude"),
    ({"parameterizations[0].uv.scale": 1e308}, r"^s\.toml: parameterizations\[0\]\.uv\.scale: "
                                               r"the uv plane would be .* wide \(st size x "
                                               r"uv\.scale\), beyond the coordinate limit"),
    ({"camera_path": {"keyframes": [{"position": [0, 0, 5], "focal_point": [0, 0, -1e16]}]}},
     r"^s\.toml: camera_path\.keyframes\[0\]\.focal_point: expected at most 1e\+15"),
    ({"parameterizations": [{p: {"centre": [0, 0, z], "normal": [0, 0, 1], "up": [0, 1, 0],
                                 "width": w, "height": 1, "resolution": [2, 2]}
                             for p, z, w in (("uv", 5, 1e300), ("st", 1, 1))}]},
     r"^s\.toml: parameterizations\[0\]\.uv\.width: expected at most 1e\+15 in magnitude"),
    ({"objects[0].generator": "sphere", "objects[0].params": {"resolution": 2**40}},
     r"^s\.toml: objects\[0\]\.params\.resolution: 1099511627776 would generate "),
    ({"camera_path.orbit.elevation": [10, 95]}, r"camera_path\.orbit\.elevation\[1\]: "
                                                r"expected a number in \[-89\.9, 89\.9\]"),
    ({"camera_path.orbit.azimuth": [30, 10]}, r"camera_path\.orbit\.azimuth: expected "
                                              r"min <= max"),
    ({"camera_path.orbit.radius": 0}, r"camera_path\.orbit\.radius: expected a finite "
                                      r"positive number"),
    ({"parameterizations[0].uv.resolution": [4, 0]},
     r"parameterizations\[0\]\.uv\.resolution: expected 2 positive integers"),
    ({"parameterizations[0].margin": -1}, r"parameterizations\[0\]\.margin: expected a finite "
                                          r"non-negative number"),
    ({"fields.visibility.filters": ["bilinear"]},
     r"fields\.visibility\.filters\[0\]: expected one of none, uv, st, uvst, got 'bilinear'"),
    ({"fields.visibility.filters": ["uv", "uv"]}, r"fields\.visibility\.filters: expected no "
                                                  r"duplicates"),
    ({"fields.visibility.filters": []}, r"fields\.visibility\.filters: expected a non-empty "
                                        r"list"),
    ({"fields.lightfield.methods": ["A9"]}, r"fields\.lightfield\.methods\[0\]: expected one of "
                                            r"A0, A1\.1"),
    ({"fields.lightfield.parameterization": 3}, r"fields\.lightfield\.parameterization: "
                                                r"expected a name or an index in \[0, 1\)"),
    ({"fields.lightfield.parameterization": "side"}, r"fields\.lightfield\.parameterization: "
                                                     r"expected one of 2pp0, got 'side'"),
    ({"lights": [{"kind": "point", "position": [0, 0, 1], "attenuation": [0, 0, 0]}]},
     r"lights\[0\]\.attenuation: expected a0 \+ a1 \+ a2 > 0, got \[0, 0, 0\]"),
    ({"lights": [{"kind": "point", "position": [0, 0, 1], "attenuation": [1, 0]}]},
     r"lights\[0\]\.attenuation: expected \[a0, a1, a2\]"),
    ({"lights": [{"kind": "spot", "position": [0, 0, 1], "direction": [0, 0, -1],
                  "cutoff": 120}]}, r"lights\[0\]\.cutoff: expected a number in \(0, 90\]"),
    ({"lights": [{"kind": "laser", "position": [0, 0, 1]}]},
     r"lights\[0\]\.kind: expected one of point, directional, spot, got 'laser'"),
    ({"lights": [{"kind": "point", "position": [0, 0, 1], "role": "key"}]},
     r"lights\[0\]\.role: expected one of capture, new, got 'key'"),
    # missing / contradictory keys
    ({"objects[0].generator": "teapot"}, r"objects\[0\]\.generator: expected one of sphere, "
                                         r"torus-knot, box, city, got 'teapot'"),
    ({"objects[0].mesh": "sample:cow"}, r"objects\[0\]: expected exactly one of mesh or "
                                        r"generator"),
    ({"objects[0].material.color": [1, 0, 0], "objects[0].material.kelvin": 3000},
     r"objects\[0\]\.material\.kelvin: give either color or kelvin, not both"),
    ({"lights": [{"kind": "point"}]}, r"lights\[0\]\.position: missing required key for a "
                                      r"point light"),
    ({"lights": [{"kind": "directional", "direction": [0, 0, 1], "position": [0, 0, 1]}]},
     r"lights\[0\]\.position: not used by a directional light"),
    ({"lights": [{"kind": "point", "position": [0, 0, 1], "cutoff": 10}]},
     r"lights\[0\]\.cutoff: only spot lights have a cutoff"),
    ({"lights": [{"position": [0, 0, 1]}]}, r"lights\[0\]\.kind: missing required key"),
    ({"parameterizations[0].st": {}}, r"parameterizations\[0\]\.st\.resolution: missing "
                                      r"required key"),
    ({"parameterizations": []}, r"parameterizations: expected at least one"),
    ({"objects": []}, r"objects: expected at least one \[\[objects\]\] table"),
    ({"camera_path.keyframes": [{"position": [0, 0, 1], "focal_point": [0, 0, 0]}]},
     r"camera_path\.keyframes: give either orbit or keyframes, not both"),
    ({"camera_path": {"keyframes": []}}, r"camera_path\.keyframes: expected at least one "
                                         r"keyframe"),
    ({"camera_path": {"frames": 3, "keyframes": [{"position": [0, 0, 5],
                                                  "focal_point": [0, 0, 0]}]}},
     r"camera_path\.frames: one keyframe gives one frame, got 3"),
    ({"camera_path": {"keyframes": [{"position": [0, 0, 5], "focal_point": [0, 0, 0],
                                     "fov": 3}]}},
     r"camera_path\.keyframes\[0\]\.fov: unknown key"),
    # geometry checks of the library, prefixed with the file
    ({"camera_path": {"keyframes": [{"position": [0, 0, 5], "focal_point": [0, 0, 5]}]}},
     r"^s\.toml: camera_path\.keyframes\[0\]\.focal_point: must differ from the position"),
    ({"parameterizations[0].up": [0, 0, 2]}, r"parameterizations\[0\]\.up: must not be "
                                             r"parallel to facing"),
    ({"parameterizations[0]": {"uv": {"centre": [0, 0, 9], "normal": [0, 0, 1],
                                      "up": [0, 0, 1], "width": 1, "height": 1,
                                      "resolution": [2, 2]},
                               "st": {"centre": [0, 0, 1], "normal": [0, 0, 1],
                                      "up": [0, 1, 0], "width": 1, "height": 1,
                                      "resolution": [2, 2]}}},
     r"^s\.toml: parameterizations\[0\]\.uv\.up: must not be parallel to the normal"),
    ({"parameterizations[0]": {"uv": {"centre": [0, 0, 9], "normal": [0, 0, 1],
                                      "up": [0, 1, 0], "width": 0, "height": 1,
                                      "resolution": [2, 2]}, "st": {}}},
     r"parameterizations\[0\]\.uv\.width: expected a finite positive number, got 0"),
    ({"parameterizations[0]": {"uv": {"centre": [0, 0, 0], "normal": [0, 0, 1],
                                      "up": [0, 1, 0], "width": 1, "height": 1,
                                      "resolution": [2, 2]},
                               "st": {"centre": [0, 0, 0], "normal": [0, 0, 1],
                                      "up": [0, 1, 0], "width": 1, "height": 1,
                                      "resolution": [2, 2]}}},
     r"s\.toml: 2pp0: the uv and st planes coincide"),
]


@pytest.mark.parametrize("overrides, message", ERRORS, ids=[m[:40] for _, m in ERRORS])
def test_validation_error(tmp_path, overrides, message):
    text = MINIMAL + """
[camera_path]
orbit = { radius = 5 }
"""
    with pytest.raises(SceneError, match=message) as info:
        load_text(tmp_path, text, overrides)
    assert "\n" not in str(info.value)
    assert str(info.value).startswith("s.toml: ")


def test_duplicate_object_names(tmp_path):
    text = MINIMAL + '\n[[objects]]\ngenerator = "box"\n'
    with pytest.raises(SceneError, match=r"s\.toml: objects\[1\]\.name: duplicate object name "
                                         r"'box'"):
        load_text(tmp_path, text)


def test_generator_params_only_with_generators(tmp_path):
    text = MINIMAL.replace('generator = "box"', 'mesh = "sample:cow"')
    with pytest.raises(SceneError, match=r"objects\[0\]\.params: only a generator takes params"):
        load_text(tmp_path, text)


def test_missing_files(tmp_path):
    with pytest.raises(SceneError, match=r"nope\.toml: scene file not found"):
        load_scene(tmp_path / "nope.toml")
    text = MINIMAL.replace('generator = "box"\nparams = { size = 1.0 }', 'mesh = "gone.ply"')
    with pytest.raises(SceneError, match=r"^s\.toml: objects\[0\]\.mesh: gone\.ply: "
                                         r"file not found$"):
        load_text(tmp_path, text)
    (tmp_path / "bad.ply").write_text("ply\nnonsense\n")
    text = MINIMAL.replace('generator = "box"\nparams = { size = 1.0 }', 'mesh = "bad.ply"')
    with pytest.raises(SceneError, match=r"^s\.toml: objects\[0\]\.mesh: .*bad\.ply: cannot "
                                         r"read mesh"):
        load_text(tmp_path, text)
    with pytest.raises(SceneError, match=r"objects\[0\]\.mesh: sample:teapot: unknown sample"):
        load_text(tmp_path, MINIMAL, {"objects[0]": {"mesh": "sample:teapot"}})


def test_processing_errors_name_the_object(tmp_path):
    with pytest.raises(SceneError, match=r"objects\[0\]\.mesh: sample:cow: cannot decimate to "
                                         r"9999 triangles"):
        load_text(tmp_path, MINIMAL, {"objects[0]": {"mesh": "sample:cow", "decimate": 9999}})
    with pytest.raises(SceneError, match=r"objects\[0\]: box: cannot decimate to 20 triangles"):
        load_text(tmp_path, MINIMAL, {"objects[0].decimate": 20})


def test_invalid_toml_and_unreadable(tmp_path):
    with pytest.raises(SceneError, match=r"^s\.toml: invalid TOML: .*line 1"):
        load_scene(scene_file(tmp_path, "name = = 3\n"))
    bad = tmp_path / "bin.toml"
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SceneError, match="cannot read scene file"):
        load_scene(bad)


# ---------------------------------------------------------------- bundled scenes

# Keep every bundled scene fast here: fewer triangles, coarser fields.
REDUCED = {
    "turtles": {f"objects[{i}].decimate": 500 for i in range(6)},
    "cows": {f"objects[{i}].decimate": 400 for i in range(10)},
    "bunny-hd": {"objects[0].decimate": 1000, "objects[0].subdivide": 1},
    "turtles-hd": {**{f"objects[{i}].decimate": 250 for i in range(9)},
                   **{f"objects[{i}].subdivide": 1 for i in range(9)}},
    "knot": {"objects[0].params.resolution": [100, 8]},
    "sphere": {"objects[0].params.resolution": 16},
}
EXPECTED_TRIANGLES = {"turtles": 3000, "turtles-hd": 9 * 1000, "cows": 4000, "bunny-hd": 4000, "knot": 1600,
                      "sphere": 16 * 8 * 2 - 2 * 16, "city": 12 * 12 * 12 + 2,
                      "default": 3072 + 528 + 12}


def test_every_bundled_scene_is_tested():
    assert set(bundled_scenes()) == set(EXPECTED_TRIANGLES)


@pytest.mark.parametrize("name", sorted(EXPECTED_TRIANGLES))
def test_bundled_scene_loads_reduced(name):
    s = load_scene(name, REDUCED.get(name))
    assert s.n_triangles == EXPECTED_TRIANGLES[name]
    cams = s.cameras()
    assert len(cams) >= 8
    for tp in s.parameterizations:
        # The thesis measures only views whose st projection lies inside uv.
        inside = sum(tp.st_inside_uv(c) for c in cams)
        assert inside >= 0.9 * len(cams)
        # y up, cameras looking roughly down -z at the group.
        assert tp.st.normal[2] > 0.9
        assert all(c.forward[2] < -0.5 for c in cams)
    assert s.fields, "a bundled scene builds at least one field"
    cells = s.build_cells()
    assert 0 < cells.n_nonempty <= cells.n_cells


def test_bundled_scene_shapes():
    shapes = {"turtles": (16, 16, 16, 16), "cows": (12, 12, 48, 48), "bunny-hd": (8, 8, 32, 32),
              "sphere": (15, 15, 30, 30), "knot": (24, 24, 48, 48)}
    for name, shape in shapes.items():
        s = load_scene(name, REDUCED.get(name))
        assert s.parameterizations[0].shape == shape
    knot = load_scene("knot", REDUCED["knot"])
    assert len(knot.capture_lights()) == 10
    assert set(knot.fields["lightfield"]["methods"]) == {"A0", "A1.2", "A2.2"}
    turtles = load_scene("turtles", REDUCED["turtles"])
    assert [o.grid for o in turtles.objects] == [(12, 12, 12)] * 6
    assert turtles.build_cells().n_cells == 10368
    default = load_scene("default")
    assert {"visibility", "lightfield"} <= set(default.fields)


@pytest.mark.slow
def test_turtles_full_resolution():
    s = load_scene("turtles")
    assert [o.mesh.n_triangles for o in s.objects] == [38510] * 6
    assert s.n_triangles == 231060
    cells = s.build_cells()
    assert cells.n_cells == 10368


def test_cheap_checks_come_before_loading_meshes(tmp_path, monkeypatch):
    def no_load(*a, **k):
        raise AssertionError("the mesh was loaded before the object was validated")
    monkeypatch.setattr(M, "load_mesh", no_load)
    with pytest.raises(SceneError, match=r"objects\[0\]\.grid: expected 3 positive integers"):
        load_text(tmp_path, MINIMAL, {"objects[0]": {"mesh": "sample:bunny", "decimate": 500,
                                                     "grid": [1, 2]}})


def test_lightfield_memory_limit_key(tmp_path):
    from vizlf.cli._common import resolve_scene
    from vizlf.lightfield import scene_lightfield
    from vizlf.scene import load_scene
    from vizlf.errors import MemoryLimitError, SceneError

    scene = load_scene(resolve_scene("default"),
                       {"fields.lightfield.memory_limit_mib": 0.001})
    assert scene.fields["lightfield"]["memory_limit_mib"] == 0.001
    with pytest.raises(SceneError, match=r"fields.lightfield.memory_limit_mib: expected a "
                                         r"finite positive number"):
        load_scene(resolve_scene("default"), {"fields.lightfield.memory_limit_mib": 0})
    with pytest.raises(MemoryLimitError, match="fields.lightfield.memory_limit_mib"):
        scene_lightfield(scene, path=tmp_path / "lf.zarr")
