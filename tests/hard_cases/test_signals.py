"""Signals reach the program (issue 13, class 6).

SIGTERM or SIGINT sent to the vizlf process alone (not its process group)
ends it within a second, whatever SIGINT disposition it inherited (a shell
starting a background job ignores SIGINT), with exit 130/143, its mesh
child included, and no temporaries left (:mod:`vizlf._signals`).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time

import pytest

from vizlf import _io, _signals

from tests._support import ROOT, child_env

# Wall time allowed between the signal and the exit: the second of the
# contract plus the scheduling noise of a loaded CI machine.
LIMIT_S = 1.5

SCENE = """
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


def start(args, *, ignore_sigint: bool, cache):
    env = child_env(extra={"VIZLF_CACHE": str(cache)})

    def preexec():
        os.setpgrp()  # its own group: the signal reaches this process alone
        if ignore_sigint:
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    return subprocess.Popen([sys.executable, "-m", "vizlf", *map(str, args)], env=env,
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=preexec)


def children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
@pytest.mark.parametrize("ignore_sigint", [True, False])
def test_signal_to_the_process_alone_ends_mesh_processing_within_a_second(
        tmp_path, sig, code, ignore_sigint):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    p = start(["info", scene], ignore_sigint=ignore_sigint, cache=tmp_path / "cache")
    deadline = time.monotonic() + 60
    kids = []
    while not kids and time.monotonic() < deadline and p.poll() is None:
        kids = children(p.pid)
        time.sleep(0.05)
    assert kids, "the mesh child never started"
    time.sleep(0.3)  # inside the child's work
    t0 = time.monotonic()
    os.kill(p.pid, sig)
    try:
        _, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        pytest.fail("the command ignored the signal")
    elapsed = time.monotonic() - t0
    assert p.returncode == code, err
    assert elapsed < LIMIT_S, elapsed
    assert "Traceback" not in err and "vizlf: interrupted" in err
    assert all(gone(k) for k in kids)
    prefix = f"vizlf-mesh-{_io.owner_tag().split('@')[0]}@{p.pid}."
    assert not [n for n in os.listdir(tempfile.gettempdir()) if n.startswith(prefix)]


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
    assert p.returncode == 143 and elapsed < LIMIT_S, (p.returncode, elapsed)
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
