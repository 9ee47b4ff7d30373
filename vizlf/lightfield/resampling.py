"""Resampling (thesis §2.4.3): a camera's rays to ``(u, v, s, t)``, the
filter's neighbouring samples and their weights, blended channels."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from vizlf.errors import VizlfError
from vizlf.geometry.kernels import bilinear_axis, pack_twoplane, pixel_direction, ray_coords
from vizlf.geometry.twoplane import TwoPlane
from vizlf.lightfield.field import LightField
from vizlf.vocabulary import CHANNELS, filter_axes


@numba.njit(cache=True, inline="always")
def pixel_neighbours(c, nu, nv, ns, nt, uv_bil, st_bil, idx, w):
    """Fill ``idx``/``w`` (length >= 16) with one ray's neighbours; returns M."""
    u0, u1, fu = bilinear_axis(c[0], nu, uv_bil)
    v0, v1, fv = bilinear_axis(c[1], nv, uv_bil)
    s0, s1, fs = bilinear_axis(c[2], ns, st_bil)
    t0, t1, ft = bilinear_axis(c[3], nt, st_bil)
    m_st = 4 if st_bil else 1
    j = 0
    for a in range(4 if uv_bil else 1):
        iu = u1 if a >= 2 else u0
        iv = v1 if a % 2 == 1 else v0
        wuv = 1.0
        if uv_bil:
            wuv = (fu if a >= 2 else 1.0 - fu) * (fv if a % 2 == 1 else 1.0 - fv)
        for b in range(m_st):
            is_ = s1 if b >= 2 else s0
            it = t1 if b % 2 == 1 else t0
            wst = 1.0
            if st_bil:
                wst = (fs if b >= 2 else 1.0 - fs) * (ft if b % 2 == 1 else 1.0 - ft)
            idx[j] = ((iu * nv + iv) * ns + is_) * nt + it
            w[j] = wuv * wst
            j += 1
    return j


#: Pixels per parallel chunk of the fused kernels (each chunk owns one row
#: of scratch neighbours, so no per-pixel allocation).
CHUNK = 64


@numba.njit(parallel=True, cache=True)
def _neighbours_kernel(coords, nu, nv, ns, nt, uv_bil, st_bil, idx, w):
    n = coords.shape[0]
    for i in numba.prange(n):
        pixel_neighbours(coords[i], nu, nv, ns, nt, uv_bil, st_bil, idx[i], w[i])


@numba.njit(parallel=True, cache=True)
def _resample_kernel(coords, nu, nv, ns, nt, uv_bil, st_bil, values, out):
    n = coords.shape[0]
    C = values.shape[1]
    n_chunks = (n + CHUNK - 1) // CHUNK
    sidx = np.empty((n_chunks, 16), np.int64)
    sw = np.empty((n_chunks, 16))
    for ch in numba.prange(n_chunks):
        idx = sidx[ch]
        w = sw[ch]
        for i in range(ch * CHUNK, min(n, (ch + 1) * CHUNK)):
            M = pixel_neighbours(coords[i], nu, nv, ns, nt, uv_bil, st_bil, idx, w)
            for c in range(C):
                out[i, c] = 0.0
            for j in range(M):
                if w[j] != 0.0:
                    for c in range(C):
                        out[i, c] += w[j] * values[idx[j], c]


def _check_coords(coords) -> np.ndarray:
    """(n, 4) C-contiguous float64; any finite coordinate is clamped to the
    field by the kernels, a non-finite one has no sample."""
    c = np.ascontiguousarray(coords, dtype=np.float64).reshape(-1, 4)
    if not np.isfinite(c).all():
        raise VizlfError("coords: contains NaN or inf")
    return c


def resample(values: np.ndarray, coords: np.ndarray, shape, filter: str) -> np.ndarray:
    """Resample per-sample rows at continuous coordinates in one pass
    (same result as :func:`blend` of :func:`neighbours`, without the
    ``(n, M)`` index and weight arrays).

    Parameters
    ----------
    values : (N, C) float array, one row per sample (C order of ``shape``).
    coords : (n, 4) continuous coordinates.

    Returns
    -------
    (n, C) float64.
    """
    uv_bil, st_bil = filter_axes(filter)
    coords = _check_coords(coords)
    _check_rows(values, shape)
    out = np.empty((len(coords), values.shape[1]))
    if len(coords):
        _resample_kernel(coords, *[int(x) for x in shape], uv_bil, st_bil, values, out)
    return out


