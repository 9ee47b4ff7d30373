"""Display colours of stored field channels and of resampled channel images.

Everything returns ``uint8`` RGB with a trailing axis of 3, for slices
``(nu, nv, ns, nt, 3)`` or images ``(rows, cols, 3)``.  Conventions follow the
thesis's viewer: depth bright = near (Fig. 4.5), normals as signed grey
ramps per axis, cell ids in false colour with "empty" black.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vizlf.errors import VizlfError
from vizlf.shading import encode_srgb8

#: What :func:`field_channel_rgb` can show, and which field each comes from.
LIGHTFIELD_VIEWS = ("radiance", "kd", "depth", "normal_x", "normal_y", "normal_z",
                    "coverage")
VISIBILITY_VIEWS = ("cells",)


def false_color_ids(ids: np.ndarray) -> np.ndarray:
    """Distinct colours for integer ids, black for -1; (..., 3) uint8.

    A multiplicative hash spreads neighbouring ids over the colour cube so
    that adjacent cells are told apart.
    """
    ids = np.asarray(ids, dtype=np.int64)
    h = (ids * 2654435761 + 12345) & 0xFFFFFF
    rgb = np.stack([(h >> 16) & 255, (h >> 8) & 255, h & 255], axis=-1)
    # Lift dark colours so that none is confused with "empty".
    rgb = 64 + (rgb * 191) // 255
    rgb[ids < 0] = 0
    return rgb.astype(np.uint8)


def scalar_to_rgb(values: np.ndarray, valid: np.ndarray | None = None,
                  lo: float | None = None, hi: float | None = None,
                  invert: bool = False) -> np.ndarray:
    """Grey ramp of scalars, (..., 3) uint8; invalid entries black.

    Valid values map to grey levels 40..255 (so that they never look
    empty).  ``lo``/``hi`` default to the range of the valid values;
    ``invert`` makes small values bright (depth: bright = near).
    """
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v) if valid is None else (np.asarray(valid, bool) & np.isfinite(v))
    if lo is None or hi is None:
        lo, hi = value_range(v, ok)
    span = hi - lo if hi > lo else 1.0
    x = np.clip((np.where(ok, v, lo) - lo) / span, 0.0, 1.0)
    if invert:
        x = 1.0 - x
    g = np.round(40 + 215 * x).astype(np.uint8)
    g[~ok] = 0
    return np.repeat(g[..., None], 3, axis=-1)


def value_range(values: np.ndarray, valid: np.ndarray) -> tuple[float, float]:
    """``(min, max)`` of the valid finite values, ``(0, 1)`` when none: the
    range a grey ramp spans (and its legend states)."""
    v = np.asarray(values, dtype=np.float64)
    vals = v[np.asarray(valid, bool) & np.isfinite(v)]
    return (float(vals.min()), float(vals.max())) if vals.size else (0.0, 1.0)


def colour_rgb(values: np.ndarray) -> np.ndarray:
    """Stored colour (8-bit sRGB as is, float linear encoded) as uint8."""
    values = np.asarray(values)
    return values if values.dtype == np.uint8 else encode_srgb8(values)


def field_channel_rgb(name: str, lightfield=None, visibility=None):
    """Display colours of a stored channel, ``(nu, nv, ns, nt, 3)`` uint8, or
    None when the field holding it was not built.

    Parameters
    ----------
    name : one of :data:`LIGHTFIELD_VIEWS` + :data:`VISIBILITY_VIEWS`.
    lightfield : vizlf.lightfield.LightField (channels dict), optional.
    visibility : vizlf.visibility.VisibilityField, optional; ``cells``
        shows the most-hit cell of each sample.
    """
    if name == "cells":
        return None if visibility is None else false_color_ids(visibility.cells[..., 0])
    if lightfield is None:
        return None
    ch = lightfield.channels
    if name in ("radiance", "kd"):
        return colour_rgb(ch[name]) if name in ch else None
    empty = _empty(lightfield)
    if name == "depth":
        if "depth" not in ch:
            return None
        depth = lightfield.uv_depth().reshape(ch["depth"].shape)
        return scalar_to_rgb(depth, ~empty, invert=True)
    if name.startswith("normal_"):
        if "normal" not in ch:
            return None
        axis = "xyz".index(name[-1])
        return scalar_to_rgb(ch["normal"][..., axis], ~empty, lo=-127.0, hi=127.0)
    if name == "coverage":
        # LightField.alpha: the stored coverage, or "not empty" when a
        # one-line prefilter made the channel redundant (and unbuilt).
        return scalar_to_rgb(lightfield.alpha().reshape(lightfield.shape), None,
                             lo=0.0, hi=1.0)
    raise VizlfError(f"channel: unknown display channel {name!r}")


def _empty(lightfield) -> np.ndarray:
    return lightfield.empty().reshape(lightfield.shape)


def resampled_rgb(name: str, values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Display colours of a channel resampled along image rays.

    Parameters
    ----------
    name : ``radiance``, ``kd`` (linear RGB values), ``depth``,
        ``normal_x|y|z`` (unit normals), ``coverage`` (0..1).
    values : (m, C) float values at the rays; valid : (m,) bool.

    Returns
    -------
    (m, 3) uint8
    """
    values = np.asarray(values, dtype=np.float64)
    if name in ("radiance", "kd"):
        return encode_srgb8(values)
    if name == "depth":
        return scalar_to_rgb(values[:, 0], valid, invert=True)
    if name.startswith("normal_"):
        return scalar_to_rgb(values[:, "xyz".index(name[-1])], valid, lo=-1.0, hi=1.0)
    if name == "coverage":
        return scalar_to_rgb(values[:, 0], valid, lo=0.0, hi=1.0)
    raise VizlfError(f"channel: unknown display channel {name!r}")


