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
from vizlf.cli._common import add_scene_argument, load_scene_args, progress, size_arg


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
    from vizlf.geometry.raycast import RayCaster

    scene = load_scene_args(args)
    cfg = V.scene_settings(scene)
    filters = args.filters or list(cfg["filters"])
    ratio = args.ratio or int(cfg["ratio"])
    nmaxes = args.nmax or [int(cfg["nmax"])]
    trace_ratios = args.trace_ratios or [ratio]
    if args.repeats < 1:
        raise VizlfError(f"--repeats: expected a positive number, got {args.repeats}")
    if args.temporal < 1:
        raise VizlfError(f"--temporal: expected a positive number of frames, "
                         f"got {args.temporal}")
    cameras = scene.cameras()
    if args.size is not None:
        cameras = [c.with_size(args.size) for c in cameras]
    frames, qualified = select_frames(cameras, scene.parameterizations,
                                      all_frames=args.all_frames, n=args.frames)

    cells = scene.build_cells()
    caster = RayCaster(scene.meshes)
    with progress("building visibility field", "samples") as cb:
        sf = V.scene_visibility(scene, caster, cells, nmax=max(nmaxes), path=args.field,
                                rebuild=args.rebuild, progress=cb)
    how = (f"built in {sf.build_seconds:.1f} s ({sf.rays_per_second / 1e6:.2f} M rays/s)"
           if sf.built else "reused")
    print(f"field {sf.path}: {how}, {sf.report.raw_bytes / 2**20:.1f} MiB raw, "
          f"compression {sf.report.ratio:.1f}:1")
    result = measure(scene, cells, caster, sf.fields, [cameras[i] for i in frames],
                     filters=filters, ratio=ratio, nmaxes=nmaxes, temporal=args.temporal,
                     trace_ratios=trace_ratios, repeats=args.repeats)
    result["repeats"] = args.repeats
    result["frames"] = len(frames)
    result["frame_indices"] = frames
    result["path_frames"] = len(cameras)
    result["frames_qualified"] = int(sum(qualified))
    result["size"] = list(cameras[0].size)
    result["field"] = {"path": str(sf.path), "built": sf.built,
                       "build_seconds": sf.build_seconds,
                       "rays": sf.estimate.rays, "rays_per_second": sf.rays_per_second,
                       "raw_bytes": sf.report.raw_bytes,
                       "stored_bytes": sf.report.stored_bytes,
                       "compression_ratio": sf.report.ratio}
    print(format_table(result))
    if args.json:
        atomic_write_json(args.json, result)
        print(f"wrote {args.json}")
    if args.plot:
        plot(result, args.plot)
        print(f"wrote {args.plot}")
    return 0


def measure(scene, cells, caster, fields, cameras, *, filters, ratio, nmaxes, temporal,
            trace_ratios, repeats: int = 1) -> dict:
    """Run every method on every camera; returns the JSON-able results.

    Each frame's stage times are medians over ``repeats`` runs."""
    from vizlf import visibility as V
    from vizlf.evaluation.metrics import hole_pixels, set_metrics
    from vizlf.viz.culling import CulledRenderer

    n_cells, nonempty = cells.n_cells, cells.n_nonempty
    colors = [o.material.color for o in scene.objects]
    size = cameras[0].size
    with CulledRenderer(scene.meshes, cells, size, colors=colors,
                        background=tuple(scene.background)) as renderer:
        # Warm-up: shader compilation, the compiled lookup, Embree's first call.
        renderer.frame(cameras[0])
        renderer.frame(cameras[0], cells.nonempty_mask)
        V.mark_field(fields, cameras[0], n_cells, ratio=ratio, filter="uvst")
        V.trace_marks(caster, cells, cameras[0], ratio=max(trace_ratios))

        def field_method(filt, nmax):
            return lambda cam: V.mark_field(fields, cam, n_cells, ratio=ratio, filter=filt,
                                            nmax=nmax).marks

        def trace_method(r):
            return lambda cam: V.trace_marks(caster, cells, cam, ratio=r).marks

        brute = _Row("brute", None, None, None, None)
        methods = [(_Row("field", f, ratio, k, temporal), field_method(f, k))
                   for k in nmaxes for f in filters]
        methods += [(_Row("trace", None, r, None, temporal), trace_method(r))
                    for r in trace_ratios]
        rings = [V.MarkRing(n_cells, temporal) for _ in methods]
        coverage = []
        # Frame by frame, every method in turn: load changes on a shared
        # machine then hit all methods alike.
        with progress("frames", "frames") as cb:
            for i, cam in enumerate(cameras):
                ib = V.item_buffer(caster, cells, cam)
                visible = ib.visible_cells(n_cells)
                fm = V.mark_field(fields, cam, n_cells, ratio=ratio)
                coverage.append(fm.covered / fm.rays)
                brute.add(cells.nonempty_mask, _frame(renderer, cam, None, repeats), 0.0,
                          ib, visible)
                for (row, lookup), ring in zip(methods, rings):
                    times = []
                    for _ in range(repeats):
                        t0 = time.perf_counter()
                        frame_marks = lookup(cam)
                        times.append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    marks = ring.push(frame_marks)
                    ms_lookup = 1e3 * (float(np.median(times)) + time.perf_counter() - t0)
                    row.add(marks, _frame(renderer, cam, marks, repeats), ms_lookup, ib,
                            visible)
                cb(i + 1, len(cameras))
    brute_ms = float(np.median(brute.ms_total))
    rows = [brute.summary(nonempty, brute_ms, hole_pixels, set_metrics)]
    rows += [row.summary(nonempty, brute_ms, hole_pixels, set_metrics) for row, _ in methods]
    return {"scene": scene.name, "triangles": int(scene.n_triangles),
            "cells_total": int(n_cells), "cells_nonempty": int(nonempty),
            "parameterizations": [list(f.parameterization.shape) for f in fields],
            "coverage": [float(c) for c in coverage], "rows": rows}


