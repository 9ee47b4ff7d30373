"""Two-plane parameterization (2PP) of lines, thesis §2.4.

A line is named by where it crosses two finite rectangles, the *uv* plane and
the *st* plane.  Each rectangle has a regular grid of samples.

Coordinate convention
---------------------
A rectangle with resolution ``(na, nb)`` maps a point to *continuous sample
coordinates* ``(a, b)`` with ``0 <= a < na``, ``0 <= b < nb``: sample ``i``
covers ``[i, i + 1)`` and its centre is ``i + 0.5``.  Nearest-sample lookup is
``floor``; bilinear interpolation works on ``a - 0.5``.  The ``a`` axis is
``normalize(up x normal)`` and ``b`` is ``normal x a``: seen from the side the
normal points to, ``a`` goes right and ``b`` goes up.

All geometry is float64.  Lines (nearly) parallel to a plane are reported
invalid, never as inf/NaN coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from vizlf.errors import GeometryError
from vizlf._validation import check_int_tuple, check_positive, check_vector
from vizlf.tolerances import PARALLEL_EPS


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


@dataclass(frozen=True, eq=False)
class Rectangle:
    """A finite, sampled rectangle in 3D.

    Use :meth:`create` to build one from user values (it validates them).
    """

    centre: np.ndarray
    normal: np.ndarray
    up: np.ndarray
    width: float
    height: float
    resolution: tuple[int, int]
    axis_a: np.ndarray = field(repr=False)
    axis_b: np.ndarray = field(repr=False)
    corner: np.ndarray = field(repr=False)

    @classmethod
    def create(cls, centre, normal, up, width, height, resolution,
               name: str = "rectangle") -> "Rectangle":
        centre = check_vector(f"{name}.centre", centre)
        normal = _unit(check_vector(f"{name}.normal", normal, nonzero=True))
        up = check_vector(f"{name}.up", up, nonzero=True)
        width = check_positive(f"{name}.width", width)
        height = check_positive(f"{name}.height", height)
        resolution = check_int_tuple(f"{name}.resolution", resolution, 2)
        a = np.cross(up, normal)
        if np.linalg.norm(a) <= 1e-9 * np.linalg.norm(up):
            raise GeometryError(f"{name}.up: must not be parallel to the normal, "
                                f"got up={up.tolist()} normal={normal.tolist()}")
        a = _unit(a)
        b = np.cross(normal, a)
        corner = centre - 0.5 * width * a - 0.5 * height * b
        return cls(centre, normal, _unit(up), width, height, resolution, a, b, corner)

    @property
    def sample_size(self) -> tuple[float, float]:
        """World size of one sample along ``a`` and ``b``."""
        return self.width / self.resolution[0], self.height / self.resolution[1]

    def corners(self) -> np.ndarray:
        """The four corners, shape ``(4, 3)``, counter-clockwise from ``corner``."""
        wa, hb = self.width * self.axis_a, self.height * self.axis_b
        c = self.corner
        return np.array([c, c + wa, c + wa + hb, c + hb])

    def to_coords(self, points: np.ndarray) -> np.ndarray:
        """Continuous sample coordinates of points lying on the plane.

        Parameters
        ----------
        points : (n, 3) float array

        Returns
        -------
        coords : (n, 2) float64 array, ``(a, b)`` in sample units.
        """
        rel = np.asarray(points, dtype=np.float64) - self.corner
        na, nb = self.resolution
        return np.stack([rel @ self.axis_a * (na / self.width),
                         rel @ self.axis_b * (nb / self.height)], axis=-1)

    def to_points(self, coords: np.ndarray) -> np.ndarray:
        """World points of continuous sample coordinates.

        Parameters
        ----------
        coords : (n, 2) float array

        Returns
        -------
        points : (n, 3) float64 array
        """
        coords = np.asarray(coords, dtype=np.float64)
        sa, sb = self.sample_size
        return (self.corner + (coords[:, :1] * sa) * self.axis_a
                + (coords[:, 1:2] * sb) * self.axis_b)

    def contains(self, coords: np.ndarray) -> np.ndarray:
        """Whether coordinates fall inside the rectangle, shape ``(n,)``."""
        na, nb = self.resolution
        return ((coords[:, 0] >= 0) & (coords[:, 0] < na)
                & (coords[:, 1] >= 0) & (coords[:, 1] < nb))


def rescale_directions(directions: np.ndarray) -> np.ndarray:
    """Directions divided by their largest absolute component, (n, 3).

    A line does not depend on the length of its direction vector; rescaling
    first keeps denormal and huge (> 1e154) lengths from underflowing or
    overflowing in norms and dot products.  Zero rows stay zero.
    """
    d = np.asarray(directions, dtype=np.float64)
    m = np.abs(d).max(axis=1, keepdims=True)
    return np.divide(d, m, out=np.zeros_like(d), where=m > 0)


def intersect_plane(origins: np.ndarray, directions: np.ndarray,
                    centre: np.ndarray, normal: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Line parameters where lines cross a plane.

    Parameters
    ----------
    origins, directions : (n, 3) float arrays
    centre, normal : (3,) float arrays, a point of the plane and its normal.

    Returns
    -------
    t : (n,) float64, ``origins + t * directions`` lies on the plane; 0 where
        invalid.
    valid : (n,) bool, False for lines (nearly) parallel to the plane or with
        a zero direction.
    """
    denom = directions @ normal
    num = (centre - origins) @ normal
    dnorm = np.linalg.norm(directions, axis=1)
    valid = np.abs(denom) > PARALLEL_EPS * dnorm
    t = np.zeros(len(origins))
    np.divide(num, denom, out=t, where=valid)
    valid &= np.isfinite(t)
    t[~valid] = 0.0
    return t, valid


