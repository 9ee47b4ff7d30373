"""Suite-wide test configuration: headless rendering, the Qt display and an
isolated vizlf cache (fixtures and hooks only: helpers are in
``tests/_support.py``).

* Off-screen pyvista plotters use EGL (no X needed).  pyvistaqt 0.14 renders
  its widgets into a Qt framebuffer object (``vtkGenericOpenGLRenderWindow``),
  so the EGL default does not interfere with the Qt tests in the same process.
* Tests marked ``qt`` get an X server: the session's ``DISPLAY`` if there is
  one, otherwise a private Xvfb started here and stopped at the end.
* ``VIZLF_CACHE``, ``XDG_CACHE_HOME`` and ``XDG_CONFIG_HOME`` point to
  directories of the session for every test and every child process (they
  inherit them): no test reads or writes the user's cache or settings.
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

from tests._support import TINY_SCENE  # noqa: E402


def pytest_configure(config):
    config.addinivalue_line("markers", "qt: needs an X server (started by the suite)")
    config.addinivalue_line("markers", "slow: takes more than a few seconds")
    if config.pluginmanager.hasplugin("pytest_pyvista") or \
            config.pluginmanager.hasplugin("pyvista"):
        if getattr(config.option, "image_cache_dir", None) is None:
            config.option.image_cache_dir = "tests/image_cache"


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    # Field files and mesh cache entries stay in this session's directory
    # (meshes are reused across the suite); a test that needs a cache of its
    # own sets VIZLF_CACHE itself, and this value comes back after it.  The
    # XDG folders hold what Qt writes for the viewer and `vizlf snapshot`
    # (shader cache, viewer.conf), which would land in ~/.cache/vizlf and
    # ~/.config/vizlf.
    patch = pytest.MonkeyPatch()
    patch.setenv("VIZLF_CACHE", str(tmp_path_factory.mktemp("vizlf-cache")))
    patch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("xdg-cache")))
    patch.setenv("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("xdg-config")))
    yield
    patch.undo()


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
    app.processEvents()
    # Let go of the X server before a private Xvfb is stopped.
    app.shutdown()


@pytest.fixture(scope="session")
def tiny_scene_path(tmp_path_factory):
    """A two-object scene small enough to build every field in a second."""
    path = tmp_path_factory.mktemp("scenes") / "tiny.toml"
    path.write_text(TINY_SCENE)
    return path


@pytest.fixture(scope="session")
def tiny_scene(tiny_scene_path):
    from vizlf.scene import load_scene

    return load_scene(tiny_scene_path)
