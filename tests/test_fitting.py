"""Covering parameterizations: every line from a camera of the path through
the bounding box crosses some fitted slab the way the visibility lookup
needs (checked on random points, not on the fitting's own corners)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vizlf.errors import GeometryError, SceneError
from vizlf.geometry.camera import Camera
from vizlf.geometry.fitting import (
    MAX_SAMPLES_PER_SIDE,
    covering_slab,
    fit,
    fit_parameterizations,
)
from vizlf.geometry.twoplane import TwoPlane
from vizlf.scene import load_scene


def orbit(centre, radius, elevations, azimuths):
    cams = []
    for el, az in zip(elevations, azimuths):
        el, az = math.radians(el), math.radians(az)
        offset = np.array([math.cos(el) * math.sin(az), math.sin(el),
                           math.cos(el) * math.cos(az)])
        cams.append(Camera.create(np.asarray(centre) + radius * offset, centre))
    return cams


def points_in(bounds, n, rng):
    lo, hi = np.asarray(bounds)
    return lo + rng.random((n, 3)) * (hi - lo)


def uncovered(slabs, cameras, points):
    """Lines camera -> point that no slab covers, over all cameras."""
    missed = 0
    for cam in cameras:
        d = points - cam.position
        missed += int(np.count_nonzero(covering_slab(slabs, np.broadcast_to(
            cam.position, d.shape), d) < 0))
    return missed


# A thin, deep box like the turtles' rows (3.05 x 1.03 x 3.3) and an orbit
# that rises: the thesis's front-face slab misses rays over its top edge.
THIN = np.array([[-1.5, -0.5, -2.2], [1.55, 0.53, 1.1]])


def test_rising_camera_is_covered_by_the_fitted_slab_not_the_front_face():
    rng = np.random.default_rng(1)
    cams = orbit(THIN.mean(axis=0), 7.0, np.linspace(5, 40, 8), np.linspace(-25, 25, 8))
    pts = points_in(THIN, 4000, rng)
    front = TwoPlane.facing(THIN, [0, 0, 1], uv_distance=20.0, uv_scale=30.0,
                            uv_resolution=(16, 16), st_resolution=(16, 16))
    assert uncovered([front], cams, pts) > 1000  # the case the fit exists for
    slabs = fit_parameterizations(THIN, cams)
    assert uncovered(slabs, cams, pts) == 0
    # Corners and face centres: the silhouette lines, where the margin matters.
    lo, hi = THIN
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    assert uncovered(slabs, cams, corners) == 0


def test_full_orbit_uses_one_slab_per_side():
    cams = orbit([0, 0, 0], 6.0, [10.0] * 12, np.arange(12) * 30.0)
    result = fit([[-1, -1, -1], [1, 1, 1]], cams)
    assert sorted(result.faces) == ["+x", "+z", "-x", "-z"]
    assert [p.name for p in result.parameterizations] == [f"fit{f}" for f in result.faces]
    assert result.uncovered_cameras == 0
    pts = points_in([[-1, -1, -1], [1, 1, 1]], 2000, np.random.default_rng(2))
    assert uncovered(result.parameterizations, cams, pts) == 0


@settings(max_examples=40, deadline=None)
@given(lo=st.tuples(*[st.floats(-5, 5)] * 3), size=st.tuples(*[st.floats(0.01, 4)] * 3),
       dirs=st.lists(st.tuples(*[st.floats(-1, 1)] * 3), min_size=1, max_size=5),
       dist=st.floats(1.5, 30.0), seed=st.integers(0, 2**32 - 1))
def test_any_cameras_outside_the_box_are_covered(lo, size, dirs, dist, seed):
    lo = np.array(lo)
    bounds = np.array([lo, lo + np.array(size)])
    centre = bounds.mean(axis=0)
    cams = []
    for d in dirs:
        d = np.array(d)
        if np.linalg.norm(d) < 1e-3:
            continue
        pos = centre + d / np.linalg.norm(d) * dist * np.linalg.norm(size)
        cams.append(Camera.create(pos, centre + 1e-3 * np.ones(3)))
    if not cams:
        return
    result = fit(bounds, cams)
    usable = [c for c, a in zip(cams, result.assignment) if a >= 0]
    assert uncovered(result.parameterizations, usable,
                     points_in(bounds, 300, np.random.default_rng(seed))) == 0


def test_resolution_from_spacing_and_samples():
    cams = orbit([0, 0, 0], 10.0, [0.0] * 3, [-20.0, 0.0, 20.0])
    (p,) = fit_parameterizations([[-2, -1, -1], [2, 1, 1]], cams, spacing=0.25, uv_samples=8)
    assert p.st.resolution == (math.ceil(p.st.width / 0.25 - 1e-9),
                               math.ceil(p.st.height / 0.25 - 1e-9))
    assert max(p.uv.resolution) == 8 and p.uv.resolution[0] > p.uv.resolution[1]
    # The uv plane goes through the camera path (median distance).
    assert np.isclose(p.uv.centre[2], np.median([c.position[2] for c in cams]))


def test_camera_inside_the_box_is_reported():
    cams = [Camera.create([0, 0, 0], [0, 0, -1]), *orbit([0, 0, 0], 5.0, [0.0], [0.0])]
    result = fit([[-1, -1, -1], [1, 1, 1]], cams)
    assert result.assignment.tolist() == [-1, 0]
    with pytest.raises(GeometryError, match=r"1 camera\(s\) \(first: #0\) lie inside"):
        fit_parameterizations([[-1, -1, -1], [1, 1, 1]], cams)


@pytest.mark.parametrize("kwargs, match", [
    ({"bounds": [[1, 0, 0], [0, 1, 1]]}, "bounds: expected min <= max"),
    ({"cameras": []}, "cameras: expected at least one camera"),
    ({"samples": 0}, r"fit.st.samples: expected a positive integer"),
    ({"spacing": 1e-9}, (rf"fit.st: \d+ samples per side, above the limit of "
                        rf"{MAX_SAMPLES_PER_SIDE}")),
    ({"margin": -1}, "margin: expected a finite non-negative number"),
])
def test_bad_arguments(kwargs, match):
    args = {"bounds": [[-1, -1, -1], [1, 1, 1]], "cameras": orbit([0, 0, 0], 5.0, [0.0], [0.0])}
    args.update(kwargs)
    with pytest.raises(GeometryError, match=match):
        fit(args.pop("bounds"), args.pop("cameras"), **args)


# ---------------------------------------------------------------- scene files

SCENE = """
[[objects]]
generator = "box"
params = { size = 1.0 }
grid = [2, 2, 2]

