"""A private X server (Xvfb) for headless runs of the Qt application.

The Qt views need a real X server (``QT_QPA_PLATFORM=offscreen`` cannot host
VTK's OpenGL widgets).  :func:`virtual_display` starts one only when no
display is available and always stops it, even on errors.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import select
import shutil
import signal
import subprocess

from vizlf.errors import VizlfError

_START_TIMEOUT_S = 20.0


def have_display() -> bool:
    """Whether ``DISPLAY`` names an X server that accepts connections."""
    display = os.environ.get("DISPLAY", "")
    if not display.startswith(":"):
        return bool(display)
    number = display[1:].split(".")[0]
    return os.path.exists(f"/tmp/.X11-unix/X{number}")


def _parent_death_signal():
    """A ``preexec_fn`` asking Linux to SIGTERM the child when we die, even by
    SIGKILL (``prctl(PR_SET_PDEATHSIG)``); None where unavailable.  libc is
    loaded here, before the fork, so the child only makes one call."""
    try:
        prctl = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").prctl
    except (OSError, AttributeError):
        return None
    pr_set_pdeathsig = 1
    return lambda: prctl(pr_set_pdeathsig, int(signal.SIGTERM))


def start_xvfb(size=(1920, 1200)) -> tuple[subprocess.Popen, str]:
    """Start Xvfb on a free display number (Xvfb picks it: ``-displayfd``).

    Returns
    -------
    process : the Xvfb process (stop it with :func:`stop_xvfb`).
    display : e.g. ``":3"``.
    """
    exe = shutil.which("Xvfb")
    if exe is None:
        raise VizlfError("no X display and Xvfb is not installed "
                         "(apt-get install xvfb), cannot open the window")
    width, height = size
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen(
            [exe, "-displayfd", str(write_fd), "-screen", "0", f"{width}x{height}x24",
             "-nolisten", "tcp", "-noreset"],
            pass_fds=(write_fd,), stdin=subprocess.DEVNULL,
            # Never outlive us, even if we are killed before stopping it.
            preexec_fn=_parent_death_signal(),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            # Its own session: a Ctrl-C meant for us must not kill the server
            # before we have closed our windows on it.
            start_new_session=True)
    finally:
        os.close(write_fd)
    # The read end stays open while the server runs: Xvfb may write to the
    # fd again and would die of SIGPIPE if it were closed.
    proc.displayfd_read = read_fd
    ready, _, _ = select.select([read_fd], [], [], _START_TIMEOUT_S)
    text = os.read(read_fd, 64).decode() if ready else ""
    if not text.strip().isdigit():
        stop_xvfb(proc)
        raise VizlfError(f"Xvfb did not start within {_START_TIMEOUT_S:.0f} s")
    return proc, f":{text.strip()}"


def stop_xvfb(proc: subprocess.Popen) -> None:
    """Terminate Xvfb and reap it (kill if it ignores SIGTERM)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    fd = getattr(proc, "displayfd_read", None)
    if fd is not None:
        os.close(fd)
        proc.displayfd_read = None


@contextlib.contextmanager
def virtual_display(size=(1920, 1200), announce=None):
    """Make sure ``DISPLAY`` points at an X server for the ``with`` block.

    Uses the existing display when there is one; otherwise starts Xvfb, sets
    ``DISPLAY`` (and ``QT_QPA_PLATFORM=xcb``) and restores both afterwards.
    Yields the display name; ``announce(display)`` is called when a server
    was started.
    """
    if have_display():
        yield os.environ["DISPLAY"]
        return
    proc, display = start_xvfb(size)
    if announce is not None:
        announce(display)
    saved = {k: os.environ.get(k) for k in ("DISPLAY", "QT_QPA_PLATFORM")}
    os.environ["DISPLAY"] = display
    os.environ["QT_QPA_PLATFORM"] = "xcb"
    try:
        yield display
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        stop_xvfb(proc)
