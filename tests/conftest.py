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
    app.processEvents()
    # Let go of the X server before a private Xvfb is stopped.
    app.shutdown()


TINY_SCENE = """
name = "tiny"
ambient = [0.05, 0.05, 0.05]
background = [0.1, 0.1, 0.12]

[[objects]]
name = "ball"
generator = "sphere"
params = { radius = 0.5, resolution = 12 }
translate = [0.3, 0.0, 0.5]
grid = [4, 4, 4]
material = { color = [0.2, 0.5, 0.9], ks = 0.4, e = 30 }

[[objects]]
name = "block"
generator = "box"
params = { size = [0.8, 1.0, 0.6] }
translate = [-0.4, 0.0, -0.4]
grid = [3, 3, 3]
material = { color = [0.8, 0.3, 0.2] }

[[parameterizations]]
name = "front"
facing = [0.0, 0.0, 1.0]
up = [0.0, 1.0, 0.0]
uv = { resolution = [4, 4], distance = 8.0, scale = 8.0 }
st = { resolution = [8, 8] }

[[lights]]
name = "key"
role = "capture"
kind = "point"
position = [3.0, 4.0, 5.0]
color = [1.0, 1.0, 1.0]

[[lights]]
name = "added"
role = "new"
kind = "point"
position = [-3.0, 1.0, 4.0]
color = [1.0, 0.8, 0.6]

[camera_path]
size = [96, 80]
view_angle = 30.0
frames = 3
orbit = { radius = 5.0, elevation = [5.0, 10.0], azimuth = [-10.0, 10.0] }

[fields.visibility]
nmax = 2
supersampling = [2, 2]

[fields.lightfield]
methods = ["A0", "A1.1"]
"""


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
