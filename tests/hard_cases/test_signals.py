"""Signals reach the program (issue 13, class 6).

SIGTERM or SIGINT sent to the vizlf process alone (``kill PID``, not its
process group) ends every kind of command within a second of the kill,
whatever SIGINT disposition it inherited (a shell starting a background job
ignores SIGINT), with exit 143/130, "vizlf: interrupted" and no traceback,
every child process gone (the mesh child, the Dask workers, the Xvfb) and no
temporaries left (:mod:`vizlf._signals`, one mechanism for the CLI and the
Qt viewer).

The bound is measured strictly, from the kill to the exit as this process
sees it (:mod:`tests.hard_cases._latency`), on a machine with a one-minute
load average up to 4 (2 cores).  A measurement above a second on a busier
machine is repeated once; if the machine is still busy, the command's own
part, from the signal's arrival to its exit as it logged them
(``VIZLF_SIGNAL_TRACE``), is held to the second instead, and the wall time
to 3 s.  Why: on a machine shared by several test runs a process may wait
hundreds of milliseconds for a core before it even sees the signal, or
before its parent sees it exit; that is the machine, not vizlf, while a
command that stays in native code, cleans up slowly or leaves the
interpreter's teardown to run fails both measures.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from vizlf import _io, _signals

from tests._support import ROOT, TINY_SCENE
from tests.hard_cases._latency import LIMIT_S, check, interrupt, measured

MESH_SCENE = """
name = "sig"
[[objects]]
mesh = "sample:bunny"
decimate = 3001
[[parameterizations]]
facing = [0.0, 0.0, 1.0]
up = [0.0, 1.0, 0.0]
uv = { resolution = [3, 3], distance = 8.0, scale = 8.0 }
st = { resolution = [6, 6] }
"""
# A visibility field that takes well over 5 s to build (about 15 s alone).
BIG_ST = "parameterizations[0].st.resolution=[512, 512]"
CODES = {signal.SIGTERM: 143, signal.SIGINT: 130}


def ids(value):
    return value.name if isinstance(value, signal.Signals) else str(value)


def no_litter(*folders: Path, pid: int) -> None:
    for folder in folders:
        left = [p for p in folder.rglob(".*") if ".tmp" in p.name or p.name.endswith(".old")]
        assert not left, left
    prefix = f"vizlf-mesh-{_io.owner_tag().split('@')[0]}@{pid}."
    assert not [n for n in os.listdir(tempfile.gettempdir()) if n.startswith(prefix)]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=ids)
def test_a_signal_ends_mesh_processing_within_a_second(tmp_path, sig):
    """``vizlf info`` while its pymeshlab child works, SIGINT inherited
    ignored (the harder case: vizlf must set its own handler)."""
    scene = tmp_path / "s.toml"
    scene.write_text(MESH_SCENE)
    result = measured(lambda: interrupt(
        ["info", scene], sig, children=1, after=0.3, ignore_sigint=True,
        env_extra={"VIZLF_CACHE": str(tmp_path / "cache")}))
    check(result, CODES[sig])
    assert result.descendants  # the mesh child was running, and is gone
    no_litter(tmp_path, pid=result.pid)


@pytest.mark.parametrize("workers, stage, sig", [(1, "building", signal.SIGINT),
                                                 (2, "building", signal.SIGTERM),
                                                 (2, "starting", signal.SIGINT)], ids=ids)
def test_a_signal_ends_a_build_within_a_second(tmp_path, workers, stage, sig):
    """``vizlf build`` of a long build, in one process or on a local Dask
    cluster of 2 workers (while it casts, or while the cluster starts):
    every worker goes too (SIGINT is only blocked while they start, so the
    client still acts on it; a worker started before it learnt to die with
    the client gets SIGTERM from exit_now)."""
    scene = tmp_path / "s.toml"
    scene.write_text(TINY_SCENE)
    out = tmp_path / "f.zarr"
    args = ["-v", "build", scene, "--set", BIG_ST, "--out", out]
    if workers > 1:
        args += ["--workers", workers]
    ready = "Dask: 2 workers" if workers > 1 and stage == "building" else "vizlf: loading"
    result = measured(lambda: interrupt(args, sig, ready=ready, after=1.0))
    check(result, CODES[sig])
    if workers > 1 and stage == "building":
        assert len(result.descendants) >= workers
    # multiprocessing's resource tracker outlives us: it would say this if
    # exit_now skipped the cluster's semaphores.
    assert "leaked semaphore" not in result.stderr
    assert not out.exists()
    no_litter(tmp_path, pid=result.pid)


def _no_display() -> dict:
    return {"VTK_DEFAULT_OPENGL_WINDOW": "vtkXOpenGLRenderWindow"}


def _without_display(env_run):
    saved = {k: os.environ.pop(k) for k in ("DISPLAY", "WAYLAND_DISPLAY") if k in os.environ}
    try:
        return env_run()
    finally:
        os.environ.update(saved)


def _xvfb_gone(result) -> None:
    display = result.stderr.split("started Xvfb on :", 1)[1].split()[0]
    deadline = time.monotonic() + 2  # it removes its socket as it exits
    while Path(f"/tmp/.X11-unix/X{display}").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not Path(f"/tmp/.X11-unix/X{display}").exists()


@pytest.mark.qt
@pytest.mark.parametrize("stage, sig", [("starting", signal.SIGINT),
                                        ("building", signal.SIGTERM)], ids=ids)
def test_a_signal_ends_a_snapshot_within_a_second(tmp_path, stage, sig):
    """``vizlf snapshot`` under its own Xvfb: while the window is being made
    (PySide6 importing: a KeyboardInterrupt inside shiboken's bootstrap used
    to abort the process), and 0.5 s into a field build on the worker
    thread.  The Xvfb goes, no PNG or temporary is written."""
    scene = tmp_path / "s.toml"
    scene.write_text(TINY_SCENE)
    out = tmp_path / "x.png"
    ready = "started Xvfb" if stage == "starting" else "snapshot: getting visibility"
    result = _without_display(lambda: measured(lambda: interrupt(
        ["snapshot", scene, "--set", BIG_ST, "--out", out], sig, ready=ready,
        after=0.0 if stage == "starting" else 0.5,
        env_extra={**_no_display(), "VIZLF_CACHE": str(tmp_path / "cache")})))
    check(result, CODES[sig])
    assert not out.exists()
    _xvfb_gone(result)
    no_litter(tmp_path, pid=result.pid)


@pytest.mark.qt
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=ids)
def test_a_signal_closes_the_app_within_a_second(tmp_path, sig):
    """An idle ``vizlf app`` (Qt's C++ loop running, where Python handlers
    do not run): the notifier on vizlf._signals' descriptor closes the
    window, whose layout is saved."""
    from vizlf.app.xvfb import virtual_display

    scene = tmp_path / "s.toml"
    scene.write_text(TINY_SCENE)
    with virtual_display(size=(1400, 800)) as display:
        env = {"DISPLAY": display, "QT_QPA_PLATFORM": "xcb",
               "VTK_DEFAULT_OPENGL_WINDOW": "vtkXOpenGLRenderWindow",
               "XDG_CONFIG_HOME": str(tmp_path / "config"),
               "VIZLF_CACHE": str(tmp_path / "cache")}
        result = measured(lambda: interrupt(["app", scene], sig, ready="window ready",
                                            after=0.5, env_extra=env))
    check(result, CODES[sig])
    assert list((tmp_path / "config").rglob("*.conf"))
    no_litter(tmp_path, pid=result.pid)


def test_a_signal_in_native_code_ends_the_command_through_the_watchdog(tmp_path):
    """Python handlers cannot run while the main thread is inside native
    code (here a 60 s sleep in libc that the signal cannot interrupt: the
    main thread blocks it, as a native loop would never return to Python);
    the watchdog, woken through the wakeup fd, removes the live temporaries
    and exits 143."""
    code = r"""
