"""``vizlf bench visibility``: the visibility field against brute force,
visibility tracing and the exact item buffer (thesis §3.5, Tables 3.1/3.2).

Every method runs on the same frames, with the same renderer and window.
Counts (cells, triangles, missed cells, hole pixels) are means over frames,
as the thesis averages; times are medians over frames.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vizlf.errors import VizlfError
from vizlf.cli._common import (add_scene_argument, load_scene_args, progress, report_stream,
                               size_arg)


def _int_list(text: str) -> list[int]:
    try:
        out = [int(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        out = []
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers separated by commas, "
                                         f"got {text!r}")
    return out


def _filter_list(text: str) -> list[str]:
    from vizlf.vocabulary import FILTERS
    out = [x.strip() for x in str(text).split(",") if x.strip()]
    bad = [x for x in out if x not in FILTERS]
    if not out or bad:
        raise argparse.ArgumentTypeError(f"expected filters among {', '.join(FILTERS)}, "
                                         f"got {text!r}")
    return out


def _variant_list(text: str) -> list[str]:
    from vizlf.vocabulary import VARIANTS
    out = [x.strip() for x in str(text).split(",") if x.strip()]
    if not out or any(x not in VARIANTS for x in out) or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"expected distinct variants among "
                                         f"{', '.join(VARIANTS)}, got {text!r}")
    return out


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "visibility", help="visibility field vs brute force, tracing and the exact answer",
        description="Run the scene's camera path (only views where the st rectangle "
                    "projects inside the uv rectangle, unless --all-frames) and measure "
                    "every filter x nmax against brute force, visibility tracing and "
                    "the exact item buffer.  Prints a table shaped like the thesis's "
                    "Table 3.1 and writes JSON.")
    add_scene_argument(p)
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="use N frames spread evenly over the qualifying ones (default all)")
    p.add_argument("--filters", type=_filter_list, default=None, metavar="F,..",
                   help="filters (default: the scene's), among none,uv,st,uvst")
    p.add_argument("--ratio", type=int, default=None, metavar="R",
                   help="resampling ratio 1:R (default: the scene's)")
    p.add_argument("--nmax", type=_int_list, default=None, metavar="N,..",
                   help="cells per sample to use, e.g. 1,5 (default: the scene's)")
    p.add_argument("--temporal", type=int, default=1, metavar="N",
                   help="keep the marks of the last N frames (default 1)")
    p.add_argument("--trace-ratios", type=_int_list, default=None, metavar="R,..",
                   help="ratios of the visibility-tracing baseline (default: --ratio)")
    p.add_argument("--repeats", type=int, default=1, metavar="K",
                   help="time every stage K times per frame, keep the median (default 1)")
    p.add_argument("--size", type=size_arg, default=None, metavar="WxH",
                   help="image size (default: the camera path's)")
    p.add_argument("--all-frames", action="store_true",
                   help="keep the frames where st is not inside uv, report their coverage")
    p.add_argument("--variants", type=_variant_list, default=None, metavar="V,..",
                   help="field variants to compare on the same frames, among thesis,complete "
                        "(default: the scene's).  thesis: the scene's parameterizations, "
                        "nmax cells per sample; complete: complete cell sets with adaptive "
                        "sampling, slabs fitted to the camera path and the Embree fallback "
                        "for rays no slab covers")
    p.add_argument("--fit-samples", type=_int_list, default=None, metavar="ST,UV",
                   help="complete variant: samples along the longer side of each fitted st "
                        "and uv rectangle (default: the scene's first parameterization's "
                        "largest st and uv resolutions)")
    p.add_argument("--profile-build", type=int, default=None, metavar="N",
                   help="also time each stage of the thesis build on N samples of the "
                        "scene's slab (lines, the Embree wrapper, cells, ranking) against "
                        "bare embreex casting the same lines, medians of --repeats")
    p.add_argument("--explain", action="store_true",
                   help="split the hole pixels by cause (outside every slab, truncation "
                        "by nmax, resampling ratio, never sampled) and print the split")
    p.add_argument("--field", default=None, metavar="PATH",
                   help="visibility field file (default: in the vizlf cache)")
    p.add_argument("--rebuild", action="store_true", help="rebuild the field")
    p.add_argument("--json", default=None, metavar="FILE", help="write the results here")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="plot cells and ms per frame over the camera path")
    p.set_defaults(func=run)


def select_frames(cameras, parameterizations, *, all_frames: bool, n: int | None):
    """Indices of the benchmark frames and, per path frame, whether it qualifies."""
    qualified = [any(p.st_inside_uv(c) for p in parameterizations) for c in cameras]
    pool = list(range(len(cameras))) if all_frames else \
        [i for i, q in enumerate(qualified) if q]
    if not pool:
        raise VizlfError(f"no frame of the camera path ({len(cameras)} frames) has the st "
                         f"rectangle inside the uv rectangle; use --all-frames")
    if n is not None:
        if n < 1:
            raise VizlfError(f"--frames: expected a positive number, got {n}")
        pick = np.unique(np.round(np.linspace(0, len(pool) - 1, min(n, len(pool)))))
        pool = [pool[int(i)] for i in pick]
    return pool, qualified


def run(args) -> int:
    from vizlf import visibility as V
    from vizlf._io import atomic_write_json
    from vizlf.session import Session

    scene = load_scene_args(args)
    cfg = V.scene_settings(scene)
    filters = args.filters or list(cfg["filters"])
    ratio = args.ratio or int(cfg["ratio"])
    nmaxes = args.nmax or [int(cfg["nmax"])]
    trace_ratios = args.trace_ratios or [ratio]
    if args.repeats < 1:
        raise VizlfError(f"--repeats: expected a positive number, got {args.repeats}")
    if args.profile_build is not None and args.profile_build < 1:
        raise VizlfError(f"--profile-build: expected a positive number, got "
                         f"{args.profile_build}")
    if args.fit_samples is not None and len(args.fit_samples) != 2:
        raise VizlfError(f"--fit-samples: expected two numbers ST,UV, got "
                         f"{','.join(map(str, args.fit_samples))}")
    if args.temporal < 1:
        raise VizlfError(f"--temporal: expected a positive number of frames, "
                         f"got {args.temporal}")
    cameras = scene.cameras()
    if args.size is not None:
        cameras = [c.with_size(args.size) for c in cameras]
    frames, qualified = select_frames(cameras, scene.parameterizations,
                                      all_frames=args.all_frames, n=args.frames)

    session = Session(scene)
    cells, caster = session.cells, session.caster
    variants = args.variants or [cfg["variant"]]
    sets = {}
    for variant in variants:
        sets[variant] = _variant_field(scene, caster, cells, variant, nmax=max(nmaxes),
                                       path=args.field if len(variants) == 1 else None,
                                       rebuild=args.rebuild, fit_samples=args.fit_samples)
    result = measure(scene, cells, caster,
                     sets["thesis"].fields if "thesis" in sets else None,
                     [cameras[i] for i in frames], filters=filters, ratio=ratio,
                     nmaxes=nmaxes, temporal=args.temporal, trace_ratios=trace_ratios,
                     repeats=args.repeats,
                     complete=sets["complete"].fields if "complete" in sets else None,
                     explain=args.explain, lines_per_sample={
                         v: sf.rays / max(sf.estimate.samples, 1) for v, sf in sets.items()})
    result["repeats"] = args.repeats
    result["frames"] = len(frames)
    result["frame_indices"] = frames
    result["path_frames"] = len(cameras)
    result["frames_qualified"] = int(sum(qualified))
    result["size"] = list(cameras[0].size)
    result["variants"] = variants
    result["fields"] = {v: _field_json(sf) for v, sf in sets.items()}
    # The first variant's field under the key the thesis rows always had.
    result["field"] = result["fields"][variants[0]]
    if args.profile_build is not None:
        result["build_profile"] = profile_build(scene, caster, cells, args.profile_build,
                                                args.repeats)
    out = report_stream(args)  # --json -: stdout is the JSON alone
    print(format_table(result), file=out)
    if "build_profile" in result:
        print(format_profile(result["build_profile"]), file=out)
    if args.explain:
        print(format_causes(result), file=out)
    if args.json:
        atomic_write_json(args.json, result)
        print(f"wrote {args.json}", file=out)
    if args.plot:
        plot(result, args.plot)
        print(f"wrote {args.plot}", file=out)
    return 0


def _variant_field(scene, caster, cells, variant, *, nmax, path, rebuild, fit_samples=None):
    """The field of one variant: the thesis's on the scene's own slabs, the
    complete one on slabs fitted to the scene's camera path, with as many
    samples along their longer sides as the scene's slab has."""
    from vizlf import visibility as V
    from vizlf.geometry.fitting import fit_parameterizations

    slabs = None
    if variant == "complete":
        own = scene.parameterizations[0]
        st_n, uv_n = fit_samples or (max(own.st.resolution), max(own.uv.resolution))
        slabs = fit_parameterizations(scene.bounds, scene.camera_path, samples=st_n,
                                      uv_samples=uv_n)
    with progress(f"building the {variant} visibility field", "samples") as cb:
        sf = V.scene_visibility(scene, caster, cells, nmax=nmax, variant=variant,
                                parameterizations=slabs, path=path, rebuild=rebuild,
                                progress=cb)
    how = (f"built in {sf.build_seconds:.1f} s ({sf.rays_per_second / 1e6:.2f} M rays/s, "
           f"{sf.rays / max(sf.estimate.samples, 1):.0f} lines/sample)"
           if sf.built else "reused")
    print(f"{variant} field {sf.path}: {how}, {sf.report.raw_bytes / 2**20:.1f} MiB raw, "
          f"{sf.report.stored_bytes / 2**20:.1f} MiB stored, compression "
          f"{sf.report.ratio:.1f}:1")
    return sf


