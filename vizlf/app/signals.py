"""SIGINT and SIGTERM inside the Qt event loop.

While Qt's C++ event loop runs, Python signal handlers wait until Python
code runs again, which in an idle window may be never: ``vizlf app`` used to
ignore SIGTERM for 40 s.  The standard fix (Python's ``signal.set_wakeup_fd``
plus a ``QSocketNotifier``, as in the Qt for Python docs and napari) makes
the C-level handler write the signal number to a socket that the event loop
watches, so the loop wakes at once and calls ``on_signal(signum)`` on the GUI
thread, where closing windows is allowed.

SIGINT keeps an inherited "ignore" (a job started in the background by a
shell ignores Ctrl-C meant for the foreground); SIGTERM is always handled.
"""

from __future__ import annotations

import contextlib
import signal
import socket
import threading

#: The signals that close the viewer.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def qt_signals(on_signal, signals=STOP_SIGNALS):
    """Deliver ``signals`` as ``on_signal(signum)`` calls from the running Qt
    event loop (or ``QApplication.processEvents``) for the ``with`` block.

    Needs a ``QCoreApplication``; does nothing off the main thread (where
    Python cannot set handlers).  The previous handlers and wakeup fd are
    restored on exit.  Yields the list of signal numbers received so far.
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return
    from PySide6.QtCore import QSocketNotifier

    reader, writer = socket.socketpair()
    reader.setblocking(False)
    writer.setblocking(False)
    previous = {}
    old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)

    def drain(*_):
        try:
            data = reader.recv(64)
        except BlockingIOError:
            return
        for signum in data:
            if signum in signals:
                received.append(signum)
                on_signal(signum)

    notifier = QSocketNotifier(reader.fileno(), QSocketNotifier.Type.Read)
    notifier.activated.connect(drain)
    try:
        for signum in signals:
            handler = signal.getsignal(signum)
            if signum == signal.SIGINT and handler == signal.SIG_IGN:
                continue
            # A no-op at the Python level: the wakeup byte does the work (a
            # handler must still be set, or the default would kill us).
            previous[signum] = signal.signal(signum, lambda *_: None)
        yield received
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        signal.set_wakeup_fd(old_fd)
        notifier.setEnabled(False)
        notifier.deleteLater()
        reader.close()
        writer.close()


def exit_now(code: int) -> None:
    """End the process with ``code`` once a signal has closed the viewer.

    Everything vizlf must do is done by then (window closed, worker
    cancelled and joined, layout saved, Xvfb stopped, no temporary file
    left), but the interpreter's teardown of VTK and Qt objects takes
    another 1.5-2.5 s, which would break the one-second promise.  Standard
    streams are flushed first.
    """
    import os
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)