def neighbours(coords: np.ndarray, shape, filter: str) -> tuple[np.ndarray, np.ndarray]:
    """Samples and weights of a resampling filter.

    Bilinear axes interpolate between the two sample centres around the
    coordinate (clamped at the border); ``none`` takes the sample containing
    it.  Neighbours are ordered uv-major: ``j = a * M_st + b`` with ``a`` and
    ``b`` in ``(0,0), (0,1), (1,0), (1,1)`` order.

    Parameters
    ----------
    coords : (n, 4) float array of continuous ``(u, v, s, t)``; any finite
        value (outside the field: the border samples).
    shape : ``(nu, nv, ns, nt)``.
    filter : ``none``, ``uv``, ``st`` or ``uvst``.

    Returns
    -------
    idx : (n, M) int64 flat sample indices (C order of ``shape``), M = 1, 4, 16.
    w : (n, M) float64 weights summing to 1.

    Raises
    ------
    VizlfError
        NaN or inf coordinates.
    """
    uv_bil, st_bil = filter_axes(filter)
    M = (4 if uv_bil else 1) * (4 if st_bil else 1)
    c = _check_coords(coords)
    idx = np.empty((len(c), M), np.int64)
    w = np.empty((len(c), M), np.float64)
    if len(c):
        _neighbours_kernel(c, *[int(x) for x in shape], uv_bil, st_bil, idx, w)
    return idx, w


@numba.njit(parallel=True, cache=True)
def _blend_kernel(values, idx, w, out):
    n, M = idx.shape
    C = values.shape[1]
    for i in numba.prange(n):
        for c in range(C):
            out[i, c] = 0.0
        for j in range(M):
            wj = w[i, j]
            if wj != 0.0:
                r = idx[i, j]
                for c in range(C):
                    out[i, c] += wj * values[r, c]


