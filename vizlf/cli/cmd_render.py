"""``vizlf render``: one image of a scene, by one of several modes.

Geometry modes (z-buffer of the scene's triangles, :mod:`vizlf.viz.culling`):
``full`` (all triangles), ``culled`` (the visibility field's marked cells),
``trace`` (cells hit by rays cast at 1:ratio).  They can also write a side
view (only the triangles sent, seen from a second camera, with the main
camera's frustum) and a hole map (pixels whose visible cell was not marked,
in red over the full render).

Modes are entries of :data:`MODES`: ``name -> handler(job) -> RenderOutput``;
a new mode adds one handler and one entry.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from vizlf._io import check_output, image_format, note_input
from vizlf._validation import parsing
from vizlf.errors import VizlfError
from vizlf.vocabulary import FILTERS, HOLE_CAUSES, VARIANTS
from vizlf.cli._common import (RenderOutput, add_scene_argument, check_image_size, load_scene_args,
                               positive_int, progress, report_stream, size_arg,
                               warn)


@dataclass
class RenderJob:
    """What a mode handler gets: the parsed arguments, the scene's session
    (meshes, cells, caster, stored fields), the camera, and a lazily built
    z-buffer renderer."""

    args: object
    session: object
    camera: object

    @property
    def scene(self):
        return self.session.scene

    @property
    def cells(self):
        return self.session.cells

    @property
    def caster(self):
        return self.session.caster

    @cached_property
    def renderer(self):
        from vizlf.viz.culling import CulledRenderer
        return CulledRenderer.of_scene(self.scene, self.cells, self.camera.size)

    def close(self) -> None:
        if "renderer" in self.__dict__:
            self.renderer.close()


def _geometry(job: RenderJob, lookup, brute: bool = False) -> RenderOutput:
    """Render the cells chosen by ``lookup(camera) -> (marks, stats)`` (or,
    with ``brute``, every triangle) and compare them with the exact item
    buffer (:func:`vizlf.evaluation.frames.geometry_frame`)."""
    from vizlf.evaluation.frames import geometry_frame

    fr = geometry_frame(job.session, job.renderer, job.camera, lookup, brute=brute)
    return RenderOutput(fr.image, fr.summary(job.session), fr.marks,
                        {"holes": fr.holes, "causes": fr.causes})


def _given_or(value, default) -> int:
    return int(default) if value is None else value


def _full(job: RenderJob) -> RenderOutput:
    from vizlf.evaluation.frames import brute_lookup
    return _geometry(job, brute_lookup(job.session), brute=True)


def _culled(job: RenderJob) -> RenderOutput:
    from vizlf.evaluation.frames import field_lookup

    cfg = job.session.settings("visibility")
    filt = job.args.filter or cfg["filters"][0]
    ratio = _given_or(positive_int("--ratio", job.args.ratio), cfg["ratio"])
    nmax = _given_or(positive_int("--nmax", job.args.nmax), cfg["nmax"])
    variant = job.args.variant or cfg["variant"]
    if variant == "complete" and job.args.nmax is None:
        nmax = None  # complete sets are used whole unless capped
    with progress("building visibility field", "samples") as cb:
        sf = job.session.visibility(max(nmax or 1, int(cfg["nmax"])), variant=variant,
                                    path=job.args.field, progress=cb)
    return _geometry(job, field_lookup(job.session, sf.fields, ratio=ratio, filter=filt,
                                       nmax=nmax))


def _trace(job: RenderJob) -> RenderOutput:
    from vizlf.evaluation.frames import trace_lookup

    ratio = _given_or(positive_int("--ratio", job.args.ratio),
                      job.session.settings("visibility")["ratio"])
    return _geometry(job, trace_lookup(job.session, ratio=ratio))


def _lightfield(job: RenderJob) -> RenderOutput:
    from vizlf.cli._relight import render_lightfield
    return render_lightfield(job)


def _relight(job: RenderJob) -> RenderOutput:
    from vizlf.cli._relight import render_relight
    return render_relight(job)


MODES = {"full": _full, "culled": _culled, "trace": _trace, "lightfield": _lightfield,
         "relight": _relight}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "render", help="render one view (full, culled by the field, traced...)",
        description="Render one frame of the camera path (--frame) or a camera file "
                    "(--camera: JSON with position, focal_point, view_up, view_angle).")
    add_scene_argument(p)
    p.add_argument("--mode", choices=list(MODES), default="full",
                   help="what to render (default %(default)s)")
    p.add_argument("--filter", default=None, choices=FILTERS,
                   help="culled: resampling filter (default: the scene's first)")
    p.add_argument("--ratio", type=int, default=None, metavar="R",
                   help="culled/trace: one ray per RxR pixels (default: the scene's)")
    p.add_argument("--nmax", type=int, default=None, metavar="N",
                   help="culled: cells per sample used (default: the scene's)")
    p.add_argument("--variant", default=None, choices=VARIANTS,
                   help="culled: field variant (default: the scene's); complete also casts "
                        "the rays no parameterization covers")
    p.add_argument("--field", default=None, metavar="PATH",
                   help="visibility field file (default: in the vizlf cache)")
    from vizlf.cli._relight import add_relight_options
    add_relight_options(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--frame", type=int, default=None, metavar="K",
                       help="frame K (from 0) of the camera path (default 0)")
    where.add_argument("--camera", default=None, metavar="FILE.json", help="camera file")
    p.add_argument("--size", type=size_arg, default=None, metavar="WxH",
                   help="image size (default: the camera path's or the camera file's)")
    p.add_argument("--out", required=True, metavar="IMAGE.png", help="the image")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="write the stats as JSON to FILE ('-': stdout; the other lines "
                        "then go to stderr)")
    p.add_argument("--side-out", default=None, metavar="IMAGE.png",
                   help="geometry modes: side view of the triangles sent")
    p.add_argument("--holes-out", default=None, metavar="IMAGE.png",
                   help="geometry modes: hole pixels over the full render, coloured by "
                        "cause (legend below the image)")
    p.set_defaults(func=run)


def camera_of(args, scene):
    """The camera named by ``--frame`` or ``--camera``, sized by ``--size``,
    within the image limit."""
    camera = _camera_of(args, scene)
    check_image_size(camera.size, "image size")
    return camera


def _camera_of(args, scene):
    from vizlf.geometry.camera import Camera

    if args.camera is not None:
        path = Path(args.camera)
        if not path.is_file():
            raise VizlfError(f"--camera {path}: camera file not found")
        note_input(path, "camera file")
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise VizlfError(f"--camera {path}: not a JSON camera file ({exc})") from None
        except RecursionError:
            raise VizlfError(f"--camera {path}: values nested too deeply to read") from None
        if not isinstance(data, dict):
            raise VizlfError(f"--camera {path}: expected a JSON object")
        with parsing(f"--camera {path}"):
            return Camera.from_dict(data, size=args.size, name=str(path))
    cams = scene.cameras()
    k = 0 if args.frame is None else args.frame
    if not 0 <= k < len(cams):
        raise VizlfError(f"--frame: expected 0 .. {len(cams) - 1}, got {k}")
    return cams[k] if args.size is None else cams[k].with_size(args.size)


def save_png(path, image: np.ndarray) -> None:
    """Write an (h, w, 3) uint8 image (PNG, or JPEG for ``.jpg``) atomically."""
    from vizlf._io import write_image
    write_image(path, image)


#: Colour of each hole cause in ``--holes-out`` (order of HOLE_CAUSES).
CAUSE_COLOURS = {"outside": (255, 0, 255), "resampling": (255, 210, 0),
                 "truncation": (255, 40, 40), "never_sampled": (0, 200, 255)}
assert tuple(CAUSE_COLOURS) == HOLE_CAUSES


def hole_map(full_image: np.ndarray, causes) -> np.ndarray:
    """Hole pixels over a dimmed full render, coloured by cause: pixel holes
    (the visible triangle is missing) in the cause's colour, cell holes that
    another cell draws correctly at half its brightness; a legend strip
    below gives each cause's share of the object pixels."""
    from PIL import Image, ImageDraw

    out = (0.45 * full_image.astype(np.float64)).astype(np.uint8)
    pct_cell, pct_pix = causes.percentages(), causes.percentages(pixel=True)
    for i, name in enumerate(HOLE_CAUSES):
        colour = np.array(CAUSE_COLOURS[name], dtype=np.float64)
        mask = causes.cause == i
        out[mask & ~causes.pixel_holes] = (0.5 * colour).astype(np.uint8)
        out[mask & causes.pixel_holes] = colour.astype(np.uint8)
    h, w = out.shape[:2]
    row = 14
    legend = Image.new("RGB", (w, row * (len(HOLE_CAUSES) + 1) + 4), (20, 20, 20))
    draw = ImageDraw.Draw(legend)
    draw.text((4, 2), "hole cause: pixel holes % / cell holes % of object pixels",
              fill=(230, 230, 230))
    for i, name in enumerate(HOLE_CAUSES):
        y = row * (i + 1) + 2
        draw.rectangle([4, y + 2, 14, y + 11], fill=CAUSE_COLOURS[name])
        draw.text((20, y), f"{name}: {pct_pix[name]:.3f} / {pct_cell[name]:.3f}",
                  fill=(230, 230, 230))
    return np.concatenate([out, np.asarray(legend)], axis=0)


