"""Shared pieces of the light-field commands (``plan``, ``render --mode
lightfield|relight``, ``bench relight``): field loading with a progress bar,
light sets, relighting options."""

from __future__ import annotations

import numpy as np

from vizlf.cli._common import RenderOutput, positive_float, positive_int, warn
from vizlf.vocabulary import (CHANNEL_IMAGES, METHODS, NORMAL_FITS, RECONSTRUCTIONS, ST_KERNELS,
                              check_choice)


def add_relight_options(p, *, method_default="A1.2") -> None:
    # Checked by the command, not by argparse choices: a bad name is then one
    # error line, not argparse's usage block.
    p.add_argument("--method", default=method_default, metavar="M",
                   help=f"relight: {', '.join(METHODS)} (default %(default)s)")
    p.add_argument("--channel", default="radiance", metavar="C",
                   help=f"lightfield/relight: {', '.join(CHANNEL_IMAGES)} "
                        f"(default %(default)s)")
    p.add_argument("--n-lights", type=int, default=None, metavar="N",
                   help="relight: number of new lights (the scene's, completed with "
                        "generated ones; default: the scene's)")
    p.add_argument("--depth-threshold", type=float, default=None, metavar="REL",
                   help="relight: reject neighbours whose depth differs by more than REL "
                        "times the scene diagonal")
    p.add_argument("--after-lighting", action="store_true",
                   help="relight: interpolate colours after lighting")
    p.add_argument("--highlights-only", action="store_true",
                   help="relight: no diffuse term for the new lights")
    p.add_argument("--reconstruction", default=None, choices=RECONSTRUCTIONS,
                   help="lightfield/relight: which samples a ray reads: the thesis's "
                        "quadrilinear filter, a focal plane at the optimal depth, or "
                        "per-pixel depth correction (default: the scene's, else thesis)")
    p.add_argument("--normal-fit", default=None, choices=NORMAL_FITS,
                   help="relight A2.x: normals from the diagonals' cross product, a "
                        "least-squares plane, the quadratic's derivative, or fitted once "
                        "per field to the multi-view point cloud (default: the scene's, "
                        "else diagonal)")
    p.add_argument("--st-kernel", default=None, choices=ST_KERNELS,
                   help="lightfield/relight, depth reconstruction: each uv neighbour's st "
                        "taps, bilinear or Keys's cubic convolution (default: the scene's, "
                        "else bilinear)")
    p.add_argument("--lf-field", default=None, metavar="PATH",
                   help="light field file (default: in the vizlf cache)")
    p.add_argument("--rebuild", action="store_true", help="rebuild the light field")


def load_lightfield(session, methods=None, *, path=None, rebuild=False, builder=None,
                    reconstruction=None):
    """The session's light field for ``methods`` (the scene's own by
    default), built with a progress bar when needed (by ``builder``, see
    :func:`vizlf.lightfield.load_or_build_lightfield`); with the depth channel
    for the ``depth`` reconstruction."""
    from vizlf.cli._common import progress

    from vizlf.lightfield import plan_from_scene

    plan = plan_from_scene(session.scene, methods, reconstruction=reconstruction)
    with progress(f"{session.scene.name}: light field", "samples") as cb:
        lf, report, built = session.lightfield(plan=plan, path=path, rebuild=rebuild,
                                               progress=cb, builder=builder)
    return lf, plan, report, built


def lights_for(scene, n=None):
    """The scene's new lights, or ``n`` of them completed with generated ones."""
    from vizlf.lightfield import scene_bounds
    from vizlf.relighting import extra_lights

    new = scene.new_lights()
    n = positive_int("--n-lights", n)
    if n is None:
        return new
    lo, hi = scene_bounds(scene)
    toward = scene.parameterizations[0].uv.normal
    return extra_lights(new, n, 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo)),
                        toward)


def options_of(args, scene):
    from vizlf.lightfield.plan import (depth_threshold_of, scene_normal_fit, scene_reconstruction,
                                       scene_st_kernel)
    from vizlf.relighting import RelightOptions

    rel = positive_float("--depth-threshold", args.depth_threshold)
    return RelightOptions(depth_threshold_of(scene, rel), bool(args.after_lighting), bool(args.highlights_only),
                          args.reconstruction or scene_reconstruction(scene),
                          normal_fit=args.normal_fit or scene_normal_fit(scene),
                          st_kernel=args.st_kernel or scene_st_kernel(scene))


