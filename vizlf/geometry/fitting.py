"""Covering two-plane parameterizations fitted to a camera path.

The thesis places one slab on a face of the bounding box (§2.4.1, after
LH96) and notes that "several 2PPs can cover an object from all sides"
(§2.4).  A slab on the front face misses every ray that reaches the object
through another face: an orbit camera that rises looks over the front st
rectangle at the rear objects.  :func:`fit_parameterizations` places and
sizes slabs so that every line from a camera of the path through any point
of the bounding box crosses both rectangles of some slab, in the direction
the visibility lookup needs (uv before st, st in front of the camera).

Why it covers (the argument the tests check numerically)
--------------------------------------------------------
Each camera is assigned the box face it sees most squarely, and only if it
lies strictly in front of that face's plane.  The st plane of the face's
slab is that plane and its uv plane is parallel, ``distance`` further out.
Seen from a camera strictly in front of a plane that has the whole box
behind it, the central projection of the box onto any parallel plane is a
projective map with a denominator of fixed sign, so it maps the (convex)
box onto the convex hull of its eight projected corners.  The rectangles
are the bounding rectangles of those corners over every camera of the
group, plus a margin, so each such line crosses both inside.  A camera
inside the box, or too close to all six face planes, is not assigned
(:class:`Fit` lists it); the lookup's fallback has to cover its rays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vizlf.errors import GeometryError

from vizlf._validation import check_int, check_positive, check_vector
from vizlf.geometry.twoplane import Rectangle, TwoPlane

#: A camera must lie this fraction of the box diagonal in front of a face's
#: plane to use it: closer, the box's projection onto the plane (the st
#: rectangle) grows without bound.
MIN_CLEARANCE = 1e-3

#: Smallest rectangle side, as a fraction of the box diagonal.
MIN_UV_SIZE = 0.01

#: Samples per rectangle side are capped: the field's memory grows with their
#: fourth power, and the scene's memory limit refuses larger builds anyway.
MAX_SAMPLES_PER_SIDE = 4096

AXIS_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")
_AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                 dtype=np.float64)


@dataclass(frozen=True)
class Fit:
    """Fitted slabs and the cameras they were fitted to.

    Attributes
    ----------
    parameterizations : list of TwoPlane, one per box face some camera uses.
    faces : the face (one of :data:`AXIS_NAMES`) of each parameterization.
    assignment : (n_cameras,) int, the parameterization fitted to each camera,
        -1 for a camera no slab can cover (inside the box or on a face plane).
    """

    parameterizations: list
    faces: list
    assignment: np.ndarray

    @property
    def uncovered_cameras(self) -> int:
        return int(np.count_nonzero(self.assignment < 0))


def _positions(cameras) -> np.ndarray:
    cams = cameras.cameras() if hasattr(cameras, "cameras") else list(cameras)
    if not cams:
        raise GeometryError("cameras: expected at least one camera")
    return np.array([c.position for c in cams], dtype=np.float64).reshape(-1, 3)


def _samples(name: str, spacing, samples, extent: float) -> int:
    if spacing is not None:
        spacing = check_positive(f"{name}.spacing", spacing)
        n = math.ceil(extent / spacing - 1e-9)
    else:
        n = check_int(f"{name}.samples", samples)
    if n > MAX_SAMPLES_PER_SIDE:
        raise GeometryError(f"{name}: {n} samples per side, above the limit of "
                            f"{MAX_SAMPLES_PER_SIDE}; use a larger spacing")
    return max(1, n)


def _resolution(name, width, height, spacing, samples) -> tuple[int, int]:
    """Square samples: ``samples`` along the longer side, or ``spacing`` wide."""
    longer = max(width, height)
    n = _samples(name, spacing, samples, longer)
    step = longer / n
    return (max(1, min(n, math.ceil(width / step - 1e-9))),
            max(1, min(n, math.ceil(height / step - 1e-9))))


def _up_for(normal: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``up`` unless it is (nearly) along ``normal``; then the next axis."""
    for cand in (up, np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])):
        if np.linalg.norm(np.cross(normal, cand)) > 1e-6 * np.linalg.norm(cand):
            return cand
    raise AssertionError("unreachable: two of the candidates are orthogonal")


def _bounding_rect(points: np.ndarray, origin: np.ndarray, a: np.ndarray, b: np.ndarray,
                   margin: float, floor: float):
    """Centre, width and height of the rectangle (axes ``a``, ``b``) around
    points of a plane, grown by ``margin`` of its size and at least ``floor``."""
    pa, pb = (points - origin) @ a, (points - origin) @ b
    lo_a, hi_a, lo_b, hi_b = pa.min(), pa.max(), pb.min(), pb.max()
    w = max((hi_a - lo_a) * (1 + 2 * margin), floor)
    h = max((hi_b - lo_b) * (1 + 2 * margin), floor)
    centre = origin + 0.5 * (lo_a + hi_a) * a + 0.5 * (lo_b + hi_b) * b
    return centre, w, h


