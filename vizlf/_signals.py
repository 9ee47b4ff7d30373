"""SIGINT and SIGTERM end any vizlf command within a second, children included.

The CLI calls :func:`install` once: both signals then get vizlf's handler,
whatever disposition was inherited (a shell starting a job in the
background gives it SIGINT ignored; ``kill PID`` must still work).  The
handler raises :class:`Interrupted` (a KeyboardInterrupt), so ``finally``
blocks remove temporaries and ``subprocess.run`` kills its child; the exit
code is 130 for SIGINT and 143 for SIGTERM (128 + the signal number).

Three ways code cooperates:

- :func:`deferred`: a critical section (a field's arrays being written by
  zarr's own thread, the two renames of a swap) records the signal and acts
  on it at its checkpoints or at its end;
- :func:`polling`: an event loop (Qt) cannot let an exception escape from a
  slot; inside it the handler only records, and the loop polls
  :func:`pending` (e.g. from a 100 ms QTimer, which also gives Python the
  chance to run the handler), quits, then calls :func:`check`;
- a watchdog thread, woken through :func:`signal.set_wakeup_fd` (written by
  the C-level handler even while the main thread is stuck in native code or
  a Qt event loop, where Python handlers do not run): when the command has
  not finished 0.7 s after the signal, it removes the live temporaries
  (:data:`vizlf._io.LIVE_TEMPORARIES`) and ends the process with the exit
  code.  It also makes :func:`pending` true at once.

A child process calls :func:`die_with_parent` so that it never outlives a
parent killed with SIGKILL (Linux ``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from pathlib import Path

#: Exit code per signal: 128 + the signal number.
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
#: Seconds between a signal and the forced exit of a command still running.
GRACE_SECONDS = 0.7


class Interrupted(KeyboardInterrupt):
    """Raised by vizlf's handler; ``signum`` is the signal received."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _State:
    installed = False
    polling = 0
    deferring = 0
    received: int | None = None  # the first signal of this command
    held: list[int] = []
    finished = threading.Event()
    wakeup: tuple[int, int, int] | None = None  # read end, write end, previous fd


_S = _State()


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _handler(signum, frame):
    if _S.received is None:
        _S.received = signum
    if _S.deferring or _S.polling:
        _S.held.append(signum)
        return
    raise Interrupted(signum)


def install(*, watchdog: bool = True) -> dict:
    """Give SIGINT and SIGTERM vizlf's handler (main thread only; elsewhere
    nothing happens) and, with ``watchdog``, start the watchdog (a command
    owns its process; a test inside pytest does not).  Returns the previous
    handlers for :func:`uninstall`."""
    if not _main_thread():
        return {}
    previous = {s: signal.signal(s, _handler) for s in EXIT_CODES}
    _S.installed, _S.received, _S.held = True, None, []
    _S.finished = threading.Event()
    if not watchdog:
        return previous
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    _S.wakeup = (read_end, write_end, signal.set_wakeup_fd(write_end,
                                                           warn_on_full_buffer=False))
    threading.Thread(target=_watch, args=(read_end, _S.finished),
                     name="vizlf-signal-watchdog", daemon=True).start()
    return previous


def uninstall(previous: dict) -> None:
    """Restore the handlers :func:`install` replaced; stops the watchdog."""
    _S.finished.set()
    for s, h in previous.items():
        signal.signal(s, h if h is not None else signal.SIG_DFL)
    if previous:
        _S.installed = False
    if _S.wakeup is not None and _main_thread():
        read_end, write_end, old = _S.wakeup
        _S.wakeup = None
        signal.set_wakeup_fd(old)
        os.close(write_end)  # the watchdog's read returns: it ends


def exit_code(exc: BaseException | None = None) -> int:
    """130 or 143 for the signal that interrupted the command (130 for a
    KeyboardInterrupt of unknown origin)."""
    signum = getattr(exc, "signum", None) or _S.received or signal.SIGINT
    return EXIT_CODES.get(signum, 128 + int(signum))


def pending() -> int | None:
    """The signal received since :func:`install`, or None: the hook an event
    loop polls."""
    return _S.received


def check() -> None:
    """Raise :class:`Interrupted` if a signal was received."""
    if _S.received is not None:
        raise Interrupted(_S.received)


@contextlib.contextmanager
def polling():
    """Inside, the handler only records the signal (for event loops, which
    poll :func:`pending`); on leaving, a recorded signal is raised."""
    _S.polling += 1
    try:
        yield
    finally:
        _S.polling -= 1
    if not _S.polling and _S.held and _main_thread():
        _S.held.clear()
        check()


@contextlib.contextmanager
def deferred():
    """Hold SIGINT/SIGTERM while the block runs; yields ``checkpoint()``,
    which raises a held signal.  A held signal is raised at the end.

    In a worker thread (where no handler runs) the checkpoint raises when
    the main thread received a signal, so workers stop too.  Without
    :func:`install` (library use), SIGINT is held for the block unless it
    is ignored.
    """
    if not _main_thread():
        yield check
        return
    temporary = None
    if not _S.installed:
        current = signal.getsignal(signal.SIGINT)
        if current is signal.SIG_IGN or current is None:
            yield lambda: None
            return
        temporary = current
        signal.signal(signal.SIGINT, _handler)
    _S.deferring += 1

    def checkpoint():
        if _S.held and _S.deferring == 1:
            signum = _S.held[0]
            _S.held.clear()
            raise Interrupted(signum)

    try:
        yield checkpoint
    finally:
        _S.deferring -= 1
        if temporary is not None:
            signal.signal(signal.SIGINT, temporary)
            if not _S.held:
                _S.received = None
    if not _S.deferring and not _S.polling and _S.held:
        signum = _S.held[0]
        _S.held.clear()
        if temporary is not None:
            _S.received = None
        raise Interrupted(signum)


def _watch(read_end: int, finished: threading.Event) -> None:
    try:
        while True:
            data = os.read(read_end, 64)
            if not data:
                return  # uninstalled
            signums = [b for b in data if b in EXIT_CODES]
            if signums:
                break
        if _S.received is None:
            _S.received = signums[0]
        if finished.wait(GRACE_SECONDS):
            return
        from vizlf import _io

        for name in list(_io.LIVE_TEMPORARIES):
            _io.remove_tree(Path(name))
        with contextlib.suppress(Exception):
            sys.stderr.write("vizlf: interrupted\n")
        exit_now(exit_code())
    finally:
        os.close(read_end)


def exit_now(code: int) -> None:
    """End the process with ``code`` after flushing the standard streams,
    skipping the interpreter's teardown (the cleanup is done by then)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def die_with_parent(parent_pid: int) -> None:
    """In a child process: be killed (SIGKILL) when the parent dies, even by
    SIGKILL, where ``finally`` blocks cannot end it (Linux prctl
    ``PR_SET_PDEATHSIG``); exit at once if the parent is already gone."""
    if sys.platform.startswith("linux"):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)
