"""The Qt viewer under Xvfb (pytest-qt), and its commands.

The Qt cases run in a child pytest process: the rest of the suite renders
with EGL, and an EGL context made in a process breaks Qt's GLX contexts
there.  ``test_qt_cases_in_a_clean_process`` starts that child (which starts
its own Xvfb when there is no display) and reports its output on failure.
"""

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
QT_CHILD = os.environ.get("VIZLF_QT_CHILD") == "1"
qt_case = pytest.mark.skipif(not QT_CHILD, reason="runs inside "
                             "test_qt_cases_in_a_clean_process")


def _cli(*args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "vizlf", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _no_display_env():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkXOpenGLRenderWindow"
    return env


@pytest.mark.qt
@pytest.mark.skipif(QT_CHILD, reason="this is the child")
def test_qt_cases_in_a_clean_process():
    env = dict(os.environ, VIZLF_QT_CHILD="1",
               VTK_DEFAULT_OPENGL_WINDOW="vtkXOpenGLRenderWindow")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", str(Path(__file__)), "-m", "qt",
                        "-k", "not clean_process"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-6000:] + r.stderr[-3000:]
    assert re.search(r"\b[1-9]\d* passed", r.stdout), r.stdout[-2000:]


@pytest.mark.qt
def test_snapshot_command_starts_and_stops_its_own_xvfb(tmp_path, tiny_scene_path):
    out = tmp_path / "window.png"
    r = _cli("snapshot", str(tiny_scene_path), "--out", str(out), "--size", "900x600",
             "--mode", "culled", env=_no_display_env())
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"wrote {out} (900x600)" in r.stdout
    m = re.search(r"started Xvfb on :(\d+)", r.stderr)
    assert m, r.stderr[-2000:]
    # Xvfb removes its lock file when it exits: nothing is left running.
    assert not Path(f"/tmp/.X{m.group(1)}-lock").exists()
    from PIL import Image

    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (600, 900, 3)
    assert img.std() > 10
    assert not list(tmp_path.glob(".*tmp*")), "atomic write left a temporary file"


def test_snapshot_rejects_bad_size(tmp_path):
    r = _cli("snapshot", "--out", str(tmp_path / "x.png"), "--size", "0x5")
    assert r.returncode == 2
    assert "size: expected WIDTHxHEIGHT with positive integers, got '0x5'" in r.stderr


def test_app_command_without_display_says_what_to_do():
    r = _cli("app", env=_no_display_env(), timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith(
        "vizlf: error: app: no X display (DISPLAY is unset); use 'vizlf snapshot")


def test_apps_entry_point_help():
    r = subprocess.run([sys.executable, str(ROOT / "apps" / "vizlf_app.py"), "--help"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "open the viewer" in r.stdout.lower()


# -- Qt cases (child process) -------------------------------------------------
@pytest.fixture
def window(qtbot, tiny_scene, xvfb_display):
    from vizlf.app.window import MainWindow

    w = MainWindow(tiny_scene)
    qtbot.addWidget(w)
    w.resize(1100, 760)
    w.show()
    qtbot.waitExposed(w)
    _idle(w)
    yield w
    w.close()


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


@pytest.mark.qt
@qt_case
def test_every_panel_renders_something(window):
    panels = _panels(window)
    for name, img in panels.items():
        background = img[0, 0]
        assert img.std() > 0, name
        assert np.any(np.any(img != background, axis=-1)), name
    assert window.render_count >= 1
    assert window.state.stats["triangles"] == window.state.scene.n_triangles
    assert window.stats_table.item(1, 1).text() == str(window.state.scene.n_triangles)


@pytest.mark.qt
@qt_case
def test_mode_change_updates_render_side_and_stats_only(window):
    before = _panels(window)
    window.mode_box.setCurrentText("culled")
    assert window.state.mode == "culled"
    after = _panels(window)
    assert _changed(before, after) == {"render", "side", "scene"}
    # The scene view changed because the marked cells are now highlighted.
    assert "scene-marked" in window.scene_plotter.actors
    assert window.state.stats["cells_marked"] > 0
    before = after
    window.mode_box.setCurrentText("lightfield")
    after = _panels(window)
    assert "render" in _changed(before, after)
    assert not {"uv", "st"} & _changed(before, after)


@pytest.mark.qt
@qt_case
def test_slider_moves_only_its_slice(window):
    before = _panels(window)
    s_slider = window.index_sliders[2]
    s_slider.setValue((s_slider.value() + 3) % (s_slider.maximum() + 1))
    assert window.state.slice_indices[2] == s_slider.value()
    after = _panels(window)
    assert _changed(before, after) == {"uv"}


@pytest.mark.qt
@qt_case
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


@pytest.mark.qt
@qt_case
def test_camera_frame_change_updates_render_side_and_stats(window):
    before = _panels(window)
    stats_before = dict(window.state.stats)
    window.frame_spin.setValue(2)
    after = _panels(window)
    assert {"render", "side", "scene"} <= _changed(before, after)
    assert not {"uv", "st"} & _changed(before, after)
    assert window.state.stats["ms_render"] != stats_before["ms_render"]


@pytest.mark.qt
@qt_case
def test_rebuild_can_be_cancelled_and_the_ui_stays_responsive(window, qtbot):
    wb = window.workbench
    wb.batch_rays = 4  # one sample per caster call: many progress calls
    window.mode_box.setCurrentText("culled")
    _idle(window)
    window.nmax_spin.setValue(6)
    assert window.job is not None and window.cancel_button.isVisible()
    ticks = []
    timer_done = threading.Event()

    def tick():
        ticks.append(time.monotonic())
        timer_done.set()

    from PySide6.QtCore import QTimer
    QTimer.singleShot(0, tick)
    qtbot.waitUntil(timer_done.is_set, timeout=5000)
    window.cancel_button.click()
    qtbot.waitUntil(lambda: window.job is None, timeout=60000)
    assert window.statusBar().currentMessage() == "build cancelled"
    assert wb.visibility_fields(6) is None
    assert not window.cancel_button.isVisible()
    # Asking again rebuilds to completion and the cache serves it afterwards.
    wb.batch_rays = 81 * 256
    window.ensure_fields()
    qtbot.waitUntil(lambda: window.job is None, timeout=60000)
    assert wb.visibility_fields(6) is not None


@pytest.mark.qt
@qt_case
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
    from vizlf._validation import VizlfError
    with pytest.raises(VizlfError, match="export: expected render, uv, st, csv or json"):
        window.export("gif", tmp_path / "x.gif")


@pytest.mark.qt
@qt_case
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
    w.nmax_spin.setValue(7)
    w.close()
    assert w.job is None or w.pool.activeThreadCount() == 0
    assert w.pool.activeThreadCount() == 0
    assert children() == []