def profile_build(scene, caster, cells, samples: int, repeats: int) -> dict:
    """Seconds per stage of the thesis build loop on ``samples`` samples, and
    bare embreex on the same float32 lines (what the wrapper adds to it)."""
    from vizlf.geometry.raycast import _unit_rows
    from vizlf.visibility.build import top_cells

    cfg_sub = [int(k) for k in scene.fields.get("visibility", {}).get("supersampling", (3, 3))]
    p = scene.parameterizations[0]
    idx = p.sample_index_grid()[:samples]
    k = cfg_sub[0] ** 2 * cfg_sub[1] ** 2

    def timed(fn):
        ts, out = [], None
        for _ in range(max(repeats, 1)):
            t0 = time.perf_counter()
            out = fn()
            ts.append(time.perf_counter() - t0)
        return float(np.median(ts)), out

    t_lines, (o, d) = timed(lambda: p.sample_lines(idx, *cfg_sub))
    caster.cast(o[:8], d[:8])  # compiled kernels outside the timing
    t_cast, hits = timed(lambda: caster.cast(o, d))
    du, _ = _unit_rows(d)
    o32 = np.ascontiguousarray((o - caster.centre) / caster.scale, dtype=np.float32)
    d32 = np.ascontiguousarray(du, dtype=np.float32)
    t_bare, _ = timed(lambda: caster.run_raw(o32, d32))
    t_cells, hit_cells = timed(lambda: cells.cell_of_hits(hits.object_id, hits.tri_id,
                                                          hits.point))
    t_rank, _ = timed(lambda: top_cells(np.asarray(hit_cells).reshape(-1, k), 5))
    total = t_lines + t_cast + t_cells + t_rank
    return {"samples": len(idx), "lines": len(o), "seconds": {
        "lines": t_lines, "cast (wrapper)": t_cast, "cells of hits": t_cells,
        "ranking": t_rank, "build total": total, "bare embreex": t_bare},
        "overhead": total / max(t_bare, 1e-12), "cast_overhead": t_cast / max(t_bare, 1e-12)}


