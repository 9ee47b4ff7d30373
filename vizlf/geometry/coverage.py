"""Which object pixels of a view the parameterizations cover.

A pixel is *covered* when its ray, as a line, crosses both rectangles of
some parameterization: only then can a two-plane field say anything about it
(Levoy & Hanrahan 1996, §2: a slab holds the lines through both planes).
Object pixels (the ray hits geometry) that no slab covers are holes of every
field, whatever its resolution; :func:`object_coverage` counts them and
:meth:`Coverage.advice` says which scene key to change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vizlf.geometry.twoplane import intersect_plane, rescale_directions

# Below this share of object pixels outside every slab, say nothing.
WARN_SHARE = 0.005
#: Rays a whole camera path's estimate casts at most (one per ``r x r``
#: pixels, ``r`` >= 4 grown to fit): a few seconds on a 3.4M-triangle mesh.
RAY_BUDGET = 250_000


def path_ratio(cameras, budget: int = RAY_BUDGET) -> int:
    """The smallest ``ratio`` >= 4 whose rays over ``cameras`` fit ``budget``."""
    pixels = sum(c.width * c.height for c in cameras)
    return max(4, math.ceil(math.sqrt(pixels / budget)))


@dataclass(frozen=True)
class Coverage:
    """Object pixels of one or more views and those outside every slab.

    ``miss_st``: outside pixels whose line crosses no st rectangle (the
    object is seen past the st plane's edge); ``miss_uv``: outside pixels
    that cross some st rectangle but not its uv one (the camera looks from
    beyond the uv rectangle).  ``side``: the axis (a unit vector along x, y
    or z) a new slab would face to catch the outside pixels: the mean
    direction back to their cameras, less its components along the existing
    slabs' normals (zero if no outside pixel).
    """

    object_pixels: int
    outside: int
    miss_st: int
    miss_uv: int
    side: np.ndarray

    @property
    def share_outside(self) -> float:
        """Outside pixels / object pixels (0 for a view without object)."""
        return self.outside / self.object_pixels if self.object_pixels else 0.0

    def advice(self, names) -> str:
        """What to change, naming the scene keys (``names``: the
        parameterizations' keys, e.g. ``["parameterizations[0]"]``)."""
        first = names[0] if names else "parameterizations[0]"
        if self.miss_uv > self.miss_st:
            return (f"the cameras look from beyond the uv rectangle: raise {first}.uv.scale "
                    f"or {first}.uv.distance, or keep camera_path inside it")
        facing = [int(x) for x in self.side]
        return (f"the object is seen past the st rectangle's edge: set parameterizations = "
                f"\"auto\" (slabs fitted to the camera path), add a parameterization with "
                f"facing = {facing}, raise {first}.margin, or narrow camera_path.orbit "
                f"(azimuth, elevation)")

    def warning(self, names, what: str = "the camera path") -> str | None:
        """One line if at least :data:`WARN_SHARE` of object pixels are
        outside, else None."""
        if self.share_outside < WARN_SHARE:
            return None
        return (f"{100 * self.share_outside:.1f}% of the object pixels of {what} are outside "
                f"every parameterization (no field can fill them): {self.advice(names)}")


def object_coverage(caster, parameterizations, cameras, ratio: int = 4) -> Coverage:
    """Count the object pixels of ``cameras`` (one ray per ``ratio`` x
    ``ratio`` pixels, cast with ``caster``) and those no parameterization
    covers."""
    total = outside = miss_st = miss_uv = 0
    towards = np.zeros(3)
    for camera in cameras:
        o, d, _ = camera.rays(ratio)
        hit = caster.cast(o, d).hit
        o, d = o[hit], rescale_directions(d[hit])
        covered = np.zeros(len(o), bool)
        any_st = np.zeros(len(o), bool)
        for tp in parameterizations:
            _, valid = tp.line_coords(o, d)
            covered |= valid
            any_st |= _crosses(tp.st, o, d)
        out = ~covered
        total += len(o)
        outside += int(out.sum())
        miss_st += int((out & ~any_st).sum())
        miss_uv += int((out & any_st).sum())
        towards -= d[out].sum(axis=0)
    return Coverage(total, outside, miss_st, miss_uv, _side(towards, parameterizations))


def _side(towards, parameterizations) -> np.ndarray:
    for tp in parameterizations:
        towards = towards - (towards @ tp.st.normal) * tp.st.normal
    side = np.zeros(3)
    if np.abs(towards).max(initial=0.0) > 0:
        axis = int(np.argmax(np.abs(towards)))
        side[axis] = np.sign(towards[axis])
    return side


def check_scene(scene, caster, cameras, what: str = "the camera path",
                ratio: int | None = None) -> tuple[Coverage, str | None]:
    """:func:`object_coverage` of ``cameras`` over ``scene``'s
    parameterizations (``ratio`` default: :func:`path_ratio`), and the
    warning line (None when covered) naming the scene keys to change;
    ``what`` names the views in it.  The CLI's ``info``/``render``/
    ``snapshot`` and the viewer print it."""
    ratio = path_ratio(cameras) if ratio is None else ratio
    cov = object_coverage(caster, scene.parameterizations, cameras, ratio)
    names = [f"parameterizations[{k}]" for k in range(len(scene.parameterizations))]
    return cov, cov.warning(names, what)


def _crosses(rect, o, d) -> np.ndarray:
    with np.errstate(all="ignore"):
        t, ok = intersect_plane(o, d, rect.centre, rect.normal)
        coords = rect.to_coords(o + t[:, None] * d)
    ok &= np.all(np.isfinite(coords), axis=1)
    coords[~ok] = 0.0
    return ok & rect.contains(coords)
