"""Illumination model of the thesis (eq. 4.1 and the relighting form 4.2).

Colours are linear RGB floats; encoding to sRGB happens only at output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Material:
    """Surface coefficients of eq. 4.1.

    ``color`` is the linear-RGB reflectance colour; the per-channel ambient and
    diffuse coefficients are ``ka * color`` and ``kd * color``, the specular
    one is ``ks`` on every channel (white highlights, as OpenGL's usual use).
    """

    color: np.ndarray
    ka: float = 0.1
    kd: float = 0.7
    ks: float = 0.0
    e: float = 20.0


@dataclass(frozen=True, eq=False)
class Light:
    """A light of eq. 4.1.

    ``kind`` is ``"point"``, ``"directional"`` or ``"spot"``; ``direction`` is
    the unit direction the light travels (directional, spot); ``color`` is
    linear RGB already multiplied by ``intensity``; ``ambient`` is the light's
    own ambient term ``I_a,l`` (linear RGB); ``attenuation`` is
    ``(a0, a1, a2)`` of ``f_att = 1 / (a0 + a1 d + a2 d^2)`` (ignored by
    directional lights); ``cutoff`` (degrees) and ``spot_exponent`` shape a
    spot; ``role`` is ``"capture"`` (used when radiance is captured) or
    ``"new"`` (added by relighting).
    """

    kind: str
    color: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    ambient: np.ndarray
    attenuation: tuple[float, float, float] = (1.0, 0.0, 0.0)
    cutoff: float = 180.0
    spot_exponent: float = 0.0
    role: str = "new"
    name: str = "light"
