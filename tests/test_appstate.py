"""The Qt-free application-state model (vizlf.appstate)."""

import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from vizlf.errors import VizlfError
from vizlf.appstate import AppState, Options
from vizlf.geometry.camera import Camera
from vizlf.geometry.twoplane import Rectangle, TwoPlane


def make_tp(uv=(4, 6), st=(8, 10), z_st=1.0, name="p"):
    st_rect = Rectangle.create((0, 0, z_st), (0, 0, 1), (0, 1, 0), 2.0, 2.0, st)
    uv_rect = Rectangle.create((0, 0, 20.0), (0, 0, 1), (0, 1, 0), 40.0, 40.0, uv)
    return TwoPlane(uv_rect, st_rect, name)


def make_scene(n_params=1, n_lights=2, fields=None):
    """A stand-in scene; its fields default to a visibility field with 8
    cells per sample (the light-field cases use a real scene)."""
    fields = {"visibility": {"nmax": 8}} if fields is None else fields
    tps = [make_tp(), make_tp(uv=(3, 3), st=(5, 5), name="q")][:n_params]
    cam = Camera.create((0, 0, 10), (0, 0, 0), (0, 1, 0), 30.0, (64, 48))
    return SimpleNamespace(parameterizations=tps, lights=[object()] * n_lights,
                           camera_path=SimpleNamespace(cameras=lambda: [cam]),
                           fields=fields)


class Recorder:
    def __init__(self, state, *names):
        self.calls = []
        for name in names:
            getattr(state.events, name).connect(
                lambda value, name=name: self.calls.append((name, value)))

    def names(self):
        return [n for n, _ in self.calls]


def test_set_scene_resets_dependents_and_centres_slices():
    state = AppState(make_scene())
    assert state.shape == (4, 6, 8, 10)
    assert state.slice_indices == (2, 3, 4, 5)
    assert state.options.lights == (0, 1)
    assert state.camera.size == (64, 48)
    state.selected = (1, 1, 1, 1)
    rec = Recorder(state, "selected", "scene", "slice_indices")
    state.set_scene(make_scene(n_lights=1))
    assert state.selected is None and state.options.lights == (0,)
    # scene, then the fields that depend on it; slice indices did not change
    # (same shape), so they emit nothing.
    assert rec.names() == ["scene", "selected"]


def test_event_only_on_real_change():
    state = AppState(make_scene())
    rec = Recorder(state, "mode", "camera", "changed")
    state.mode = "full"
    state.camera = Camera.create((0, 0, 10), (0, 0, 0), (0, 1, 0), 30.0, (64, 48))
    assert rec.calls == []
    state.mode = "culled"
    assert rec.calls == [("mode", "culled"), ("changed", "mode")]


def test_update_is_a_transaction():
    state = AppState(make_scene())
    rec = Recorder(state, "mode", "slice_indices")
    with pytest.raises(VizlfError, match=r"slice_indices: t index 10 out of range 0\.\.9"):
        state.update(mode="trace", slice_indices=(0, 0, 0, 10))
    assert state.mode == "full" and rec.calls == []
    seen = []
    # An observer of the first field already sees the second one's new value.
    state.events.mode.connect(lambda _: seen.append(state.slice_indices))
    state.update(mode="trace", slice_indices=(1, 2, 3, 4))
    assert seen == [(1, 2, 3, 4)]


@pytest.mark.parametrize("field, value, message", [
    ("mode", "wire", r"mode: expected one of full, culled"),
    ("slice_channel", "alpha", r"slice_channel: expected one of radiance"),
    ("slice_layout", "grid", r"slice_layout: expected one of single, mosaic"),
    ("slice_indices", (0, 0, 0), r"slice_indices: expected 4 integers"),
    ("slice_indices", "abcd", r"slice_indices: expected 4 integers"),
    ("selected", (0, 6, 0, 0), r"selected: v index 6 out of range 0\.\.5"),
    ("camera", "cam", r"camera: expected a Camera, got str"),
    ("options", {"filter": "uv"}, r"options: expected Options, got dict"),
    ("options", Options(filter="xy"), r"filter: expected one of none, uv, st, uvst"),
    ("options", Options(channel="rgb"), r"channel: expected one of radiance"),
    ("options", Options(method="A9"), r"method: expected one of A0"),
    ("options", Options(ratio=0), r"ratio: expected a positive integer, got 0"),
    ("options", Options(n_max=True), r"n_max: expected a positive integer"),
    ("options", Options(lights=(0, 5)), r"lights: index 5 out of range for 2 lights"),
    ("options", Options(depth_threshold=-1.0),
     r"depth_threshold: expected a finite number >= 0, got -1\.0"),
    ("options", Options(depth_threshold=float("nan")), r"depth_threshold: expected a finite"),
    ("options", Options(after_lighting=1), r"after_lighting: expected true or false, got 1"),
    ("options", Options(highlights_only="yes"), r"highlights_only: expected true or false"),
    ("param_index", 1, r"param_index: expected 0\.\.0, got 1"),
    ("param_index", -1, r"param_index: expected a non-negative integer, got -1"),
])
def test_invalid_values_rejected(field, value, message):
    state = AppState(make_scene())
    before = state._values[field]
    with pytest.raises(VizlfError, match=message):
        setattr(state, field, value)
    assert state._values[field] is before


