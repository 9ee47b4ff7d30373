"""SIGINT and SIGTERM inside the Qt event loop.

While Qt's C++ event loop runs, Python signal handlers wait until Python
code runs again, which in an idle window may be never: ``vizlf app`` used to
ignore SIGTERM for 40 s.  The standard fix (Python's ``signal.set_wakeup_fd``
plus a ``QSocketNotifier``, as in the Qt for Python docs and napari) makes
the C-level handler write the signal number to a socket that the event loop
watches, so the loop wakes at once and calls ``on_signal(signum)`` on the GUI
thread, where closing windows is allowed.

This is the Qt side of :mod:`vizlf._signals` (the CLI-wide handling): inside
:func:`qt_signals` its handler only records the signal
(:func:`vizlf._signals.polling`, since an exception must not escape a Qt
slot), and leaving the block raises :class:`vizlf._signals.Interrupted`, so
a closed viewer ends like any interrupted command (exit 130 / 143).
"""

from __future__ import annotations

import contextlib
import signal
import socket
import threading

from vizlf import _signals


@contextlib.contextmanager
def qt_signals(on_signal):
    """Deliver SIGINT/SIGTERM as ``on_signal(signum)`` calls from the running
    Qt event loop (or ``QApplication.processEvents``) for the ``with`` block;
    a signal received raises :class:`~vizlf._signals.Interrupted` when the
    block ends.

    Needs a ``QCoreApplication``; does nothing off the main thread (where
    Python cannot set handlers).  Outside the CLI (library use, tests)
    vizlf's handlers are installed for the block only.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    from PySide6.QtCore import QSocketNotifier

    own = {} if signal.getsignal(signal.SIGTERM) is _signals._handler \
        else _signals.install()
    reader, writer = socket.socketpair()
    reader.setblocking(False)
    writer.setblocking(False)
    old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)

    def drain(*_):
        try:
            data = reader.recv(64)
        except BlockingIOError:
            return
        for signum in data:
            if signum in _signals.EXIT_CODES:
                on_signal(signum)

    notifier = QSocketNotifier(reader.fileno(), QSocketNotifier.Type.Read)
    notifier.activated.connect(drain)
    try:
        with _signals.polling():
            yield
    finally:
        signal.set_wakeup_fd(old_fd)
        notifier.setEnabled(False)
        notifier.deleteLater()
        reader.close()
        writer.close()
        if own:
            _signals.uninstall(own)


def exit_now(code: int) -> None:
    """End the process with ``code`` once a signal has closed the viewer.

    Everything vizlf must do is done by then (window closed, worker
    cancelled, layout saved, Xvfb stopped), but the interpreter's teardown
    of VTK and Qt objects takes another 1.5-2.5 s, which would break the
    one-second promise.  Temporaries still being written (by a cancelled
    worker) are removed, as the signal watchdog of :mod:`vizlf._signals`
    does, and standard streams are flushed first.
    """
    import os
    import sys
    from pathlib import Path

    from vizlf import _io

    for name in list(_io.LIVE_TEMPORARIES):
        _io.remove_tree(Path(name))

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)