def format_profile(prof: dict) -> str:
    bare = prof["seconds"]["bare embreex"]
    lines = [f"build profile: {prof['samples']:,} samples, {prof['lines']:,} lines; build "
             f"{prof['overhead']:.2f}x bare embreex (its cast alone "
             f"{prof['cast_overhead']:.2f}x)"]
    for stage, sec in prof["seconds"].items():
        lines.append(f"  {stage:>16}: {1e3 * sec:8.1f} ms  {sec / max(bare, 1e-12):5.2f}x bare  "
                     f"{prof['lines'] / max(sec, 1e-12) / 1e6:6.2f} M lines/s")
    return "\n".join(lines)


def _field_json(sf) -> dict:
    out = {"path": str(sf.path), "variant": sf.variant, "built": sf.built,
           "build_seconds": sf.build_seconds, "rays": sf.rays,
           "rays_per_second": sf.rays_per_second, "raw_bytes": sf.report.raw_bytes,
           "stored_bytes": sf.report.stored_bytes, "compression_ratio": sf.report.ratio,
           "samples": sf.estimate.samples,
           "lines_per_sample": sf.rays / max(sf.estimate.samples, 1),
           "parameterizations": [{"name": f.parameterization.name,
                                  "shape": list(f.parameterization.shape)}
                                 for f in sf.fields]}
    if sf.variant == "complete":
        entries = sum(len(f.ids) for f in sf.fields)
        # What the thesis's fixed array would take for the same sets.
        out["entries"] = entries
        out["fixed_layout_bytes"] = sum(f.parameterization.n_samples * f.nmax * 6
                                        for f in sf.fields)
        out["nmax_largest_set"] = max(f.nmax for f in sf.fields)
    if sf.stats is not None:
        out["new_cells_per_round"] = list(sf.stats.new_cells_per_round)
        out["lines_max"] = sf.stats.lines_histogram_max
    return out


