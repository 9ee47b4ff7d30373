"""The Qt viewer under Xvfb (pytest-qt), and its commands.

The Qt cases live in ``app_qt_cases.py`` and run in a child pytest process:
the rest of the suite renders with EGL, and an EGL context made in a process
breaks Qt's GLX contexts there.  ``test_qt_cases_in_a_clean_process`` starts
that child (which starts its own Xvfb when there is no display) and reports
its output on failure.
"""

import os
import re
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from tests._support import ROOT, run_cli


def _no_display_env():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkXOpenGLRenderWindow"
    return env


def _tail(text, n):
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    return (text or "")[-n:]


@pytest.mark.qt
def test_qt_cases_in_a_clean_process():
    env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW="vtkXOpenGLRenderWindow")
    # faulthandler_timeout: a case that takes over 2 minutes dumps every
    # thread's stack to the child's stderr.
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-o", "faulthandler_timeout=120",
           str(Path(__file__).with_name("app_qt_cases.py"))]
    try:
        r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=400)
    except subprocess.TimeoutExpired as e:
        # Two full-suite runs of 2026-12-15 saw this child sit idle until the
        # timeout; it never did when run alone or after the modules before
        # it, and the cause is not found yet.  The stacks are kept in a
        # warning, and the cases must then pass in a second child.
        warnings.warn(f"Qt cases timed out once; their stacks:\n{_tail(e.stdout, 2000)}\n"
                      f"{_tail(e.stderr, 20000)}")
        r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=400)
    assert r.returncode == 0, r.stdout[-6000:] + r.stderr[-3000:]
    assert re.search(r"\b[1-9]\d* passed", r.stdout), r.stdout[-2000:]


@pytest.mark.qt
def test_snapshot_command_starts_and_stops_its_own_xvfb(tmp_path, tiny_scene_path):
    out = tmp_path / "window.png"
    r = run_cli(["snapshot", str(tiny_scene_path), "--out", str(out), "--size", "900x600",
                 "--mode", "culled"], env=_no_display_env())
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"wrote {out} (900x600)" in r.stdout
    m = re.search(r"started Xvfb on :(\d+)", r.stderr)
    assert m, r.stderr[-2000:]
    # Xvfb removes its socket when it exits: nothing is left running.
    assert not Path(f"/tmp/.X11-unix/X{m.group(1)}").exists()
    from PIL import Image

    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (600, 900, 3)
    assert img.std() > 10
    assert not list(tmp_path.glob(".*tmp*")), "atomic write left a temporary file"


def test_snapshot_rejects_bad_size(tmp_path):
    r = run_cli(["snapshot", "--out", str(tmp_path / "x.png"), "--size", "0x5"])
    assert r.returncode == 2
    assert "size: expected WIDTHxHEIGHT with positive integers, got '0x5'" in r.stderr