def run(args) -> int:
    from vizlf._io import atomic_write_json

    from vizlf.session import Session

    scene = load_scene_args(args)
    camera = camera_of(args, scene)
    # Refused before the work: a name vizlf may not write, or an image type
    # it would mislabel.
    for name in (args.out, args.side_out, args.holes_out):
        if name is not None:
            image_format(name)
            check_output(name)
    if args.json:
        check_output(args.json)
    out = report_stream(args)
    job = RenderJob(args, Session(scene), camera)
    try:
        result = MODES[args.mode](job)
        if (args.side_out or args.holes_out) and result.marks is None:
            raise VizlfError(f"--side-out/--holes-out: only for geometry modes, "
                             f"not {args.mode}")
        save_png(args.out, result.image)
        print(f"wrote {args.out}", file=out)
        if args.side_out:
            save_png(args.side_out, job.renderer.side_view(camera))
            print(f"wrote {args.side_out}", file=out)
        if args.holes_out:
            job.renderer.set_triangles(None)
            full = job.renderer.render(camera)
            save_png(args.holes_out, hole_map(full, result.extra["causes"]))
            print(f"wrote {args.holes_out}", file=out)
    finally:
        job.close()
    from vizlf.geometry.coverage import check_scene

    coverage, message = check_scene(scene, job.caster, [camera], "this view")
    stats = {"mode": args.mode, "scene": scene.name, "camera": camera.to_dict(),
             **result.stats, "outside_pct": 100.0 * coverage.share_outside}
    print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                   for k, v in stats.items() if k != "camera"), file=out)
    if args.json:
        atomic_write_json(args.json, stats)
    if message:
        warn(message)
    return 0
