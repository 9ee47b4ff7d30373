"""The baselines measured against the field: visibility tracing (§3.3.2,
rays cast at render time) and the exact item buffer (one ray per pixel)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vizlf.visibility.lookup import FrameMarks


def trace_marks(caster, scene_cells, camera, *, ratio: int = 1) -> FrameMarks:
    """Visibility tracing (§3.3.2): cast the 1:ratio rays, mark the hit cells."""
    origins, directions, _ = camera.rays(ratio)
    hits = caster.cast(origins, directions)
    ids = np.asarray(scene_cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point))
    marks = np.zeros(int(scene_cells.n_cells), dtype=bool)
    marks[ids[ids >= 0]] = True
    return FrameMarks(marks, len(origins), int(np.count_nonzero(hits.hit)))


@dataclass(frozen=True)
class ItemBuffer:
    """The exact visibility of one image (one Embree ray per pixel centre).

    Attributes
    ----------
    object_id, tri_id, cell : (rows, cols) int32, -1 for background pixels.
    """

    object_id: np.ndarray
    tri_id: np.ndarray
    cell: np.ndarray

    @property
    def object_pixels(self) -> int:
        return int(np.count_nonzero(self.cell >= 0))

    def visible_cells(self, n_cells: int) -> np.ndarray:
        """(n_cells,) bool, the exact set of visible cells."""
        out = np.zeros(int(n_cells), dtype=bool)
        out[self.cell[self.cell >= 0]] = True
        return out


def item_buffer(caster, scene_cells, camera) -> ItemBuffer:
    """Per pixel: the visible triangle and the cell holding its visible point."""
    origins, directions, shape = camera.rays(1)
    hits = caster.cast(origins, directions)
    ids = np.asarray(scene_cells.cell_of_hits(hits.object_id, hits.tri_id, hits.point))
    return ItemBuffer(np.asarray(hits.object_id, dtype=np.int32).reshape(shape),
                      np.asarray(hits.tri_id, dtype=np.int32).reshape(shape),
                      ids.astype(np.int32).reshape(shape))
