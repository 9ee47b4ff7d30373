"""SIGINT and SIGTERM end any vizlf command within a second, children included.

This module is the one signal mechanism of vizlf: it owns the handlers, the
wakeup fd and the watchdog; an event loop (the Qt viewer,
:mod:`vizlf.app.signals`) only plugs a notifier into it (:func:`listening`).

The CLI calls :func:`install` once: both signals then get vizlf's handler,
whatever disposition was inherited (a shell starting a job in the
background gives it SIGINT ignored; ``kill PID`` must still work).  The
handler raises :class:`Interrupted` (a KeyboardInterrupt), so ``finally``
blocks remove temporaries and ``subprocess.run`` kills its child; the exit
code is 130 for SIGINT and 143 for SIGTERM (128 + the signal number).

Python runs a handler only between bytecodes of the main thread, which may
be never while it waits in native code (Embree, VTK, a Qt event loop).  So
:func:`install` also sets :func:`signal.set_wakeup_fd`: the C-level handler
writes the signal number to a pipe at once, and a watcher thread reading it

- makes :func:`pending` true,
- forwards the signal to every :func:`listening` descriptor (an event
  loop's notifier wakes on it and stops the loop),
- and, as the watchdog, when the command has not finished
  :data:`GRACE_SECONDS` after the signal, removes the live temporaries
  (:data:`vizlf._io.LIVE_TEMPORARIES`) and ends the process with the exit
  code.

Three ways code cooperates:

- :func:`deferred`: a critical section (a field's arrays being written by
  zarr's own thread, the two renames of a swap) records the signal and acts
  on it at its checkpoints or at its end;
- :func:`polling`: an event loop cannot let an exception escape from a
  callback; inside it the handler only records, the loop watches a
  :func:`listening` descriptor (or polls :func:`pending`), quits, and
  leaving the block raises the signal;
- :func:`exit_now` ends an interrupted command after its cleanup, without
  the interpreter's teardown (numba, Embree, VTK, Qt: up to 2.5 s).

With ``VIZLF_SIGNAL_TRACE=FILE`` in the environment, the arrival of a signal
(as the watcher reads it) and the exit are appended to FILE with their
``time.monotonic()`` (one clock for all processes of the machine): where the
time between a ``kill`` and the exit goes (:func:`trace`).

A child process calls :func:`die_with_parent` so that it never outlives a
parent killed with SIGKILL (Linux ``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import _thread
import contextlib
import os
import signal
import sys
import threading
import time
from pathlib import Path

from vizlf import _io

#: Exit code per signal: 128 + the signal number.
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
#: Seconds between a signal and the forced exit of a command still running.
GRACE_SECONDS = 0.5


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
    # read end, write end, previous wakeup fd, the handlers install() replaced
    wakeup: tuple[int, int, int, dict] | None = None
    listeners: list[int] = []  # write ends of the listening() pipes


_S = _State()


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _handler(signum, frame):
    if _S.received is None:
        trace(f"signal {signal.Signals(signum).name}")
        _S.received = signum
    if _S.deferring or _S.polling:
        _S.held.append(signum)
        return
    raise Interrupted(signum)


def _deliver_when_released(lock, signum: int) -> None:
    with lock:
        _thread.interrupt_main(signum)


def _unraisable(hook):
    """``sys.unraisablehook`` for an :class:`Interrupted` raised where Python
    can only print and drop it (a garbage-collector callback such as Dask's
    ``GCDiagnosis``, a ``__del__``): the interruption is delivered again to
    the main thread, where the handler raises it in the command's own code,
    instead of a traceback under "Exception ignored" and a command running on
    until the watchdog."""

    def unraisable(info):
        if isinstance(info.exc_value, Interrupted):
            # Delivered from another thread once this hook has returned: in
            # the main thread the handler would run, and be dropped, inside it.
            returned = _thread.allocate_lock()
            returned.acquire()
            _thread.start_new_thread(_deliver_when_released, (returned, info.exc_value.signum))
            returned.release()
            return
        hook(info)

    unraisable.previous = hook
    return unraisable


def install(*, watchdog: bool = True) -> dict:
    """Give SIGINT and SIGTERM vizlf's handler and start the watcher of the
    wakeup fd (main thread only; elsewhere nothing happens).  With
    ``watchdog`` the watcher also forces the exit :data:`GRACE_SECONDS`
    after a signal (a command owns its process; a test inside pytest does
    not).  Returns the previous handlers for :func:`uninstall`.  Installed
    again inside (a command run by a test that installed), only the
    handlers change: the outer watcher serves."""
    if not _main_thread():
        return {}
    previous = {s: signal.signal(s, _handler) for s in EXIT_CODES}
    if _S.wakeup is not None:
        return previous
    _S.installed, _S.received, _S.held = True, None, []
    _S.finished = threading.Event()
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    old = signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    _S.wakeup = (read_end, write_end, old, previous)
    sys.unraisablehook = _unraisable(sys.unraisablehook)
    threading.Thread(target=_watch, args=(read_end, _S.finished, watchdog),
                     name="vizlf-signal-watchdog", daemon=True).start()
    return previous


def uninstall(previous: dict) -> None:
    """Restore the handlers :func:`install` replaced; the outermost also
    stops the watcher."""
    for s, h in previous.items():
        signal.signal(s, h if h is not None else signal.SIG_DFL)
    if _S.wakeup is not None and _S.wakeup[3] is previous:
        _, write_end, old, _ = _S.wakeup
        _S.wakeup = None
        _S.installed = False
        _S.finished.set()
        signal.set_wakeup_fd(old)
        sys.unraisablehook = getattr(sys.unraisablehook, "previous", sys.unraisablehook)
        os.close(write_end)  # the watcher's read returns: it ends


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
def listening():
    """For an event loop: yields a non-blocking file descriptor that becomes
    readable with one byte (the signal number) per SIGINT/SIGTERM; inside,
    the handler only records (:func:`polling`) and leaving the block raises
    a signal received.  A signal received before the block is not written:
    check :func:`pending` on entry.  Without :func:`install` (library use)
    vizlf's handlers and watcher are installed for the block, without the
    forced exit."""
    own = install(watchdog=False) if _S.wakeup is None else {}
    read_end, write_end = os.pipe()
    os.set_blocking(read_end, False)
    os.set_blocking(write_end, False)
    _S.listeners.append(write_end)
    try:
        with polling():
            yield read_end
    finally:
        _S.listeners.remove(write_end)
        os.close(write_end)
        os.close(read_end)
        if own:
            uninstall(own)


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


def _watch(read_end: int, finished: threading.Event, watchdog: bool) -> None:
    try:
        while True:
            data = os.read(read_end, 64)
            if not data:
                return  # uninstalled
            signums = bytes(b for b in data if b in EXIT_CODES)
            if not signums:
                continue
            if _S.received is None:
                trace(f"signal {signal.Signals(signums[0]).name}")
                _S.received = signums[0]
            for fd in list(_S.listeners):
                with contextlib.suppress(OSError):
                    os.write(fd, signums)
            if watchdog:
                break
        if finished.wait(GRACE_SECONDS):
            return
        with contextlib.suppress(Exception):
            sys.stderr.write("vizlf: interrupted\n")
        exit_now(exit_code())
    finally:
        os.close(read_end)


def trace(event: str) -> None:
    """Append ``<time.monotonic()> <event>`` to ``$VIZLF_SIGNAL_TRACE`` when it
    is set (module docs); one ``write`` of an ``O_APPEND`` file, so the lines
    of threads and processes do not mix."""
    name = os.environ.get("VIZLF_SIGNAL_TRACE")
    if not name:
        return
    with contextlib.suppress(OSError):
        fd = os.open(name, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{time.monotonic():.6f} {os.getpid()} {event}\n".encode())
        finally:
            os.close(fd)


def exit_now(code: int) -> None:
    """End the process with ``code`` once an interrupted command is cleaned
    up: the temporaries still being written (by a worker thread that cannot
    be stopped) are removed, every descendant process is sent SIGTERM (a
    Dask worker started before it could learn to die with us, an Xvfb that
    removes its socket on SIGTERM), the standard streams are flushed, and
    the interpreter's teardown is skipped."""
    for name in list(_io.LIVE_TEMPORARIES):
        _io.remove_tree(Path(name))
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    for pid in descendants():
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)
    _unlink_semaphores()
    trace(f"exit {code}")
    os._exit(code)