def measure(scene, cells, caster, fields, cameras, *, filters, ratio, nmaxes, temporal,
            trace_ratios, repeats: int = 1, complete=None, explain: bool = False,
            lines_per_sample: dict | None = None) -> dict:
    """Run every method on every camera; returns the JSON-able results.

    ``fields`` are the thesis rows' fields (None for none), ``complete`` the
    complete variant's (looked up with the Embree fallback, uncapped).  Each
    frame's stage times are medians over ``repeats`` runs.  ``explain``
    splits every row's hole pixels by cause (:mod:`vizlf.visibility.holes`).
    """
    from vizlf import visibility as V
    from vizlf.evaluation.frames import visibility_errors
    from vizlf.geometry.fitting import covering_slab
    from vizlf.viz.culling import CulledRenderer

    n_cells, nonempty = cells.n_cells, cells.n_nonempty
    size = cameras[0].size
    lines = lines_per_sample or {}
    variants = {v: f for v, f in (("thesis", fields), ("complete", complete)) if f is not None}
    with CulledRenderer.of_scene(scene, cells, size) as renderer:
        # Warm-up: shader compilation, the compiled lookup, Embree's first call.
        renderer.frame(cameras[0])
        renderer.frame(cameras[0], cells.nonempty_mask)
        for f in variants.values():
            V.mark_field(f, cameras[0], n_cells, ratio=ratio, filter="uvst")
        V.trace_marks(caster, cells, cameras[0], ratio=max(trace_ratios))

        def field_method(f, filt, nmax, fallback=None):
            return lambda cam: V.mark_field(f, cam, n_cells, ratio=ratio, filter=filt,
                                            nmax=nmax, fallback=fallback)

        def trace_method(r):
            return lambda cam: V.trace_marks(caster, cells, cam, ratio=r)

        brute = _Row("brute", None, None, None, None)
        methods = []
        if fields is not None:
            methods += [(_Row("field", f, ratio, k, temporal, "thesis", lines.get("thesis")),
                         field_method(fields, f, k)) for k in nmaxes for f in filters]
        if complete is not None:
            methods += [(_Row("field", f, ratio, None, temporal, "complete",
                              lines.get("complete")),
                         field_method(complete, f, None, (caster, cells))) for f in filters]
        methods += [(_Row("trace", None, r, None, temporal), trace_method(r))
                    for r in trace_ratios]
        rings = [V.MarkRing(n_cells, temporal) for _ in methods]
        coverage = []
        # Frame by frame, every method in turn: load changes on a shared
        # machine then hit all methods alike.
        with progress("frames", "frames") as cb:
            for i, cam in enumerate(cameras):
                ib = V.item_buffer(caster, cells, cam)
                first = next(iter(variants.values()), None)
                if first is not None:
                    fm = V.mark_field(first, cam, n_cells, ratio=ratio)
                    coverage.append(fm.covered / fm.rays)
                outside = {v: _outside_pct(ib, cam, [x.parameterization for x in f],
                                           covering_slab)
                           for v, f in variants.items()}
                brute.add(cells.nonempty_mask, _frame(renderer, cam, None, repeats), 0.0,
                          visibility_errors(cells, ib, cells.nonempty_mask))
                for (row, lookup), ring in zip(methods, rings):
                    times = []
                    for _ in range(repeats):
                        t0 = time.perf_counter()
                        frame_marks = lookup(cam)
                        times.append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    marks = ring.push(frame_marks.marks)
                    ms_lookup = 1e3 * (float(np.median(times)) + time.perf_counter() - t0)
                    err = visibility_errors(cells, ib, marks)
                    err["outside_pct"] = outside.get(row.variant, 0.0)
                    err["fallback_pct"] = 100.0 * frame_marks.fallback / frame_marks.rays \
                        if row.method == "field" else 0.0
                    err["ms_fallback"] = 1e3 * frame_marks.fallback_seconds \
                        if row.method == "field" else 0.0
                    if explain:
                        err["causes"] = _causes(row, variants, ib, cam, cells, marks,
                                                caster)
                    row.add(marks, _frame(renderer, cam, marks, repeats), ms_lookup, err)
                cb(i + 1, len(cameras))
    brute_ms = float(np.median(brute.ms_total))
    rows = [brute.summary(nonempty, brute_ms)]
    rows += [row.summary(nonempty, brute_ms) for row, _ in methods]
    shown = fields if fields is not None else complete
    return {"scene": scene.name, "triangles": int(scene.n_triangles),
            "cells_total": int(n_cells), "cells_nonempty": int(nonempty),
            "parameterizations": [list(f.parameterization.shape) for f in shown],
            "coverage": [float(c) for c in coverage], "rows": rows}


