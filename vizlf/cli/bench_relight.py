"""``vizlf bench relight SCENE``: relighting error and speed against ray tracing.

For every frame of the scene's camera path (or ``--frames`` of them, evenly
spaced), every method, filter, light count and option set: render the view
from the light field, ray-trace the same view through Embree with the same
lights, materials and shading function, and compare.  Times are medians
over frames of per-frame medians over ``--repeats`` renders (after one
warm-up render per configuration), timed in rounds: per frame, each round
renders every configuration once and ray-traces every light set's
reference once, so the ratios compare renders of the same moment on a
shared machine; errors are means over frames, taken
over the whole ray-traced image (object pixels outside the light field's
projected overlap count as errors; ``uncovered_pct`` says how many).  The
reference time includes its own ray generation, as the light-field render's.
"""

from __future__ import annotations

import contextlib
import itertools
import statistics
import time

import numpy as np

from vizlf._io import atomic_write_json
from vizlf.errors import VizlfError
from vizlf.cli._common import (add_scene_argument, format_table, load_scene_args,
                               report_stream, size_arg)

STAGES = ("rays", "resample", "intersection", "normal", "shading", "geometry")
ERRORS = ("deltaE_mean", "deltaE_p95", "psnr", "normal_err_mean", "normal_err_p95",
          "point_err_mean", "point_err_p95", "deltaE_mean_band", "deltaE_mean_interior",
          "normal_err_mean_band", "normal_err_mean_interior", "point_err_mean_band",
          "point_err_mean_interior", "coverage_mismatch_frac", "coverage_outward",
          "coverage_inward", "uncovered_pct")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "relight", help="relighting methods: error and ms per frame vs ray tracing",
        description=__doc__.split("\n\n", 1)[1])
    add_scene_argument(p)
    p.add_argument("--methods", default=None, metavar="M1,M2",
                   help="methods (default: the scene's fields.lightfield.methods)")
    p.add_argument("--filters", default="none,uvst", metavar="F1,F2",
                   help="resampling filters (default %(default)s)")
    p.add_argument("--lights", default=None, metavar="N1,N2",
                   help="numbers of new lights (default: the scene's count); the scene's "
                        "lights are completed with generated ones")
    p.add_argument("--options", default="none", metavar="O1,O2",
                   help="option sets: 'none', 'thr=REL' (depth threshold, times the "
                        "scene diagonal), 'after' (interpolate after lighting), "
                        "'highlights', 'plane' / 'quadratic' / 'cloud' (A2.x normals from a "
                        "least-squares plane / the quadratic's derivative / fitted once per "
                        "field to the multi-view point cloud, timed apart), 'cubic' (the "
                        "depth reconstruction's st taps by Keys's cubic convolution; A0 "
                        "runs once per st kernel); combine with '+', e.g. "
                        "none,thr=0.02+after")
    p.add_argument("--reconstructions", default="thesis", metavar="R1,R2",
                   help="light-field reconstructions: thesis (quadrilinear), focal (focal "
                        "plane at the optimal depth), depth (per-pixel depth correction) "
                        "(default %(default)s)")
    p.add_argument("--size", type=size_arg, default=None, metavar="WxH",
                   help="image size (default: the camera path's)")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="use N evenly spaced frames of the camera path (default: all)")
    p.add_argument("--repeats", type=int, default=3, metavar="R",
                   help="timed renders per frame, light-field and reference alike; the "
                        "frame's time is their median (default %(default)s)")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="threads of the compiled kernels and of Embree (default: all "
                        "cores); 1 makes CPU time a clean measure of work on a busy "
                        "machine")
    p.add_argument("--json", default=None, metavar="FILE", help="write the rows as JSON")
    p.add_argument("--lf-field", default=None, metavar="PATH",
                   help="light field file (default: in the vizlf cache)")
    p.add_argument("--rebuild", action="store_true", help="rebuild the light field")
    p.set_defaults(func=run)


def _list(text, name, convert=str):
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise VizlfError(f"--{name}: expected a comma-separated list, got {text!r}")
    try:
        return [convert(t) for t in items]
    except ValueError:
        raise VizlfError(f"--{name}: cannot read {text!r}") from None


