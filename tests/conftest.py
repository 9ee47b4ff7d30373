"""Suite-wide test configuration: headless rendering and the Qt display.

* Off-screen pyvista plotters use EGL (no X needed).  pyvistaqt 0.14 renders
  its widgets into a Qt framebuffer object (``vtkGenericOpenGLRenderWindow``),
  so the EGL default does not interfere with the Qt tests in the same process.
* Tests marked ``qt`` get an X server: the session's ``DISPLAY`` if there is
  one, otherwise a private Xvfb started here and stopped at the end.
* pytest-pyvista compares images against ``tests/image_cache`` (refresh with
  ``--reset_image_cache``; keep new images with ``--add_missing_images``).
"""

import os

# Both must be set before pyvista is imported anywhere in the session.
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
# Tests never read user configuration of matplotlib backends.
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402


def pytest_configure(config):
    config.addinivalue_line("markers", "qt: needs an X server (started by the suite)")
    config.addinivalue_line("markers", "slow: takes more than a few seconds")
    if config.pluginmanager.hasplugin("pytest_pyvista") or \
            config.pluginmanager.hasplugin("pyvista"):
        if getattr(config.option, "image_cache_dir", None) is None:
            config.option.image_cache_dir = "tests/image_cache"


@pytest.fixture(scope="session")
def xvfb_display():
    """An X display for the Qt tests (Xvfb when the session has none)."""
    from vizlf.app.xvfb import virtual_display

    with virtual_display() as display:
        yield display


@pytest.fixture(scope="session")
def qapp(xvfb_display):
    """pytest-qt's application, created only once the display exists."""
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(["vizlf-tests"])
    yield app
