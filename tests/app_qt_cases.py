"""Qt cases of the viewer (pytest-qt), run by ``test_app.py`` in a clean
child process (see there why).  Running this file directly also works:
``python -m pytest tests/app_qt_cases.py``.
"""

import json
import os
import threading
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.qt


@pytest.fixture(autouse=True, scope="module")
def private_settings(tmp_path_factory):
    """QSettings of these tests go to a temporary folder, never the user's."""
    from PySide6.QtCore import QSettings

    folder = tmp_path_factory.mktemp("qsettings")
    QSettings.setDefaultFormat(QSettings.IniFormat)
    for scope in (QSettings.UserScope, QSettings.SystemScope):
        QSettings.setPath(QSettings.IniFormat, scope, str(folder))
    return folder


@pytest.fixture(scope="module")
def main_window(qapp, tiny_scene, xvfb_display):
    """One window for the module (each test resets it: see ``window``)."""
    from PySide6.QtTest import QTest

    from vizlf.app.window import MainWindow

    w = MainWindow(tiny_scene)
    w.resize(1100, 760)
    w.show()
    assert QTest.qWaitForWindowExposed(w)
    yield w
    w.close()


@pytest.fixture
def window(main_window, tiny_scene):
    """The module's window back at the tiny scene with default settings; its
    field caches are kept (so tests do not rebuild what earlier ones built)."""
    from vizlf.appstate import Options
    from vizlf.viz.workbench import Workbench

    w = main_window
    w.state.update(mode="full", slice_channel="cells", slice_layout="single",
                   show_cells=False, options=Options())
    w.load(tiny_scene)
    w.workbench.batch_rays = Workbench.batch_rays
    _idle(w)
    return w


def _idle(window):
    from PySide6.QtWidgets import QApplication

    from vizlf.app.main import wait_idle
    wait_idle(QApplication.instance(), window, timeout=120, settle=0.1)


def _panels(window):
    _idle(window)
    return {name: np.asarray(p.screenshot(return_img=True))
            for name, p in window.plotters.items()}


def _changed(before, after):
    return {k for k in before if before[k].shape != after[k].shape
            or np.abs(before[k].astype(int) - after[k].astype(int)).max() > 0}


def test_every_panel_renders_something(window):
    panels = _panels(window)
    for name, img in panels.items():
        background = img[0, 0]
        assert img.std() > 0, name
        assert np.any(np.any(img != background, axis=-1)), name
    assert window.render_count >= 1
    assert window.state.stats["triangles"] == window.state.scene.n_triangles
    assert window.stats_table.item(1, 1).text() == str(window.state.scene.n_triangles)


def test_mode_change_updates_render_side_and_stats_only(window):
    before = _panels(window)
    renders = window.render_count
    window.mode_box.setCurrentText("culled")
    assert window.state.mode == "culled"
    after = _panels(window)
    # With the scene's n_max the culled image may equal the full one (no
    # holes): the render view is redrawn, the slices are not.
    assert {"side", "scene"} <= _changed(before, after) <= {"render", "side", "scene"}
    assert window.render_count > renders
    # The scene view changed because the marked cells are now highlighted.
    assert "scene-marked" in window.scene_plotter.actors
    assert window.state.stats["cells_marked"] > 0
    before = after
    window.mode_box.setCurrentText("lightfield")
    after = _panels(window)
    assert "render" in _changed(before, after)
    assert not {"uv", "st"} & _changed(before, after)


def test_slider_moves_only_its_slice(window):
    before = _panels(window)
    s_slider = window.index_sliders[2]
    s_slider.setValue((s_slider.value() + 3) % (s_slider.maximum() + 1))
    assert window.state.slice_indices[2] == s_slider.value()
    after = _panels(window)
    assert _changed(before, after) == {"uv"}


def test_clicking_a_render_pixel_selects_its_sample(window):
    before = _panels(window)
    w, h = window.render_plotter.window_size
    assert window.click_render(w / 2, h / 2)
    sel = window.state.selected
    assert sel is not None and window.state.slice_indices == sel
    assert [s.value() for s in window.index_sliders] == list(sel)
    assert "scene-selected-bundle" in window.scene_plotter.actors
    after = _panels(window)
    assert {"scene", "uv", "st"} <= _changed(before, after)
    assert "render" not in _changed(before, after)