def _frame(renderer, camera, marks, repeats: int):
    """Render ``repeats`` times; the per-stage medians, the last image."""
    runs = [renderer.frame(camera, marks) for _ in range(repeats)]
    return type(runs[-1])(runs[-1].image, runs[-1].triangles,
                          float(np.median([r.ms_list for r in runs])),
                          float(np.median([r.ms_render for r in runs])))


class _Row:
    """Per-frame measurements of one method."""

    def __init__(self, method, filt, ratio, nmax, temporal):
        self.key = (method, filt, ratio, nmax, temporal)
        self.frames = []  # (marks, FrameResult, ms_lookup, ItemBuffer, visible)
        self.ms_total = []

    def add(self, marks, fr, ms_lookup, ib, visible):
        self.frames.append((marks, fr.triangles, ms_lookup, fr.ms_list, fr.ms_render,
                            ib, visible))
        self.ms_total.append(ms_lookup + fr.ms_list + fr.ms_render)

    def summary(self, nonempty, brute_ms, hole_pixels, set_metrics) -> dict:
        method, filt, ratio, nmax, temporal = self.key
        per = {"cells": [], "triangles": [], "missed_cells": [], "overdraw_cells": [],
               "holes_pct": [], "ms_lookup": [], "ms_list": [], "ms_render": [],
               "ms_total": self.ms_total}
        for marks, tris, ms_lookup, ms_list, ms_render, ib, visible in self.frames:
            s = set_metrics(visible, marks)
            per["cells"].append(int(marks.sum()))
            per["triangles"].append(int(tris))
            per["missed_cells"].append(s["missed"])
            per["overdraw_cells"].append(s["overdraw"])
            per["holes_pct"].append(hole_pixels(ib.cell, marks)[1])
            per["ms_lookup"].append(ms_lookup)
            per["ms_list"].append(ms_list)
            per["ms_render"].append(ms_render)
        mean = {k: float(np.mean(per[k])) for k in ("cells", "triangles", "missed_cells",
                                                     "overdraw_cells", "holes_pct")}
        med = {k: float(np.median(per[k])) for k in ("ms_lookup", "ms_list", "ms_render",
                                                     "ms_total")}
        return {"method": method, "filter": filt, "ratio": ratio, "nmax": nmax,
                "temporal": temporal, "cells": mean["cells"],
                "cells_pct": 100.0 * mean["cells"] / max(nonempty, 1),
                "triangles": mean["triangles"], "missed_cells": mean["missed_cells"],
                "overdraw_cells": mean["overdraw_cells"], "holes_pct": mean["holes_pct"],
                **med, "time_pct": 100.0 * med["ms_total"] / brute_ms,
                "per_frame": {k: [float(x) for x in v] for k, v in per.items()}}


def format_table(result: dict) -> str:
    """The results as a text table (thesis Table 3.1 plus the baselines)."""
    head = (f"{result['scene']}: {result['triangles']:,} triangles, "
            f"{result['cells_nonempty']:,} non-empty cells of {result['cells_total']:,}, "
            f"{result['frames']} frames ({result['frames_qualified']} of "
            f"{result['path_frames']} path frames qualify), "
            f"{result['size'][0]}x{result['size'][1]}; resampling rays inside the "
            f"parameterization: {100 * float(np.mean(result['coverage'])):.1f}% "
            f"(min {100 * float(np.min(result['coverage'])):.1f}%)")
    cols = ("method", "filter", "nmax", "ratio", "cells", "% cells", "triangles", "missed",
            "holes %", "overdraw", "ms look", "ms list", "ms rend", "ms total", "% time")
    lines = [head, "  ".join(f"{c:>9}" for c in cols)]
    for r in result["rows"]:
        vals = (r["method"], r["filter"] or "-", r["nmax"] or "-",
                f"1:{r['ratio']}" if r["ratio"] else "-", f"{r['cells']:.1f}",
                f"{r['cells_pct']:.1f}%", f"{r['triangles']:,.0f}",
                f"{r['missed_cells']:.1f}", f"{r['holes_pct']:.2f}",
                f"{r['overdraw_cells']:.1f}", f"{r['ms_lookup']:.1f}",
                f"{r['ms_list']:.1f}", f"{r['ms_render']:.1f}", f"{r['ms_total']:.1f}",
                f"{r['time_pct']:.1f}%")
        lines.append("  ".join(f"{str(v):>9}" for v in vals))
    lines.append(f"counts: means over frames; times: medians over frames (each the "
                 f"median of {result.get('repeats', 1)} runs)")
    return "\n".join(lines)


def _label(r: dict) -> str:
    if r["method"] == "field":
        return f"field {r['filter']} n{r['nmax']} 1:{r['ratio']}"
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