def _outside_pct(ib, camera, parameterizations, covering_slab) -> float:
    """Object pixels whose own ray crosses no parameterization, in %."""
    rr, cc = np.nonzero(ib.object_id >= 0)
    if len(rr) == 0:
        return 0.0
    o, d = camera.pixel_rays(rr + 0.5, cc + 0.5)
    return 100.0 * float(np.mean(covering_slab(parameterizations, o, d) < 0))


def _causes(row, variants, ib, camera, cells, marks, caster) -> dict:
    """Cell and pixel holes of one row's frame by cause, in % of object
    pixels.  Tracing holes all come from its 1:ratio rays: resampling."""
    from vizlf.visibility.holes import HoleCauses, explain, pixel_holes
    from vizlf.vocabulary import HOLE_CAUSES

    if row.method == "field":
        hc = explain(variants[row.variant], ib, camera, cells, marks, filter=row.filter,
                     nmax=row.nmax, caster=caster)
    elif row.method == "trace":
        holes = (ib.cell >= 0) & ~marks[np.maximum(ib.cell, 0)]
        cause = np.where(holes, HOLE_CAUSES.index("resampling"), -1).astype(np.int8)
        hc = HoleCauses(cause, pixel_holes(ib, cells, marks)[0], ib.object_pixels)
    else:
        return {}
    return {"cells": hc.percentages(), "pixels": hc.percentages(pixel=True)}


def _frame(renderer, camera, marks, repeats: int):
    """Render ``repeats`` times; the per-stage medians, the last image."""
    runs = [renderer.frame(camera, marks) for _ in range(repeats)]
    return type(runs[-1])(runs[-1].image, runs[-1].triangles,
                          float(np.median([r.ms_list for r in runs])),
                          float(np.median([r.ms_render for r in runs])))