[camera_path]
frames = 6
orbit = { radius = 5.0, elevation = [5.0, 60.0], azimuth = [-30.0, 30.0] }
"""


def load(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return load_scene(path)


def test_scene_auto_covers_its_camera_path(tmp_path):
    s = load(tmp_path, 'parameterizations = "auto"\n' + SCENE)
    # The path rises to 60 degrees: the top face sees those cameras squarer.
    assert [p.name for p in s.parameterizations] == ["auto+y", "auto+z"]
    pts = points_in(s.bounds, 500, np.random.default_rng(3))
    assert uncovered(s.parameterizations, s.cameras(), pts) == 0


def test_scene_fit_table_with_spacing(tmp_path):
    s = load(tmp_path, SCENE.replace("60.0", "30.0") + """
[[parameterizations]]
name = "slab"
fit = true
st = { spacing = 0.1 }
uv = { samples = 4, distance = 3.0 }
""")
    (p,) = s.parameterizations
    assert p.name == "slab" and max(p.uv.resolution) == 4
    assert max(p.st.resolution) == math.ceil(max(p.st.width, p.st.height) / 0.1 - 1e-9)
    assert np.isclose((p.uv.centre - p.st.centre) @ p.st.normal, 3.0)


@pytest.mark.parametrize("tail, match", [
    ('[[parameterizations]]\nfit = false\n', r"parameterizations\[0\].fit: expected true"),
    ('[[parameterizations]]\nfit = true\nst = { spacing = -1 }\n',
     r"parameterizations\[0\].st.spacing: expected"),
    (('[[parameterizations]]\nfit = true\nname = "a"\n[[parameterizations]]\nfit = true\n'
     'name = "a"\n'), "two parameterizations are named 'a"),
])
def test_scene_fit_errors(tmp_path, tail, match):
    with pytest.raises(SceneError, match=match):
        load(tmp_path, SCENE + tail)


def test_scene_parameterizations_string_other_than_auto(tmp_path):
    with pytest.raises(SceneError, match=r'parameterizations: expected "auto" or '):
        load(tmp_path, 'parameterizations = "all"\n' + SCENE)


def test_scene_fit_refuses_a_camera_inside_the_box(tmp_path):
    text = SCENE.replace("radius = 5.0", "radius = 0.1")
    with pytest.raises(SceneError, match=r"parameterizations\[0\].fit: 6 camera\(s\) of the "
                                         r"camera path lie inside"):
        load(tmp_path, text + '[[parameterizations]]\nfit = true\n')