def _click(widget, x, y, drag_to=None):
    """A real press and release of the left button at widget pixel (x, y)
    (top-left origin), through Qt and the VTK render window."""
    from PySide6.QtCore import QPoint, Qt
    from PySide6.QtTest import QTest

    QTest.mousePress(widget, Qt.LeftButton, Qt.NoModifier, QPoint(x, y))
    if drag_to is not None:
        QTest.mouseMove(widget, QPoint(*drag_to))
    QTest.mouseRelease(widget, Qt.LeftButton, Qt.NoModifier,
                       QPoint(*(drag_to or (x, y))))


def test_a_real_click_on_the_render_view_selects_and_inspects_a_sample(window):
    assert window.state.selected is None
    window.mode_box.setCurrentText("lightfield")  # builds the light field too
    _idle(window)
    rp = window.render_plotter
    w, h = rp.width(), rp.height()
    # A drag is a camera move, not a selection.
    _click(rp, w // 2, h // 2, drag_to=(w // 2 + 40, h // 2))
    _idle(window)
    assert window.state.selected is None
    _click(rp, w // 2, h // 2)
    _idle(window)
    sel = window.state.selected
    # The sample is the one the handler names for the same display point
    # (VTK's y axis points up).
    pix = window.image_view.display_to_pixel(w / 2, h - h / 2 - 1)
    window.state.selected = None
    assert window.state.select_pixel(*pix) and window.state.selected == sel
    assert "scene-selected-bundle" in window.scene_plotter.actors
    rows = dict(window.sample_rows())
    assert rows["sample (u, v, s, t)"] == str(sel)
    vis = window.workbench.visibility_fields(window.state.options.n_max)[0]
    cells = [int(c) for c in vis.cells[sel] if c >= 0]
    text = rows["cells (hits of 16 lines)"]
    assert text == (", ".join(f"{c} ×{n}" for c, n in zip(cells, vis.counts[sel]))
                    or "none (empty)")
    lf = window.workbench.lightfield(0)
    flat = int(np.ravel_multi_index(sel, lf.shape))
    if lf.empty()[flat]:
        assert rows["light field"] == "empty: every line missed the scene"
    else:
        assert rows["depth (from uv)"] == f"{lf.uv_depth()[flat]:.4f}"
        rgb = tuple(int(x) for x in lf.channels["radiance"][sel])
        assert rows["radiance"].startswith(f"sRGB {rgb}")
        assert {"normal", "coverage"} <= set(rows)
    table = {window.inspector.item(i, 0).text(): window.inspector.item(i, 1).text()
             for i in range(window.inspector.rowCount())}
    assert table == rows


def test_a_real_click_on_a_slice_selects_that_sample(window):
    up = window.uv_plotter
    window.state.slice_indices = (0, 0, 3, 4)
    _idle(window)
    # Click the centre of uv sample (2, 1): where VTK projects it.
    ren = up.renderer
    ren.SetWorldPoint(2.5, 1.5, 0.0, 1.0)
    ren.WorldToDisplay()
    dx, dy, _ = ren.GetDisplayPoint()
    _click(up, int(round(dx)), int(round(up.height() - 1 - dy)))
    _idle(window)
    assert window.state.selected == (2, 1, 3, 4)
    assert dict(window.sample_rows())["sample (u, v, s, t)"] == "(2, 1, 3, 4)"


def test_controls_follow_the_scene_and_the_mode(window):
    from vizlf.appstate import MODES
    st = window.state
    assert st.options.n_max == 2 and window.nmax_spin.maximum() == 2
    kd = window.slice_channel_box.findText("kd")
    item = window.slice_channel_box.model().item(kd)
    assert not item.isEnabled() and "kd channel" in item.toolTip()
    window.mode_box.setCurrentText("full")
    assert not window.method_box.isEnabled() and not window.filter_box.isEnabled()
    window.mode_actions["relight"].trigger()
    assert st.mode == "relight" and window.method_box.isEnabled()
    assert not window.nmax_spin.isEnabled()
    for w in window._tooltips():
        assert w.toolTip(), w
    assert [a.shortcut().toString() for a in window.mode_actions.values()] == \
        [f"Ctrl+{k + 1}" for k in range(len(MODES))]


def test_camera_frame_change_updates_render_side_and_stats(window):
    before = _panels(window)
    stats_before = dict(window.state.stats)
    window.frame_spin.setValue(2)
    after = _panels(window)
    assert {"render", "side", "scene"} <= _changed(before, after)
    assert not {"uv", "st"} & _changed(before, after)
    assert window.state.stats["ms_render"] != stats_before["ms_render"]


def test_rebuild_can_be_cancelled_and_the_ui_stays_responsive(window, qtbot,
                                                              monkeypatch, tmp_path):
    from PySide6.QtCore import QTimer

    wb = window.workbench
    window.mode_box.setCurrentText("culled")
    _idle(window)
    # Hold the worker inside the real build's first progress call until the
    # test lets it go: the build is provably still running meanwhile.
    gate, in_build = threading.Event(), threading.Event()
    build = wb.build_visibility

    def gated_build(n_max, progress=None):
        def gated(done, total):
            in_build.set()
            gate.wait(30)
            progress(done, total)
        return build(n_max, gated)

    monkeypatch.setattr(wb, "build_visibility", gated_build)
    wb.batch_rays = 16  # one sample per caster call
    n_max = window.state.offer.nmax
    # As if it had never been built: nothing in memory, an empty store.
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path / "cache"))
    wb.session._visibility.clear()
    window.ensure_fields()
    assert window.job is not None and window.cancel_button.isVisible()
    qtbot.waitUntil(in_build.is_set, timeout=30000)
    ticks = []
    QTimer.singleShot(0, lambda: ticks.append(window.pool.activeThreadCount()))
    qtbot.waitUntil(lambda: bool(ticks), timeout=5000)
    assert ticks == [1]  # the event loop ran while the worker was busy
    window.cancel_button.click()
    gate.set()
    qtbot.waitUntil(lambda: window.job is None, timeout=60000)
    assert window.statusBar().currentMessage() == "build cancelled"
    assert wb.visibility_fields(n_max) is None
    assert not window.cancel_button.isVisible()
    # Asking again rebuilds to completion and the cache serves it afterwards.
    wb.batch_rays = 81 * 256
    window.ensure_fields()
    qtbot.waitUntil(lambda: window.job is None, timeout=60000)
    assert window.statusBar().currentMessage() in ("built visibility",
                                                   "read stored visibility")
    assert wb.visibility_fields(n_max) is not None