#: Smallest distance between parallel uv and st planes, relative to their
#: smallest sample side.
MIN_GAP_RATIO = 1e-7


@dataclass(frozen=True, eq=False)
class TwoPlane:
    """A two-plane parameterization: a uv rectangle and an st rectangle."""

    uv: Rectangle
    st: Rectangle
    name: str = "2pp"

    def __post_init__(self):
        gap = abs((self.uv.centre - self.st.centre) @ self.st.normal)
        if np.allclose(self.uv.normal, self.st.normal) or \
                np.allclose(self.uv.normal, -self.st.normal):
            if gap <= 1e-12 * max(self.st.width, self.st.height):
                raise GeometryError(f"{self.name}: the uv and st planes coincide")
            # A line joins a uv and an st sample about a sample apart sideways:
            # with planes much closer than that it runs within gap/sample
            # radians of them and misses the scene: an empty field, silently.
            sample = min(*self.uv.sample_size, *self.st.sample_size)
            if gap < MIN_GAP_RATIO * sample:
                raise GeometryError(
                    f"{self.name}: the uv and st planes are {gap:.3g} apart, "
                    f"{gap / sample:.2g} of a sample ({sample:.3g}): the lines between "
                    f"samples would run almost along the planes (at least "
                    f"{MIN_GAP_RATIO:g} of a sample); move them apart")

    @classmethod
    def facing(cls, bounds, direction, *, up=(0.0, 1.0, 0.0), uv_distance,
               uv_scale=10.0, uv_resolution, st_resolution, margin=0.05,
               name="2pp") -> "TwoPlane":
        """The thesis's recommended placement (LH96, §2.4.1).

        The st plane faces ``direction`` and touches the bounding box
        ``bounds = (min, max)`` on that side, sized to the box's shadow plus
        ``margin``; the uv plane is parallel, ``uv_distance`` further along
        ``direction`` and ``uv_scale`` times larger.
        """
        lo = check_vector(f"{name}.bounds[0]", bounds[0])
        hi = check_vector(f"{name}.bounds[1]", bounds[1])
        d = _unit(check_vector(f"{name}.facing", direction, nonzero=True))
        uv_distance = check_positive(f"{name}.uv_distance", uv_distance)
        uv_scale = check_positive(f"{name}.uv_scale", uv_scale)
        margin = check_positive(f"{name}.margin", margin, allow_zero=True)
        centre = 0.5 * (lo + hi)
        half = 0.5 * (hi - lo)
        st_centre = centre + d * float(np.abs(d) @ half)
        probe = Rectangle.create(st_centre, d, up, 1.0, 1.0, (1, 1), f"{name}.st")
        corners = centre + half * np.array([[sx, sy, sz] for sx in (-1, 1)
                                            for sy in (-1, 1) for sz in (-1, 1)])
        rel = corners - st_centre
        ea, eb = rel @ probe.axis_a, rel @ probe.axis_b
        size = (1.0 + margin) * 2.0
        w = max(size * np.abs(ea).max(), 1e-12 * (1 + np.abs(hi - lo).max()))
        h = max(size * np.abs(eb).max(), 1e-12 * (1 + np.abs(hi - lo).max()))
        st = Rectangle.create(st_centre, d, up, w, h, st_resolution, f"{name}.st")
        uv = Rectangle.create(st_centre + uv_distance * d, d, up, w * uv_scale,
                              h * uv_scale, uv_resolution, f"{name}.uv")
        return cls(uv, st, name)

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """``(nu, nv, ns, nt)``."""
        return self.uv.resolution + self.st.resolution

    @property
    def n_samples(self) -> int:
        # Exact Python integers: a numpy product wraps around in int64 and
        # would let absurd resolutions slip past memory estimates.
        return math.prod(self.shape)

    def line_coords(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``(u, v, s, t)`` of lines.

        Parameters
        ----------
        origins, directions : (n, 3) float arrays. Lines, not rays: the uv
            plane may lie behind the origin.

        Returns
        -------
        coords : (n, 4) float64, zeros where invalid.
        valid : (n,) bool, the line crosses both rectangles inside and is not
            parallel to either plane.
        """
        o = np.asarray(origins, dtype=np.float64)
        d = rescale_directions(directions)
        with np.errstate(all="ignore"):
            t_uv, ok_uv = intersect_plane(o, d, self.uv.centre, self.uv.normal)
            t_st, ok_st = intersect_plane(o, d, self.st.centre, self.st.normal)
            uv = self.uv.to_coords(o + t_uv[:, None] * d)
            st = self.st.to_coords(o + t_st[:, None] * d)
        coords = np.concatenate([uv, st], axis=1)
        valid = ok_uv & ok_st & np.all(np.isfinite(coords), axis=1)
        valid &= self.uv.contains(coords[:, :2]) & self.st.contains(coords[:, 2:])
        coords[~valid] = 0.0
        return coords, valid

    def ray_coords(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``(u, v, s, t)`` of *rays*: the numpy reference of the
        compiled lookups (:func:`vizlf.geometry.kernels.ray_coords`).

        Unlike :meth:`line_coords`, a ray is valid only if it reaches the st
        plane in front of its origin and crosses uv before st (the field's
        lines run from uv to st); a camera looking away from the field gets
        nothing rather than the view of the opposite direction.

        Returns
        -------
        coords : (n, 4) float64, zeros where invalid.
        valid : (n,) bool
        """
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(directions, dtype=np.float64)
        coords, valid = self.line_coords(o, d)
        t_uv, _ = intersect_plane(o, d, self.uv.centre, self.uv.normal)
        t_st, _ = intersect_plane(o, d, self.st.centre, self.st.normal)
        valid &= (t_st > 0) & (t_st > t_uv)
        coords[~valid] = 0.0
        return coords, valid

    def coords_to_lines(self, coords) -> tuple[np.ndarray, np.ndarray]:
        """Lines of continuous coordinates: uv point and unit direction to st.

        Parameters
        ----------
        coords : (n, 4) float array

        Returns
        -------
        origins : (n, 3) float64, points on the uv plane.
        directions : (n, 3) float64 unit vectors from the uv to the st point.
        """
        coords = np.ascontiguousarray(coords, dtype=np.float64).reshape(-1, 4)
        frames = np.array([[r.corner, r.axis_a * r.sample_size[0],
                            r.axis_b * r.sample_size[1]] for r in (self.uv, self.st)])
        origins = np.empty((len(coords), 3))
        directions = np.empty((len(coords), 3))
        _lines_kernel(coords, frames, -self.st.normal, origins, directions)
        return origins, directions

    def sample_lines(self, indices, sub_uv: int = 3, sub_st: int = 3
                     ) -> tuple[np.ndarray, np.ndarray]:
        """The bundle of lines of each sample (thesis §3.2.2: 3x3 x 3x3 = 81).

        Sub-sample positions are stratified at ``(j + 0.5) / k`` inside the uv
        and st cells; ``k = 1`` gives the line through both cell centres.

        Parameters
        ----------
        indices : (m, 4) int array of ``(iu, iv, is, it)``.
        sub_uv, sub_st : sub-grid size on each plane.

        Returns
        -------
        origins, directions : (m * sub_uv**2 * sub_st**2, 3) float64; the lines
            of sample ``i`` are rows ``i * K .. (i + 1) * K - 1``.
        """
        idx = np.asarray(indices, dtype=np.float64).reshape(-1, 4)
        ou = (np.arange(sub_uv) + 0.5) / sub_uv
        os_ = (np.arange(sub_st) + 0.5) / sub_st
        a, b, c, e = np.meshgrid(ou, ou, os_, os_, indexing="ij")
        offsets = np.stack([a.ravel(), b.ravel(), c.ravel(), e.ravel()], axis=1)
        coords = (idx[:, None, :] + offsets[None, :, :]).reshape(-1, 4)
        return self.coords_to_lines(coords)

    def sample_index_grid(self) -> np.ndarray:
        """All sample indices in C order of ``shape``, shape ``(N, 4)``."""
        grids = np.meshgrid(*[np.arange(n) for n in self.shape], indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1)

    def overlap_mask(self, camera, ratio: int = 1
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Where the projections of the two rectangles overlap in an image.

        Evaluated exactly at the resampling rays of ``camera`` at ``1:ratio``
        (one ray per ``ratio x ratio`` block of pixels).

        Returns
        -------
        mask : (rows, cols) bool, the block's ray crosses both rectangles.
        coords : (rows, cols, 4) float64 continuous coordinates (0 outside).
        """
        origins, directions, shape = camera.rays(ratio)
        coords, valid = self.line_coords(origins, directions)
        return valid.reshape(shape), coords.reshape(shape + (4,))

    def st_inside_uv(self, camera) -> bool:
        """Whether, seen from ``camera``, the st rectangle's projection lies
        entirely inside the uv rectangle's (thesis §3.5 restricts its camera
        animation to such views, so that the whole field is resampled).
        """
        # Pull the corners in by a hair: the far edges are outside by the
        # half-open rule of the sample coordinates.
        corners = self.st.centre + (1 - 1e-9) * (self.st.corners() - self.st.centre)
        origins = np.repeat(camera.position[None], 4, axis=0)
        _, valid = self.line_coords(origins, corners - camera.position)
        return bool(np.all(valid))


@njit(cache=True, nogil=True)
def _lines_kernel(coords, frames, fallback, origins, directions):
    """uv points and unit directions to the st points of continuous coords;
    ``frames[p]`` is a plane's corner and its two sample-sized axes."""
    for i in range(coords.shape[0]):
        n2 = 0.0
        for k in range(3):
            pu = frames[0, 0, k] + coords[i, 0] * frames[0, 1, k] + coords[i, 1] * frames[0, 2, k]
            ps = frames[1, 0, k] + coords[i, 2] * frames[1, 1, k] + coords[i, 3] * frames[1, 2, k]
            origins[i, k] = pu
            directions[i, k] = ps - pu
            n2 += (ps - pu) ** 2
        n = np.sqrt(n2)
        for k in range(3):
            # The planes never coincide (checked at construction), but a uv
            # and an st point can: fall back to the st normal.
            directions[i, k] = directions[i, k] / n if n > 0 else fallback[k]