def heat_rgb(values: np.ndarray, valid: np.ndarray, hi: float) -> np.ndarray:
    """Error map: black (0) through red to yellow and white (``hi`` and
    above); invalid pixels dark grey.  (..., 3) uint8."""
    x = np.clip(np.asarray(values, dtype=np.float64) / max(hi, 1e-12), 0.0, 1.0)
    x = np.where(np.isfinite(x), x, 1.0)
    rgb = np.stack([np.clip(3 * x, 0, 1), np.clip(3 * x - 1, 0, 1),
                    np.clip(3 * x - 2, 0, 1)], axis=-1)
    out = np.round(255 * rgb).astype(np.uint8)
    out[~np.asarray(valid, bool)] = 40
    return out


# -- legends -------------------------------------------------------------------
#: Grey of the darkest and brightest valid value of a ramp (see scalar_to_rgb).
_RAMP = np.array([[40, 40, 40], [255, 255, 255]], np.uint8)
_EMPTY = np.zeros(3, np.uint8)


@dataclass(frozen=True)
class Legend:
    """The key of a false-colour or scalar image.

    ``ramp`` (k, 3) uint8 colours from ``low`` to ``high`` (labels at both
    ends), or None for a categorical key; ``swatches``: ``(label, rgb)``
    pairs for special values (empty, holes, outside).
    """

    title: str
    ramp: np.ndarray | None = None
    low: str = ""
    high: str = ""
    swatches: tuple = ()


def _number(x: float) -> str:
    return f"{x:.3g}"


def channel_legend(name: str, values=None, valid=None, *,
                   depth: str = "depth from uv") -> Legend | None:
    """The legend of a display channel (None for colours: they are the
    scene's own).

    ``values``/``valid``: the shown values of ``depth`` (their range labels
    the ramp, as :func:`scalar_to_rgb` spans it), which ``depth`` names (the
    slices show the stored depths from uv, the render view the distance
    from the camera); the other ramps have fixed ranges.
    """
    empty = (("empty", _EMPTY),)
    if name in ("radiance", "kd"):
        return None
    if name == "cells":
        return Legend("cells: one colour per cell id (first cell of the sample)",
                      swatches=empty)
    if name == "depth":
        lo, hi = value_range(values, valid) if values is not None else (0.0, 1.0)
        return Legend(depth, _RAMP[::-1], f"{_number(lo)} (near)",
                      f"{_number(hi)} (far)", empty)
    if name.startswith("normal_"):
        return Legend(f"normal {name[-1]}", _RAMP, "-1", "+1", empty)
    if name == "coverage":
        return Legend("coverage", _RAMP, "0", "1", empty)
    raise VizlfError(f"channel: unknown display channel {name!r}")


def field_channel_legend(name: str, lightfield=None) -> Legend | None:
    """The legend of :func:`field_channel_rgb` slices of ``name`` (the
    depth ramp spans the whole field's depths, as the slices do)."""
    if name == "depth" and lightfield is not None and "depth" in lightfield.channels:
        return channel_legend(name, lightfield.uv_depth(), ~lightfield.empty())
    return channel_legend(name)


def heat_legend(hi: float) -> Legend:
    """The legend of :func:`heat_rgb` images (ΔE maps)."""
    x = np.linspace(0.0, 1.0, 16)
    return Legend("ΔE 2000", heat_rgb(x * hi, np.ones_like(x, bool), hi), "0",
                  f"{_number(hi)}+", (("outside the object", np.full(3, 40, np.uint8)),))


#: Candidate hole colours, saturated and unlike shading greys.
_HOLE_CANDIDATES = np.array([[255, 0, 255], [0, 255, 255], [0, 255, 0], [255, 255, 0],
                             [255, 0, 0], [0, 0, 255], [255, 128, 0]], np.uint8)


def hole_color(colors, background) -> np.ndarray:
    """A hole colour that cannot be confused with the scene: the candidate
    farthest (in sRGB) from every object colour at any shading level from
    dark to full, and from the background.  (3,) uint8.

    Parameters
    ----------
    colors : object colours, linear RGB in [0, 1].
    background : (3,) uint8 sRGB background.
    """
    lin = np.clip(np.asarray(colors, np.float64).reshape(-1, 3), 0.0, 1.0)
    shades = np.concatenate([encode_srgb8(lin * k).reshape(-1, 3)
                             for k in (0.25, 0.5, 0.75, 1.0)])
    scene = np.vstack([shades, np.asarray(background, np.uint8).reshape(1, 3)]).astype(float)
    d = np.linalg.norm(_HOLE_CANDIDATES[:, None, :].astype(float) - scene[None], axis=-1)
    return _HOLE_CANDIDATES[int(np.argmax(d.min(axis=1)))].copy()


def hole_legend(color) -> Legend:
    return Legend("holes", swatches=(("visible cell not marked (hole)", color),))