def parse_options(text: str, scene_size: float):
    """``'-'``, ``'thr=0.02+after'``... -> (label, RelightOptions)."""
    from vizlf.relighting import RelightOptions
    from vizlf.vocabulary import NORMAL_FITS

    out = []
    for item in _list(text, "options"):
        thr, after, hl, fit, kernel = None, False, False, "diagonal", "bilinear"
        for part in item.split("+"):
            if part in ("-", "none"):
                continue
            if part.startswith("thr="):
                try:
                    thr = float(part[4:]) * scene_size
                except ValueError:
                    raise VizlfError(f"--options: bad threshold in {item!r}") from None
                if not thr > 0:
                    raise VizlfError(f"--options: threshold must be positive in {item!r}")
            elif part == "after":
                after = True
            elif part == "highlights":
                hl = True
            elif part in NORMAL_FITS[1:]:
                fit = part
            elif part == "cubic":
                kernel = part
            else:
                raise VizlfError(f"--options: unknown option {part!r} (expected -, thr=REL, "
                                 f"after, highlights, {', '.join(NORMAL_FITS[1:])}, cubic)")
        out.append((item, RelightOptions(thr, after, hl, normal_fit=fit, st_kernel=kernel)))
    return out


def run(args) -> int:
    import os

    # OpenMP workers that spin after a parallel region would bill their
    # waiting to whatever is measured next (the reference after a render);
    # must be set before the first compiled parallel call.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    from vizlf.cli._relight import lights_for, load_lightfield
    from vizlf.lightfield import scene_size
    from vizlf.cli._relight import with_focal_depth
    from vizlf.session import Session
    from vizlf.vocabulary import FILTERS, METHODS, RECONSTRUCTIONS, check_choices
    from vizlf.evaluation.frames import relight_frame, relight_reference
    from vizlf.relighting import Illumination, reference_lights, relight

    scene = load_scene_args(args)
    methods = _list(args.methods, "methods") if args.methods else \
        list(scene.fields.get("lightfield", {}).get("methods", ["A0"]))
    check_choices("--methods", methods, METHODS)
    filters = check_choices("--filters", _list(args.filters, "filters"), FILTERS)
    recons = check_choices("--reconstructions", _list(args.reconstructions,
                                                      "reconstructions"), RECONSTRUCTIONS)
    counts = _list(args.lights, "lights", int) if args.lights else [len(scene.new_lights())]
    if any(n < 0 for n in counts):
        raise VizlfError("--lights: expected non-negative integers")
    size = scene_size(scene)
    option_sets = parse_options(args.options, size)
    cams = scene.cameras()
    if args.repeats < 1:
        raise VizlfError("--repeats: expected a positive integer")
    if args.frames is not None:
        if args.frames < 1:
            raise VizlfError("--frames: expected a positive integer")
        pick = np.unique(np.linspace(0, len(cams) - 1, min(args.frames, len(cams)))
                         .round().astype(int))
        cams = [cams[i] for i in pick]
    if args.size is not None:
        cams = [c.with_size(args.size) for c in cams]

    machine = _machine()
    field_methods = sorted(set(methods) | set(scene.fields.get("lightfield", {})
                                              .get("methods", [])))
    t0 = time.perf_counter()
    session = Session(scene, threads=args.threads)
    lf, plan, report, built = load_lightfield(
        session, field_methods, path=args.lf_field, rebuild=args.rebuild,
        reconstruction="depth" if "depth" in recons else None)
    load_s = time.perf_counter() - t0
    illum = Illumination.from_scene(scene)
    if args.threads is not None:
        import numba
        if not 1 <= args.threads <= numba.config.NUMBA_NUM_THREADS:
            raise VizlfError(f"--threads: expected 1 .. {numba.config.NUMBA_NUM_THREADS}, "
                             f"got {args.threads}")
        numba.set_num_threads(args.threads)
    caster = session.caster
    refs = {}  # (frame, lights): the reference, shared by the methods that use it
    precomputed = {}  # per-field work (normals fitted once per field): seconds

    import dataclasses

    configs = []
    warm = set()  # light sets whose reference has run once
    for method, filt, recon in itertools.product(methods, filters, recons):
        for n in ([0] if method == "A0" else counts):
            lights = lights_for(scene, n) if method != "A0" else []
            for label, opts in (_a0_sets(option_sets) if method == "A0" else option_sets):
                opts = with_focal_depth(scene, lf, dataclasses.replace(
                    opts, reconstruction=recon))
                L, H = reference_lights(method, illum, lights, opts)
                key = (tuple(id(x) for x in L), tuple(id(x) for x in H))
                pre = _precompute(method, lf, opts, precomputed)
                # Warm-up: compiled kernels, field caches, Embree, page faults.
                relight(method, lf, cams[0], lights, illum, filter=filt, options=opts,
                        staged=True)
                if key not in warm:
                    warm.add(key)
                    relight_reference(caster, cams[0], method, illum, lights, opts)
                configs.append((method, filt, recon, n, label, opts, lights, key, pre))
    # Errors and the stage profile: one render per configuration and frame.
    per = [[] for _ in configs]
    for k, cam in enumerate(cams):
        for c, (method, filt, recon, n, label, opts, lights, key, pre) in enumerate(configs):
            if (k, key) not in refs:
                refs[k, key] = relight_reference(caster, cam, method, illum, lights, opts)
            fr = relight_frame(lf, cam, method, lights, illum, caster=caster,
                               scene_size=size, filter=filt, options=opts,
                               reference=refs[k, key])
            # The stage profile comes from the staged path (same result,
            # each stage over all rays before the next).
            prof = fr.result.timings if method == "A0" else relight(
                method, lf, cam, lights, illum, filter=filt, options=opts,
                staged=True).timings
            per[c].append(({**prof, "geometry": fr.result.timings.get("geometry", 0.0)},
                           fr.errors))
    # Times: per frame, rounds of one render of every configuration and one
    # reference render of every light set, so that every ratio compares
    # renders of the same moment on a machine others share.
    for k, cam in enumerate(cams):
        times = [[] for _ in configs]
        ref_times = {}
        for _ in range(args.repeats):
            timed = set()
            for c, (method, filt, recon, n, label, opts, lights, key, pre) in \
                    enumerate(configs):
                if key not in timed:
                    timed.add(key)
                    ref_times.setdefault(key, []).append(_time_once(
                        lambda: relight_reference(caster, cam, method, illum, lights, opts)))
                times[c].append(_time_once(
                    lambda: relight(method, lf, cam, lights, illum, filter=filt,
                                    options=opts)))
        for c, (method, filt, recon, n, label, opts, lights, key, pre) in enumerate(configs):
            prof, errors = per[c][k]
            wall, cpu = _medians(times[c])
            ref_wall, ref_cpu = _medians(ref_times[key])
            per[c][k] = ({**prof, "total": wall, "cpu": 1e3 * cpu,
                          "cpu_reference": 1e3 * ref_cpu}, 1e3 * ref_wall, errors)
    rows = [{**_row(*cfg[:5], per[c]), "precompute_s": cfg[8]}
            for c, cfg in enumerate(configs)]
    with contextlib.redirect_stdout(report_stream(args)):  # --json -: stdout is the JSON
        _print(scene, lf, plan, report, built, load_s, cams, rows)
        for what, s in precomputed.items():
            print(f"per-field precomputation (not in the per-frame times): {what} {s:.2f} s")
    if args.json:
        atomic_write_json(args.json, {
            "scene": scene.name, "frames": len(cams), "size": list(cams[0].size),
            "threads": args.threads, "repeats": args.repeats,
            "machine": machine | {"load_after": list(os.getloadavg()),
                                  "seconds": time.perf_counter() - t0},
            "field": {"channels": list(plan.channels), "shape": list(plan.shape),
                      "raw_mb": report.raw_bytes / 1e6, "stored_mb": report.stored_bytes / 1e6,
                      "ratio": report.ratio, "built": built,
                      "build_s": lf.build_seconds if built else None},
            "rows": rows})
    return 0