def with_focal_depth(scene, lf, options):
    """``options`` with the focal depth of the scene's bounding box when the
    reconstruction needs one and the field has no depth channel to take it
    from (:func:`vizlf.lightfield.plan.scene_focal_depth`)."""
    import dataclasses

    from vizlf.lightfield.plan import scene_focal_depth

    return dataclasses.replace(options, focal_depth=scene_focal_depth(
        scene, lf, options.reconstruction, options.focal_depth))


def render_lightfield(job):
    """``render --mode lightfield``: a stored channel, no relighting."""
    return _render(job, relight=False)


def render_relight(job):
    """``render --mode relight``: a relit view and its errors against the
    ray-traced reference."""
    return _render(job, relight=True)


def _render(job, *, relight: bool):
    import time

    from vizlf.lightfield import display_image, scene_bounds, scene_size, view_of
    from vizlf.lightfield.plan import scene_recon
    from vizlf.evaluation.frames import relight_frame
    from vizlf.relighting import Illumination, channel_image

    args, scene, camera = job.args, job.scene, job.camera
    check_choice("--channel", args.channel, CHANNEL_IMAGES)
    method = check_choice("--method", args.method, METHODS) if relight else "A0"
    filt = args.filter or "none"
    methods = None if not relight else sorted({method, *plan_methods(scene)})
    # bad options are refused before the light field is built
    opts = options_of(args, scene)
    if relight:
        lights = lights_for(scene, args.n_lights)
    lf, plan, report, built = load_lightfield(job.session, methods, path=args.lf_field,
                                              rebuild=args.rebuild,
                                              reconstruction=opts.reconstruction)
    opts = with_focal_depth(scene, lf, opts)
    bounds = scene_bounds(scene)
    stats = {"method": method, "filter": filt, "channel": args.channel,
             "reconstruction": opts.reconstruction, "st_kernel": opts.st_kernel,
             "field_built": built, "field_mb": report.stored_bytes / 1e6,
             "field_ratio": report.ratio}
    recon = scene_recon(scene, lf, opts.reconstruction, opts.focal_depth, opts.st_kernel)
    view = view_of(lf.twoplane, camera, recon)
    if not relight:
        t0 = time.perf_counter()
        img = channel_image(lf, view, args.channel, filt, bounds, recon)
        stats["ms_total"] = 1e3 * (time.perf_counter() - t0)
        return RenderOutput(img, stats)
    fr = relight_frame(lf, camera, method, lights, Illumination.from_scene(scene),
                       caster=job.caster, scene_size=scene_size(scene), filter=filt,
                       options=opts, warm_up=True)
    res = fr.result
    stats.update(fr.summary())
    stats["lights"] = len(lights)
    if fr.errors["psnr"] is None:
        warn("no object pixel in this view (an object too small to cover a pixel, or out "
             "of view): the error metrics are undefined")
    ch = args.channel
    m = res.mask.reshape(-1)[view.sel]
    if ch == "radiance":
        values = res.image.reshape(-1, 3)[view.sel]
        img = display_image("radiance", values, np.ones(len(values), bool), view, lf.background)
    elif ch.startswith(("normal_", "point_")):
        src = res.normal if ch.startswith("normal_") else res.point
        img = display_image(ch, src.reshape(-1, 3)[view.sel], m, view, lf.background, bounds)
    else:
        img = channel_image(lf, view, ch, filt, bounds, recon)
    return RenderOutput(img, stats)


def plan_methods(scene):
    lf = scene.fields.get("lightfield") or {}
    return list(lf.get("methods", ["A0"]))


def build_command(session, args, builder=None) -> int:
    """``vizlf build --field lightfield``: build (or reuse) the scene's light
    field and report its plan, build time, rays/s and storage."""
    scene = session.scene
    lf, plan, report, built = load_lightfield(session, path=args.out, rebuild=args.rebuild,
                                              builder=builder)
    print(f"{scene.name}: light field {'x'.join(map(str, plan.shape))} for "
          f"{', '.join(plan.methods)}; channels {', '.join(plan.channels)}; "
          f"{plan.lines_per_sample} lines per sample")
    if built:
        rate = plan.n_rays / max(lf.build_seconds, 1e-9)
        print(f"built in {lf.build_seconds:.2f} s: {plan.n_rays:,} rays, "
              f"{rate / 1e6:.2f} M rays/s")
    else:
        print("reused the stored field (scene and plan unchanged; --rebuild to rebuild)")
    print(f"on disk: {report.stored_bytes / 1e6:.3f} MB, compression {report.ratio:.1f}:1 "
          f"({report.raw_bytes / 1e6:.3f} MB raw; the thesis's 15x15x30x30 sphere: 2.025 MB)")
    print(report.summary())
    return 0
