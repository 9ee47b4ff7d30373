"""The words of vizlf, spelled once: resampling filters, relighting methods,
light-field channels, render modes, field variants and reconstructions.

The core, the scene reader, the CLI's choices, the viewer's menus and the
documentation all take their names from here; a ``Literal`` type per word
lets type checkers catch a misspelling.  :func:`check_choice` is the one
validation of such a word at a public entry point.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal, get_args

from vizlf.errors import VizlfError

#: Resampling filters of a 4D table (thesis §2.4.2, §3.3.2): ``none`` =
#: nearest sample, ``uv`` / ``st`` = bilinear on that plane, ``uvst`` =
#: quadrilinear.
Filter = Literal["none", "uv", "st", "uvst"]
FILTERS: tuple[str, ...] = get_args(Filter)

#: Relighting methods of thesis ch. 4 (Table 4.1): A0 = no relighting; A1.x
#: stored normals, A2.x normals approximated from the depths; x = 1 adds
#: lights to the captured radiance, 2 relights the stored diffuse colour, 3
#: removes the capture lights first.
Method = Literal["A0", "A1.1", "A1.2", "A1.3", "A2.1", "A2.2", "A2.3"]
METHODS: tuple[str, ...] = get_args(Method)

#: Channels a light field can store per sample.  ``silhouette`` (each
#: sample's signed distance to its uv view's silhouette, located at build
#: time) is added by the plan to every field with depth.
Channel = Literal["radiance", "kd", "depth", "normal", "coverage", "object", "silhouette"]
CHANNELS: tuple[str, ...] = get_args(Channel)

#: Channels each relighting method reads (Table 4.1).  ``coverage`` is added
#: by the plan to depth-based methods when the prefilter has more than one
#: line per sample (with one line it equals "not empty", so it is redundant).
METHOD_CHANNELS: dict[str, tuple[str, ...]] = {
    "A0": ("radiance",),
    "A1.1": ("radiance", "depth", "normal"),
    "A1.2": ("kd", "depth", "normal", "object"),
    "A1.3": ("radiance", "depth", "normal", "object"),
    "A2.1": ("radiance", "depth"),
    "A2.2": ("kd", "depth", "object"),
    "A2.3": ("radiance", "depth", "object"),
}
assert tuple(METHOD_CHANNELS) == METHODS

#: Images of a stored channel seen from a camera (no relighting): a scalar or
#: one component of a vector channel; ``point_*`` is the surface point
#: estimated from the depths (§4.2.5).
ChannelImage = Literal["radiance", "kd", "depth", "coverage", "normal_x", "normal_y",
                       "normal_z", "point_x", "point_y", "point_z"]
CHANNEL_IMAGES: tuple[str, ...] = get_args(ChannelImage)

#: How a view is rendered: the z-buffer of every triangle (``full``), of the
#: cells the visibility field marks (``culled``), of the cells hit by rays
#: cast at 1:ratio (``trace``, visibility tracing); a stored light-field
#: channel (``lightfield``); a relit light field (``relight``).
RenderMode = Literal["full", "culled", "trace", "lightfield", "relight"]
RENDER_MODES: tuple[str, ...] = get_args(RenderMode)

#: The viewer's render view adds two error maps against the exact reference.
ViewerMode = Literal["full", "culled", "trace", "lightfield", "relight", "holes", "deltae"]
VIEWER_MODES: tuple[str, ...] = get_args(ViewerMode)

#: Stored layouts of the visibility field: the thesis's fixed ``n_max`` cells
#: per sample, or every cell any line of the sample hit (variable length).
Variant = Literal["thesis", "complete"]
VARIANTS: tuple[str, ...] = get_args(Variant)

#: Why a pixel of a culled frame is a hole (vizlf.visibility.holes): its ray
#: crosses no parameterization; the 1:ratio resampling looked up other
#: samples; n_max cut its cell; no line of its samples hit its cell.
HoleCause = Literal["outside", "resampling", "truncation", "never_sampled"]
HOLE_CAUSES: tuple[str, ...] = get_args(HoleCause)

#: Light-field reconstruction: the thesis's quadrilinear filter, a focal plane
#: at the plenoptic-sampling optimal depth (Isaksen et al. 2000; Chai et al.
#: 2000), per-pixel depth correction (Gortler et al. 1996).
Reconstruction = Literal["thesis", "focal", "depth"]
RECONSTRUCTIONS: tuple[str, ...] = get_args(Reconstruction)

#: How A2.x approximates normals from the estimated points: the thesis's
#: cross product of the 2x2 st neighbours' diagonals (§4.2.7), a
#: least-squares plane through the 3x3 st neighbourhood, the derivative
#: of the quadratic through the nearest sample and its four st neighbours at
#: the point, or per-sample normals fitted to the multi-view point cloud of
#: every uv view's hit points (plane + MLS quadric, Hoppe et al. 1992, Alexa
#: et al. 2003), computed once per field and blended like stored normals.
NormalFit = Literal["diagonal", "plane", "quadratic", "cloud"]
NORMAL_FITS: tuple[str, ...] = get_args(NormalFit)

#: How the depth reconstruction reads each uv neighbour's st samples: the
#: thesis's bilinear taps, or Keys 1981's cubic convolution (4x4 taps,
#: Catmull-Rom) where they see the estimated surface
#: (:mod:`vizlf.lightfield.resampling`); the other reconstructions keep
#: the bilinear taps.
StKernel = Literal["bilinear", "cubic"]
ST_KERNELS: tuple[str, ...] = get_args(StKernel)

#: The two precomputed fields a scene can ask for.
FieldKind = Literal["visibility", "lightfield"]
FIELD_KINDS: tuple[str, ...] = get_args(FieldKind)


def check_choice(name: str, value, choices: Iterable[str], *, error=VizlfError) -> str:
    """Return ``value`` if it is one of ``choices``; else ``error`` naming
    ``name`` and the choices."""
    choices = tuple(choices)
    if not isinstance(value, str) or value not in choices:
        raise error(f"{name}: expected one of {', '.join(choices)}, got {value!r}")
    return value


def check_choices(name: str, values, choices: Iterable[str], *, error=VizlfError
                  ) -> tuple[str, ...]:
    """A non-empty sequence of distinct words, each one of ``choices``."""
    if isinstance(values, str) or not isinstance(values, Iterable):
        raise error(f"{name}: expected a list of names, got {values!r}")
    values = tuple(values)
    if not values:
        raise error(f"{name}: expected at least one of {', '.join(tuple(choices))}")
    for v in values:
        check_choice(name, v, choices, error=error)
    if len(set(values)) != len(values):
        raise error(f"{name}: names repeat in {list(values)!r}")
    return values


def filter_axes(name: str) -> tuple[bool, bool]:
    """``(bilinear on uv, bilinear on st)`` of a filter."""
    check_choice("filter", name, FILTERS)
    return name in ("uv", "uvst"), name in ("st", "uvst")
