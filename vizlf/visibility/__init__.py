"""The visibility field (thesis chapter 3).

A visibility field stores, for every sample ``(u, v, s, t)`` of a two-plane
parameterization, the ``n_max`` cells most often hit by the lines of that
sample (a 4D item buffer, §3.2.2).  At render time the field is resampled along
the camera rays that cross both rectangles, the cells found are marked in a
marking grid over the scene's global cell ids, and only the triangles of marked
cells are sent to the z-buffer (Fig. 3.3).

Modules: ``field`` (the data of both variants), ``build`` (the thesis build
and the complete one with adaptive sampling), ``lookup`` (resampling and
marking, the fallback for rays no slab covers), ``trace`` (baselines),
``holes`` (image-space errors and their causes), ``store`` (files).

The package also holds the two baselines measured against the field:
visibility tracing (§3.3.2, rays cast at render time) and the exact item
buffer (one ray per pixel), and the temporal ring of marking grids (§3.3.3).

Arrays
------
``cells`` : (nu, nv, ns, nt, n_max) int32 global cell ids, -1 = empty; per
sample the cells are sorted by decreasing hit count, ties by increasing cell
id, padding last.  ``counts`` : same shape, uint16 hits per cell (0 = empty).
"""

from vizlf.visibility.build import (Adaptive, BuildStats, build_complete, build_visibility,
                                    estimate_build, estimate_complete, top_cells)
from vizlf.visibility.field import (FILTERS, BuildEstimate, CellSets, VisibilityError,
                                    VisibilityField, check_filter)
from vizlf.visibility.holes import HoleCauses, explain, pixel_holes
from vizlf.visibility.lookup import FrameMarks, MarkRing, mark_coords, mark_field
from vizlf.visibility.store import (DEFAULTS, KIND, SceneField, default_field_path, field_arrays,
                                    field_hash, field_params, fields_from_arrays,
                                    load_visibility, save_visibility, scene_settings,
                                    scene_visibility)
from vizlf.visibility.trace import ItemBuffer, item_buffer, trace_marks

__all__ = ["DEFAULTS", "FILTERS", "KIND", "Adaptive", "BuildEstimate", "BuildStats", "CellSets",
           "FrameMarks", "HoleCauses", "ItemBuffer", "MarkRing", "SceneField",
           "VisibilityError", "VisibilityField", "build_complete", "build_visibility",
           "check_filter", "default_field_path", "estimate_build", "estimate_complete",
           "explain", "field_arrays", "field_hash", "field_params", "fields_from_arrays",
           "item_buffer", "load_visibility", "mark_coords", "mark_field", "pixel_holes",
           "save_visibility", "scene_settings", "scene_visibility", "top_cells", "trace_marks"]