class _Row:
    """Per-frame measurements of one method."""

    def __init__(self, method, filt, ratio, nmax, temporal, variant=None,
                 lines_per_sample=None):
        self.key = (method, filt, ratio, nmax, temporal)
        self.method, self.filter, self.nmax, self.variant = method, filt, nmax, variant
        self.lines_per_sample = lines_per_sample
        self.frames = []  # (marks, triangles, ms_lookup, ms_list, ms_render, errors)
        self.ms_total = []

    def add(self, marks, fr, ms_lookup, errors):
        self.frames.append((marks, fr.triangles, ms_lookup, fr.ms_list, fr.ms_render,
                            errors))
        self.ms_total.append(ms_lookup + fr.ms_list + fr.ms_render)

    def summary(self, nonempty, brute_ms) -> dict:
        method, filt, ratio, nmax, temporal = self.key
        per = {"cells": [], "triangles": [], "missed_cells": [], "overdraw_cells": [],
               "holes_pct": [], "pixel_holes_pct": [], "outside_pct": [],
               "fallback_pct": [], "ms_fallback": [], "ms_lookup": [], "ms_list": [],
               "ms_render": [], "ms_total": self.ms_total}
        causes = []
        for marks, tris, ms_lookup, ms_list, ms_render, err in self.frames:
            per["cells"].append(int(marks.sum()))
            per["triangles"].append(int(tris))
            per["missed_cells"].append(err["missed_cells"])
            per["overdraw_cells"].append(err["overdraw_cells"])
            for k in ("holes_pct", "pixel_holes_pct"):
                per[k].append(err[k])
            for k in ("outside_pct", "fallback_pct", "ms_fallback"):
                per[k].append(err.get(k, 0.0))
            per["ms_lookup"].append(ms_lookup)
            per["ms_list"].append(ms_list)
            per["ms_render"].append(ms_render)
            if err.get("causes"):
                causes.append(err["causes"])
        mean = {k: float(np.mean(per[k])) for k in (
            "cells", "triangles", "missed_cells", "overdraw_cells", "holes_pct",
            "pixel_holes_pct", "outside_pct", "fallback_pct")}
        med = {k: float(np.median(per[k])) for k in ("ms_lookup", "ms_list", "ms_render",
                                                     "ms_total", "ms_fallback")}
        out = {"method": method, "filter": filt, "ratio": ratio, "nmax": nmax,
               "temporal": temporal, "variant": self.variant, "cells": mean["cells"],
               "cells_pct": 100.0 * mean["cells"] / max(nonempty, 1),
               "triangles": mean["triangles"], "missed_cells": mean["missed_cells"],
               "overdraw_cells": mean["overdraw_cells"], "holes_pct": mean["holes_pct"],
               "pixel_holes_pct": mean["pixel_holes_pct"],
               "outside_pct": mean["outside_pct"], "fallback_pct": mean["fallback_pct"],
               "lines_per_sample": self.lines_per_sample,
               **med, "time_pct": 100.0 * med["ms_total"] / brute_ms,
               "per_frame": {k: [float(x) for x in v] for k, v in per.items()}}
        if causes:
            out["causes"] = {kind: {c: float(np.mean([f[kind][c] for f in causes]))
                                    for c in causes[0][kind]}
                             for kind in ("cells", "pixels")}
        return out