def _time_once(render) -> tuple[float, float]:
    """One ``render()``: its own wall time and the process CPU time around
    it (seconds, :func:`vizlf.evaluation.frames.timed`)."""
    from vizlf.evaluation.frames import timed

    t = timed(render, 1).timings
    return t["total"], t["cpu"]


def _medians(times) -> tuple[float, float]:
    return (statistics.median(w for w, _ in times), statistics.median(u for _, u in times))


def _a0_sets(option_sets):
    """The option sets A0 runs: the first of each st kernel (A0 reads no
    other option)."""
    seen = {}
    for label, opts in option_sets:
        seen.setdefault(opts.st_kernel, (label, opts))
    return list(seen.values())


def _precompute(method, lf, opts, done: dict) -> float | None:
    """Seconds of the per-field work the method's frames reuse (A2.x
    normals fitted once per field), measured on its first use; None when
    the method has none."""
    from vizlf.lightfield.surface import PIXEL_FITS, sample_normals_approx

    if not method.startswith("A2") or opts.normal_fit in PIXEL_FITS:
        return None
    what = f"{opts.normal_fit} normals"
    if what not in done:
        t0 = time.perf_counter()
        sample_normals_approx(lf, opts.depth_threshold, opts.normal_fit)
        done[what] = time.perf_counter() - t0
    return done[what]


