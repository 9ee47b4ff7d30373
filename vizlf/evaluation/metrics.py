"""Image-space error metrics: colour, PSNR, normals, points, silhouettes, cells.

Every function returns finite numbers for any input, including NaN, inf,
denormal and huge values, and defines its result for empty masks:

- a statistic over no pixels is ``0.0`` (error metrics), or the PSNR cap
  :data:`PSNR_CAP_DB`, with ``count == 0``;
- pixels outside the mask get ``0.0`` in the per-pixel maps.

Per-pixel statistics are returned as :class:`ErrorStats`, which unpacks as
``per_pixel, mean, p95 = ...`` and also carries ``count``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vizlf.errors import VizlfError
from vizlf._validation import check_int, check_positive

PSNR_CAP_DB = 100.0
"""PSNR of identical images (and of an empty mask): a finite stand-in for +inf."""

ZERO_VECTOR_ANGLE_DEG = 180.0
"""Angular error where either normal is zero or non-finite: the worst case,
so that a method producing no normal is penalized rather than ignored."""

RELATIVE_ERROR_CAP = 1e6
"""Upper bound of :func:`relative_point_error` (in units of ``scale``); also
the error where either point is non-finite."""

_FMAX = np.finfo(np.float64).max
_ENCODINGS = ("linear", "srgb", "srgb8")


@dataclass(frozen=True)
class ErrorStats:
    """A per-pixel error map and its statistics over the masked pixels.

    Attributes
    ----------
    per_pixel : ndarray, shape (h, w)
        Error per pixel, ``0.0`` outside the mask.
    mean, p95 : float
        Mean and 95th percentile over the masked pixels (``0.0`` if none).
    count : int
        Number of masked pixels.
    """

    per_pixel: np.ndarray
    mean: float
    p95: float
    count: int

    def __iter__(self):
        # Unpacks as the (per_pixel, mean, p95) triple the callers expect.
        return iter((self.per_pixel, self.mean, self.p95))


def delta_e_2000(rgb_a, rgb_b, mask=None, *, encoding: str = "linear") -> ErrorStats:
    """CIEDE2000 colour difference per pixel (colour-science, D65).

    Both images go sRGB -> XYZ -> CIE Lab (D65 white) and are compared with
    ``colour.delta_E(..., method="CIE 2000")``.

    Parameters
    ----------
    rgb_a, rgb_b : array_like, shape (h, w, 3)
        Images in the same ``encoding``.  Values are clipped to the display
        range [0, 1] (after dividing by 255 for ``"srgb8"``) so that
        high-dynamic-range values compare as the white they display as and
        cannot produce NaN; NaN counts as 0 (black).
    mask : array_like of bool, shape (h, w), optional
        Pixels to include (default all).
    encoding : {"linear", "srgb", "srgb8"}
        Linear RGB floats, sRGB-encoded floats in [0, 1], or sRGB-encoded
        8-bit values in [0, 255].

    Returns
    -------
    ErrorStats
        ΔE00 per pixel, its mean and 95th percentile over the mask.
    """
    import colour

    if encoding not in _ENCODINGS:
        raise VizlfError(f"encoding: expected one of {', '.join(_ENCODINGS)}, "
                         f"got {encoding!r}")
    a = _colour_image("rgb_a", rgb_a, encoding)
    b = _colour_image("rgb_b", rgb_b, encoding)
    _same_shape("rgb_a", a, "rgb_b", b)
    m = _mask(mask, a.shape[:-1])
    decode = encoding != "linear"
    lab_a = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(a[m], apply_cctf_decoding=decode))
    lab_b = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(b[m], apply_cctf_decoding=decode))
    values = np.asarray(colour.delta_E(lab_a, lab_b, method="CIE 2000"), dtype=np.float64)
    return _stats(values.reshape(-1), m)


def psnr(a, b, mask=None, peak: float = 1.0) -> float:
    """Peak signal-to-noise ratio in dB, ``10 log10(peak² / MSE)``.

    Parameters
    ----------
    a, b : array_like, shape (h, w) or (h, w, c)
        Images on the same scale; the MSE averages over pixels and channels.
        NaN counts as 0 and ±inf as the largest float (computed without
        overflow, so the result stays finite).
    mask : array_like of bool, shape (h, w), optional
        Pixels to include (default all).
    peak : float
        The largest possible value (1.0 for [0, 1] images, 255 for 8-bit).

    Returns
    -------
    float
        PSNR, at most :data:`PSNR_CAP_DB` (identical images, empty mask).
    """
    peak = check_positive("peak", peak, error=VizlfError)
    x = _finite_array("a", a)
    y = _finite_array("b", b)
    _same_shape("a", x, "b", y)
    if x.ndim not in (2, 3):
        raise VizlfError(f"a: expected an (h, w) or (h, w, c) image, got shape {x.shape}")
    m = _mask(mask, x.shape[:2])
    # Halving first keeps a - b finite for values up to the largest float.
    d = (0.5 * x[m] - 0.5 * y[m]).reshape(-1)
    s = float(np.max(np.abs(d))) if d.size else 0.0
    if s == 0.0:
        return PSNR_CAP_DB
    q = float(np.mean(np.square(d / s)))  # in [1/n, 1]: s is attained
    value = 20.0 * np.log10(peak) - 20.0 * (np.log10(2.0) + np.log10(s)) - 10.0 * np.log10(q)
    return float(min(value, PSNR_CAP_DB))


def angular_error_deg(n_a, n_b, mask=None) -> ErrorStats:
    """Angle between two normal (or direction) maps, in degrees.

    Computed as ``atan2(|a × b|, a · b)``, accurate at tiny angles (where
    ``acos`` of a dot product loses everything below ~1e-8 rad) and
    independent of the vectors' lengths, which need not be unit.  Each vector
    is first scaled by a power of two (exact) so that huge and denormal
    components neither overflow nor underflow.

    Parameters
    ----------
    n_a, n_b : array_like, shape (h, w, 3) (any (..., 3))
        Vectors.  Where either is zero or has a non-finite component the
        error is :data:`ZERO_VECTOR_ANGLE_DEG` (180°).
    mask : array_like of bool, shape (h, w), optional
        Pixels to include (default all).

    Returns
    -------
    ErrorStats
        Angle per pixel in [0, 180], its mean and 95th percentile over the mask.
    """
    a = _vectors("n_a", n_a)
    b = _vectors("n_b", n_b)
    _same_shape("n_a", a, "n_b", b)
    m = _mask(mask, a.shape[:-1])
    a, bad_a = _unit_scaled(a[m])
    b, bad_b = _unit_scaled(b[m])
    sin = _norm(np.cross(a, b))
    cos = np.einsum("ij,ij->i", a, b)
    angle = np.degrees(np.arctan2(sin, cos))
    angle[bad_a | bad_b] = ZERO_VECTOR_ANGLE_DEG
    return _stats(angle, m)


def relative_point_error(p_a, p_b, scale: float, mask=None) -> ErrorStats:
    """Distance between two point maps divided by a scene size.

    Parameters
    ----------
    p_a, p_b : array_like, shape (h, w, 3) (any (..., 3))
        Points (e.g. estimated and exact intersections).
    scale : float
        Positive length, e.g. the scene's bounding-box diagonal.
    mask : array_like of bool, shape (h, w), optional
        Pixels to include (default all).

    Returns
    -------
    ErrorStats
        ``|p_a - p_b| / scale`` per pixel, capped at
        :data:`RELATIVE_ERROR_CAP` (which is also the value where either
        point is non-finite).
    """
    scale = check_positive("scale", scale, error=VizlfError)
    a = _vectors("p_a", p_a)
    b = _vectors("p_b", p_b)
    _same_shape("p_a", a, "p_b", b)
    m = _mask(mask, a.shape[:-1])
    a, b = a[m], b[m]
    bad = ~(np.all(np.isfinite(a), axis=-1) & np.all(np.isfinite(b), axis=-1))
    a, b = np.where(bad[:, None], 0.0, a), np.where(bad[:, None], 0.0, b)
    # Subtraction is exact for denormals and hypot neither overflows nor
    # underflows; only a difference beyond the largest float becomes inf,
    # which the cap absorbs.
    with np.errstate(over="ignore"):
        dist = _norm(a - b) / scale
    err = np.minimum(dist, RELATIVE_ERROR_CAP)
    err[bad] = RELATIVE_ERROR_CAP
    return _stats(err, m)


def silhouette_band(object_mask, width_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Split an image into a band around the silhouette and the object interior.

    Distances use the chessboard metric (a (2w+1)² square neighbourhood).  The
    image border is not a silhouette: pixels beyond it count as copies of the
    nearest edge pixel.

    Parameters
    ----------
    object_mask : array_like of bool, shape (h, w)
        Object pixels.
    width_px : int
        Band half-width in pixels (0 gives an empty band).

    Returns
    -------
    band : ndarray of bool, shape (h, w)
        Object and background pixels within ``width_px`` of a pixel of the
        other class.
    interior : ndarray of bool, shape (h, w)
        Object pixels not in the band.
    """
    m = _bool_image("object_mask", object_mask)
    grown = _dilate(m, check_int("width_px", width_px, minimum=0, error=VizlfError))
    interior = ~_dilate(~m, int(width_px))
    return grown & ~interior, interior