def test_app_command_without_display_says_what_to_do():
    r = run_cli(["app"], env=_no_display_env(), timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith(
        "vizlf: error: app: no X display (DISPLAY is unset); use 'vizlf snapshot")


def test_apps_entry_point_help():
    r = subprocess.run([sys.executable, str(ROOT / "apps" / "vizlf_app.py"), "--help"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "open the viewer" in r.stdout.lower()


def test_snapshot_rejects_an_unknown_mode_before_starting_anything(tmp_path):
    from vizlf.errors import VizlfError
    from vizlf.app.main import snapshot

    with pytest.raises(VizlfError, match="mode: expected one of full, culled"):
        snapshot(None, tmp_path / "x.png", mode="wire")
    assert not (tmp_path / "x.png").exists()


def test_wait_idle_gives_up_on_a_busy_window():
    from vizlf.errors import VizlfError
    from vizlf.app.main import wait_idle

    class Busy:
        def is_idle(self):
            return False

    class App:
        def processEvents(self):
            pass

    with pytest.raises(VizlfError, match="snapshot: the window was still busy after 0 s"):
        wait_idle(App(), Busy(), timeout=0.05)


def test_xvfb_missing_or_silent_is_reported(monkeypatch, tmp_path):
    from vizlf.errors import VizlfError
    from vizlf.app import xvfb

    monkeypatch.setattr(xvfb.shutil, "which", lambda name: None)
    with pytest.raises(VizlfError, match="no X display and Xvfb is not installed"):
        xvfb.start_xvfb()
    # A server that never reports its display number is stopped, not leaked.
    fake = tmp_path / "Xvfb"
    fake.write_text("#!/bin/sh\necho $$ > \"$(dirname \"$0\")/pid\"\nexec sleep 30\n")
    fake.chmod(0o755)
    monkeypatch.setattr(xvfb.shutil, "which", lambda name: str(fake))
    monkeypatch.setattr(xvfb, "_START_TIMEOUT_S", 0.5)
    with pytest.raises(VizlfError, match="Xvfb did not start within 0 s"):
        xvfb.start_xvfb()
    pid = int((tmp_path / "pid").read_text())
    assert not Path(f"/proc/{pid}").exists() or \
        Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"


def test_virtual_display_restores_the_environment(monkeypatch):
    from vizlf.app import xvfb

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    with xvfb.virtual_display(size=(320, 240)) as display:
        assert os.environ["DISPLAY"] == display and xvfb.have_display()
        assert os.environ["QT_QPA_PLATFORM"] == "xcb"
        socket = Path(f"/tmp/.X11-unix/X{display[1:]}")
        assert socket.exists()
    assert "DISPLAY" not in os.environ
    assert os.environ["QT_QPA_PLATFORM"] == "offscreen"
    assert not socket.exists()


def test_xvfb_dies_with_a_killed_parent():
    code = ("import time; from vizlf.app.xvfb import start_xvfb; p, d = start_xvfb(); "
            "print(p.pid, d, flush=True); time.sleep(60)")
    parent = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                              text=True)
    pid, display = parent.stdout.readline().split()
    assert Path(f"/tmp/.X11-unix/X{display[1:]}").exists()
    parent.kill()
    parent.wait()
    socket, stat = Path(f"/tmp/.X11-unix/X{display[1:]}"), Path(f"/proc/{pid}/stat")

    def gone():
        try:
            dead = stat.read_text().rsplit(")", 1)[1].split()[0] in "ZX"
        except (OSError, IndexError):
            dead = True
        return dead and not socket.exists()

    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not gone():
        time.sleep(0.05)
    assert gone()


# -- stable screenshots and signals (issue 12) --------------------------------
@pytest.mark.qt
def test_deterministic_snapshots_are_byte_identical(tmp_path, tiny_scene_path):
    outs = [tmp_path / "a.png", tmp_path / "b.png"]
    for out in outs:
        r = run_cli(["snapshot", str(tiny_scene_path), "--out", str(out), "--size", "900x600",
                     "--mode", "culled", "--frame", "1", "--deterministic"],
                     env=_no_display_env())
        assert r.returncode == 0, r.stderr[-3000:]
    assert outs[0].read_bytes() == outs[1].read_bytes()
    from PIL import Image

    img = np.asarray(Image.open(outs[0]).convert("RGB"))
    assert img.shape == (600, 900, 3) and img.std() > 10


@pytest.mark.qt
def test_snapshot_of_one_panel_from_a_camera_file(tmp_path, tiny_scene_path, tiny_scene):
    import json

    from PIL import Image

    cam = tiny_scene.cameras()[2]
    (tmp_path / "cam.json").write_text(json.dumps(cam.to_dict()))
    out = tmp_path / "render.png"
    r = run_cli(["snapshot", str(tiny_scene_path), "--out", str(out), "--panel", "render",
                 "--camera", str(tmp_path / "cam.json"), "--size", "500x300"],
                 env=_no_display_env())
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"wrote {out} (500x300)" in r.stdout
    # The panel alone, at the size asked for (not the window's).
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (300, 500, 3) and img.std() > 10


def test_snapshot_rejects_a_frame_outside_the_path(tmp_path, tiny_scene_path):
    r = run_cli(["snapshot", str(tiny_scene_path), "--out", str(tmp_path / "x.png"),
                 "--frame", "3"], env=_no_display_env())
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == "vizlf: error: frame: expected 0 .. 2, got 3"
    assert not (tmp_path / "x.png").exists()


def test_snapshot_rejects_what_the_scene_does_not_build(tmp_path, tiny_scene_path):
    r = run_cli(["snapshot", str(tiny_scene_path), "--out", str(tmp_path / "x.png"),
                 "--nmax", "5"], env=_no_display_env())
    assert r.returncode == 2
    assert "vizlf: error: n_max: the scene's visibility field holds 2 cells per " \
           "sample, got 5" in r.stderr


@pytest.mark.qt
def test_snapshot_after_build_reads_the_stored_field_and_builds_nothing_else(tmp_path,
                                                                          tiny_scene_path):
    env = dict(_no_display_env(), VIZLF_CACHE=str(tmp_path / "cache"))
    r = run_cli(["build", tiny_scene_path], env=env)
    assert r.returncode == 0, r.stderr[-3000:]

    def files():
        return {p: p.stat().st_mtime_ns for p in (tmp_path / "cache").rglob("*")
                if p.is_file()}

    stored = files()
    assert any("visibility" in str(p) for p in stored)
    r = run_cli(["snapshot", tiny_scene_path, "--out", tmp_path / "x.png", "--mode", "culled",
                 "--slice-channel", "cells"], env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    # The visibility field was read, not rebuilt (no file rewritten), and the
    # light field, which neither the culled mode nor the cells slices need,
    # was not built.
    assert files() == stored
    assert "vizlf: snapshot: read stored visibility" in r.stderr
    assert "snapshot: built" not in r.stderr


@pytest.mark.qt
def test_snapshot_of_a_bare_mesh_builds_and_shows_both_fields(tmp_path):
    from PIL import Image

    from tests.test_mesh_scene import write_obj
    from vizlf.geometry import mesh as meshlib

    obj = tmp_path / "ball.obj"
    write_obj(obj, meshlib.sphere(radius=1.0, resolution=12))
    out = tmp_path / "x.png"
    r = run_cli(["snapshot", obj, "--out", out, "--deterministic"],
                env=dict(_no_display_env(), VIZLF_CACHE=str(tmp_path / "cache")))
    assert r.returncode == 0, r.stderr[-3000:]
    # No scene file: the scene built around the mesh asks for both fields,
    # and the default view shows both (culled render, light-field slices).
    assert "vizlf: snapshot: built visibility" in r.stderr
    assert "vizlf: snapshot: built lightfield" in r.stderr
    assert "vizlf: snapshot: showing the culled render and radiance slices" in r.stderr
    assert "warning" not in r.stderr  # the fitted slab covers the ball
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (700, 1360, 3) and img.std() > 10