import ctypes, signal, sys
from vizlf import _io, _signals
_signals.install()
signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
tmp = sys.argv[1]
open(tmp, "w").close()
_io.LIVE_TEMPORARIES.add(tmp)
print("ready", flush=True)
ctypes.CDLL(None).sleep(60)
"""
    tmp = tmp_path / ".out.png.tmp"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp)], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    # Into the native sleep first: a Python handler would still run (in the
    # main thread) while it executes bytecode.
    time.sleep(0.5)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=30)
    elapsed = time.monotonic() - t0
    assert p.returncode == 143 and elapsed <= LIMIT_S, (p.returncode, elapsed)
    assert not tmp.exists()


def test_event_loops_poll_instead_of_raising():
    previous = _signals.install(watchdog=False)
    try:
        with _signals.polling():
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(100):
                if _signals.pending():
                    break
                time.sleep(0.01)
            assert _signals.pending() == signal.SIGTERM
            with pytest.raises(_signals.Interrupted):
                _signals.check()
    except _signals.Interrupted:
        pass
    finally:
        _signals.uninstall(previous)
    assert _signals.exit_code(_signals.Interrupted(signal.SIGTERM)) == 143


def test_deferred_sections_act_at_their_checkpoints():
    previous = _signals.install(watchdog=False)
    reached = []
    try:
        with pytest.raises(_signals.Interrupted) as info:
            with _signals.deferred() as checkpoint:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)
                reached.append("after the signal")  # held, not raised here
                checkpoint()
                reached.append("never")
    finally:
        _signals.uninstall(previous)
    assert reached == ["after the signal"] and info.value.signum == signal.SIGINT


def test_an_interruption_python_would_drop_is_delivered_again():
    # Python hands an exception raised in a __del__ or a garbage-collector
    # callback (Dask's GCDiagnosis) to sys.unraisablehook and drops it: the
    # command printed "Exception ignored ... Interrupted" and ran on.
    hook = sys.unraisablehook
    previous = _signals.install(watchdog=False)

    class Dropped:
        def __del__(self):
            raise _signals.Interrupted(signal.SIGTERM)

    reached = []
    try:
        with pytest.raises(_signals.Interrupted) as info:
            Dropped()
            for _ in range(1000):
                time.sleep(0.001)
            reached.append("never")
    finally:
        _signals.uninstall(previous)
    assert info.value.signum == signal.SIGTERM and not reached
    assert sys.unraisablehook is hook