#: Distance bands from the silhouette (pixels, chessboard metric), as
#: ``(label, lo, hi)``: a pixel at distance ``d`` is in the band when
#: ``lo < d <= hi``.  Wide enough to see errors that reach 10 px and more
#: inwards (a 2-px band files them as interior).
SILHOUETTE_BANDS = (("0-2", 0, 2), ("2-5", 2, 5), ("5-10", 5, 10), ("10-20", 10, 20),
                    (">20", 20, math.inf))


def silhouette_distance(object_mask) -> np.ndarray:
    """Chessboard distance of every pixel to the nearest pixel of the other
    class (object vs background): 1 next to the silhouette.  As in
    :func:`silhouette_band`, the image border is not a silhouette; in an
    image of one class only every pixel is infinitely far (the largest
    int64).

    Returns
    -------
    (h, w) int64.
    """
    from scipy import ndimage

    m = _bool_image("object_mask", object_mask)
    if m.all() or not m.any():
        return np.full(m.shape, np.iinfo(np.int64).max, np.int64)
    inside = ndimage.distance_transform_cdt(m, metric="chessboard")
    outside = ndimage.distance_transform_cdt(~m, metric="chessboard")
    return np.where(m, inside, outside).astype(np.int64)


def mean_by_silhouette_distance(per_pixel, mask, object_mask) -> dict[str, float | None]:
    """Mean of ``per_pixel`` over ``mask`` in each :data:`SILHOUETTE_BANDS`
    band of ``object_mask``'s silhouette (``None`` for an empty band: no
    pixel is not a perfect score)."""
    return split_by_silhouette_distance(per_pixel, mask, object_mask)[0]


