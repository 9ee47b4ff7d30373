"""Entry points of the Qt viewer: the interactive app and the headless
whole-window snapshot (used by ``vizlf app``, ``vizlf snapshot`` and
``apps/vizlf_app.py``), and :func:`wait_idle`, the way to drive the window
from a script or a pytest-qt test."""

from __future__ import annotations

import time

from vizlf.appstate import MODES, PANELS
from vizlf.errors import VizlfError
from vizlf.app.xvfb import virtual_display

#: Default window size: fits a 1366x768 screen with its panel and title bar.
DEFAULT_SIZE = (1360, 700)


def _application():
    from PySide6.QtWidgets import QApplication

    return QApplication.instance() or QApplication(["vizlf"])


def wait_idle(app, window, timeout: float, settle: float = 0.3, stop=None) -> None:
    """Process events until the window has no build running and no render
    pending for ``settle`` seconds.

    Use this, not ``QTest.qWait``, to wait for a window in a test: ``qWait``
    sleeps in Qt's own loop and the build thread's progress signals pile up
    (a 1.7 s build took 22.5 s).  Raises :class:`~vizlf.errors.VizlfError`
    after ``timeout`` seconds, and ``KeyboardInterrupt`` as soon as ``stop()``
    returns true (a signal arrived).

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
        if stop is not None and stop():
            raise KeyboardInterrupt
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
    end the loop at once (:mod:`vizlf.app.signals`); the exit code is then
    ``128 + signal number``.  ``announce(text)`` is told when the window is
    open.
    """
    from vizlf.app.signals import qt_signals
    from vizlf.app.window import MainWindow

    app = _application()
    window = MainWindow(scene, settings=settings())

    def stop(_signum):
        window.close()
        app.quit()

    with qt_signals(stop) as received:
        if not window.settings.contains(MainWindow.SETTINGS_KEYS[0]):
            window.resize(*DEFAULT_SIZE)
        window.show()
        if announce is not None:
            announce("vizlf app: window open (close it, or Ctrl-C / SIGTERM)")
        code = int(app.exec())
    return 128 + received[0] if received else code


def snapshot(scene, out, size=DEFAULT_SIZE, *, mode: str | None = None,
             options: dict | None = None, slice_channel: str | None = None,
             slice_layout: str | None = None, select_centre: bool = True,
             frame: int | None = None, camera=None, panel: str | None = None,
             deterministic: bool = False, timeout: float = 600.0,
             announce=None) -> tuple[int, int]:
    """Render the whole window (or one panel) offscreen and write it to
    ``out`` (PNG).

    Uses the current X display, or a private Xvfb started for the call and
    always stopped (``announce(display)`` is told when one is started).
    ``mode``, ``options`` (:class:`~vizlf.appstate.Options` fields),
    ``slice_channel`` and ``slice_layout`` are set on the state first;
    ``frame`` picks a camera of the scene's path, ``camera`` (a
    :class:`~vizlf.geometry.camera.Camera`) replaces it.  Waits until every
    field the views need is built.  With ``select_centre`` the centre pixel
    of the render view is selected, so the scene view shows its line and
    bundle, the slices mark it and the inspector lists it.  ``panel`` (one
    of :data:`~vizlf.appstate.PANELS`) writes that panel alone;
    ``deterministic`` hides the timings so that two runs write the same
    bytes.  SIGINT/SIGTERM stop the wait (``KeyboardInterrupt``) and the
    window and Xvfb are closed.

    Returns
    -------
    the image's ``(width, height)``.
    """
    if mode is not None and mode not in MODES:
        raise VizlfError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if panel is not None and panel not in PANELS:
        raise VizlfError(f"panel: expected one of {', '.join(PANELS)}, got {panel!r}")
    if frame is not None:
        n_frames = len(scene.cameras())
        if not 0 <= frame < n_frames:
            raise VizlfError(f"frame: expected 0 .. {n_frames - 1}, got {frame}")
    width, height = size
    with virtual_display(size=(max(1920, width + 64), max(1200, height + 64)),
                         announce=announce):
        from vizlf.app.signals import qt_signals
        from vizlf.app.window import MainWindow, write_png

        app = _application()
        window = MainWindow(scene, deterministic=deterministic)
        try:
            with qt_signals(lambda _s: None) as received:
                window.resize(width, height)
                window.show()
                state = window.state
                if frame is not None:
                    window.frame_spin.setValue(frame)
                if camera is not None:
                    state.camera = camera
                changes = {k: v for k, v in (("mode", mode),
                                             ("slice_channel", slice_channel),
                                             ("slice_layout", slice_layout))
                           if v is not None}
                state.update(**changes)
                if options:
                    state.set_options(**options)
                wait_idle(app, window, timeout, stop=lambda: bool(received))
                if select_centre:
                    cam = state.camera
                    state.select_pixel(cam.height / 2, cam.width / 2)
                wait_idle(app, window, timeout, stop=lambda: bool(received))
                if window.build_error is not None:
                    raise VizlfError(window.build_error)
                image = window.snapshot(panel)
            write_png(out, image)
        finally:
            window.close()
            window.deleteLater()
            app.processEvents()
            # Qt must let go of the X server before a private Xvfb stops.
            app.shutdown()
    return image.shape[1], image.shape[0]

