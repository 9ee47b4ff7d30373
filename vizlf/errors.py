"""Every exception vizlf raises for bad input or unusable data, in one place.

All subclass :class:`VizlfError` (a :class:`ValueError`), whose message is
one line that names the argument, key or file to fix; the CLI prints it as
``vizlf: error: ...`` and exits with status 2.  One class per layer of
input: scene files, meshes, geometry, memory limits, outputs, stored fields,
visibility and sweep settings.
"""

from __future__ import annotations


class VizlfError(ValueError):
    """Base class of every error vizlf raises for bad input."""


class SceneError(VizlfError):
    """A scene file or scene setting is invalid (message names the key)."""


class MeshError(VizlfError):
    """A mesh cannot be read or fails the sanity checks."""


class GeometryError(VizlfError):
    """A geometric setting is degenerate (zero-area plane, zero vector...)."""


class MemoryLimitError(VizlfError):
    """A build would need more memory than the configured limit."""


class OutputError(VizlfError):
    """An output file cannot be written (no such folder, no permission...)."""


class FieldFileError(VizlfError):
    """A stored field is missing, truncated, corrupted, stale or foreign.

    ``reason`` is a short machine-readable word (``missing``, ``stale``,
    ``corrupt``...) that callers use to decide whether to rebuild.
    """

    def __init__(self, message: str, reason: str = ""):
        super().__init__(message)
        self.reason = reason


class VisibilityError(VizlfError):
    """A visibility setting is invalid (filter name, n_max, ratio...)."""


class SweepError(VizlfError):
    """A sweep specification or directory that cannot be used."""


class DistributedError(VizlfError):
    """A cluster setting that cannot be used, or a cluster that failed."""