def split_by_silhouette_distance(per_pixel, mask, object_mask) -> tuple[dict, dict]:
    """``per_pixel``'s mean over ``mask`` in each :data:`SILHOUETTE_BANDS`
    band (as :func:`mean_by_silhouette_distance`), and each band's part of
    the mean over all of ``mask``: the band's sum over ``mask``'s pixel
    count, so the parts add up to that mean and say which pixels hold it
    up (0 for an empty band, which adds nothing; all None for an empty
    ``mask``, whose mean is undefined).
    """
    v = _finite_array("per_pixel", per_pixel)
    m = _mask(mask, v.shape[:2])
    d = silhouette_distance(object_mask)
    _same_shape("per_pixel", v, "object_mask", d)
    n = int(np.count_nonzero(m))
    means, parts = {}, {}
    for label, lo, hi in SILHOUETTE_BANDS:
        sel = m & (d > lo) & (d <= hi)
        means[label] = float(v[sel].mean()) if sel.any() else None
        parts[label] = float(v[sel].sum()) / n if n else None
    return means, parts


def coverage_mismatch(mask_a, mask_b) -> tuple[int, float]:
    """Pixels that are object in one image and background in the other.

    Parameters
    ----------
    mask_a, mask_b : array_like of bool, shape (h, w)
        Object masks.

    Returns
    -------
    count : int
        Number of mismatched pixels.
    fraction : float
        ``count`` over all pixels of the image (0.0 for an empty image).
    """
    a = _bool_image("mask_a", mask_a)
    b = _bool_image("mask_b", mask_b)
    _same_shape("mask_a", a, "mask_b", b)
    count = int(np.count_nonzero(a ^ b))
    return count, count / a.size if a.size else 0.0