def test_unknown_field_and_option():
    state = AppState(make_scene())
    with pytest.raises(AttributeError, match="AppState has no field 'zoom'"):
        state.zoom = 2
    with pytest.raises(VizlfError, match="options: unknown option 'gamma'"):
        state.set_options(gamma=2.2)


def test_scene_without_cameras_rejected():
    scene = make_scene()
    scene.camera_path = SimpleNamespace(cameras=lambda: [])
    with pytest.raises(VizlfError, match="scene: the camera path has no camera"):
        AppState(scene)


def test_set_options_keeps_the_others():
    state = AppState(make_scene())
    rec = Recorder(state, "options")
    state.set_options(filter="uvst", n_max=5)
    assert state.options == Options(filter="uvst", n_max=5, ratio=1, lights=(0, 1))
    assert len(rec.calls) == 1


def test_param_index_switch_clamps_slices_and_clears_selection():
    state = AppState(make_scene(n_params=2))
    state.update(slice_indices=(3, 5, 7, 9), selected=(3, 5, 7, 9))
    rec = Recorder(state, "param_index", "slice_indices", "selected")
    state.param_index = 1
    assert state.shape == (3, 3, 5, 5)
    assert state.slice_indices == (2, 2, 4, 4)
    assert state.selected is None
    assert rec.names() == ["param_index", "selected", "slice_indices"]


def test_select_pixel_names_the_sample_of_the_pixel_ray():
    state = AppState(make_scene())
    cam, tp = state.camera, state.parameterization
    # Aim at a known st sample centre from the camera: the pixel that sees it
    # must select that st index, and the uv index of the same line.
    target_st = np.array([[5.5, 2.5]])
    p_st = tp.st.to_points(target_st)
    pix, ok = cam.project(p_st)
    assert ok[0]
    assert state.select_pixel(*pix[0])
    d = p_st[0] - cam.position
    coords, valid = tp.line_coords(cam.position[None], d[None])
    expected = tuple(int(c) for c in np.floor(coords[0]))
    assert state.selected == expected and expected[2:] == (5, 2)
    assert state.slice_indices == expected
    o, direction = state.selected_line
    np.testing.assert_allclose(o, cam.position)
    np.testing.assert_allclose(direction, d / np.linalg.norm(d), atol=1e-9)


def test_select_pixel_outside_clears():
    state = AppState(make_scene())
    state.selected = (0, 0, 0, 0)
    # The image corner looks past the 2x2 st rectangle.
    assert not state.select_pixel(0.5, 0.5)
    assert state.selected is None and state.selected_line is None


def test_disconnect_and_decorator():
    state = AppState(make_scene())
    calls = []

    @state.events.mode.connect
    def on_mode(value):
        calls.append(value)

    state.mode = "trace"
    state.events.mode.disconnect(on_mode)
    state.mode = "full"
    assert calls == ["trace"] and len(state.events.mode) == 0


def test_a_callbacks_error_reaches_the_caller_and_dropped_views_are_let_go():
    import gc

    state = AppState(make_scene())

    def refuse(value):
        raise VizlfError(f"view: cannot show {value}")

    state.events.mode.connect(refuse)
    # The view's own error, as the caller would catch it (not psygnal's
    # EmitLoopError), after the value was stored.
    with pytest.raises(VizlfError, match="^view: cannot show trace$"):
        state.mode = "trace"
    assert state.mode == "trace"
    state.events.mode.disconnect(refuse)

    class View:
        def __init__(self):
            self.seen = []
            state.events.mode.connect(self.on_mode)

        def on_mode(self, value):
            self.seen.append(value)

    view = View()
    state.mode = "full"
    assert view.seen == ["full"]
    del view
    gc.collect()
    # Bound methods are held weakly: a replaced view is not called again.
    assert len(state.events.mode) == 0


