"""The stored light field (thesis ch. 4, Fig. 4.2): channels, their encodings
and the geometry they imply.

A light field over a two-plane parameterization holds, per sample
``[iu, iv, is, it]``, only the channels its plan asks for:

``radiance``
    (…, 3) RGB shaded at capture by eq. 4.1 with the capture
    lights; 8-bit sRGB (colour-science's encoding), or float16
    linear when the scene asks for high dynamic range.  Misses
    take the background.  Prefiltered: the mean over the sample's
    k×k (uv) × k×k (st) lines.
``kd``
    (…, 3) diffuse coefficient ``kd * color`` of the surface (cast
    without illumination), same encoding as ``radiance``.
``depth``
    (…) signed distance from the uv plane along the sample's centre line
    (positive toward st), read with :meth:`LightField.uv_depth`.  It is
    *stored* as a float32 offset from the centre line's st crossing, so
    that a uv plane "at infinity" (1e6 away) costs no precision; the
    uv→st length is exact geometry, added back in float64.  Empty samples
    hold :data:`DEPTH_EMPTY`; never inf/NaN.
``normal``
    (…, 3) int8, unit normal facing the uv side times 127.
``coverage``
    (…) uint8, 255 × the fraction of the sample's lines that hit.
``object``
    (…) int16, object index, -1 for an empty sample.
``silhouette``
    (…) float16, the sample's signed distance, in st samples (positive on
    the surface, clipped to ±1.5), to its uv view's silhouette: the
    contour through the crossings that the build bisects with extra lines
    between each hit sample and its empty st neighbours
    (:mod:`vizlf.lightfield.silhouette`).  Planned with ``depth``; the
    ``depth`` reconstruction interpolates it as its coverage.

Samples whose lines hit different surfaces
------------------------------------------
``radiance`` and ``coverage`` average over *all* lines (a prefilter: a
silhouette sample mixes object and background).  ``depth``, ``normal``,
``kd`` and ``object`` describe one surface, the *front surface* of the
sample: the object of the nearest hit among its lines, and of that object
only the hits within ``depth_tolerance`` of the nearest one.  Depth is the
mean distance of those hits to the uv plane (measured along the uv normal,
then converted to a distance along the centre line), the normal is the
renormalized mean of their shading normals (each turned to face the uv
side), kd the mean of their coefficients.  A farther surface seen by a few
lines of the bundle is thus never averaged into a point between two
surfaces.
"""

from __future__ import annotations

import numpy as np

from vizlf.errors import FieldFileError, VizlfError
from vizlf.geometry.twoplane import Rectangle, TwoPlane, intersect_plane
from vizlf.shading import decode_lut
from vizlf.vocabulary import CHANNELS




#: Depth of an empty sample: float32's largest finite value ("infinitely far",
#: as the thesis puts it), so that ``depth == DEPTH_EMPTY`` marks emptiness
#: without any inf/NaN in the stored array.
DEPTH_EMPTY = float(np.finfo(np.float32).max)


def quantize_normals(n: np.ndarray) -> np.ndarray:
    """Unit normals to int8 per axis (``round(127 n)``, Fig. 4.2's 8 bits)."""
    return np.clip(np.round(np.asarray(n, dtype=np.float64) * 127.0), -127, 127
                   ).astype(np.int8)


def dequantize_normals(q: np.ndarray) -> np.ndarray:
    """int8 normals to float32 unit vectors (zero stays zero)."""
    n = q.astype(np.float32) / np.float32(127.0)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.where(length > 0, n / np.where(length > 0, length, 1), 0).astype(np.float32)


def st_distances(twoplane: TwoPlane, origins, directions) -> np.ndarray:
    """Distance along each unit line from its uv point to the st plane, (n,).

    The offset of the stored depths: exact geometry, never stored.
    """
    t, _ = intersect_plane(np.asarray(origins, float), np.asarray(directions, float),
                           twoplane.st.centre, twoplane.st.normal)
    return t


def twoplane_to_dict(tp: TwoPlane) -> dict:
    def rect(r: Rectangle):
        return {"centre": r.centre.tolist(), "normal": r.normal.tolist(),
                "up": r.up.tolist(), "width": r.width, "height": r.height,
                "resolution": list(r.resolution)}
    return {"name": tp.name, "uv": rect(tp.uv), "st": rect(tp.st)}


def twoplane_from_dict(data: dict) -> TwoPlane:
    def rect(r, name):
        return Rectangle.create(r["centre"], r["normal"], r["up"], r["width"],
                                r["height"], tuple(r["resolution"]), name)
    return TwoPlane(rect(data["uv"], "uv"), rect(data["st"], "st"), data["name"])