def hole_pixels(exact_cell_image, marked) -> tuple[np.ndarray, float]:
    """Object pixels whose exactly visible cell was not marked (holes).

    Parameters
    ----------
    exact_cell_image : array_like of int, shape (h, w)
        Global id of the cell visible at each pixel (an item buffer), -1 for
        background.
    marked : array_like of bool, shape (n_cells,)
        Marking grid over global cell ids.

    Returns
    -------
    hole_mask : ndarray of bool, shape (h, w)
        Object pixels whose cell is not marked.
    pct : float
        Holes as a percentage of object pixels (0.0 with no object pixels).
    """
    cells = np.asarray(exact_cell_image)
    if cells.ndim != 2 or cells.dtype.kind not in "iu":
        raise VizlfError(f"exact_cell_image: expected an (h, w) integer array, got "
                         f"{cells.dtype} of shape {cells.shape}")
    flags = np.asarray(marked)
    if flags.ndim != 1 or flags.dtype != np.bool_:
        raise VizlfError(f"marked: expected a 1-D bool array over global cells, got "
                         f"{flags.dtype} of shape {flags.shape}")
    if cells.size and (cells.min() < -1 or cells.max() >= flags.size):
        raise VizlfError(f"exact_cell_image: cell ids must be in [-1, {flags.size - 1}], "
                         f"got [{cells.min()}, {cells.max()}]")
    obj = cells >= 0
    holes = np.zeros(cells.shape, dtype=bool)
    holes[obj] = ~flags[cells[obj]]
    n_obj = int(np.count_nonzero(obj))
    pct = 100.0 * np.count_nonzero(holes) / n_obj if n_obj else 0.0
    return holes, float(pct)


def set_metrics(exact_cells, marked_cells) -> dict[str, int]:
    """Compare the set of marked cells with the exactly visible set.

    Parameters
    ----------
    exact_cells, marked_cells : array_like
        Either integer global cell ids (repeats allowed, negative ids such
        as -1 = empty are ignored) or a bool marking grid over global cells.

    Returns
    -------
    dict
        ``missed`` (visible, not marked), ``overdraw`` (marked, not visible),
        ``marked`` and ``exact`` set sizes, all ints.
    """
    exact = _cell_set("exact_cells", exact_cells)
    marked = _cell_set("marked_cells", marked_cells)
    return {
        "missed": int(np.setdiff1d(exact, marked, assume_unique=True).size),
        "overdraw": int(np.setdiff1d(marked, exact, assume_unique=True).size),
        "marked": int(marked.size),
        "exact": int(exact.size),
    }


# --- helpers ----------------------------------------------------------------

def _stats(values: np.ndarray, m: np.ndarray) -> ErrorStats:
    per_pixel = np.zeros(m.shape, dtype=np.float64)
    per_pixel[m] = values
    if values.size == 0:
        return ErrorStats(per_pixel, 0.0, 0.0, 0)
    return ErrorStats(per_pixel, float(np.mean(values)), float(np.percentile(values, 95)),
                      int(values.size))


