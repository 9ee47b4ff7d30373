"""The sampling rate a scene needs: the plenoptic-sampling prediction of
Chai, Tong, Chan & Shum 2000, *Plenoptic Sampling* (SIGGRAPH), for a
two-plane light field.

Depths ``z`` are distances from the uv (camera) plane, positive toward st; ``D`` is the uv→st distance (the analysis's focal
length).  A point at depth ``z`` seen from uv positions ``u`` lands on st at
``s = u + (x - u) D / z``: its disparity is ``1 - D / z`` st units per uv
unit.  Reconstructing on a focal plane at ``z_f`` (Isaksen, McMillan &
Gortler 2000, *Dynamically Reparameterized Light Fields*) leaves the residual
disparity ``D |1/z_f - 1/z|``, smallest over ``[z_min, z_max]`` at the
harmonic mean

    z_opt = 2 / (1/z_min + 1/z_max),

and the spectrum stays alias-free while the uv spacing is at most

    Δuv_max = 2 Δst / (D (1/z_min - 1/z_max)),

with ``Δst`` the larger of the st sample spacing and the output pixel's
footprint on st (Chai et al.'s ``K = min(1/(2Δv), 1/(2δv))``).  This answers
the analyst's question "is this artefact sampling, or a bug?": below the
prediction's uv resolution, doubled and blurred detail away from the focal
depth is expected.  The same bound on st: an st sample wider than the
output pixel's footprint (``Δst / δv > 1``) magnifies the image, so detail
finer than two st samples is lost and what the reconstruction interpolates
between samples (blur, shading that ripples along the st grid, an outline
placed between samples) is st sampling, expected at any uv resolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vizlf._validation import check_positive
from vizlf.errors import VizlfError
from vizlf.geometry.twoplane import TwoPlane
from vizlf.lightfield.field import LightField


@dataclass(frozen=True)
class SamplingPrediction:
    """Chai et al. 2000's prediction for one parameterization.

    Attributes
    ----------
    z_min, z_max : depth range of the scene (from uv, positive toward st).
    source : where the range comes from (``"bounding box"``, ``"depth channel"``).
    slab : ``D``, the uv→st distance.
    z_opt : optimal constant focal depth (harmonic mean of the range).
    st_spacing : the st sample spacing (largest of the two axes).
    pixel_spacing : the output pixel's footprint on st (0 if not given).
    uv_spacing : the parameterization's uv spacing (largest axis).
    uv_spacing_max : largest alias-free uv spacing (``inf`` for a single
        depth).
    uv_resolution_needed : ``(nu, nv)`` that reach ``uv_spacing_max``.
    uv_resolution : the parameterization's ``(nu, nv)``.
    st_resolution : the parameterization's ``(ns, nt)``.
    """

    z_min: float
    z_max: float
    source: str
    slab: float
    z_opt: float
    st_spacing: float
    pixel_spacing: float
    uv_spacing: float
    uv_spacing_max: float
    uv_resolution_needed: tuple[int, int]
    uv_resolution: tuple[int, int]
    st_resolution: tuple[int, int]

    @property
    def sufficient(self) -> bool:
        """The parameterization's uv spacing is within the prediction."""
        return self.uv_spacing <= self.uv_spacing_max

    @property
    def st_magnification(self) -> float | None:
        """Output pixels per st sample (``Δst / δv``; None without a pixel
        footprint): above 1 the image is magnified."""
        return self.st_spacing / self.pixel_spacing if self.pixel_spacing > 0 else None

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["uv_resolution_needed"] = list(self.uv_resolution_needed)
        d["uv_resolution"] = list(self.uv_resolution)
        d["uv_spacing_max"] = None if math.isinf(self.uv_spacing_max) else self.uv_spacing_max
        d["st_resolution"] = list(self.st_resolution)
        d["sufficient"] = self.sufficient
        d["st_magnification"] = self.st_magnification
        return d

    def describe(self) -> str:
        nu, nv = self.uv_resolution_needed
        lim = ("any (a single depth)" if math.isinf(self.uv_spacing_max)
               else f"{self.uv_spacing_max:.4g}")
        verdict = ("at or above the prediction: remaining artefacts are not uv aliasing"
                   if self.sufficient else
                   f"below the prediction by {self.uv_spacing / self.uv_spacing_max:.2f}x: "
                   f"doubled/blurred detail away from z_opt is uv aliasing, expected")
        mag = self.st_magnification
        if mag is None:
            st_line = "  st: no image size given, st magnification unknown"
        elif mag > 1.0:
            st_line = (f"  st {self.st_resolution[0]}x{self.st_resolution[1]}: one sample "
                       f"spans {mag:.3g} pixels, the image is magnified: blur, shading "
                       f"rippling along the st grid and outlines placed between samples "
                       f"are st sampling, expected")
        else:
            st_line = (f"  st {self.st_resolution[0]}x{self.st_resolution[1]}: a sample "
                       f"spans {mag:.3g} pixels, at or finer than the image: st "
                       f"interpolation adds no visible blur")
        return "\n".join([
            f"plenoptic sampling (Chai et al. 2000), depths from the {self.source}:",
            f"  depth range from uv: {self.z_min:.4g} .. {self.z_max:.4g} "
            f"(uv->st distance {self.slab:.4g})",
            f"  optimal focal depth z_opt = 2 / (1/z_min + 1/z_max) = {self.z_opt:.4g}",
            f"  st spacing {self.st_spacing:.4g}, pixel footprint on st "
            f"{self.pixel_spacing:.4g}",
            f"  largest alias-free uv spacing {lim} -> uv resolution {nu}x{nv}",
            f"  this parameterization: uv {self.uv_resolution[0]}x{self.uv_resolution[1]} "
            f"(spacing {self.uv_spacing:.4g}), {verdict}", st_line])