class LightField:
    """A built (or loaded) extended light field.

    Parameters
    ----------
    twoplane : TwoPlane
    channels : dict of channel name to array ``(nu, nv, ns, nt[, c])``.
    params : the plan's :meth:`LightFieldPlan.params`.
    """

    def __init__(self, twoplane: TwoPlane, channels: dict, params: dict):
        self.twoplane = twoplane
        self.channels = dict(channels)
        self.params = dict(params)
        self.background = np.asarray(params.get("background", (0, 0, 0)), float)
        self.hdr = bool(params.get("hdr", False))
        self.build_seconds = 0.0
        self._cache = {}

    @property
    def shape(self):
        return self.twoplane.shape

    def has(self, channel: str) -> bool:
        return channel in self.channels

    def require(self, *channels: str, method: str = "") -> None:
        missing = [c for c in channels if c not in self.channels]
        if missing:
            who = f"{method}: " if method else ""
            raise VizlfError(f"{who}the light field has no {', '.join(missing)} channel "
                             f"(built channels: {', '.join(self.channels) or 'none'}); "
                             f"add the method to lightfield.methods and rebuild")

    def _cached(self, key, fn):
        if key not in self._cache:
            self._cache[key] = fn()
        return self._cache[key]

    # Flat float views used by the resampling kernels (one row per sample).
    def colour_linear(self, channel: str) -> np.ndarray:
        """``radiance`` or ``kd`` as (N, 3) float32 linear RGB."""
        self.require(channel)

        def make():
            a = self.channels[channel].reshape(-1, 3)
            if a.dtype == np.uint8:
                return decode_lut().astype(np.float32)[a]
            return a.astype(np.float32)
        return self._cached(("lin", channel), make)

    def radiance_alpha(self) -> np.ndarray:
        """(N, 4) float32 linear radiance and coverage, resampled together by
        A0 (one pass gives the image and its object mask)."""
        def make():
            out = np.empty((self.colour_linear("radiance").shape[0], 4), np.float32)
            out[:, :3] = self.colour_linear("radiance")
            out[:, 3] = self.alpha() if {"depth", "object", "coverage"} & set(self.channels) \
                else 1.0
            return out
        return self._cached("radiance_alpha", make)

    def empty(self) -> np.ndarray:
        """(N,) bool, samples whose lines all missed (or whose front surface is
        unknown), from the depth, object or coverage channel."""
        def make():
            if "depth" in self.channels:
                return self.channels["depth"].reshape(-1) >= DEPTH_EMPTY
            if "object" in self.channels:
                return self.channels["object"].reshape(-1) < 0
            if "coverage" in self.channels:
                return self.channels["coverage"].reshape(-1) == 0
            raise VizlfError("the light field has no depth, object or coverage channel: "
                             "emptiness is unknown")
        return self._cached("empty", make)

    def alpha(self) -> np.ndarray:
        """(N,) float32 coverage in [0, 1] (1 for every non-empty sample when
        no coverage channel was built)."""
        def make():
            if "coverage" in self.channels:
                return self.channels["coverage"].reshape(-1).astype(np.float32) / 255.0
            return (~self.empty()).astype(np.float32)
        return self._cached("alpha", make)

    def centre_lines(self) -> tuple[np.ndarray, np.ndarray]:
        """uv points and unit directions of every sample's centre line, (N, 3)."""
        def make():
            idx = self.twoplane.sample_index_grid()
            return self.twoplane.coords_to_lines(idx + 0.5)
        return self._cached("lines", make)

    def uv_depth(self) -> np.ndarray:
        """(N,) float64 signed distance of each sample's hit from the uv plane
        along its centre line (0 for empty samples; mask with :meth:`empty`)."""
        def make():
            self.require("depth")
            o, d = self.centre_lines()
            dep = self.channels["depth"].reshape(-1).astype(np.float64)
            # Built fields store depth from the st crossing; channels given
            # directly without that parameter are distances from uv.
            if self.params.get("depth_origin") == "st":
                dep = dep + st_distances(self.twoplane, o, d)
            dep[self.empty()] = 0.0
            return dep
        return self._cached("uv_depth", make)

    def plane_distance(self) -> np.ndarray:
        """(N,) float64 distance of each sample's hit to the uv plane along the
        uv normal (0 for empty samples; mask with :meth:`empty`)."""
        def make():
            _, d = self.centre_lines()
            z = self.uv_depth() * (d @ self.twoplane.uv.normal)
            z[self.empty()] = 0.0
            return z
        return self._cached("z", make)

    def hit_points(self) -> np.ndarray:
        """(N, 3) float64 hit point of every sample along its centre line."""
        def make():
            o, d = self.centre_lines()
            return o + self.uv_depth()[:, None] * d
        return self._cached("points", make)

    def normals(self) -> np.ndarray:
        self.require("normal")
        return self._cached("normals", lambda: dequantize_normals(
            self.channels["normal"].reshape(-1, 3)))

    def objects(self) -> np.ndarray:
        self.require("object")
        return self._cached("objects", lambda: self.channels["object"].reshape(-1))

    def save(self, path, scene_hash: str):
        """Store through :mod:`vizlf.store`; returns its ``StoreReport``."""
        from vizlf.store import save_field
        return save_field(path, self.channels, kind="lightfield", params=self.params,
                          scene_hash=scene_hash)

    @classmethod
    def load(cls, path, scene_hash: str | None = None) -> "LightField":
        """Read a stored field; :class:`FieldFileError` if its parameterization
        does not describe its arrays."""
        from vizlf.store import load_field
        arrays, params, report = load_field(path, kind="lightfield", scene_hash=scene_hash)
        lf = cls(_stored_twoplane(path, arrays, params), arrays, params)
        lf.store_report = report
        return lf


def _stored_twoplane(path, arrays: dict, params: dict) -> TwoPlane:
    """The stored parameterization, checked against the stored arrays (the
    resampling kernels index the arrays by its shape)."""
    try:
        tp = twoplane_from_dict(params["twoplane"])
    except (KeyError, TypeError, ValueError) as exc:
        raise FieldFileError(f"{path}: corrupt light field parameters "
                             f"({type(exc).__name__}: {exc})") from None
    for name, a in arrays.items():
        extra = (3,) if name in ("radiance", "kd", "normal") else ()
        if name not in CHANNELS or a.shape != tp.shape + extra:
            raise FieldFileError(f"{path}: array {name!r} of shape {a.shape} does not "
                                 f"fit the stored parameterization {tp.shape}")
    return tp