def test_exports(window, tmp_path):
    window.mode_box.setCurrentText("culled")
    _idle(window)
    png = window.export("render", tmp_path / "render.png")
    from PIL import Image

    assert np.asarray(Image.open(png)).shape[:2] == window.image_view.image.shape[:2]
    window.export("uv", tmp_path / "uv.png")
    stats = json.loads(window.export("json", tmp_path / "stats.json").read_text())
    assert stats["cells_marked"] == window.state.stats["cells_marked"]
    rows = (tmp_path / "stats.csv")
    window.export("csv", rows)
    assert rows.read_text().splitlines()[0] == "stat,value"
    from vizlf.errors import VizlfError
    with pytest.raises(VizlfError, match="export: expected render, uv, st, csv or json"):
        window.export("gif", tmp_path / "x.gif")


def test_closing_leaves_no_threads_or_processes(qtbot, tiny_scene, xvfb_display):
    from vizlf.app.window import MainWindow

    def children():
        out = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
                    cmd = (d / "cmdline").read_bytes()
                except OSError:
                    continue
                if int(fields[1]) == os.getpid() and b"Xvfb" not in cmd:
                    out.append(int(d.name))
        return out

    w = MainWindow(tiny_scene)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    assert w.job is not None  # the new window's fields are being built
    w.close()
    assert w.job is None or w.pool.activeThreadCount() == 0
    assert w.pool.activeThreadCount() == 0
    assert children() == []


def test_dragging_the_render_view_moves_the_camera(window):
    from vizlf.viz.convert import camera_from_vtk

    before = _panels(window)
    style = window.render_plotter.iren.interactor.GetInteractorStyle()
    style.InvokeEvent("StartInteractionEvent")
    assert all(a.GetVisibility() for a in window.preview_actors)
    window.render_plotter.camera.Azimuth(25.0)
    style.InvokeEvent("EndInteractionEvent")
    assert not any(a.GetVisibility() for a in window.preview_actors)
    expected = camera_from_vtk(window.render_plotter, size=window.state.camera.size)
    np.testing.assert_allclose(window.state.camera.position, expected.position)
    after = _panels(window)
    assert {"render", "side", "scene"} <= _changed(before, after)


def test_scene_view_camera_can_become_the_render_camera(window):
    cam = window.scene_plotter.camera
    window.use_scene_cam.click()
    np.testing.assert_allclose(window.state.camera.position, cam.position)
    np.testing.assert_allclose(window.state.camera.focal_point, cam.focal_point)


def test_resolution_change_rebuilds_and_going_back_reuses_the_cache(window, qtbot):
    first = window.workbench
    window.st_res_spin.setValue(4)
    window.apply_res.click()
    assert window.state.shape == (4, 4, 4, 4)
    assert window.workbench is not first
    _idle(window)
    assert window.uv_view.image.shape[:2] == (4, 4)
    assert window.workbench.visibility_fields(window.state.options.n_max) is not None
    window.st_res_spin.setValue(8)
    window.apply_res.click()
    assert window.workbench is first and window.job is None
    assert window.state.shape == (4, 4, 8, 8)


