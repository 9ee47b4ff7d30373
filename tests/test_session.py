"""The session: one way from a scene to its cells, caster and stored fields."""

import threading

import pytest

from vizlf.errors import MemoryLimitError, VizlfError
from vizlf.scene import load_scene
from vizlf.session import Session


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_open_by_name_and_what_the_scene_asks_for():
    s = Session.open("sphere")
    assert s.scene.name == "sphere"
    assert s.wants("lightfield") and not s.wants("visibility")
    assert repr(s).startswith("Session('sphere', 1 objects, ")
    with pytest.raises(VizlfError, match=r"sphere\.toml: the scene has no "
                                         r"\[fields\.visibility\] table"):
        s.require("visibility")
    with pytest.raises(VizlfError, match="kind: expected one of visibility, lightfield"):
        s.wants("fields")


def test_caster_and_cells_are_built_once_whoever_asks_first(tiny_scene):
    s = Session(tiny_scene)
    got = []
    threads = [threading.Thread(target=lambda: got.append((s.caster, s.cells)))
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len({id(c) for c, _ in got}) == 1 and len({id(g) for _, g in got}) == 1
    # The caster's and the cells' triangle numbering is the same.
    assert list(s.cells.tri_base) == [0, *[int(x) for x in
                                           __import__("numpy").cumsum(
                                               [m.n_triangles for m in s.meshes])]]


def test_a_stored_field_is_reused_by_another_session(tiny_scene_path, cache):
    first = Session(load_scene(tiny_scene_path)).visibility()
    assert first.built and first.path.is_relative_to(cache)
    again = Session(load_scene(tiny_scene_path)).visibility()
    assert not again.built and again.path == first.path
    for a, b in zip(first.fields, again.fields):
        assert (a.cells == b.cells).all()


def test_settings_coexist_in_the_store(tiny_scene_path, cache):
    """Another n_max is another entry: switching back rebuilds nothing."""
    scene = load_scene(tiny_scene_path)
    one = Session(scene).visibility(1)
    three = Session(scene).visibility(3)
    assert one.built and three.built and one.path != three.path
    assert not Session(scene).visibility(1).built
    assert not Session(scene).visibility(3).built


def test_memory_held_fields_serve_smaller_nmax_without_rebuilding(tiny_scene, cache):
    s = Session(tiny_scene)
    big = s.visibility(3)
    small = s.visibility(2)
    assert small is not big and small.fields[0].nmax == 2
    assert (small.fields[0].cells == big.fields[0].cells[..., :2]).all()
    assert s.cached_visibility(4) is None


def test_the_scene_memory_limit_bounds_every_build(tiny_scene_path, cache):
    scene = load_scene(tiny_scene_path, {"fields.visibility.memory_limit_mib": 0.001})
    with pytest.raises(MemoryLimitError, match=r"visibility build needs about .* above the "
                                               r"limit of 1\.0 KiB"):
        Session(scene).visibility()
    assert not any(cache.rglob("*.zarr"))


def test_cli_build_then_a_session_builds_nothing(tiny_scene_path, cache, capsys):
    from vizlf.cli import main

    assert main(["build", str(tiny_scene_path)]) == 0
    assert main(["build", str(tiny_scene_path), "--field", "lightfield"]) == 0
    s = Session(load_scene(tiny_scene_path))
    assert not s.visibility().built
    assert not s.lightfield()[2]


def test_the_viewer_workbench_reads_the_cli_fields(tiny_scene_path, cache, monkeypatch):
    """What the app does: the Workbench asks its session; nothing is cast."""
    pytest.importorskip("pyvista")
    from vizlf.cli import main
    from vizlf.geometry import raycast
    from vizlf.viz.workbench import Workbench

    assert main(["build", str(tiny_scene_path)]) == 0
    wb = Workbench(load_scene(tiny_scene_path))
    try:
        cast = []
        monkeypatch.setattr(raycast.RayCaster, "cast",
                            lambda self, *a, **k: cast.append(1))
        assert wb.build_visibility(wb.session.settings("visibility")["nmax"]) is not None
        assert cast == []
    finally:
        wb.close()


def test_depth_thresholds_are_fractions_of_the_scene_size_everywhere(tiny_scene):
    """The CLI, the sweeps, bench relight and the viewer give the threshold as
    a fraction of the scene's size; the core takes world units."""
    from vizlf.lightfield.plan import depth_threshold_of, scene_size

    assert depth_threshold_of(tiny_scene, None) is None
    assert depth_threshold_of(tiny_scene, 0) is None  # the viewer's "off"
    assert depth_threshold_of(tiny_scene, 0.05) == pytest.approx(0.05 * scene_size(tiny_scene))
    with pytest.raises(VizlfError, match="depth_threshold: expected a finite positive number"):
        depth_threshold_of(tiny_scene, -1.0)