def _unlink_semaphores() -> None:
    """Run multiprocessing's finalizers of named semaphores (a local Dask
    cluster's), which the interpreter's exit would run and ``os._exit``
    skips: else its resource tracker unlinks them after us and prints a
    warning about "leaked semaphore objects" below "vizlf: interrupted"."""
    util = sys.modules.get("multiprocessing.util")
    if util is None:
        return
    from multiprocessing.synchronize import SemLock

    for finalizer in list(getattr(util, "_finalizer_registry", {}).values()):
        if getattr(finalizer, "_callback", None) is SemLock._cleanup:
            with contextlib.suppress(Exception):
                finalizer()


def descendants(pid: int | None = None) -> list[int]:
    """The processes below ``pid`` (default this one), children first, from
    Linux's ``/proc/PID/task/TID/children`` (empty elsewhere)."""
    found, todo = [], [os.getpid() if pid is None else pid]
    while todo:
        parent = todo.pop(0)
        try:
            tasks = os.listdir(f"/proc/{parent}/task")
        except OSError:
            continue
        for tid in tasks:
            try:
                with open(f"/proc/{parent}/task/{tid}/children") as fh:
                    kids = [int(k) for k in fh.read().split()]
            except OSError:
                continue
            found += kids
            todo += kids
    return found


@contextlib.contextmanager
def sigint_blocked_for_children():
    """Threads and processes started inside (a Dask cluster's event loop and
    its workers) inherit SIGINT blocked, so that a Ctrl-C to the whole
    process group reaches only this process, which stops them.  Blocking,
    unlike ignoring, keeps this process responsive: the kernel gives a
    SIGINT to a thread that does not block it (the watcher of
    :func:`install`), whose C-level handler has the main thread raise at
    its next bytecode.  Main thread only; elsewhere nothing changes."""
    if not _main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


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