def format_table(result: dict) -> str:
    """The results as a text table (thesis Table 3.1 plus the baselines)."""
    head = (f"{result['scene']}: {result['triangles']:,} triangles, "
            f"{result['cells_nonempty']:,} non-empty cells of {result['cells_total']:,}, "
            f"{result['frames']} frames ({result['frames_qualified']} of "
            f"{result['path_frames']} path frames qualify), "
            f"{result['size'][0]}x{result['size'][1]}; resampling rays inside the "
            f"parameterization: {100 * float(np.mean(result['coverage'])):.1f}% "
            f"(min {100 * float(np.min(result['coverage'])):.1f}%)")
    cols = ("method", "variant", "filter", "nmax", "ratio", "cells", "% cells", "triangles",
            "missed", "holes %", "pix hol %", "outside %", "fallbk %", "overdraw",
            "ms look", "ms list", "ms rend", "ms total", "% time")
    lines = [head, "  ".join(f"{c:>9}" for c in cols)]
    for r in result["rows"]:
        vals = (r["method"], r.get("variant") or "-", r["filter"] or "-", r["nmax"] or "-",
                f"1:{r['ratio']}" if r["ratio"] else "-", f"{r['cells']:.1f}",
                f"{r['cells_pct']:.1f}%", f"{r['triangles']:,.0f}",
                f"{r['missed_cells']:.1f}", f"{r['holes_pct']:.2f}",
                f"{r['pixel_holes_pct']:.3f}", f"{r['outside_pct']:.2f}",
                f"{r['fallback_pct']:.1f}", f"{r['overdraw_cells']:.1f}",
                f"{r['ms_lookup']:.1f}", f"{r['ms_list']:.1f}", f"{r['ms_render']:.1f}",
                f"{r['ms_total']:.1f}", f"{r['time_pct']:.1f}%")
        lines.append("  ".join(f"{str(v):>9}" for v in vals))
    for v, f in result.get("fields", {}).items():
        extra = ""
        if v == "complete":
            extra = (f", {f['entries']:,} entries (largest set {f['nmax_largest_set']}; a "
                     f"fixed array would take {f['fixed_layout_bytes'] / 2**20:.1f} MiB), "
                     f"new cells per round {f['new_cells_per_round']}")
        lines.append(f"{v} field: {f['samples']:,} samples, {f['lines_per_sample']:.0f} "
                     f"lines/sample, {f['raw_bytes'] / 2**20:.2f} MiB raw, "
                     f"{f['stored_bytes'] / 2**20:.2f} MiB stored "
                     f"({f['compression_ratio']:.1f}:1), build {f['build_seconds']:.1f} s"
                     f"{' (reused)' if not f['built'] else ''}{extra}")
    lines.append(f"holes %: object pixels whose visible cell is not marked; pix hol %: "
                 f"whose visible triangle is not drawn; outside %: whose ray crosses no "
                 f"slab; fallbk %: rays cast by the Embree fallback.  Counts: means over "
                 f"frames; times: medians over frames (each the median of "
                 f"{result.get('repeats', 1)} runs)")
    return "\n".join(lines)


def format_causes(result: dict) -> str:
    """``--explain``: each row's hole pixels by cause, % of object pixels."""
    from vizlf.vocabulary import HOLE_CAUSES

    lines = ["hole pixels by cause (% of object pixels; cell holes / pixel holes):",
             "  ".join(f"{c:>22}" for c in ("row",) + HOLE_CAUSES)]
    for r in result["rows"]:
        if "causes" not in r:
            continue
        c = r["causes"]
        lines.append("  ".join(f"{v:>22}" for v in (_label(r),) + tuple(
            f"{c['cells'][k]:.3f} / {c['pixels'][k]:.3f}" for k in HOLE_CAUSES)))
    return "\n".join(lines)


def _label(r: dict) -> str:
    if r["method"] == "field":
        cap = f"n{r['nmax']}" if r["nmax"] else "all"
        return f"{r.get('variant') or 'field'} {r['filter']} {cap} 1:{r['ratio']}"
    if r["method"] == "trace":
        return f"trace 1:{r['ratio']}"
    return "brute force"


def plot(result: dict, path) -> None:
    """Cells and ms per frame over the camera path (thesis Figs. 3.13/3.14)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vizlf._io import atomic_path

    x = result["frame_indices"]
    fig, axes = plt.subplots(1, 3, figsize=(18, 4.8))
    for r in result["rows"]:
        style = "k-" if r["method"] == "brute" else ("--" if r["method"] == "trace" else "-")
        pf = r["per_frame"]
        if r["method"] != "brute":
            axes[0].plot(x, pf["cells"], style, label=_label(r))
            axes[2].plot(x, pf["holes_pct"], style, label=_label(r))
        axes[1].plot(x, pf["ms_total"], style, label=_label(r))
    axes[0].axhline(result["cells_nonempty"], color="k", lw=0.8)
    axes[0].set(title="cells rendered (line: all non-empty)", xlabel="camera path frame",
                ylabel="cells")
    axes[1].set(title="ms per frame (total)", xlabel="camera path frame", ylabel="ms")
    axes[2].set(title="hole pixels", xlabel="camera path frame", ylabel="% object pixels")
    axes[1].set_ylim(bottom=0)
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=8)
    fig.suptitle(f"{result['scene']}: {result['triangles']:,} triangles, "
                 f"{result['size'][0]}x{result['size'][1]}; resampling rays inside the "
            f"parameterization: {100 * float(np.mean(result['coverage'])):.1f}% "
            f"(min {100 * float(np.min(result['coverage'])):.1f}%)")
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
