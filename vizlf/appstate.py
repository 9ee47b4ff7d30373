"""The application-state model of the viewer, independent of any GUI toolkit.

One :class:`AppState` holds everything the linked views show: the scene, the
current camera, which parameterization is active, the fixed slice indices
``(u, v, s, t)``, the selected sample, the render mode and the method options.
Views *observe* it (``state.events.<name>.connect(callback)``: psygnal
signals, the event library of napari) and write back through it
(``state.camera = ...``); a view never talks to another view.  The design
follows napari's evented models (``napari/components/dims.py``): plain
attributes, validated on assignment, one event per attribute, emitted only
when the value actually changes (and after a whole :meth:`AppState.update`
is stored), so that two views writing the same value to each other do not
loop.

Only numpy, psygnal and the core geometry are used here: the model is tested
without Qt, and the Qt widgets are thin adapters around it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from psygnal import EmitLoopError, SignalInstance

from vizlf.errors import VizlfError
from vizlf._validation import check_int
from vizlf.geometry.camera import Camera
from vizlf.vocabulary import FILTERS, METHOD_CHANNELS, METHODS, VIEWER_MODES, check_choice

#: Render modes of the render view (issue 5): full geometry, visibility-culled,
#: visibility tracing, a light-field channel, a relit image, and the two error
#: maps against the exact reference.
MODES = VIEWER_MODES
#: Channels the slice views can show.  ``cells`` is the visibility field's
#: first cell id per sample (false colour); the rest are light-field channels.
SLICE_CHANNELS = ("radiance", "kd", "depth", "normal_x", "normal_y", "normal_z",
                  "coverage", "cells")
#: Channels the render view can show in ``lightfield`` mode.
RENDER_CHANNELS = ("radiance", "kd", "depth", "normal_x", "normal_y", "normal_z",
                   "coverage")
SLICE_LAYOUTS = ("single", "mosaic")
#: Parts of the viewer window a snapshot can show alone.
PANELS = ("scene", "render", "side", "slices", "uv", "st", "controls", "stats", "sample")

#: The stored field each mode reads (None: the meshes alone).
MODE_FIELDS = {"full": None, "trace": None, "culled": "visibility", "holes": "visibility",
               "lightfield": "lightfield", "relight": "lightfield", "deltae": "lightfield"}
#: Stored light-field channels a display channel reads (any one suffices:
#: coverage falls back to "not empty", see ``LightField.alpha``).
DISPLAY_SOURCES = {"radiance": ("radiance",), "kd": ("kd",), "depth": ("depth",),
                   "normal_x": ("normal",), "normal_y": ("normal",),
                   "normal_z": ("normal",), "coverage": ("coverage", "depth", "object")}


@dataclass(frozen=True)
class Offer:
    """What a scene asks to be built, hence what the viewer can show.

    ``visibility``: the scene has ``[fields.visibility]``;
    ``lightfield_param``: index of the parameterization its
    ``[fields.lightfield]`` samples (None without one); ``channels``: the
    stored channels that light field will hold (its plan's); ``nmax``: cells
    per sample of the scene's visibility field.
    """

    visibility: bool = False
    lightfield_param: int | None = None
    channels: tuple[str, ...] = ()
    nmax: int = 1

    @classmethod
    def of(cls, scene) -> "Offer":
        fields = scene.fields
        nmax = int((fields.get("visibility") or {}).get("nmax", 1))
        if "lightfield" not in fields:
            return cls("visibility" in fields, None, (), nmax)
        from vizlf.lightfield import plan_from_scene

        plan = plan_from_scene(scene)
        names = [tp.name for tp in scene.parameterizations]
        return cls("visibility" in fields, names.index(plan.twoplane.name),
                   tuple(plan.channels), nmax)

    def why_not(self, kind: str, value, param_index: int = 0) -> str | None:
        """Why ``value`` (a ``mode``, ``slice_channel``, light-field
        ``channel`` or relighting ``method``) cannot be shown for the
        parameterization ``param_index``, or None when it can."""
        if kind == "mode":
            need = MODE_FIELDS[value]
        elif kind == "slice_channel":
            need = "visibility" if value == "cells" else "lightfield"
        else:
            need = "lightfield"
        if need == "visibility" and not self.visibility:
            return f"{value} needs the visibility field; the scene has no [fields.visibility]"
        if need != "lightfield":
            return None
        if self.lightfield_param is None:
            return f"{value} needs the light field; the scene has no [fields.lightfield]"
        if param_index != self.lightfield_param:
            return (f"{value} needs the light field, which the scene builds for "
                    f"parameterization {self.lightfield_param} only")
        if kind == "method":
            missing = [c for c in METHOD_CHANNELS[value] if c not in self.channels]
        elif kind in ("slice_channel", "channel"):
            sources = DISPLAY_SOURCES[value]
            missing = [] if any(c in self.channels for c in sources) else list(sources[:1])
        else:
            missing = []
        if missing:
            return (f"{value} needs the {', '.join(missing)} channel, which the scene's "
                    f"light field does not build (add a method that reads it to "
                    f"[fields.lightfield] methods)")
        return None

    def first_view(self, param_index: int = 0) -> dict:
        """The ``mode`` and ``slice_channel`` of a first look that shows every
        field the scene builds: the visibility-culled render when it builds
        a visibility field (else the full geometry), and slices of the light
        field's radiance when it builds one for ``param_index`` (else the
        visibility field's cells; None when neither)."""
        return {"mode": self.first("mode", ("culled", "full"), param_index),
                "slice_channel": self.first("slice_channel", SLICE_CHANNELS, param_index)}

    def first(self, kind: str, values, param_index: int = 0, prefer=None):
        """``prefer`` if it can be shown, else the first of ``values`` that can
        (None when none can)."""
        for v in ((prefer,) if prefer is not None else ()) + tuple(values):
            if self.why_not(kind, v, param_index) is None:
                return v
        return None


class Events:
    """One psygnal signal per field, emitted with the new value, plus
    ``changed`` emitted with the name of every field that changed (for views
    that redraw on anything).

    psygnal (napari's event library) holds bound methods weakly, so a view
    that is dropped stops receiving events; a callback may connect or
    disconnect others while an event is emitted.
    """

    def __init__(self, names):
        self.changed = SignalInstance((str,), name="changed")
        for name in names:
            setattr(self, name, SignalInstance((object,), name=name))


@dataclass(frozen=True)
class Options:
    """Method options of the render view (immutable: assign a new one with
    :meth:`AppState.set_options` so that observers see the change).

    ``filter`` is the thesis's postfilter in every mode: the union of the
    neighbours' cells for the visibility field, interpolation over the same
    neighbours for light fields.  ``lights`` indexes ``scene.lights``; the
    relit modes add the selected lights whose role is ``new``.
    """

    filter: str = "none"
    ratio: int = 2
    n_max: int = 1
    temporal: int = 1
    channel: str = "radiance"
    method: str = "A0"
    lights: tuple[int, ...] = ()
    #: A fraction of the scene's size, as on the CLI; 0 = off (no rejection).
    depth_threshold: float = 0.0
    after_lighting: bool = False
    highlights_only: bool = False


def _positive_int(name, value):
    return check_int(name, value, error=VizlfError)


def check_options(options: Options, n_lights: int | None = None) -> Options:
    """Validate every field of an :class:`Options`."""
    check_choice("filter", options.filter, FILTERS)
    check_choice("channel", options.channel, RENDER_CHANNELS)
    # Unavailable channels and methods are refused by AppState (it knows the
    # scene's offer); this checks the spelling only.
    check_choice("method", options.method, METHODS)
    for key in ("ratio", "n_max", "temporal"):
        _positive_int(key, getattr(options, key))
    thr = options.depth_threshold
    if isinstance(thr, bool) or not isinstance(thr, (int, float, np.floating)) \
            or not np.isfinite(thr) or thr < 0:
        raise VizlfError(f"depth_threshold: expected a finite number >= 0, got {thr!r}")
    for key in ("after_lighting", "highlights_only"):
        if not isinstance(getattr(options, key), (bool, np.bool_)):
            raise VizlfError(f"{key}: expected true or false, got "
                             f"{getattr(options, key)!r}")
    lights = tuple(int(i) for i in options.lights)
    if n_lights is not None:
        bad = [i for i in lights if not 0 <= i < n_lights]
        if bad:
            raise VizlfError(f"lights: index {bad[0]} out of range for {n_lights} "
                             f"lights")
    return options


class AppState:
    """Evented state of the viewer.

    Attributes (each assignment is validated, then emits
    ``events.<name>(new_value)`` and ``events.changed(name)`` if the value
    changed):

    ``scene``
        the loaded scene (``parameterizations``, ``objects``, ``lights``,
        ``camera_path``) or None.
    ``camera``
        the current :class:`~vizlf.geometry.camera.Camera`.
    ``param_index``
        index of the active parameterization.
    ``slice_indices``
        ``(iu, iv, is, it)``: the uv-image is shown at fixed ``(is, it)``,
        the st-image at fixed ``(iu, iv)``.
    ``selected``
        ``(iu, iv, is, it)`` of the selected sample, or None.
    ``selected_line``
        ``(origin (3,), unit direction (3,))`` of the ray that selected it,
        or None.
    ``mode``
        one of :data:`MODES`.
    ``options``
        :class:`Options`.
    ``slice_channel``, ``slice_layout``
        what the slice views show (:data:`SLICE_CHANNELS`,
        :data:`SLICE_LAYOUTS`).
    ``show_cells``
        draw the non-empty cells in the scene view.
    ``marked_cells``
        global ids of the cells the current camera marks (written by the
        render view), ``(k,)`` int array, or None.
    ``stats``
        dict of numbers shown by the stats panel (written by the render view).

    The scene decides what can be shown (:attr:`offer`): a mode, slice
    channel, channel or method that needs a field the scene does not build is
    refused with the reason, and :meth:`set_scene` starts from the scene's
    own settings (``[fields.visibility]`` nmax, ratio and first filter,
    ``[fields.lightfield]`` first method).
    """

    _FIELDS = ("scene", "camera", "param_index", "slice_indices", "selected",
               "selected_line", "mode", "options", "slice_channel", "slice_layout",
               "show_cells", "marked_cells", "stats")

    def __init__(self, scene=None, camera: Camera | None = None):
        object.__setattr__(self, "events", Events(self._FIELDS))
        object.__setattr__(self, "_offer", (None, Offer()))
        self._values = {"scene": None, "camera": None, "param_index": 0,
                        "slice_indices": (0, 0, 0, 0), "selected": None,
                        "selected_line": None, "mode": "full", "options": Options(),
                        "slice_channel": "cells", "slice_layout": "single",
                        "show_cells": False, "marked_cells": None, "stats": {}}
        if scene is not None:
            self.set_scene(scene, camera)
        elif camera is not None:
            self.camera = camera

    # -- generic evented attributes -------------------------------------
    def __getattr__(self, name):
        values = self.__dict__.get("_values")
        if values is not None and name in values:
            return values[name]
        raise AttributeError(name)

    def __setattr__(self, name, value):
        if name in ("_values", "_offer"):
            object.__setattr__(self, name, value)
        elif name == "param_index":
            self.set_param_index(value)
        else:
            self.update(**{name: value})

    def update(self, **values) -> None:
        """Assign several fields as one transaction.

        Fields are validated in argument order (later ones see the earlier
        new values, e.g. slice indices are checked against a new scene's
        shape); if any is invalid nothing changes.  Events are emitted only
        after every value is stored, so an observer never sees a half-updated
        state.
        """
        unknown = set(values) - set(self._FIELDS)
        if unknown:
            raise AttributeError(f"AppState has no field {sorted(unknown)[0]!r}")
        old = dict(self._values)
        changed = []
        try:
            for name, value in values.items():
                value = getattr(self, f"_check_{name}", lambda v: v)(value)
                if not _same(self._values[name], value):
                    self._values[name] = value
                    if name not in changed:
                        changed.append(name)
        except BaseException:
            self._values = old
            raise
        try:
            for name in changed:
                getattr(self.events, name).emit(self._values[name])
            for name in changed:
                self.events.changed.emit(name)
        except EmitLoopError as exc:
            # The callback's own error (a VizlfError a caller catches), not
            # psygnal's wrapper around it.
            raise exc.__cause__ from None

    # -- validators -------------------------------------------------------
    def _check_camera(self, camera):
        if camera is not None and not isinstance(camera, Camera):
            raise VizlfError(f"camera: expected a Camera, got {type(camera).__name__}")
        return camera

    def _check_param_index(self, index):
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                or index < 0:
            raise VizlfError(f"param_index: expected a non-negative integer, "
                             f"got {index!r}")
        n = len(self.scene.parameterizations) if self.scene is not None else 1
        if index >= n:
            raise VizlfError(f"param_index: expected 0..{n - 1}, got {index}")
        return int(index)

    def _check_index4(self, name, value):
        try:
            idx = tuple(int(v) for v in value)
        except (TypeError, ValueError):
            raise VizlfError(f"{name}: expected 4 integers, got {value!r}") from None
        if len(idx) != 4:
            raise VizlfError(f"{name}: expected 4 integers, got {value!r}")
        shape = self.shape
        if shape is not None:
            for i, n, axis in zip(idx, shape, "uvst"):
                if not 0 <= i < n:
                    raise VizlfError(f"{name}: {axis} index {i} out of range "
                                     f"0..{n - 1}")
        return idx

    def _check_slice_indices(self, value):
        return self._check_index4("slice_indices", value)

    def _check_selected(self, value):
        return None if value is None else self._check_index4("selected", value)

    def _offered(self, kind, value):
        if self.scene is not None:
            reason = self.offer.why_not(kind, value, self.param_index)
            if reason is not None:
                raise VizlfError(f"{kind}: {reason}")
        return value

    def _check_mode(self, value):
        return self._offered("mode", check_choice("mode", value, MODES))

    def _check_options(self, value):
        if not isinstance(value, Options):
            raise VizlfError(f"options: expected Options, got {type(value).__name__}")
        n_lights = len(self.scene.lights) if self.scene is not None else None
        check_options(value, n_lights)
        if value.n_max > self.offer.nmax and self.scene is not None:
            raise VizlfError(f"n_max: the scene's visibility field holds {self.offer.nmax} "
                             f"cells per sample, got {value.n_max} (raise "
                             f"[fields.visibility] nmax)")
        if self.scene is not None and \
                self.offer.why_not("mode", "lightfield", self.param_index) is None:
            self._offered("channel", value.channel)
            self._offered("method", value.method)
        return value

    def _check_slice_channel(self, value):
        if value is None:  # a scene that builds no field has no slice to show
            if self.scene is not None and self.offer.first(
                    "slice_channel", SLICE_CHANNELS, self.param_index) is not None:
                raise VizlfError("slice_channel: None only when the scene builds no field")
            return None
        return self._offered("slice_channel", check_choice("slice_channel", value,
                                                      SLICE_CHANNELS))

    def _check_slice_layout(self, value):
        return check_choice("slice_layout", value, SLICE_LAYOUTS)

    def _check_show_cells(self, value):
        return bool(value)

    # -- derived values and actions --------------------------------------
    @property
    def offer(self) -> "Offer":
        """What the current scene builds (:class:`Offer`), computed once per
        scene."""
        scene, offer = self._offer
        if scene is not self.scene:
            offer = Offer() if self.scene is None else Offer.of(self.scene)
            object.__setattr__(self, "_offer", (self.scene, offer))
        return offer

    @property
    def parameterization(self):
        """The active :class:`~vizlf.geometry.twoplane.TwoPlane`, or None."""
        if self.scene is None or not self.scene.parameterizations:
            return None
        return self.scene.parameterizations[self.param_index]

    @property
    def shape(self) -> tuple[int, int, int, int] | None:
        tp = self.parameterization
        return None if tp is None else tp.shape

    def set_scene(self, scene, camera: Camera | None = None) -> None:
        """Replace the scene; resets everything that depends on it.

        Without ``camera`` the first camera of the scene's path is used.
        All lights of the scene start enabled; slices start at the centre.
        The method options start from the scene's field settings; the mode
        and slice channel are kept when the scene offers them, otherwise the
        first it offers is taken.
        """
        if camera is None:
            cameras = list(scene.camera_path.cameras())
            if not cameras:
                raise VizlfError("scene: the camera path has no camera")
            camera = cameras[0]
        from vizlf.visibility import scene_settings

        offer = Offer.of(scene)
        param = 0 if offer.lightfield_param is None or offer.visibility \
            else offer.lightfield_param
        shape = scene.parameterizations[param].shape if scene.parameterizations else None
        centre = tuple(n // 2 for n in shape) if shape else (0, 0, 0, 0)
        vis, lf = scene_settings(scene), scene.fields.get("lightfield") or {}
        options = replace(
            self.options, lights=tuple(range(len(scene.lights))),
            n_max=int(vis["nmax"]), ratio=int(vis["ratio"]), filter=vis["filters"][0],
            method=offer.first("method", lf.get("methods", ()), param) or "A0",
            channel=offer.first("channel", RENDER_CHANNELS, param,
                                self.options.channel) or "radiance")
        object.__setattr__(self, "_offer", (scene, offer))
        self.update(scene=scene, param_index=param, camera=camera, selected=None,
                    selected_line=None, slice_indices=centre, marked_cells=None,
                    stats={}, options=options, **self._fallbacks(offer, param))

    def _fallbacks(self, offer: "Offer", param: int) -> dict:
        """The mode and slice channel kept if ``offer`` shows them for
        ``param``, otherwise the first it shows (the slice channel None when
        the scene builds no field at all)."""
        return {"mode": offer.first("mode", MODES, param, self.mode),
                "slice_channel": offer.first("slice_channel", SLICE_CHANNELS, param,
                                             self.slice_channel)}

    def set_options(self, **changes) -> None:
        """Change some method options, e.g. ``state.set_options(filter="uv")``."""
        unknown = set(changes) - set(Options.__dataclass_fields__)
        if unknown:
            raise VizlfError(f"options: unknown option {sorted(unknown)[0]!r}")
        self.options = replace(self.options, **changes)

    def set_param_index(self, index: int) -> None:
        """Switch parameterization; the selection is cleared and the slice
        indices are clamped to the new shape."""
        index = self._check_param_index(index)
        shape = self.scene.parameterizations[index].shape if self.scene else None
        slices = self.slice_indices if shape is None else tuple(
            min(i, n - 1) for i, n in zip(self.slice_indices, shape))
        self.update(param_index=index, selected=None, selected_line=None,
                    slice_indices=slices, **self._fallbacks(self.offer, index))

    def select_pixel(self, row: float, col: float) -> bool:
        """Select the sample of the active parameterization that the current
        camera's ray through pixel ``(row, col)`` names (nearest sample of its
        ``TwoPlane.line_coords``).

        The slice indices jump to the sample.  Returns False (and clears the
        selection) when the ray misses either rectangle.
        """
        tp = self.parameterization
        if tp is None or self.camera is None:
            return False
        o, d = self.camera.pixel_rays(np.array([float(row)]), np.array([float(col)]))
        coords, valid = tp.line_coords(o, d)
        if not valid[0]:
            self.update(selected=None, selected_line=None)
            return False
        idx = tuple(int(min(int(np.floor(c)), n - 1))
                    for c, n in zip(coords[0], tp.shape))
        self.update(selected_line=(o[0].copy(), d[0].copy()), selected=idx,
                    slice_indices=idx)
        return True

    def camera_frames(self) -> list[Camera]:
        """The scene's camera path (empty without a scene)."""
        return [] if self.scene is None else list(self.scene.camera_path.cameras())


def _same(a, b) -> bool:
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)
                and a.shape == b.shape and bool(np.array_equal(a, b)))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, Camera) or isinstance(b, Camera):
        return (isinstance(a, Camera) and isinstance(b, Camera)
                and a.to_dict() == b.to_dict())
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return False
