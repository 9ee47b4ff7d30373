"""Entry points of the Qt viewer: the interactive app and the headless
whole-window snapshot (used by ``vizlf app``, ``vizlf snapshot`` and
``apps/vizlf_app.py``)."""

from __future__ import annotations

import time

from vizlf.errors import VizlfError
from vizlf.appstate import MODES
from vizlf.app.xvfb import virtual_display


def _application():
    from PySide6.QtWidgets import QApplication

    return QApplication.instance() or QApplication(["vizlf"])


def wait_idle(app, window, timeout: float, settle: float = 0.3) -> None:
    """Process events until the window has no build running and no render
    pending for ``settle`` seconds."""
    t0 = time.monotonic()
    quiet_since = None
    while True:
        app.processEvents()
        if window.is_idle():
            quiet_since = quiet_since or time.monotonic()
            if time.monotonic() - quiet_since >= settle:
                return
        else:
            quiet_since = None
        if time.monotonic() - t0 > timeout:
            raise VizlfError(f"snapshot: the window was still busy after {timeout:.0f} s")
        time.sleep(0.01)


def run_app(scene) -> int:
    """Open the main window on ``scene`` and run the event loop."""
    from vizlf.app.window import MainWindow

    app = _application()
    window = MainWindow(scene)
    window.resize(1500, 950)
    window.show()
    return int(app.exec())


def snapshot(scene, out, size=(1500, 950), *, mode: str | None = None,
             options: dict | None = None, slice_channel: str | None = None,
             slice_layout: str | None = None, select_centre: bool = True,
             timeout: float = 600.0, announce=None) -> tuple[int, int]:
    """Render the whole window offscreen and write it to ``out`` (PNG).

    Uses the current X display, or a private Xvfb started for the call and
    always stopped (``announce(display)`` is told when one is started).
    ``mode``, ``options`` (:class:`~vizlf.appstate.Options` fields),
    ``slice_channel`` and ``slice_layout`` are set on the state first.
    Waits until every field the views need is built.  With
    ``select_centre`` the centre pixel of the render view is selected, so the
    scene view shows its line and bundle and the slices mark it.

    Returns
    -------
    the image's ``(width, height)``.
    """
    if mode is not None and mode not in MODES:
        raise VizlfError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    width, height = size
    with virtual_display(size=(max(1920, width + 64), max(1200, height + 64)),
                         announce=announce):
        from vizlf.app.window import MainWindow, write_png

        app = _application()
        window = MainWindow(scene)
        try:
            window.resize(width, height)
            window.show()
            state = window.state
            changes = {k: v for k, v in (("mode", mode), ("slice_channel", slice_channel),
                                         ("slice_layout", slice_layout)) if v is not None}
            state.update(**changes)
            if options:
                state.set_options(**options)
            wait_idle(app, window, timeout)
            if select_centre:
                cam = state.camera
                state.select_pixel(cam.height / 2, cam.width / 2)
            wait_idle(app, window, timeout)
            image = window.snapshot()
            write_png(out, image)
        finally:
            window.close()
            window.deleteLater()
            app.processEvents()
            # Qt must let go of the X server before a private Xvfb stops.
            app.shutdown()
    return image.shape[1], image.shape[0]