def test_unchecking_a_new_light_changes_the_relit_image(window):
    window.mode_box.setCurrentText("relight")
    window.method_box.setCurrentText("A1.1")
    before = _panels(window)
    de_before = window.state.stats["deltaE_mean"]
    names = [window.lights_list.item(i).text() for i in range(window.lights_list.count())]
    new = next(i for i, n in enumerate(names) if "(new," in n)
    from PySide6.QtCore import Qt
    window.lights_list.item(new).setCheckState(Qt.Unchecked)
    assert new not in window.state.options.lights
    after = _panels(window)
    assert _changed(before, after) == {"render"}
    assert window.state.stats["deltaE_mean"] != de_before


def test_export_without_content_is_an_error(window, tmp_path):
    from vizlf.errors import VizlfError
    from vizlf.app.window import write_png

    window.state.slice_channel = "radiance"
    window.workbench.session._lightfields.clear()  # as if the light field was not built
    window.cancel_build(wait=True)
    window.uv_view.refresh()
    assert window.uv_view.image is None
    with pytest.raises(VizlfError, match="uv slice: nothing to export"):
        window.export("uv", tmp_path / "uv.png")
    with pytest.raises(VizlfError, match="export: no image to write yet"):
        write_png(tmp_path / "none.png", None)


def test_open_scene_reports_errors_and_loads_scenes(window, tiny_scene_path, tmp_path):
    window.open_scene(tmp_path / "missing.toml")
    assert "scene file not found" in window.statusBar().currentMessage()
    window.open_scene(tiny_scene_path)
    assert window.state.scene.hash == window.workbench.scene.hash


def test_open_takes_a_mesh_file(window, tmp_path, tiny_scene):
    # An octahedron: the viewer builds the scene around it (both fields).
    v = ["v 1 0 0", "v -1 0 0", "v 0 1 0", "v 0 -1 0", "v 0 0 1", "v 0 0 -1"]
    f = ["f 1 3 5", "f 3 2 5", "f 2 4 5", "f 4 1 5", "f 3 1 6", "f 2 3 6", "f 4 2 6",
         "f 1 4 6"]
    (tmp_path / "octa.obj").write_text("\n".join(v + f) + "\n")
    try:
        window.open_scene(tmp_path / "octa.obj")
        st = window.state
        assert st.scene.n_triangles == 8 and st.offer.visibility
        assert st.offer.lightfield_param is not None
        _idle(window)
        assert window.image_view.image is not None
    finally:
        window.load(tiny_scene)


def test_the_window_warns_when_the_view_is_outside_the_parameterization(
        window, tiny_scene_path, tiny_scene):
    from vizlf.scene import load_scene

    banner = window.coverage_banner
    assert not banner.isVisible() and window.check_coverage() is None
    # A uv rectangle too small for the camera path: no field covers the view.
    small = load_scene(tiny_scene_path, {"parameterizations[0].uv.scale": 0.5})
    render = window.render_plotter.geometry()
    try:
        window.load(small)
        _idle(window)
        assert banner.isVisible()
        assert window.render_plotter.geometry() == render  # nothing moved
        assert banner.text() == (
            "⚠ 100.0% of the object pixels of this view are outside every "
            "parameterization (no field can fill them): the cameras look from beyond "
            "the uv rectangle: raise parameterizations[0].uv.scale or "
            "parameterizations[0].uv.distance, or keep camera_path inside it")
    finally:
        window.load(tiny_scene)
    _idle(window)
    assert not banner.isVisible()


@pytest.mark.parametrize("size", [(1366, 768), (1360, 700)])
def test_every_control_is_on_screen_at_1366x768(qapp, qtbot, tiny_scene, xvfb_display,
                                                size):
    from PySide6.QtWidgets import QWidget

    from vizlf.app.window import MainWindow

    w = MainWindow(tiny_scene)
    qtbot.addWidget(w)
    w.resize(*size)
    w.show()
    qtbot.waitExposed(w)
    _idle(w)
    assert (w.width(), w.height()) == size
    assert not w.controls_scroll.verticalScrollBar().isVisible()
    tabs = w.control_tabs
    for i in range(tabs.count()):
        tabs.setCurrentIndex(i)
        qapp.processEvents()
        page = tabs.widget(i)
        for control in page.findChildren(QWidget):
            if control.parent() is page:
                assert not control.visibleRegion().isEmpty(), (tabs.tabText(i), control)
    w.close()