def slab_distance(twoplane: TwoPlane) -> float:
    """``D``: distance from the uv plane to the st centre (positive)."""
    return abs(float((twoplane.st.centre - twoplane.uv.centre) @ twoplane.uv.normal))


def _toward_st(twoplane: TwoPlane) -> float:
    """+1 when the uv normal points toward st, -1 otherwise (a scene's uv
    normal usually faces the viewers, away from st)."""
    return 1.0 if (twoplane.st.centre - twoplane.uv.centre) @ twoplane.uv.normal >= 0 else -1.0


def box_depth_range(twoplane: TwoPlane, lo, hi) -> tuple[float, float]:
    """Depth range (from uv, toward st) of the box ``[lo, hi]``: its eight
    corners projected on the uv normal."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    corners = np.array([[(lo, hi)[(k >> i) & 1][i] for i in range(3)] for k in range(8)])
    z = (corners - twoplane.uv.centre) @ twoplane.uv.normal * _toward_st(twoplane)
    return float(z.min()), float(z.max())


def field_depth_range(lf: LightField) -> tuple[float, float]:
    """Depth range of the surfaces a built field stores (its depth channel).

    Raises
    ------
    VizlfError
        No depth channel, or every sample empty.
    """
    lf.require("depth")

    # Once per field: every relit frame's reconstruction asks for it.
    def make():
        z = lf.plane_distance()[~lf.empty()] * _toward_st(lf.twoplane)
        return (float(z.min()), float(z.max())) if z.size else None
    rng = lf._cached("depth_range", make)
    if rng is None:
        raise VizlfError("depth: every sample of the light field is empty (no depth range)")
    return rng


def optimal_focal_depth(z_min: float, z_max: float) -> float:
    """Chai et al. 2000's ``z_opt = 2 / (1/z_min + 1/z_max)`` for ``0 < z_min <= z_max``."""
    return 2.0 / (1.0 / z_min + 1.0 / z_max)


def plenoptic_sampling(twoplane: TwoPlane, z_min: float, z_max: float, *,
                       pixel_spacing: float = 0.0, source: str = "bounding box"
                       ) -> SamplingPrediction:
    """The prediction of the module docstring for depths ``[z_min, z_max]``.

    Raises
    ------
    VizlfError
        A depth not beyond the uv plane (``z_min <= 0``: the scene reaches the
        camera plane, no finite spacing is alias-free), ``z_max < z_min``, or
        a negative pixel spacing.
    """
    z_min = check_positive("z_min", z_min, error=VizlfError)
    z_max = check_positive("z_max", z_max, error=VizlfError)
    if z_max < z_min:
        raise VizlfError(f"z_max: expected at least z_min = {z_min:g}, got {z_max:g}")
    pixel_spacing = check_positive("pixel_spacing", pixel_spacing, allow_zero=True,
                                   error=VizlfError)
    D = slab_distance(twoplane)
    st_step = max(twoplane.st.sample_size)
    step = max(st_step, pixel_spacing)
    spread = 1.0 / z_min - 1.0 / z_max
    uv_max = math.inf if spread <= 0.0 else 2.0 * step / (D * spread)
    uv = twoplane.uv
    need = ((1, 1) if math.isinf(uv_max) else
            (max(1, math.ceil(uv.width / uv_max)), max(1, math.ceil(uv.height / uv_max))))
    return SamplingPrediction(z_min, z_max, source, D, optimal_focal_depth(z_min, z_max),
                              st_step, pixel_spacing, max(uv.sample_size), uv_max, need,
                              tuple(uv.resolution), tuple(twoplane.st.resolution))


def pixel_footprint(twoplane: TwoPlane, camera) -> float:
    """Size on st of one pixel of ``camera`` at the st centre."""
    dist = float(np.linalg.norm(twoplane.st.centre - camera.position))
    return dist * 2.0 * camera.half_extent()[1] / camera.size[1]