def _machine() -> dict:
    """What the timings were measured on: cores, CPU model and the load
    average (1, 5, 15 min) when the bench started (``run`` adds it at the
    end and the bench's duration), so a results page can say how busy the
    machine was."""
    import os
    import platform

    model = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        with open("/proc/cpuinfo") as f:
            model = next((line.split(":", 1)[1].strip() for line in f
                          if line.startswith("model name")), model)
    return {"cores": os.cpu_count(), "cpu": model, "platform": platform.platform(),
            "load_before": list(os.getloadavg())}


def _row(method, filt, recon, n, label, per) -> dict:
    med = statistics.median
    row = {"method": method, "filter": filt, "reconstruction": recon, "lights": n,
           "options": label}
    row["clamped_pixels"] = int(np.mean([e["clamped_pixels"] for _, _, e in per]))
    for name in ERRORS:
        vals = [e[name] for _, _, e in per if e.get(name) is not None]
        row[name] = float(np.mean(vals)) if vals else None
    # A band's part of the mean is averaged like the mean itself (over the
    # frames that have one), so the parts still add up to deltaE_mean.
    for key in ("deltaE_by_distance", "deltaE_part_by_distance"):
        row[key] = {}
        for band in per[0][2][key]:
            vals = [e[key][band] for _, _, e in per if e[key][band] is not None]
            row[key][band] = float(np.mean(vals)) if vals else None
    row["ms_total"] = med(1e3 * t["total"] for t, _, _ in per)
    row["ms_reference"] = med(ms for _, ms, _ in per)
    for s in STAGES:
        row[f"ms_{s}"] = med(1e3 * t.get(s, 0.0) for t, _, _ in per)
    row["speedup"] = row["ms_reference"] / max(row["ms_total"], 1e-9)
    # CPU time of the process (all threads): the work done, less sensitive
    # than wall time to other processes sharing the cores.
    row["cpu_ms_total"] = med(t["cpu"] for t, _, _ in per)
    row["cpu_ms_reference"] = med(t["cpu_reference"] for t, _, _ in per)
    row["frames"] = len(per)
    return row


def _print(scene, lf, plan, report, built, load_s, cams, rows) -> None:
    w, h = cams[0].size
    what = f"built in {lf.build_seconds:.1f} s" if built else f"reused ({load_s:.2f} s)"
    print(f"scene {scene.name}: light field {'x'.join(map(str, plan.shape))}, channels "
          f"{', '.join(plan.channels)}; {what}; {report.raw_bytes / 1e6:.3f} MB raw -> "
          f"{report.stored_bytes / 1e6:.3f} MB stored ({report.ratio:.1f}:1)")
    print(f"{len(cams)} frames at {w}x{h}; times are medians over frames, errors means; "
          f"cpu = process CPU ms (all threads)")
    def point_err(r):
        return None if r["point_err_mean"] is None else 100 * r["point_err_mean"]

    def stages(r):
        return "/".join(f"{r[f'ms_{s}']:.1f}" for s in STAGES[:-1]) + \
            f" | {r['ms_geometry']:.1f}"

    def key(k, scale=None):
        return lambda r: r[k] if r[k] is None or scale is None else scale * r[k]

    print(format_table([
        ("method", key("method"), ""), ("filter", key("filter"), ""),
        ("recon", key("reconstruction"), ""), ("L", key("lights"), "d"),
        ("options", key("options"), ""), ("dE", key("deltaE_mean"), ".2f"),
        ("dE95", key("deltaE_p95"), ".2f"), ("PSNR", key("psnr"), ".2f"),
        ("nErr", key("normal_err_mean"), ".2f"), ("nErr95", key("normal_err_p95"), ".2f"),
        ("ptErr%", point_err, ".3f"), ("cov%", key("coverage_mismatch_frac", 100.0), ".2f"),
        ("out/in", lambda r: None if r["coverage_outward"] is None else
         f"{r['coverage_outward']:.0f}/{r['coverage_inward']:.0f}", ""),
        ("unc%", key("uncovered_pct"), ".1f"),
        ("ms", key("ms_total"), ".1f"), ("ref ms", key("ms_reference"), ".1f"),
        ("x ref", key("speedup"), ".2f"), ("cpu", key("cpu_ms_total"), ".1f"),
        ("refcpu", key("cpu_ms_reference"), ".1f"),
        ("staged rays/resample/isect/normal/shade | fused pass ms", stages, "")], rows))