def test_appstate_imports_no_gui():
    code = ("import sys, vizlf.appstate; "
            "bad = [m for m in ('pyvista', 'vtk', 'vtkmodules', 'PySide6', 'qtpy') "
            "if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


# -- the scene decides the settings and what can be shown (issue 12) ---------
def _tiny(tmp_path, fields):
    from tests._support import TINY_SCENE
    from vizlf.scene import load_scene

    text = TINY_SCENE[:TINY_SCENE.index("[fields.visibility]")] + fields
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return load_scene(path)


def test_state_starts_from_the_scenes_field_settings(tmp_path):
    scene = _tiny(tmp_path, '[fields.visibility]\nnmax = 3\nratio = 4\n'
                            'filters = ["uvst", "none"]\n'
                            '[fields.lightfield]\nmethods = ["A2.1", "A0"]\n')
    state = AppState(scene)
    o = state.options
    assert (o.n_max, o.ratio, o.filter, o.method) == (3, 4, "uvst", "A2.1")
    assert state.offer.visibility and state.offer.lightfield_param == 0
    assert set(state.offer.channels) >= {"radiance", "depth"}
    assert "kd" not in state.offer.channels


def test_what_the_scene_does_not_build_is_refused_with_the_reason(tmp_path):
    state = AppState(_tiny(tmp_path, '[fields.lightfield]\nmethods = ["A0", "A1.1"]\n'))
    assert state.slice_channel == "radiance"  # "cells" needs a visibility field
    with pytest.raises(VizlfError, match=r"mode: culled needs the visibility field; "
                                         r"the scene has no \[fields.visibility\]"):
        state.mode = "culled"
    with pytest.raises(VizlfError, match="slice_channel: cells needs the visibility"):
        state.slice_channel = "cells"
    with pytest.raises(VizlfError, match=r"slice_channel: kd needs the kd channel, which "
                                         r"the scene's light field does not build"):
        state.slice_channel = "kd"
    with pytest.raises(VizlfError, match="method: A1.2 needs the kd, object channel"):
        state.set_options(method="A1.2")
    with pytest.raises(VizlfError, match="n_max: the scene's visibility field holds 1 "):
        state.set_options(n_max=2)
    state.update(mode="relight", slice_channel="depth")
    state.set_options(method="A1.1", channel="normal_z")
    assert state.options.method == "A1.1"


def test_a_scene_without_fields_offers_the_meshes_only(tmp_path):
    state = AppState(_tiny(tmp_path, ""))
    state.mode = "trace"
    assert state.slice_channel is None
    with pytest.raises(VizlfError, match="mode: lightfield needs the light field; the "
                                         "scene has no"):
        state.mode = "lightfield"
    with pytest.raises(VizlfError, match="slice_channel: radiance needs the light field"):
        state.slice_channel = "radiance"


def test_switching_to_a_parameterization_without_the_light_field_falls_back(tmp_path):
    from tests._support import TINY_SCENE

    scene = _tiny(tmp_path, TINY_SCENE[TINY_SCENE.index("[fields.visibility]"):]
                  + '\n[[parameterizations]]\nname = "side"\nfacing = [1.0, 0.0, 0.0]\n'
                    'up = [0.0, 1.0, 0.0]\n'
                    'uv = { resolution = [2, 2], distance = 8.0, scale = 8.0 }\n'
                    'st = { resolution = [4, 4] }\n')
    state = AppState(scene)
    state.update(mode="lightfield", slice_channel="depth")
    state.param_index = 1
    assert (state.mode, state.slice_channel) == ("full", "cells")
    with pytest.raises(VizlfError, match="mode: lightfield needs the light field, which "
                                         "the scene builds for parameterization 0 only"):
        state.mode = "lightfield"
    state.param_index = 0
    state.mode = "lightfield"


@pytest.mark.parametrize("fields, view", [
    ('[fields.visibility]\nnmax = 1\n[fields.lightfield]\nmethods = ["A0"]\n',
     ("culled", "radiance")),
    ('[fields.visibility]\nnmax = 1\n', ("culled", "cells")),
    ('[fields.lightfield]\nmethods = ["A0"]\n', ("full", "radiance")),
    ("", ("full", None))])
def test_the_first_view_shows_every_field_the_scene_builds(tmp_path, fields, view):
    state = AppState(_tiny(tmp_path, fields))
    first = state.offer.first_view(state.param_index)
    assert (first["mode"], first["slice_channel"]) == view
    state.update(**first)  # always offered