def blend(values: np.ndarray, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted sum of sample rows: ``out[i] = sum_j w[i, j] values[idx[i, j]]``.

    Parameters
    ----------
    values : (N, C) float array.
    idx, w : (n, M) from :func:`neighbours` (weights may be re-normalized).

    Returns
    -------
    (n, C) float64.

    Raises
    ------
    VizlfError
        ``idx`` and ``w`` of different shapes, or an index outside ``values``
        (the compiled kernel does not check its reads).
    """
    values = np.asarray(values)
    idx = np.asarray(idx)
    w = np.asarray(w)
    if idx.ndim != 2 or w.shape != idx.shape:
        raise VizlfError(f"idx, w: expected two (n, M) arrays of the same shape, got "
                         f"{idx.shape} and {w.shape}")
    out = np.empty((len(idx), values.shape[1]))
    if idx.size:
        lo, hi = int(idx.min()), int(idx.max())
        if lo < 0 or hi >= len(values):
            raise VizlfError(f"idx: sample indices must be in [0, {len(values)}), got "
                             f"{hi if hi >= len(values) else lo}")
        _blend_kernel(values, idx, w, out)
    return out


def _check_rows(values: np.ndarray, shape) -> None:
    """The compiled resampling kernels index ``values`` by ``shape``."""
    n = int(np.prod([int(x) for x in shape], dtype=np.int64))
    if values.ndim != 2 or len(values) != n:
        raise VizlfError(f"values: expected {n} rows (one per sample of {tuple(shape)}), "
                         f"got shape {values.shape}")


@dataclass(eq=False)
class View:
    """The resampling rays of one camera (computed once, shared by channels).

    Attributes
    ----------
    shape : ``(rows, cols)``.
    inside : (rows * cols,) bool, the ray crosses both rectangles.
    sel : flat pixel indices of the inside rays.
    coords : (m, 4) their continuous coordinates.
    origin, direction : (m, 3) camera position and unit directions.
    """

    shape: tuple[int, int]
    inside: np.ndarray
    sel: np.ndarray
    coords: np.ndarray
    origin: np.ndarray
    direction: np.ndarray
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    _nb: dict = field(default_factory=dict)

    def neighbours(self, shape, filter: str):
        if filter not in self._nb:
            self._nb[filter] = neighbours(self.coords, shape, filter)
        return self._nb[filter]


@numba.njit(cache=True, inline="always")
def _pixel_ray(i, j, W, H, pos, fwd, right, up, hx, hy, planes):
    """Camera.pixel_rays + TwoPlane.ray_coords of pixel (i, j), scalar:
    ``(ok, u, v, s, t, unit direction)``."""
    dx, dy, dz = pixel_direction(i, j, W, H, hx, hy, fwd, right, up)
    nd = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx /= nd
    dy /= nd
    dz /= nd
    ok, u, v, s, t = ray_coords(planes, pos[0], pos[1], pos[2], dx, dy, dz, 1.0)
    return ok, u, v, s, t, dx, dy, dz


@numba.njit(parallel=True, cache=True)
def _camera_count_kernel(W, H, pos, fwd, right, up, hx, hy, planes, valid, counts):
    for i in numba.prange(H):
        cnt = 0
        for j in range(W):
            ok = _pixel_ray(i, j, W, H, pos, fwd, right, up, hx, hy, planes)[0]
            valid[i * W + j] = ok
            cnt += ok
        counts[i] = cnt


@numba.njit(parallel=True, cache=True)
def _camera_coords_kernel(W, H, pos, fwd, right, up, hx, hy, planes, valid, start,
                          coords, dirs):
    for i in numba.prange(H):
        k = start[i]
        for j in range(W):
            if not valid[i * W + j]:
                continue
            _ok, a0, b0, a1, b1, dx, dy, dz = _pixel_ray(i, j, W, H, pos, fwd, right, up,
                                                          hx, hy, planes)
            coords[k, 0] = a0
            coords[k, 1] = b0
            coords[k, 2] = a1
            coords[k, 3] = b1
            dirs[k, 0] = dx
            dirs[k, 1] = dy
            dirs[k, 2] = dz
            k += 1


@numba.njit(parallel=True, cache=True)
def _image_kernel(W, H, pos, fwd, right, up, hx, hy, planes, nu, nv, ns, nt, uv_bil,
                  st_bil, values, bg, image, valid):
    # A0 in one pass per pixel: ray, coordinates, neighbours, weighted sum,
    # background outside the overlap; nothing but the image is stored.
    C = values.shape[1]
    for i in numba.prange(H):
        idx = np.empty(16, np.int64)
        w = np.empty(16)
        for j in range(W):
            p = i * W + j
            ok, a0, b0, a1, b1, _x, _y, _z = _pixel_ray(i, j, W, H, pos, fwd, right, up,
                                                        hx, hy, planes)
            valid[p] = ok
            if not ok:
                for c in range(C):
                    image[p, c] = bg[c]
                continue
            M = pixel_neighbours((a0, b0, a1, b1), nu, nv, ns, nt, uv_bil, st_bil, idx, w)
            for c in range(C):
                acc = 0.0
                for k in range(M):
                    if w[k] != 0.0:
                        acc += w[k] * values[idx[k], c]
                image[p, c] = acc


def _camera_planes(twoplane: TwoPlane, camera):
    W, H = camera.size
    hx, hy = camera.half_extent()
    return (W, H, camera.position, camera.forward, camera.right, camera.up, hx, hy,
            pack_twoplane(twoplane))


def render_samples(twoplane: TwoPlane, camera, values: np.ndarray, filter: str, background
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Resample per-sample rows along every pixel ray of ``camera`` in one
    compiled pass (A0's fast path: the same rays as :func:`view_of`, the
    same weights as :func:`resample`).

    Parameters
    ----------
    values : (N, C) float array, one row per sample.
    background : (C,) value outside the projected overlap.

    Returns
    -------
    image : (rows, cols, C) float64.
    inside : (rows, cols) bool, the projected overlap.
    """
    uv_bil, st_bil = filter_axes(filter)
    _check_rows(values, twoplane.shape)
    W, H = camera.size
    C = values.shape[1]
    image = np.empty((W * H, C))
    valid = np.empty(W * H, np.bool_)
    bg = np.zeros(C)
    bg[:] = np.asarray(background, float).reshape(-1)[:C]
    _image_kernel(*_camera_planes(twoplane, camera), *twoplane.shape, uv_bil, st_bil, values,
                  bg, image, valid)
    return image.reshape(H, W, C), valid.reshape(H, W)


def view_of(twoplane: TwoPlane, camera) -> View:
    """Resampling rays of ``camera`` inside the projected overlap of the
    two rectangles.

    The same rays and coordinates as :meth:`TwoPlane.ray_coords` on
    ``Camera.rays(1)`` (a test checks it), computed in one compiled pass:
    the numpy version costs more than a whole A0 frame at 512x512.  Rays,
    not lines: a camera looking away from the field sees nothing.
    """
    t0 = time.perf_counter()
    c0 = time.process_time()
    W, H = camera.size
    # Two passes (count, then write compacted) instead of full-image arrays
    # and a gather: only the rays inside the overlap are ever stored.
    cam = _camera_planes(twoplane, camera)
    valid = np.empty(W * H, np.bool_)
    counts = np.empty(H, np.int64)
    _camera_count_kernel(*cam, valid, counts)
    start = np.zeros(H, np.int64)
    np.cumsum(counts[:-1], out=start[1:])
    m = int(counts.sum())
    coords = np.empty((m, 4))
    dirs = np.empty((m, 3))
    _camera_coords_kernel(*cam, valid, start, coords, dirs)
    sel = np.flatnonzero(valid)
    return View((H, W), valid, sel, coords, np.broadcast_to(camera.position, (m, 3)), dirs,
                time.perf_counter() - t0, time.process_time() - c0)


def scatter(view: View, values: np.ndarray, fill) -> np.ndarray:
    """Image ``(rows, cols, C)`` with ``values`` at the inside pixels and
    ``fill`` elsewhere."""
    values = np.asarray(values)
    C = values.shape[1] if values.ndim == 2 else 1
    img = np.empty((view.shape[0] * view.shape[1], C), dtype=values.dtype
                   if values.dtype != np.bool_ else np.bool_)
    img[:] = np.asarray(fill, dtype=img.dtype).reshape(-1)[:C] if np.ndim(fill) else fill
    img[view.sel] = values.reshape(len(view.sel), C)
    return img.reshape(view.shape + ((C,) if values.ndim == 2 else ()))


def resample_channel(lf: LightField, view: View, channel: str, filter: str = "none"
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Resample a stored channel along the view's rays.

    ``radiance``/``kd`` are interpolated in linear RGB; ``depth`` and
    ``normal`` only over non-empty neighbours (weights renormalized) and
    a pixel is valid where the interpolated coverage is at least 1/2;
    ``coverage`` and ``object`` (nearest of the filter's neighbours by
    weight) as is.

    Returns
    -------
    values : (m, C) float64 at the view's inside rays.
    valid : (m,) bool.
    """
    ones = np.ones(len(view.sel), bool)
    if channel in ("radiance", "kd"):
        return resample(lf.colour_linear(channel), view.coords, lf.shape, filter), ones
    if channel == "coverage":
        lf.require("coverage")
        return resample(lf.alpha()[:, None], view.coords, lf.shape, filter), ones
    idx, w = view.neighbours(lf.shape, filter)
    empty = lf.empty()
    occ = blend(lf.alpha()[:, None], idx, w)[:, 0]
    wn = np.where(empty[idx], 0.0, w)
    s = wn.sum(axis=1, keepdims=True)
    valid = (occ >= 0.5) & (s[:, 0] > 0)
    wn = wn / np.where(s > 0, s, 1.0)
    if channel == "depth":
        return blend(lf.uv_depth()[:, None], idx, wn), valid
    if channel == "normal":
        n = blend(lf.normals(), idx, wn)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        ok = length[:, 0] > 1e-9
        return np.where(ok[:, None], n / np.where(ok, length[:, 0], 1)[:, None], 0), \
            valid & ok
    if channel == "object":
        best = np.argmax(w, axis=1)
        obj = lf.objects()[idx[np.arange(len(idx)), best]]
        return obj[:, None].astype(np.float64), obj >= 0
    raise VizlfError(f"channel: expected one of {', '.join(CHANNELS)}, got {channel!r}")