def _finite_array(name: str, value) -> np.ndarray:
    try:
        x = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise VizlfError(f"{name}: expected a numeric array") from None
    return np.nan_to_num(x, nan=0.0, posinf=_FMAX, neginf=-_FMAX)


def _colour_image(name: str, value, encoding: str) -> np.ndarray:
    x = _finite_array(name, value)
    if x.ndim < 1 or x.shape[-1] != 3:
        raise VizlfError(f"{name}: expected an (h, w, 3) image, got shape {x.shape}")
    if encoding == "srgb8":
        x = x / 255.0
    return np.clip(x, 0.0, 1.0)


def _vectors(name: str, value) -> np.ndarray:
    try:
        x = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise VizlfError(f"{name}: expected a numeric array") from None
    if x.ndim < 1 or x.shape[-1] != 3:
        raise VizlfError(f"{name}: expected an (h, w, 3) array, got shape {x.shape}")
    return x


def _bool_image(name: str, value) -> np.ndarray:
    x = np.asarray(value)
    if x.ndim != 2 or x.dtype != np.bool_:
        raise VizlfError(f"{name}: expected an (h, w) bool array, got "
                         f"{x.dtype} of shape {x.shape}")
    return x


def _same_shape(name_a: str, a: np.ndarray, name_b: str, b: np.ndarray) -> None:
    if a.shape != b.shape:
        raise VizlfError(f"{name_a} and {name_b}: shapes differ, {a.shape} vs {b.shape}")


def _mask(mask, shape: tuple[int, ...]) -> np.ndarray:
    if mask is None:
        return np.ones(shape, dtype=bool)
    m = np.asarray(mask)
    if m.dtype != np.bool_ or m.shape != shape:
        raise VizlfError(f"mask: expected a bool array of shape {shape}, got "
                         f"{m.dtype} of shape {m.shape}")
    return m


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row of an (n, 3) array without under/overflow."""
    return np.hypot(np.hypot(v[:, 0], v[:, 1]), v[:, 2])


def _row_exponent(v: np.ndarray) -> np.ndarray:
    """Per row, the binary exponent of the largest absolute component (0 for 0)."""
    return np.frexp(np.max(np.abs(v), axis=-1))[1]


def _unit_scaled(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale each row by an exact power of two into (-1, 1]; flag zero/non-finite rows."""
    bad = ~np.all(np.isfinite(v), axis=-1)
    v = np.where(bad[:, None], 0.0, v)
    bad |= ~np.any(v != 0.0, axis=-1)
    return np.ldexp(v, -_row_exponent(v)[:, None]), bad


def _shift(x: np.ndarray, k: int, axis: int) -> np.ndarray:
    """``x`` moved by ``k`` along ``axis``, replicating the edge."""
    n = x.shape[axis]
    idx = np.clip(np.arange(n) + k, 0, n - 1)
    return np.take(x, idx, axis=axis)


def _dilate(m: np.ndarray, r: int) -> np.ndarray:
    """Square dilation of radius ``r`` (separable; O(log r) passes per axis)."""
    out = m
    for axis in (0, 1):
        done, step = 0, 1
        while done < r:
            s = min(step, r - done)
            out = out | _shift(out, s, axis) | _shift(out, -s, axis)
            done += s
            step *= 2
    return out


def _cell_set(name: str, value) -> np.ndarray:
    x = np.asarray(value)
    if x.dtype == np.bool_:
        return np.flatnonzero(x.reshape(-1))
    if x.size == 0:
        return np.zeros(0, dtype=np.int64)
    if x.dtype.kind not in "iu":
        raise VizlfError(f"{name}: expected integer cell ids or a bool marking grid, "
                         f"got {x.dtype}")
    x = np.unique(x.reshape(-1).astype(np.int64))
    return x[x >= 0]