def fit(bounds, cameras, *, up=(0.0, 1.0, 0.0), samples: int = 16,
        uv_samples: int = 16, spacing: float | None = None,
        uv_spacing: float | None = None, uv_distance: float | None = None,
        margin: float = 0.02, name: str = "fit") -> Fit:
    """Slabs covering every line from the cameras through the bounding box.

    Parameters
    ----------
    bounds : (2, 3) ``(min, max)`` of the geometry.
    cameras : sequence of :class:`~vizlf.geometry.camera.Camera`, or anything
        with ``cameras()`` (a scene's ``CameraPath``).
    up : preferred ``up`` of the rectangles (replaced on faces it is normal to).
    samples, uv_samples : samples along the longer side of the st / uv
        rectangle (square samples); ignored when ``spacing`` / ``uv_spacing``
        (world length of one sample) is given.
    uv_distance : distance of the uv plane in front of the st plane; default
        the median distance of the slab's cameras, which puts the uv plane
        through the camera path (each camera's rays then cross few uv samples).
    margin : fraction of each rectangle's size added on every side, so that
        rays through the box's silhouette stay inside the half-open samples.
    name : parameterization name; with several slabs, the face is appended
        (``fit+z``, ``fit-x``...).

    Returns
    -------
    Fit
    """
    lo = check_vector("bounds[0]", np.asarray(bounds, dtype=np.float64)[0])
    hi = check_vector("bounds[1]", np.asarray(bounds, dtype=np.float64)[1])
    if np.any(hi < lo):
        raise GeometryError(f"bounds: expected min <= max, got {lo.tolist()} {hi.tolist()}")
    up = check_vector("up", up, nonzero=True)
    margin = check_positive("margin", margin, allow_zero=True)
    if uv_distance is not None:
        uv_distance = check_positive("uv_distance", uv_distance)
    pos = _positions(cameras)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    diag = float(np.linalg.norm(hi - lo))
    # A flat or point-like box still gets rectangles of a usable size.
    scale = diag if diag > 0 else max(1.0, float(np.abs(centre).max()))
    corners = centre + half * np.array([[sx, sy, sz] for sx in (-1, 1)
                                        for sy in (-1, 1) for sz in (-1, 1)])
    # clearance[i, f]: how far camera i lies in front of face f's plane.
    face_offset = np.abs(_AXES) @ half
    clearance = (pos - centre) @ _AXES.T - face_offset[None, :]
    dist = np.linalg.norm(pos - centre, axis=1)[:, None]
    squareness = np.where(clearance > MIN_CLEARANCE * scale, clearance / np.maximum(dist, 1e-300),
                          -np.inf)
    best = np.argmax(squareness, axis=1)
    usable = np.isfinite(squareness[np.arange(len(pos)), best])
    faces_used = [f for f in range(6) if np.any(usable & (best == f))]
    assignment = np.full(len(pos), -1, dtype=np.int64)
    slabs, faces = [], []
    for f in faces_used:
        mine = usable & (best == f)
        assignment[mine] = len(slabs)
        cams = pos[mine]
        normal = _AXES[f]
        st_origin = centre + normal * face_offset[f]
        dist_uv = float(np.median(clearance[mine, f])) if uv_distance is None else uv_distance
        frame = Rectangle.create(st_origin, normal, _up_for(normal, up), 1.0, 1.0, (1, 1))
        rects = []
        for plane, offset in (("st", 0.0), ("uv", dist_uv)):
            origin = st_origin + offset * normal
            # Central projection of every corner from every camera onto the
            # plane: cam + k (corner - cam), k from the plane's equation.
            rel = corners[None, :, :] - cams[:, None, :]
            k = ((origin - cams) @ normal)[:, None] / (rel @ normal)
            pts = (cams[:, None, :] + k[..., None] * rel).reshape(-1, 3)
            # A uv plane through a single camera would shrink to a point:
            # keep it a usable size, which the lines only need to cross.
            c, w, h = _bounding_rect(pts, origin, frame.axis_a, frame.axis_b, margin,
                                     MIN_UV_SIZE * scale)
            label = f"{name}.{plane}"
            res = _resolution(label, w, h, *((spacing, samples) if plane == "st"
                                             else (uv_spacing, uv_samples)))
            rects.append(Rectangle.create(c, normal, frame.up, w, h, res, label))
        slab_name = name if len(faces_used) == 1 else f"{name}{AXIS_NAMES[f]}"
        slabs.append(TwoPlane(rects[1], rects[0], slab_name))
        faces.append(AXIS_NAMES[f])
    return Fit(slabs, faces, assignment)


def fit_parameterizations(bounds, cameras, **options) -> list[TwoPlane]:
    """The slabs of :func:`fit` (same parameters), for callers that need only
    the parameterizations; raises GeometryError if some camera cannot be
    covered (inside the box or on a face plane)."""
    result = fit(bounds, cameras, **options)
    if result.uncovered_cameras:
        first = int(np.flatnonzero(result.assignment < 0)[0])
        raise GeometryError(f"cameras: {result.uncovered_cameras} camera(s) (first: #{first}) "
                            f"lie inside the bounding box or on a face plane; no slab can "
                            f"cover them")
    return result.parameterizations


def covering_slab(parameterizations: Sequence[TwoPlane], origins, directions) -> np.ndarray:
    """Index of the first parameterization each ray crosses as the visibility
    lookup does (uv before st, st ahead), -1 for none; shape ``(n,)``."""
    out = np.full(len(origins), -1, dtype=np.int64)
    for i, p in enumerate(parameterizations):
        _, ok = p.ray_coords(origins, directions)
        out[(out < 0) & ok] = i
    return out
