"""The viewer's main window: linked views around one AppState.

Layout: scene view | render view on top, side view | uv/st slices below,
controls and the stats panel in docks on the right, a progress bar with a
cancel button in the status bar.  Every widget writes to the
:class:`~vizlf.appstate.AppState` and redraws from its events; no widget
talks to another.  Field builds run on a worker thread (``QThreadPool``) and
never block the event loop; rendering (VTK) stays on the GUI thread.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("QT_API", "pyside6")
# The off-screen renderers (vizlf.viz.culling) must use GLX windows here, not
# EGL: an EGL context created before the Qt widgets are shown breaks Qt's
# own OpenGL contexts ("QOpenGLWidget: Failed to make context current").
os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkXOpenGLRenderWindow"

from PySide6 import QtCore, QtGui, QtWidgets  # noqa: E402
from pyvistaqt import QtInteractor  # noqa: E402

from vizlf import _io, _signals  # noqa: E402
from vizlf.errors import VizlfError  # noqa: E402
from vizlf.appstate import (FILTERS, METHODS, MODE_FIELDS, MODES,  # noqa: E402
                            RENDER_CHANNELS, SLICE_CHANNELS, SLICE_LAYOUTS, AppState)
from vizlf.app.legend import LegendBar  # noqa: E402
from vizlf.viz.channels import field_channel_legend, field_channel_rgb  # noqa: E402
from vizlf.viz.convert import apply_camera, camera_from_vtk  # noqa: E402
from vizlf.viz.views import ImageView, SceneView, SideView, SliceView, mesh_polydata  # noqa: E402
from vizlf.viz.workbench import STAT_KEYS, BuildCancelled, Workbench  # noqa: E402

#: Stats that vary from run to run (hidden in a deterministic window).
TIMING_KEYS = frozenset(k for k, _ in STAT_KEYS if k.startswith("ms_") or k == "time_pct")



class ClickFilter(QtCore.QObject):
    """Calls ``on_click(x, y)`` (VTK display coordinates: device pixels from
    the bottom-left) when the left button is pressed and released on
    ``widget`` without moving more than :attr:`slop` pixels in between (a
    drag rotates the camera instead).  The events still reach VTK."""

    slop = 2

    def __init__(self, widget, on_click):
        super().__init__(widget)
        self.widget, self.on_click = widget, on_click
        self._press = None
        widget.installEventFilter(self)

    def eventFilter(self, obj, event) -> bool:
        kind = event.type()
        if kind in (QtCore.QEvent.MouseButtonPress, QtCore.QEvent.MouseButtonRelease) \
                and event.button() == QtCore.Qt.LeftButton:
            pos = event.position()
            if kind == QtCore.QEvent.MouseButtonPress:
                self._press = (pos.x(), pos.y())
            elif self._press is not None:
                moved = max(abs(pos.x() - self._press[0]), abs(pos.y() - self._press[1]))
                self._press = None
                if moved <= self.slop:
                    # The conversion QVTKRenderWindowInteractor applies.
                    scale = self.widget.devicePixelRatioF()
                    self.on_click(pos.x() * scale,
                                  (self.widget.height() - pos.y() - 1) * scale)
        return False


class _BuildSignals(QtCore.QObject):
    progress = QtCore.Signal(int, int)
    done = QtCore.Signal(str)
    failed = QtCore.Signal(str)
    cancelled = QtCore.Signal()


class BuildJob(QtCore.QRunnable):
    """Runs ``work(progress)`` on a pool thread; ``cancel()`` makes the next
    progress call raise :class:`BuildCancelled`.  ``done`` carries what
    ``work`` returns (a status message), else ``built NAME``."""

    def __init__(self, name: str, work):
        super().__init__()
        self.name = name
        self.work = work
        self.signals = _BuildSignals()
        self._cancel = False
        self.setAutoDelete(False)

    def cancel(self) -> None:
        self._cancel = True

    def _progress(self, done: int, total: int) -> None:
        if self._cancel:
            raise BuildCancelled(self.name)
        self.signals.progress.emit(int(done), int(total))

    def run(self) -> None:
        try:
            message = self.work(self._progress)
        except BuildCancelled:
            self.signals.cancelled.emit()
        except Exception as exc:  # reported in the status bar, never lost
            self.signals.failed.emit(f"{self.name}: {exc}")
        else:
            self.signals.done.emit(message or f"built {self.name}")


def _interactor(parent) -> QtInteractor:
    # off_screen=False explicitly: the test suite sets pyvista.OFF_SCREEN.
    qi = QtInteractor(parent, off_screen=False, auto_update=False)
    qi.setMinimumSize(220, 200)
    return qi


class MainWindow(QtWidgets.QMainWindow):
    """The viewer.

    ``job_started(name)`` and ``job_ended(message)`` tell what the build
    worker does (the status bar shows the same).

    Parameters
    ----------
    scene : vizlf.scene.Scene
    state : AppState, optional (a new one otherwise).
    settings : QtCore.QSettings, optional: the window's geometry and dock
        layout are restored from it and saved to it on close (none: the
        default layout, nothing saved; what snapshots and tests use).
    deterministic : hide everything that differs between two runs of the
        same view (the timings), so that screenshots are byte-identical.
    """

    #: QSettings keys of the saved layout.
    SETTINGS_KEYS = ("window/geometry", "window/state")
    job_started = QtCore.Signal(str)
    job_ended = QtCore.Signal(str)

    def __init__(self, scene, state: AppState | None = None, parent=None, *,
                 settings: QtCore.QSettings | None = None, deterministic: bool = False):
        super().__init__(parent)
        self.settings, self.deterministic = settings, bool(deterministic)
        self.setWindowTitle("vizlf")
        self.state = state or AppState()
        self.pool = QtCore.QThreadPool(self)
        self.pool.setMaxThreadCount(1)
        self.job: BuildJob | None = None
        #: The message of the last build that failed (a memory limit...), for
        #: ``vizlf snapshot``, which must not exit 0 on a refused build.
        self.build_error: str | None = None
        self.workbench: Workbench | None = None
        self._workbenches: dict[str, Workbench] = {}
        self.last_result = None
        self.render_count = 0
        self._render_pending = False
        self._side_placed = False
        self._build_ui()
        self.load(scene)
        if settings is not None:
            geometry, layout = (settings.value(k) for k in self.SETTINGS_KEYS)
            if geometry is not None:
                self.restoreGeometry(geometry)
            if layout is not None:
                self.restoreState(layout)

    # -- construction --------------------------------------------------
    def _build_ui(self) -> None:
        central = QtWidgets.QWidget(self)
        grid = QtWidgets.QGridLayout(central)
        grid.setContentsMargins(2, 2, 2, 2)
        self.scene_plotter = _interactor(central)
        self.render_plotter = _interactor(central)
        self.side_plotter = _interactor(central)
        slices = QtWidgets.QWidget(central)
        sl = QtWidgets.QHBoxLayout(slices)
        sl.setContentsMargins(0, 0, 0, 0)
        self.uv_plotter = _interactor(slices)
        self.st_plotter = _interactor(slices)
        sl.addWidget(self.uv_plotter)
        sl.addWidget(self.st_plotter)
        #: Keys of the render view's and the slices' colours.
        self.legends: dict[str, LegendBar] = {}
        #: What ``vizlf snapshot --panel NAME`` can grab alone.
        self.panels = {"uv": self.uv_plotter, "st": self.st_plotter}
        #: Says, like `vizlf render`/`snapshot`, which share of the view's
        #: object pixels no parameterization covers and what to change.
        self.coverage_banner = QtWidgets.QLabel(central)
        self.coverage_banner.setWordWrap(True)
        self.coverage_banner.setStyleSheet(
            "QLabel { background: #fff3b0; color: #4a3800; border: 1px solid #c9a400; "
            "padding: 3px; }")
        # Its room is kept when hidden and its height fixed (three lines, the
        # advice's length at the default width; the tooltip has it all): the
        # views never move when it comes and goes, so a click lands where
        # the user aimed.
        policy = self.coverage_banner.sizePolicy()
        policy.setRetainSizeWhenHidden(True)
        self.coverage_banner.setSizePolicy(policy)
        self.coverage_banner.setAlignment(QtCore.Qt.AlignLeft | QtCore.Qt.AlignTop)
        self.coverage_banner.setFixedHeight(
            3 * self.coverage_banner.fontMetrics().lineSpacing() + 10)
        self.coverage_banner.setVisible(False)
        self._coverage_key = None
        grid.addWidget(self.coverage_banner, 0, 0, 1, 2)
        for (r, c), (title, w) in {(1, 0): ("Scene", self.scene_plotter),
                                   (1, 1): ("Render", self.render_plotter),
                                   (2, 0): ("Side view", self.side_plotter),
                                   (2, 1): ("Slices", slices)}.items():
            box = QtWidgets.QGroupBox(title, central)
            lay = QtWidgets.QVBoxLayout(box)
            lay.setContentsMargins(2, 2, 2, 2)
            lay.addWidget(w)
            if title in ("Render", "Slices"):
                self.legends[title.lower()] = LegendBar(box)
                lay.addWidget(self.legends[title.lower()])
            grid.addWidget(box, r, c)
            self.panels[title.split()[0].lower()] = box
        self.setCentralWidget(central)
        self.plotters = {"scene": self.scene_plotter, "render": self.render_plotter,
                         "side": self.side_plotter, "uv": self.uv_plotter,
                         "st": self.st_plotter}
        self.image_view = ImageView(self.render_plotter)
        self.side_view = None
        self._build_dock()
        self._build_menus()
        self._build_status()
        self._connect_render_view()

    def _combo(self, items, on_change) -> QtWidgets.QComboBox:
        box = QtWidgets.QComboBox()
        box.addItems(list(items))
        box.currentTextChanged.connect(on_change)
        return box

    def _spin(self, lo, hi, on_change) -> QtWidgets.QSpinBox:
        box = QtWidgets.QSpinBox()
        box.setRange(lo, hi)
        box.valueChanged.connect(on_change)
        return box

    def _build_dock(self) -> None:
        st = self.state
        self.mode_box = self._combo(MODES, self._set_mode)
        self.filter_box = self._combo(FILTERS, lambda v: st.set_options(filter=v))
        self.ratio_spin = self._spin(1, 32, lambda v: st.set_options(ratio=v))
        self.nmax_spin = self._spin(1, 16, lambda v: st.set_options(n_max=v))
        self.temporal_spin = self._spin(1, 32, lambda v: st.set_options(temporal=v))
        self.channel_box = self._combo(RENDER_CHANNELS,
                                       lambda v: st.set_options(channel=v))
        self.method_box = self._combo(METHODS, lambda v: st.set_options(method=v))
        self.threshold_spin = QtWidgets.QDoubleSpinBox()
        self.threshold_spin.setDecimals(3)
        self.threshold_spin.setRange(0.0, 1e6)
        self.threshold_spin.setSingleStep(0.05)
        self.threshold_spin.setSpecialValueText("off")
        self.threshold_spin.valueChanged.connect(
            lambda v: st.set_options(depth_threshold=float(v)))
        self.after_box = QtWidgets.QCheckBox("interpolate after lighting")
        self.after_box.toggled.connect(lambda v: st.set_options(after_lighting=bool(v)))
        self.highlights_box = QtWidgets.QCheckBox("highlights only")
        self.highlights_box.toggled.connect(
            lambda v: st.set_options(highlights_only=bool(v)))
        self.param_box = QtWidgets.QComboBox()
        self.param_box.currentIndexChanged.connect(self._on_param)
        self.lights_list = QtWidgets.QListWidget()
        self.lights_list.setMaximumHeight(48)
        self.lights_list.itemChanged.connect(self._on_lights)
        self.frame_spin = self._spin(0, 0, self._on_frame)
        self.use_scene_cam = QtWidgets.QPushButton("Render from scene-view camera")
        self.use_scene_cam.clicked.connect(self._take_scene_camera)
        self.show_cells_box = QtWidgets.QCheckBox("show non-empty cells")
        self.show_cells_box.toggled.connect(lambda v: setattr(st, "show_cells", v))
        self.slice_channel_box = self._combo(SLICE_CHANNELS,
                                             lambda v: setattr(st, "slice_channel", v))
        self.layout_box = self._combo(SLICE_LAYOUTS,
                                      lambda v: setattr(st, "slice_layout", v))
        self.index_sliders = []
        for k, axis in enumerate("uvst"):
            s = QtWidgets.QSlider(QtCore.Qt.Horizontal)
            s.valueChanged.connect(lambda v, k=k: self._on_slider(k, v))
            self.index_sliders.append(s)
        self.st_res_spin = self._spin(1, 512, lambda _v: None)
        self.uv_res_spin = self._spin(1, 512, lambda _v: None)
        self.apply_res = QtWidgets.QPushButton("Rebuild at this resolution")
        self.apply_res.clicked.connect(self._apply_resolution)
        culled, relit = ("culled", "holes"), ("relight", "deltae")
        #: The modes each method control applies to (disabled in the others).
        self._applies = {
            self.filter_box: culled + ("lightfield",) + relit,
            self.ratio_spin: culled + ("trace",), self.nmax_spin: culled,
            self.temporal_spin: culled, self.channel_box: ("lightfield",),
            self.method_box: relit, self.lights_list: relit, self.threshold_spin: relit,
            self.after_box: relit, self.highlights_box: relit}
        for w, tip in self._tooltips().items():
            w.setToolTip(tip)
        # Three short pages rather than one long form: at 1366x768 every
        # control is on screen without scrolling (tested).
        pages = {
            "Render": (("mode", self.mode_box), ("filter", self.filter_box),
                       ("ratio 1:", self.ratio_spin), ("n_max", self.nmax_spin),
                       ("temporal frames", self.temporal_spin),
                       ("channel", self.channel_box), ("method", self.method_box),
                       ("lights", self.lights_list),
                       ("depth threshold", self.threshold_spin),
                       ("", self.after_box), ("", self.highlights_box)),
            "Slices": (("slice channel", self.slice_channel_box),
                       ("slice layout", self.layout_box),
                       *[(f"{a} index", s) for a, s in zip("uvst", self.index_sliders)]),
            "Scene": (("parameterization", self.param_box),
                      ("camera frame", self.frame_spin), ("", self.use_scene_cam),
                      ("", self.show_cells_box), ("uv resolution", self.uv_res_spin),
                      ("st resolution", self.st_res_spin), ("", self.apply_res))}
        self.control_tabs = QtWidgets.QTabWidget()
        for title, rows in pages.items():
            page = QtWidgets.QWidget()
            form = QtWidgets.QFormLayout(page)
            for label, w in rows:
                form.addRow(label, w)
            self.control_tabs.addTab(page, title)
        panel = self.control_tabs
        self.stats_table = QtWidgets.QTableWidget(len(STAT_KEYS), 2)
        self.stats_table.setHorizontalHeaderLabels(["stat", "value"])
        self.stats_table.verticalHeader().setVisible(False)
        for i, (_, label) in enumerate(STAT_KEYS):
            self.stats_table.setItem(i, 0, QtWidgets.QTableWidgetItem(label))
            self.stats_table.setItem(i, 1, QtWidgets.QTableWidgetItem(""))
        self.stats_table.horizontalHeader().setStretchLastSection(True)
        self.stats_table.verticalHeader().setDefaultSectionSize(19)
        self.stats_table.setWordWrap(False)
        self.stats_table.resizeColumnToContents(0)
        controls = QtWidgets.QDockWidget("Controls", self)
        controls.setObjectName("controls")
        self.controls_scroll = scroll = QtWidgets.QScrollArea()
        scroll.setWidget(panel)
        scroll.setWidgetResizable(True)
        # The controls get the height they need; the stats and sample docks
        # below take what is left (the scroll bar only on tiny screens).
        scroll.setMinimumHeight(min(panel.sizeHint().height() + 4, 480))
        controls.setWidget(scroll)
        stats = QtWidgets.QDockWidget("Stats", self)
        stats.setObjectName("stats")
        stats.setWidget(self.stats_table)
        self.inspector = QtWidgets.QTableWidget(0, 2)
        self.inspector.setHorizontalHeaderLabels(["selected sample", ""])
        self.inspector.verticalHeader().setVisible(False)
        self.inspector.horizontalHeader().setStretchLastSection(True)
        self.inspector.setWordWrap(True)
        self.inspector.setToolTip("What the selected sample stores: its indices, the "
                                  "cells its lines hit (visibility field) and its "
                                  "light-field channels.  Click a render or slice pixel "
                                  "to select one.")
        inspector = QtWidgets.QDockWidget("Sample", self)
        inspector.setObjectName("sample")
        inspector.setWidget(self.inspector)
        self.addDockWidget(QtCore.Qt.RightDockWidgetArea, controls)
        self.splitDockWidget(controls, stats, QtCore.Qt.Vertical)
        self.tabifyDockWidget(stats, inspector)
        self.docks = {"controls": controls, "stats": stats, "sample": inspector}
        self.panels.update(self.docks)
        self.resizeDocks([controls, stats], [3, 2], QtCore.Qt.Vertical)
        panel.setMinimumWidth(330)
        self.resizeDocks([controls], [360], QtCore.Qt.Horizontal)

    def _tooltips(self) -> dict:
        return {
            self.mode_box: "What the render view shows: full geometry, visibility-culled "
                           "(cells looked up in the visibility field), tracing (cells hit "
                           "by rays), a light-field channel, a relit image, the hole map "
                           "or the ΔE map against the ray-traced reference (Ctrl+1..7)",
            self.filter_box: "Postfilter over the neighbouring samples: union of their "
                             "cells (visibility) or interpolation (light field)",
            self.ratio_spin: "Rays per pixel block: one ray per ratio×ratio pixels",
            self.nmax_spin: "Cells per sample used from the visibility field (at most "
                            "the scene's [fields.visibility] nmax)",
            self.temporal_spin: "Union of the marks of the last N frames",
            self.channel_box: "Light-field channel shown by the 'lightfield' mode",
            self.method_box: "Relighting method (thesis Table 4.1) of 'relight' and "
                             "'deltae'",
            self.lights_list: "Lights of the relit image (new lights are added to "
                              "the captured ones)",
            self.threshold_spin: "Depth threshold of the interpolation (0 = off)",
            self.after_box: "Interpolate the relit colours instead of the channels",
            self.highlights_box: "Add only the new lights' highlights",
            self.param_box: "Active two-plane parameterization",
            self.frame_spin: "Camera of the scene's path (Alt+Left / Alt+Right)",
            self.use_scene_cam: "Render from where the scene view looks",
            self.show_cells_box: "Draw the non-empty cells in the scene view",
            self.slice_channel_box: "Field channel the uv/st slices show",
            self.layout_box: "One slice, or a 5×5 mosaic of slices",
            **{s: f"Fixed {a} index of the slices" for a, s in
               zip("uvst", self.index_sliders)},
            self.uv_res_spin: "Samples per side of the uv plane (Rebuild to apply)",
            self.st_res_spin: "Samples per side of the st plane (Rebuild to apply)",
            self.apply_res: "Reload the scene at these plane resolutions and rebuild"}

    def _build_menus(self) -> None:
        menu = self.menuBar().addMenu("&File")
        for text, slot in (("&Open scene or mesh...", self._open_dialog),
                           ("Export &render PNG...", lambda: self._export_dialog("render")),
                           ("Export uv &slice PNG...", lambda: self._export_dialog("uv")),
                           ("Export s&t slice PNG...", lambda: self._export_dialog("st")),
                           ("Export stats &CSV...", lambda: self._export_dialog("csv")),
                           ("Export stats &JSON...", lambda: self._export_dialog("json")),
                           ("&Quit", self.close)):
            menu.addAction(text).triggered.connect(slot)
        view = self.menuBar().addMenu("&View")
        self.mode_actions = {}
        for k, mode in enumerate(MODES):
            act = view.addAction(f"Mode: {mode}")
            act.setShortcut(QtGui.QKeySequence(f"Ctrl+{k + 1}"))
            act.triggered.connect(lambda _c=False, m=mode: self._set_mode(m))
            self.mode_actions[mode] = act
        view.addSeparator()
        for text, keys, step in (("Next camera frame", "Alt+Right", 1),
                                 ("Previous camera frame", "Alt+Left", -1)):
            act = view.addAction(text)
            act.setShortcut(QtGui.QKeySequence(keys))
            act.triggered.connect(lambda _c=False, d=step: self.frame_spin.setValue(
                self.frame_spin.value() + d))

    def _set_mode(self, mode: str) -> None:
        try:
            self.state.mode = mode
        except VizlfError as exc:  # a mode the scene does not build a field for
            self.statusBar().showMessage(str(exc))

    def _build_status(self) -> None:
        self.progress = QtWidgets.QProgressBar()
        self.progress.setMaximumWidth(240)
        self.progress.setVisible(False)
        self.cancel_button = QtWidgets.QPushButton("Cancel")
        self.cancel_button.setVisible(False)
        self.cancel_button.clicked.connect(self.cancel_build)
        self.statusBar().addPermanentWidget(self.progress)
        self.statusBar().addPermanentWidget(self.cancel_button)

    def _connect_render_view(self) -> None:
        iren = self.render_plotter.iren.interactor
        style = iren.GetInteractorStyle()
        style.AddObserver("StartInteractionEvent", lambda *_: self._preview(True))
        style.AddObserver("EndInteractionEvent", lambda *_: self._camera_from_render())
        self.render_plotter.installEventFilter(self)
        # Clicks are read from the Qt mouse events: pyvista's interactor
        # style captures the VTK button events once a press starts a
        # rotation, so the interactor's release observers never run.
        self._clicks = [ClickFilter(self.render_plotter, self.click_render),
                        ClickFilter(self.uv_plotter, lambda x, y: self.uv_view.select_at(x, y)),
                        ClickFilter(self.st_plotter, lambda x, y: self.st_view.select_at(x, y))]

    def eventFilter(self, obj, event) -> bool:
        # The letterboxed image depends on the render view's aspect.
        if obj is self.render_plotter and event.type() == QtCore.QEvent.Resize \
                and self.image_view.image is not None:
            QtCore.QTimer.singleShot(0, self._reletterbox)
        return super().eventFilter(obj, event)

    def _reletterbox(self) -> None:
        if self.image_view.image is not None and self.workbench is not None:
            self.image_view.show(self.image_view.image)
            self.render_plotter.render()

    # -- scene ---------------------------------------------------------------
    def load(self, scene) -> None:
        """Show a new scene: new workbench, views reset, fields rebuilt."""
        self.cancel_build(wait=True)
        st = self.state
        for view in (getattr(self, "scene_view", None), getattr(self, "uv_view", None),
                     getattr(self, "st_view", None)):
            if view is not None:
                view.disconnect()
        # One workbench per scene version: going back to a resolution reuses
        # its cells, renderer and built fields.
        self.workbench = self._workbenches.get(scene.hash)
        if self.workbench is None:
            self.workbench = self._workbenches[scene.hash] = Workbench(scene)
        st.set_scene(scene)
        for p in self.plotters.values():
            p.clear()
        wb = self.workbench
        self.scene_view = SceneView(self.scene_plotter, st, wb.cells)
        self.uv_view = SliceView(self.uv_plotter, st, "uv", self._channel)
        self.st_view = SliceView(self.st_plotter, st, "st", self._channel)
        self.side_view = SideView(self.side_plotter, wb.meshes, wb.colors)
        self._side_placed = False
        self._setup_render_scene(scene)
        self._sync_widgets()
        self._connect_state_once()
        self._show_slice_legend()
        self.schedule_render()
        self.ensure_fields()

    def _setup_render_scene(self, scene) -> None:
        """Mesh actors in the render view, visible only while dragging (a live
        preview; the computed image is shown otherwise)."""
        self.preview_actors = []
        for k, (mesh, color) in enumerate(zip(self.workbench.meshes,
                                              self.workbench.colors)):
            actor = self.render_plotter.add_mesh(mesh_polydata(mesh), color=color,
                                                 name=f"preview{k}", reset_camera=False)
            actor.SetVisibility(False)
            self.preview_actors.append(actor)
        self.render_plotter.set_background(tuple(self.workbench.background / 255.0))
        self.image_view.pad = self.workbench.background
        apply_camera(self.render_plotter, self.state.camera, set_size=False)

    def _connect_state_once(self) -> None:
        if getattr(self, "_state_connected", False):
            return
        self._state_connected = True
        ev = self.state.events
        ev.camera.connect(self._on_camera)
        for name in ("mode", "options", "param_index"):
            getattr(ev, name).connect(lambda _v: self._on_render_inputs())
        ev.stats.connect(self._show_stats)
        ev.selected.connect(lambda _v: self.show_sample())
        for name in ("slice_channel", "param_index"):
            getattr(ev, name).connect(lambda _v: self._show_slice_legend())
        ev.selected.connect(lambda v: v is not None and self.docks["sample"].raise_())
        for name in ("mode", "options", "slice_channel", "slice_layout",
                     "slice_indices", "show_cells", "param_index"):
            getattr(ev, name).connect(lambda _v: self._sync_widgets())

    def _show_slice_legend(self) -> None:
        st, wb = self.state, self.workbench
        shown = wb is not None and self.uv_view.image is not None
        self.legends["slices"].set_legend(
            field_channel_legend(st.slice_channel, wb.lightfield(st.param_index))
            if shown else None)

    def _channel(self, name):
        wb, st = self.workbench, self.state
        vis = wb.visibility_fields(st.options.n_max)
        return field_channel_rgb(name, lightfield=wb.lightfield(st.param_index),
                                 visibility=None if vis is None else vis[st.param_index])

    def _sync_widgets(self) -> None:
        """Widgets show the state's values (signals blocked: no echo)."""
        st, opt = self.state, self.state.options
        shape = st.shape or (1, 1, 1, 1)
        pairs = [(self.mode_box, st.mode), (self.filter_box, opt.filter),
                 (self.channel_box, opt.channel), (self.method_box, opt.method),
                 (self.slice_channel_box, st.slice_channel or ""),
                 (self.layout_box, st.slice_layout)]
        for box, value in pairs:
            box.blockSignals(True)
            box.setCurrentText(value)
            box.blockSignals(False)
        # What the scene does not build is disabled, with the reason.
        for box, kind in ((self.mode_box, "mode"), (self.channel_box, "channel"),
                          (self.method_box, "method"),
                          (self.slice_channel_box, "slice_channel")):
            for i in range(box.count()):
                reason = None if st.scene is None else \
                    st.offer.why_not(kind, box.itemText(i), st.param_index)
                item = box.model().item(i)
                item.setEnabled(reason is None)
                item.setToolTip(reason or "")
        for mode, act in self.mode_actions.items():
            act.setEnabled(st.scene is None or st.offer.why_not("mode", mode,
                                                                st.param_index) is None)
        self.slice_channel_box.setEnabled(st.slice_channel is not None)
        self.nmax_spin.setMaximum(max(st.offer.nmax, 1))
        for widget, modes in self._applies.items():
            widget.setEnabled(st.mode in modes)
        for spin, value in ((self.ratio_spin, opt.ratio), (self.nmax_spin, opt.n_max),
                            (self.temporal_spin, opt.temporal)):
            spin.blockSignals(True)
            spin.setValue(value)
            spin.blockSignals(False)
        for s, n, i in zip(self.index_sliders, shape, st.slice_indices):
            s.blockSignals(True)
            s.setRange(0, n - 1)
            s.setValue(i)
            s.blockSignals(False)
        n_frames = len(st.camera_frames())
        self.frame_spin.blockSignals(True)
        self.frame_spin.setRange(0, max(n_frames - 1, 0))
        self.frame_spin.blockSignals(False)
        for box, value in ((self.show_cells_box, st.show_cells),
                           (self.after_box, opt.after_lighting),
                           (self.highlights_box, opt.highlights_only)):
            box.blockSignals(True)
            box.setChecked(value)
            box.blockSignals(False)
        self.threshold_spin.blockSignals(True)
        self.threshold_spin.setValue(opt.depth_threshold)
        self.threshold_spin.blockSignals(False)
        self.param_box.blockSignals(True)
        names = [tp.name for tp in st.scene.parameterizations] if st.scene else []
        if [self.param_box.itemText(i) for i in range(self.param_box.count())] != names:
            self.param_box.clear()
            self.param_box.addItems(names)
        self.param_box.setCurrentIndex(st.param_index)
        self.param_box.blockSignals(False)
        self.lights_list.blockSignals(True)
        labels = [f"{lt.name} ({lt.role}, {lt.kind})"
                  for lt in (st.scene.lights if st.scene else ())]
        if [self.lights_list.item(i).text() for i in range(self.lights_list.count())] \
                != labels:
            self.lights_list.clear()
            for label in labels:
                item = QtWidgets.QListWidgetItem(label)
                item.setFlags(item.flags() | QtCore.Qt.ItemIsUserCheckable)
                self.lights_list.addItem(item)
        for i in range(self.lights_list.count()):
            self.lights_list.item(i).setCheckState(
                QtCore.Qt.Checked if i in opt.lights else QtCore.Qt.Unchecked)
        self.lights_list.blockSignals(False)
        tp = st.parameterization
        if tp is not None:
            for spin, res in ((self.uv_res_spin, tp.uv.resolution[0]),
                              (self.st_res_spin, tp.st.resolution[0])):
                spin.blockSignals(True)
                spin.setValue(res)
                spin.blockSignals(False)

    # -- widget -> state -------------------------------------------------
    def _on_slider(self, k: int, value: int) -> None:
        idx = list(self.state.slice_indices)
        idx[k] = value
        self.state.slice_indices = tuple(idx)

    def _on_param(self, index: int) -> None:
        if index >= 0:
            self.state.param_index = index

    def _on_lights(self, _item) -> None:
        checked = tuple(i for i in range(self.lights_list.count())
                        if self.lights_list.item(i).checkState() == QtCore.Qt.Checked)
        self.state.set_options(lights=checked)

    def _on_frame(self, k: int) -> None:
        frames = self.state.camera_frames()
        if 0 <= k < len(frames):
            self.state.camera = frames[k]

    def _take_scene_camera(self) -> None:
        self.state.camera = camera_from_vtk(self.scene_plotter, size=self.state.camera.size)

    def _camera_from_render(self) -> None:
        self._preview(False)
        self.state.camera = camera_from_vtk(self.render_plotter,
                                            size=self.state.camera.size)

    def _preview(self, on: bool) -> None:
        for actor in self.preview_actors:
            actor.SetVisibility(on)
        ren = self.render_plotter.renderer
        if on:
            ren.TexturedBackgroundOff()
        elif self.image_view.image is not None:
            ren.TexturedBackgroundOn()

    def click_render(self, x: float, y: float) -> bool:
        """A click at display position ``(x, y)`` of the render view (pixels
        from the bottom-left) selects the sample of that pixel's ray."""
        pix = self.image_view.display_to_pixel(x, y)
        return pix is not None and self.state.select_pixel(*pix)

    def _apply_resolution(self) -> None:
        """Reload the scene with the new plane resolutions (a rebuild)."""
        from vizlf.scene import load_scene

        st = self.state
        i = st.param_index
        uv, sres = self.uv_res_spin.value(), self.st_res_spin.value()
        overrides = {f"parameterizations[{i}].uv.resolution": [uv, uv],
                     f"parameterizations[{i}].st.resolution": [sres, sres]}
        try:
            scene = load_scene(st.scene.path, overrides)
        except VizlfError as exc:
            self.statusBar().showMessage(str(exc))
            return
        camera = st.camera
        self.load(scene)
        st.camera = camera

    # -- state -> views --------------------------------------------------
    def _on_camera(self, camera) -> None:
        apply_camera(self.render_plotter, camera, set_size=False)
        self.schedule_render()

    def _on_render_inputs(self) -> None:
        self.schedule_render()
        self.ensure_fields()

    def schedule_render(self) -> None:
        """Render once the current burst of state changes is over."""
        if not self._render_pending:
            self._render_pending = True
            QtCore.QTimer.singleShot(0, self.render_now)

    def render_now(self) -> None:
        self._render_pending = False
        if self.workbench is None:
            return
        try:
            result = self.workbench.render(self.state)
        except VizlfError as exc:
            self.statusBar().showMessage(str(exc))
            return
        self.last_result = result
        self.render_count += 1
        self.image_view.show(result.image)
        self.legends["render"].set_legend(result.legend)
        self.render_plotter.add_text(result.message, position="upper_left", font_size=9,
                                     color="white", name="render-message")
        self.render_plotter.render()
        marked = None if result.marks is None else np.flatnonzero(result.marks)
        self.state.update(marked_cells=marked, stats=result.stats)
        cam = self.state.camera
        side_cam = None if self._side_placed else self.workbench.side_camera(cam)
        self.side_view.show(cam, result.triangles, side_cam)
        self._side_placed = True
        self.side_plotter.render()
        for p in (self.scene_plotter, self.uv_plotter, self.st_plotter):
            p.render()
        self.check_coverage()

    def check_coverage(self) -> str | None:
        """Show (or hide) the banner warning that object pixels of the current
        view fall outside every parameterization, with the share and the
        scene keys to change (:func:`vizlf.geometry.coverage.check_scene`,
        as the CLI's commands warn); returns its text.  Checked once per
        scene and camera."""
        from vizlf.geometry.coverage import check_scene

        st, wb = self.state, self.workbench
        key = (wb.scene.hash, json.dumps(st.camera.to_dict()))
        if key != self._coverage_key:
            self._coverage_key = key
            message = check_scene(wb.scene, wb.caster, [st.camera], "this view")[1]
            self.coverage_banner.setText(f"⚠ {message}" if message else "")
            self.coverage_banner.setToolTip(message or "")
            self.coverage_banner.setVisible(message is not None)
        text = self.coverage_banner.text()
        return text[2:] if text else None

    def _show_stats(self, stats: dict) -> None:
        # Only the numbers the current mode measures are listed, and no
        # timings in a deterministic window.
        if self.deterministic:
            stats = {k: v for k, v in stats.items() if k not in TIMING_KEYS}
        for i, (key, _) in enumerate(STAT_KEYS):
            v = stats.get(key, "")
            text = f"{v:.2f}" if isinstance(v, float) else str(v)
            self.stats_table.item(i, 1).setText(text)
            self.stats_table.setRowHidden(i, key not in stats)

    def sample_rows(self) -> list[tuple[str, str]]:
        """The inspector's rows for the selected sample (none without one)."""
        from vizlf.viz.inspector import sample_rows

        st, wb = self.state, self.workbench
        if st.selected is None or wb is None:
            return []
        vis = wb.visibility_fields(st.options.n_max)
        lf = wb.lightfield(st.param_index)
        offered = {"visibility": st.offer.visibility,
                   "lightfield": st.offer.lightfield_param == st.param_index}
        have = {"visibility": vis is not None, "lightfield": lf is not None}
        return sample_rows(st.parameterization, st.selected,
                           visibility=None if vis is None else vis[st.param_index],
                           lightfield=lf,
                           not_built=[k for k in offered if offered[k] and not have[k]])

    def show_sample(self) -> None:
        rows = self.sample_rows()
        self.inspector.setRowCount(len(rows))
        for i, (label, text) in enumerate(rows):
            self.inspector.setItem(i, 0, QtWidgets.QTableWidgetItem(label))
            item = QtWidgets.QTableWidgetItem(text)
            item.setToolTip(text)
            self.inspector.setItem(i, 1, item)
        self.inspector.resizeColumnToContents(0)
        self.inspector.resizeRowsToContents()

    # -- builds --------------------------------------------------------------
    def missing_fields(self) -> list[str]:
        """Fields the current mode or slice channel needs and the workbench
        lacks (only fields the scene builds: the state refuses the others)."""
        st, wb = self.state, self.workbench
        need = {MODE_FIELDS[st.mode]}
        if st.slice_channel is not None:
            need.add("visibility" if st.slice_channel == "cells" else "lightfield")
        missing = []
        if "visibility" in need and wb.visibility_fields(st.offer.nmax) is None:
            missing.append("visibility")
        if "lightfield" in need and wb.lightfield(st.param_index) is None:
            missing.append("lightfield")
        return missing

    def ensure_fields(self) -> None:
        """Start a worker build of the missing fields (one job at a time)."""
        if self.job is not None:
            return
        need = self.missing_fields()
        if not need:
            return
        wb, st = self.workbench, self.state
        # The scene's own n_max: smaller ones are its truncations.
        n_max, param = st.offer.nmax, st.param_index

        def work(progress):
            # Say whether each field was built or read from the store that
            # the CLI's commands share (vizlf.session.Session).
            done = []
            for name in need:
                if name == "visibility":
                    wb.build_visibility(n_max, progress)
                    built = wb.session.cached_visibility(n_max).built
                else:
                    built = wb.build_lightfield(param, progress).build_seconds > 0
                done.append(f"{'built' if built else 'read stored'} {name}")
            return ", ".join(done)

        self.start_job(BuildJob(" + ".join(need), work))

    def start_job(self, job: BuildJob) -> None:
        self.job = job
        job.signals.progress.connect(self._on_progress)
        job.signals.done.connect(self._on_job_done)
        job.signals.failed.connect(self._on_job_failed)
        job.signals.cancelled.connect(self._on_job_cancelled)
        self.progress.setRange(0, 0)
        self.progress.setVisible(True)
        self.cancel_button.setVisible(True)
        self.statusBar().showMessage(f"building {job.name}...")
        self.job_started.emit(job.name)
        self.pool.start(job)

    def cancel_build(self, wait: bool = False) -> None:
        """Cancel the running build (at its next progress call)."""
        if self.job is not None:
            self.job.cancel()
        if wait:
            self.pool.waitForDone()
            QtCore.QCoreApplication.processEvents()

    def _on_progress(self, done: int, total: int) -> None:
        self.progress.setRange(0, max(total, 1))
        self.progress.setValue(done)

    def _end_job(self, message: str) -> None:
        self.job = None
        self.progress.setVisible(False)
        self.cancel_button.setVisible(False)
        self.statusBar().showMessage(message)
        self.job_ended.emit(message)

    def _on_job_done(self, message: str) -> None:
        self._end_job(message)
        if self.workbench is None:  # finished while the window was closing
            return
        self.uv_view.refresh()
        self.st_view.refresh()
        self._show_slice_legend()
        self.show_sample()
        self.schedule_render()
        self.ensure_fields()

    def _on_job_failed(self, message: str) -> None:
        self.build_error = message
        self._end_job(message)

    def _on_job_cancelled(self) -> None:
        self._end_job("build cancelled")

    def is_idle(self) -> bool:
        """No build running and no render pending."""
        return self.job is None and not self._render_pending

    # -- files ---------------------------------------------------------------
    def _open_dialog(self) -> None:
        from vizlf.scene import MESH_SUFFIXES

        meshes = " ".join(f"*{x}" for x in MESH_SUFFIXES)
        path, _ = QtWidgets.QFileDialog.getOpenFileName(
            self, "Open a scene or a mesh", "",
            f"Scenes and meshes (*.toml {meshes});;Scenes (*.toml);;Meshes ({meshes})")
        if path:
            self.open_scene(path)

    def open_scene(self, path) -> None:
        from vizlf.scene import load_scene

        try:
            scene = load_scene(path)
        except VizlfError as exc:
            self.statusBar().showMessage(str(exc))
            return
        self.load(scene)

    def _export_dialog(self, what: str) -> None:
        filt = {"csv": "CSV (*.csv)", "json": "JSON (*.json)"}.get(what, "PNG (*.png)")
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, f"Export {what}", "", filt)
        if path:
            self.export(what, path)

    def export(self, what: str, path) -> Path:
        """Write the render image (``render``), a slice (``uv``/``st``,
        upscaled so that samples are visible), or the stats (``csv``,
        ``json``) atomically to ``path``."""
        path = Path(path)
        if what == "json":
            _io.atomic_write_json(path, _jsonable(self.state.stats))
        elif what == "csv":
            buf = io.StringIO()
            w = csv.writer(buf)
            w.writerow(["stat", "value"])
            for key, _ in STAT_KEYS:
                if key in self.state.stats:
                    w.writerow([key, self.state.stats[key]])
            _io.atomic_write_text(path, buf.getvalue())
        elif what == "render":
            write_png(path, self.image_view.image)
        elif what in ("uv", "st"):
            view = self.uv_view if what == "uv" else self.st_view
            if view.image is None:
                raise VizlfError(f"{what} slice: nothing to export (channel not built)")
            # Slices are [a, b] with b up: turn into a screenshot-order image.
            img = np.flipud(np.swapaxes(view.image, 0, 1))
            scale = max(1, 256 // max(img.shape[:2]))
            write_png(path, np.repeat(np.repeat(img, scale, 0), scale, 1))
        else:
            raise VizlfError(f"export: expected render, uv, st, csv or json, got {what!r}")
        return path

    def show_panel_alone(self, panel: str, size) -> None:
        """Hide every other panel and resize the window so that ``panel`` (one
        of :attr:`panels`) is ``size`` = ``(width, height)`` pixels, for
        ``vizlf snapshot --panel NAME --size WxH``.

        Raises :class:`~vizlf.errors.VizlfError` when the panel cannot take
        that size (its widgets' minimum, or more than the screen allows).
        """
        if panel not in self.panels:
            raise VizlfError(f"panel: expected one of {', '.join(self.panels)}, "
                             f"got {panel!r}")
        width, height = size
        widget = self.panels[panel]
        docked = panel in self.docks
        for name, dock in self.docks.items():
            dock.setVisible(name == panel)
        self.centralWidget().setVisible(not docked)
        inside = {"uv": "slices", "st": "slices"}.get(panel, panel)
        for name in ("scene", "render", "side", "slices"):
            self.panels[name].setVisible(name == inside)
        for name in ("uv", "st"):
            self.panels[name].setVisible(inside != "slices" or panel in ("slices", name))
        app = QtWidgets.QApplication.instance()
        # The window's frame, menus and margins around the panel are only
        # known once laid out: correct the window by the difference until
        # the panel has the size (a few rounds at most).
        for _ in range(6):
            app.processEvents()
            got = widget.size()
            if (got.width(), got.height()) == (width, height):
                return
            self.resize(self.width() + width - got.width(),
                        self.height() + height - got.height())
        got = widget.size()
        raise VizlfError(f"size: the {panel} panel cannot be {width}x{height} pixels "
                         f"(it keeps {got.width()}x{got.height()}: its controls' "
                         f"minimum, or the screen's size)")

    def snapshot(self, panel: str | None = None) -> np.ndarray:
        """The whole window, or one of :attr:`panels` alone, as an (h, w, 3)
        uint8 image."""
        if panel is not None and panel not in self.panels:
            raise VizlfError(f"panel: expected one of {', '.join(self.panels)}, "
                             f"got {panel!r}")
        for p in self.plotters.values():
            p.render()
        widget = self if panel is None else self.panels[panel]
        img = widget.grab().toImage().convertToFormat(QtGui.QImage.Format.Format_RGB888)
        w, h = img.width(), img.height()
        arr = np.frombuffer(img.constBits(), np.uint8, count=img.sizeInBytes())
        return arr.reshape(h, img.bytesPerLine())[:, :3 * w].reshape(h, w, 3).copy()

    # -- shutdown ------------------------------------------------------------
    def closeEvent(self, event) -> None:
        if self.settings is not None:
            for key, value in zip(self.SETTINGS_KEYS, (self.saveGeometry(),
                                                       self.saveState())):
                self.settings.setValue(key, value)
            self.settings.sync()
        # After SIGINT/SIGTERM the process ends within the second: the worker
        # may be inside a long compiled call with no progress call to stop
        # at, so it is cancelled but not waited for (it only builds in
        # memory; exit_now removes live temporaries of any file write).
        self.cancel_build(wait=_signals.pending() is None)
        self.job = None
        for p in self.plotters.values():
            p.close()
        for wb in self._workbenches.values():
            wb.close()
        self._workbenches.clear()
        self.workbench = None
        super().closeEvent(event)


def write_png(path, image: np.ndarray) -> None:
    """Write an (h, w, 3) uint8 image atomically: PNG, or JPEG for a ``.jpg``
    name (:func:`vizlf._io.write_image`: the output policy and the type
    by suffix)."""
    if image is None:
        raise VizlfError("export: no image to write yet")
    _io.write_image(path, image[..., :3])


def _jsonable(stats: dict) -> dict:
    out = {}
    for k, v in stats.items():
        if isinstance(v, (np.integer,)):
            v = int(v)
        elif isinstance(v, (np.floating, float)):
            v = float(v) if np.isfinite(v) else None
        out[k] = v
    return out
