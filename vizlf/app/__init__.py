"""The Qt application (PySide6 + pyvistaqt).

Importing this package imports no Qt: :mod:`vizlf.app.xvfb` is used by the
test suite and the ``snapshot`` command before any Qt module is loaded; the
window lives in :mod:`vizlf.app.window`.
"""
