"""SIGINT and SIGTERM inside the Qt event loop.

While Qt's C++ event loop runs, Python signal handlers wait until Python
code runs again, which in an idle window may be never: ``vizlf app`` used to
ignore SIGTERM for 40 s.  The standard fix (a wakeup fd written by the
C-level handler, watched by a ``QSocketNotifier``, as in the Qt for Python
docs and napari) makes the loop wake at once and call ``on_signal(signum)``
on the GUI thread, where closing windows is allowed.

The wakeup fd, the handlers and the watchdog are :mod:`vizlf._signals`'
(one mechanism for the whole program, so its watchdog also covers a GUI
thread stuck in a long VTK render); this module only plugs a notifier into
:func:`vizlf._signals.listening`.  Leaving :func:`qt_signals` raises
:class:`vizlf._signals.Interrupted`, so a closed viewer ends like any
interrupted command (exit 130 / 143).
"""

from __future__ import annotations

import contextlib
import os
import threading

from vizlf import _signals


@contextlib.contextmanager
def qt_signals(on_signal):
    """Deliver SIGINT/SIGTERM as ``on_signal(signum)`` calls from the running
    Qt event loop (or ``QApplication.processEvents``) for the ``with`` block;
    a signal received raises :class:`~vizlf._signals.Interrupted` when the
    block ends.

    Needs a ``QCoreApplication``; does nothing off the main thread (where
    Python cannot set handlers).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    from PySide6.QtCore import QSocketNotifier, QTimer

    with _signals.listening() as fd:
        def drain(*_):
            try:
                data = os.read(fd, 64)
            except BlockingIOError:
                return
            for signum in data:
                on_signal(signum)

        notifier = QSocketNotifier(fd, QSocketNotifier.Type.Read)
        notifier.activated.connect(drain)
        if _signals.pending() is not None:  # arrived before the loop could see it
            QTimer.singleShot(0, lambda: on_signal(_signals.pending()))
        try:
            yield
        finally:
            notifier.setEnabled(False)
            notifier.deleteLater()
