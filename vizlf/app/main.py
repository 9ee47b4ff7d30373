"""Entry points of the Qt viewer: the interactive app and the headless
whole-window snapshot (used by ``vizlf app``, ``vizlf snapshot`` and
``apps/vizlf_app.py``), and :func:`wait_idle`, the way to drive the window
from a script or a pytest-qt test."""

from __future__ import annotations

import time

from vizlf import _signals
from vizlf.appstate import MODES, PANELS
from vizlf.errors import VizlfError
from vizlf.vocabulary import check_choice
from vizlf.app.xvfb import virtual_display

#: Default window size: fits a 1366x768 screen with its panel and title bar.
DEFAULT_SIZE = (1360, 700)


def _window_module():
    """``vizlf.app.window``, imported with SIGINT/SIGTERM held: a
    KeyboardInterrupt raised inside shiboken's import bootstrap is a fatal
    error (the process aborts with a core dump).  The signal is raised when
    the import ends, or the watchdog of :mod:`vizlf._signals` ends the
    process in time."""
    with _signals.deferred():
        from vizlf.app import window
    return window


def _application():
    from PySide6.QtWidgets import QApplication

    return QApplication.instance() or QApplication(["vizlf"])


def wait_idle(app, window, timeout: float, settle: float = 0.3) -> None:
    """Process events until the window has no build running and no render
    pending for ``settle`` seconds.

    Use this, not ``QTest.qWait``, to wait for a window in a test: ``qWait``
    sleeps in Qt's own loop and the build thread's progress signals pile up
    (a 1.7 s build took 22.5 s).  Raises :class:`~vizlf.errors.VizlfError`
    after ``timeout`` seconds, and :class:`vizlf._signals.Interrupted` as
    soon as SIGINT or SIGTERM arrives.

    Example (pytest-qt)::

        def test_culled(qapp, qtbot):
            w = MainWindow(load_scene("default"))
            qtbot.addWidget(w)
            w.show()
            w.state.mode = "culled"
            wait_idle(qapp, w, timeout=120)
            assert w.state.stats["cells_marked"] > 0
    """
    t0 = time.monotonic()
    quiet_since = None
    while True:
        app.processEvents()
        _signals.check()
        if window.is_idle():
            quiet_since = quiet_since or time.monotonic()
            if time.monotonic() - quiet_since >= settle:
                return
        else:
            quiet_since = None
        if time.monotonic() - t0 > timeout:
            raise VizlfError(f"snapshot: the window was still busy after {timeout:.0f} s")
        time.sleep(0.01)


def settings():
    """The QSettings holding the viewer's saved window layout (the user's
    configuration folder; tests point ``QSettings.setPath`` elsewhere)."""
    from PySide6.QtCore import QSettings

    return QSettings("vizlf", "viewer")


def run_app(scene, announce=None) -> int:
    """Open the main window on ``scene`` and run the event loop.

    SIGINT and SIGTERM close the window (the build worker is cancelled) and
    end the loop at once (:mod:`vizlf.app.signals`), then raise
    :class:`vizlf._signals.Interrupted`.  ``announce(text)`` is told when the
    window is open and its first fields and views are ready.
    """
    MainWindow = _window_module().MainWindow
    from PySide6.QtCore import QTimer

    from vizlf.app.signals import qt_signals

    app = _application()
    window = MainWindow(scene, settings=settings())

    def stop(_signum):
        window.close()
        app.quit()

    with qt_signals(stop):
        window.state.update(**window.state.offer.first_view(window.state.param_index))
        if not window.settings.contains(MainWindow.SETTINGS_KEYS[0]):
            window.resize(*DEFAULT_SIZE)
        window.show()

        def when_ready():
            if not window.is_idle():
                QTimer.singleShot(100, when_ready)
            elif announce is not None:
                announce("vizlf app: window ready (close it, or Ctrl-C / SIGTERM)")

        QTimer.singleShot(0, when_ready)
        return int(app.exec())