def test_window_layout_is_saved_and_restored(qtbot, tiny_scene, xvfb_display,
                                             private_settings):
    from PySide6.QtCore import QSettings

    from vizlf.app.window import MainWindow

    settings = QSettings(str(private_settings / "layout.ini"), QSettings.IniFormat)
    w = MainWindow(tiny_scene, settings=settings)
    qtbot.addWidget(w)
    w.resize(1000, 640)
    w.show()
    qtbot.waitExposed(w)
    w.docks["stats"].setFloating(True)
    w.close()
    assert settings.contains("window/geometry") and settings.contains("window/state")
    again = MainWindow(tiny_scene, settings=QSettings(str(private_settings / "layout.ini"),
                                                      QSettings.IniFormat))
    qtbot.addWidget(again)
    again.show()
    qtbot.waitExposed(again)
    assert again.docks["stats"].isFloating()
    assert (again.width(), again.height()) == (1000, 640)
    again.close()


def test_a_deterministic_window_hides_the_timings(qtbot, tiny_scene, xvfb_display):
    from vizlf.app.window import TIMING_KEYS, MainWindow
    from vizlf.viz.workbench import STAT_KEYS

    w = MainWindow(tiny_scene, deterministic=True)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    w.state.mode = "culled"
    _idle(w)
    assert "ms_total" in w.state.stats  # measured, only not shown
    shown = {key for i, (key, _) in enumerate(STAT_KEYS) if not w.stats_table.isRowHidden(i)}
    assert "cells_marked" in shown and not shown & TIMING_KEYS
    from vizlf.errors import VizlfError
    with pytest.raises(VizlfError, match="panel: expected one of uv, st, scene"):
        w.snapshot("toolbar")
    render = w.snapshot("render")
    assert render.shape[:2] == (w.panels["render"].height(), w.panels["render"].width())
    # One panel alone at the size asked for (the rest hidden), not blank.
    for panel, size in (("controls", (420, 500)), ("st", (250, 230))):
        w.show_panel_alone(panel, size)
        _idle(w)
        image = w.snapshot(panel)
        assert image.shape == (size[1], size[0], 3) and image.std() > 10, panel
    with pytest.raises(VizlfError, match=r"size: the render panel cannot be 50x40 pixels "
                                         r"\(it keeps \d+x\d+: its controls' minimum"):
        w.show_panel_alone("render", (50, 40))
    with pytest.raises(VizlfError, match="panel: expected one of uv, st, scene"):
        w.show_panel_alone("toolbar", (50, 40))
    w.close()


def test_false_colour_and_scalar_images_have_a_legend(window):
    window.mode_box.setCurrentText("holes")
    _idle(window)
    legend = window.legends["render"]
    assert legend.isVisible() and "hole" in legend.text()
    assert legend.legend.swatches[0][1] is window.workbench.hole_color
    window.state.update(mode="lightfield")
    window.state.set_options(channel="depth")
    _idle(window)
    # The render view shows what `vizlf render --channel depth` shows.
    assert legend.text().startswith("distance from the camera; ") and \
        "(near)" in legend.text()
    window.state.set_options(channel="radiance")
    _idle(window)
    assert not legend.isVisible()  # the scene's own colours need no key
    slices = window.legends["slices"]
    window.state.slice_channel = "cells"
    _idle(window)
    assert slices.isVisible() and slices.text().startswith("cells: one colour per cell")
    window.state.slice_channel = "normal_z"
    _idle(window)
    assert slices.text() == "normal z; -1 … +1; empty"
    window.state.slice_channel = "radiance"
    _idle(window)
    assert not slices.isVisible()


# Last: QApplication.quit() closes every window, the module's one too.
def test_run_app_opens_the_window_and_returns_when_quit(qapp, tiny_scene, xvfb_display,
                                                        monkeypatch):
    from PySide6.QtCore import QTimer

    from vizlf.app import window as window_module
    from vizlf.app.main import run_app

    shown = []
    show = window_module.MainWindow.show

    def record_show(self):
        shown.append(self)
        show(self)

    monkeypatch.setattr(window_module.MainWindow, "show", record_show)
    visible = []

    def check_and_quit():
        visible.extend(w.isVisible() for w in shown)
        qapp.quit()

    QTimer.singleShot(1500, check_and_quit)
    assert run_app(tiny_scene) == 0
    assert visible == [True] and shown[0].state.scene is tiny_scene
    shown[0].close()
