"""Stored channels shown from any camera, as the thesis's software could
(colour, kd, depth, coverage, normals, estimated points)."""

from __future__ import annotations

import numpy as np

from vizlf.lightfield.field import LightField
from vizlf.lightfield.resampling import View, blend, resample_channel, scatter
from vizlf.lightfield.surface import intersect
from vizlf.shading import encode_srgb8
from vizlf.vocabulary import CHANNEL_IMAGES, check_choice


def box_distance_range(position, bounds) -> tuple[float, float]:
    """Nearest and farthest distance from ``position`` to the box
    ``bounds = (lo, hi)`` (0 inside it)."""
    lo, hi = (np.asarray(b, float).reshape(3) for b in bounds)
    p = np.asarray(position, float).reshape(3)
    near = float(np.linalg.norm(p - np.clip(p, lo, hi)))
    far = float(np.linalg.norm(np.maximum(np.abs(p - lo), np.abs(p - hi))))
    return near, far


def display_image(channel: str, values: np.ndarray, valid: np.ndarray, view: View,
                  background, bounds=None) -> np.ndarray:
    """An (rows, cols, 3) uint8 image of a resampled channel.

    ``radiance``/``kd``: sRGB of linear RGB (background outside the object);
    ``depth`` (distance from the camera): bright = near, scaled to the
    distances the box ``bounds`` spans from the camera (without bounds, to
    the valid pixels' range), black where invalid; ``normal_*``:
    ``(n + 1) / 2``; ``point_*``: scaled to ``bounds`` (the scene's box);
    ``coverage``: as is.  With bounds, one scale serves every frame and
    every reconstruction of a scene, so their images compare.
    """
    check_choice("channel", channel, CHANNEL_IMAGES)
    bg = np.asarray(background, float)
    if channel in ("radiance", "kd"):
        rgb = np.where(valid[:, None], values, bg)
        return encode_srgb8(scatter(view, rgb, bg))
    v = np.asarray(values, float).reshape(len(valid), -1)
    if channel == "depth":
        d = v[:, 0]
        if bounds is not None and len(view.origin):
            lo, hi = box_distance_range(view.origin[0], bounds)
            g = 0.15 + 0.85 * (hi - d) / max(hi - lo, 1e-300)
        elif valid.any():
            lo, hi = d[valid].min(), d[valid].max()
            g = 0.15 + 0.85 * (hi - d) / (hi - lo) if hi > lo else np.ones_like(d)
        else:
            g = np.zeros_like(d)
    elif channel == "coverage":
        g = v[:, 0]
    elif channel.startswith("normal_"):
        g = 0.5 * (v[:, "xyz".index(channel[-1])] + 1.0)
    else:
        axis = "xyz".index(channel[-1])
        lo, hi = (np.asarray(bounds[0])[axis], np.asarray(bounds[1])[axis]) \
            if bounds is not None else (v[valid, axis].min(initial=0),
                                        v[valid, axis].max(initial=1))
        g = (v[:, axis] - lo) / max(hi - lo, 1e-12)
    g = np.where(valid, np.clip(g, 0.0, 1.0), 0.0)
    img = scatter(view, g[:, None], 0.0)[..., 0]
    return np.repeat(np.round(255 * img).astype(np.uint8)[..., None], 3, axis=2)


def channel_values(lf: LightField, view: View, channel: str, filter: str = "none",
                   recon=None) -> tuple[np.ndarray, np.ndarray]:
    """A stored channel resampled along a view's rays, ``(values (m, C),
    valid (m,))``: the one definition of each channel image, which
    :func:`channel_image` and the viewer colour.

    ``depth`` is the distance from the camera to the intersection estimated
    from the stored depths (§4.2.5): each stored depth is measured along its
    own sample line, so the raw values jump between uv samples.
    ``point_*`` is that intersection; ``kd`` is valid where the neighbours
    are mostly object (kd itself is 0 on empty samples).

    Every channel reads the samples of reconstruction ``recon`` (a
    :class:`~vizlf.lightfield.resampling.Recon` from
    :func:`~vizlf.lightfield.resampling.reconstruction`; default the
    thesis's quadrilinear neighbours), through the same neighbour search as
    relighting, so a channel image shows what the relit image is made of.
    """
    check_choice("channel", channel, CHANNEL_IMAGES)
    if channel.startswith("point_") or channel == "depth":
        _, delta, occ, ref, point, _, t_uv = intersect(lf, view, filter, recon=recon)
        values = point if channel != "depth" else (t_uv + delta)[:, None]
        return values, (occ >= 0.5) & (ref >= 0)
    source = channel.split("_")[0]
    values, valid = resample_channel(lf, view, source, filter, recon)
    if source == "kd":
        obj = ~lf.empty()
        occ = blend(obj.astype(np.float32)[:, None], *view.neighbours(lf.shape, filter, recon))
        valid = occ[:, 0] >= 0.5
    return values, valid


def channel_image(lf: LightField, view: View, channel: str, filter: str = "none",
                  bounds=None, recon=None) -> np.ndarray:
    """Show a stored channel from any camera (no relighting): ``radiance`` is
    A0, the rest as :func:`channel_values` defines them (with ``recon``)."""
    values, valid = channel_values(lf, view, channel, filter, recon)
    return display_image(channel, values, valid, view, lf.background, bounds)