def snapshot(scene, out, size=DEFAULT_SIZE, *, mode: str | None = None,
             options: dict | None = None, slice_channel: str | None = None,
             slice_layout: str | None = None, select_centre: bool = True,
             frame: int | None = None, camera=None, panel: str | None = None,
             deterministic: bool = False, timeout: float = 600.0,
             announce=None, note=None) -> tuple[int, int]:
    """Render the whole window (or one panel) offscreen and write it to
    ``out`` (PNG).

    Uses the current X display, or a private Xvfb started for the call and
    always stopped (``announce(display)`` is told when one is started).
    ``mode``, ``options`` (:class:`~vizlf.appstate.Options` fields),
    ``slice_channel`` and ``slice_layout`` are set on the state first (the
    mode and slice channel default to :meth:`~vizlf.appstate.Offer.first_view`:
    every field the scene builds is shown);
    ``frame`` picks a camera of the scene's path, ``camera`` (a
    :class:`~vizlf.geometry.camera.Camera`) replaces it.  Waits until every
    field the views need is built.  With ``select_centre`` the centre pixel
    of the render view is selected, so the scene view shows its line and
    bundle, the slices mark it and the inspector lists it.  ``panel`` (one
    of :data:`~vizlf.appstate.PANELS`) writes that panel alone, ``size``
    pixels large (the rest of the window hidden), else ``size`` is the
    window's;
    ``deterministic`` hides the timings so that two runs write the same
    bytes.  ``note(text)`` is told when a field build starts and ends.
    SIGINT/SIGTERM stop the wait (:class:`vizlf._signals.Interrupted`): the
    worker is cancelled and the Xvfb stopped.

    Returns
    -------
    the image's ``(width, height)``.
    """
    for name, value, words in (("mode", mode, MODES), ("panel", panel, PANELS)):
        if value is not None:
            check_choice(name, value, words)
    if frame is not None:
        n_frames = len(scene.cameras())
        if not 0 <= frame < n_frames:
            raise VizlfError(f"frame: expected 0 .. {n_frames - 1}, got {frame}")
    width, height = size
    # Room for the window around a panel of that size (menus, docks...).
    with virtual_display(size=(max(1920, width + 640), max(1200, height + 400)),
                         announce=announce):
        window_module = _window_module()
        MainWindow, write_png = window_module.MainWindow, window_module.write_png
        from vizlf.app.signals import qt_signals

        app = _application()
        window = MainWindow(scene, deterministic=deterministic)
        interrupted = False
        try:
            with qt_signals(lambda _signum: None):
                window.resize(width, height)
                window.show()
                if note is not None:
                    def started(name):
                        note(f"snapshot: getting {name} (stored, else built)...")

                    window.job_started.connect(started)
                    window.job_ended.connect(lambda message: note(f"snapshot: {message}"))
                    if window.job is not None:  # started by the constructor
                        started(window.job.name)
                state = window.state
                if frame is not None:
                    window.frame_spin.setValue(frame)
                if camera is not None:
                    state.camera = camera
                # By default the picture shows every field the scene builds.
                changes = {**state.offer.first_view(state.param_index),
                           **{k: v for k, v in (("mode", mode),
                                                ("slice_channel", slice_channel),
                                                ("slice_layout", slice_layout))
                              if v is not None}}
                state.update(**changes)
                if options:
                    state.set_options(**options)
                if note is not None:
                    slices = f"{state.slice_channel} slices" if state.slice_channel \
                        else "no slices"
                    note(f"snapshot: showing the {state.mode} render and {slices}")
                wait_idle(app, window, timeout)
                if select_centre:
                    cam = state.camera
                    state.select_pixel(cam.height / 2, cam.width / 2)
                wait_idle(app, window, timeout)
                if window.build_error is not None:
                    raise VizlfError(window.build_error)
                if panel is not None:
                    window.show_panel_alone(panel, size)
                    wait_idle(app, window, timeout)
                image = window.snapshot(panel)
            write_png(out, image)
        except KeyboardInterrupt:
            # SIGINT/SIGTERM: the process ends within the second (the CLI
            # calls exit_now), so only the worker is told to stop and the
            # Xvfb is stopped; closing the views would take longer than that
            # on a loaded machine.
            window.cancel_build()
            interrupted = True
            raise
        finally:
            if not interrupted:
                _close(app, window)
    return image.shape[1], image.shape[0]


def _close(app, window) -> None:
    window.close()
    window.deleteLater()
    app.processEvents()
    # Qt must let go of the X server before a private Xvfb stops.
    app.shutdown()

