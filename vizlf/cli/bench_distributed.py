"""``vizlf bench distributed SCENE``: field builds and sweeps on Dask workers
against the same work in one process (issue 14, ``docs/scaling.md``)."""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from vizlf._io import atomic_write_json
from vizlf.cli._common import (
    add_scene_argument, format_table, load_scene_args, parse_overrides, report_stream,
    resolve_scene, size_arg)

#: The sweep's accuracy columns, which must not depend on where a point ran.
SWEEP_ACCURACY = ("holes_pct", "missed_cells", "overdraw_cells", "cells", "triangles",
                  "trace_holes_pct")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "distributed", help="builds and sweeps on 1, 2, ... Dask workers vs one process",
        description="Build the scene's field in this process (Embree on every core) and "
                    "on local Dask clusters of each --workers count (one thread per "
                    "worker): median build time and rays/s over --repeats, speed-up "
                    "against one worker of the same run, and whether the field is "
                    "bit-identical to the one-process build.  With --sweep-param, also "
                    "a visibility sweep in this process and on each cluster: wall time, "
                    "speed-up and whether every accuracy value is identical.")
    add_scene_argument(p)
    p.add_argument("--field", choices=("visibility", "lightfield"), default="visibility")
    p.add_argument("--workers", default="1,2", metavar="N,M,...",
                   help="cluster sizes to measure (default %(default)s)")
    p.add_argument("--repeats", type=int, default=3, metavar="R",
                   help="builds per setting; medians (default %(default)s)")
    p.add_argument("--sweep-param", action="append", default=[], metavar="NAME=V1,..",
                   help="a visibility sweep parameter (repeatable); none = no sweep")
    p.add_argument("--frames", type=int, default=2, metavar="N",
                   help="camera frames per sweep point (default %(default)s)")
    p.add_argument("--size", type=size_arg, default=(64, 64), metavar="WxH",
                   help="sweep image size (default 64x64)")
    p.add_argument("--no-build", action="store_true",
                   help="only the sweep (with --sweep-param)")
    p.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    p.set_defaults(func=run)


def _counts(text: str) -> list[int]:
    from vizlf.distributed import check_cluster
    from vizlf.errors import DistributedError

    try:
        counts = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        counts = []
    if not counts:
        raise DistributedError(f"--workers: expected N,M,... positive integers, got {text!r}")
    for n in counts:
        check_cluster(n)
    return counts


def _spec(n):
    """None: in this process; n: a local cluster of n workers, one thread each."""
    from vizlf.distributed import ClusterSpec

    return ClusterSpec() if n is None else ClusterSpec(workers=n, cluster=True)


def _arrays(scene, field: str, path):
    """The stored arrays of a built field (for the bit-identity check)."""
    from vizlf import store

    kind = "visibility" if field == "visibility" else "lightfield"
    arrays, _, _ = store.load_field(path, kind=kind)
    return arrays


def _build(scene, field: str, path, builder=None, here=None) -> tuple[float, int, dict]:
    """Build (rebuild) the field at ``path``: seconds, rays cast (the
    complete variant's adaptive lines counted) and what the field holds.
    ``here``: the in-process ``(caster, cells)``, made once per setting as
    each worker makes its own once (a large scene's BVH takes seconds)."""
    if field == "visibility":
        from vizlf import visibility as V

        caster, cells = here if builder is None else (None, None)
        sf = V.scene_visibility(scene, caster, cells, path=path, rebuild=True,
                                builder=builder)
        if sf.stats is None:
            return sf.build_seconds, sf.estimate.rays, {"variant": "thesis"}
        f = sf.fields
        return sf.build_seconds, sf.stats.rays, {
            "variant": "complete", "samples": sf.stats.samples,
            "lines_per_sample": sf.stats.lines_per_sample,
            "lines_max": sf.stats.lines_histogram_max,
            "entries_per_sample": sum(len(x.ids) for x in f) / max(sf.stats.samples, 1),
            "raw_bytes": sf.report.raw_bytes}
    from vizlf.lightfield import plan_from_scene, scene_lightfield

    plan = plan_from_scene(scene)
    lf, _, _ = scene_lightfield(scene, plan, path=path, rebuild=True, builder=builder)
    return lf.build_seconds, plan.n_rays, {"channels": list(plan.channels)}


def bench_builds(scene, overrides, field: str, counts, repeats: int, work: Path) -> list:
    """One row per setting: in process, then each cluster size."""
    from vizlf import distributed as D

    ref = D.SceneRef.of(scene, overrides)
    rows = []
    base = None
    for n in [None, *counts]:
        times, busy, cpu, same, startup = [], [], [], True, None
        t0 = time.perf_counter()
        with D.connect(_spec(n)) as c:
            if c is not None:
                startup = time.perf_counter() - t0
            here = None
            if c is None and field == "visibility":
                from vizlf.geometry.raycast import RayCaster
                here = RayCaster(scene.meshes), scene.build_cells()
            # Round -1 is the cold one (each worker loads the scene, builds its
            # caster and cells, compiles its kernels): reported, not in the median.
            for r in range(-1, repeats):
                path = work / f"{n or 0}-{r + 1}.zarr"
                builder = None
                if c is not None:
                    maker = D.visibility_builder if field == "visibility" \
                        else D.lightfield_builder
                    builder = maker(c, ref, path)
                seconds, rays, held = _build(scene, field, path, builder, here)
                times.append(seconds)
                if builder is not None:
                    builder.finish()
                    busy.append(builder.stats.busy_seconds)
                    cpu.append(builder.stats.cpu_seconds)
                if r < 0:
                    cold = times.pop()
                    busy, cpu = [], []
                got = _arrays(scene, field, path)
                if base is None:
                    base = got
                same &= got.keys() == base.keys() and all(
                    np.array_equal(got[k], base[k]) for k in base)
        med = statistics.median(times)
        rows.append({"what": "build", "setting": "in process" if n is None
                     else f"{n} worker{'s' if n > 1 else ''}", "workers": n,
                     "repeats": repeats, "median_s": med, "first_s": cold,
                     "startup_s": startup, "rays": rays, "rays_per_s": rays / med,
                     # The workers' share of the wall time spent casting blocks:
                     # 1 = all busy; below, the client, transfers or the machine's
                     # other load kept them waiting.
                     "busy_s": statistics.median(busy) if busy else None,
                     "efficiency": statistics.median(busy) / (med * n) if busy else None,
                     # Rays per CPU second of the workers: with one thread per
                     # worker, the rate of one core however loaded the machine.
                     "rays_per_cpu_s": rays / statistics.median(cpu)
                     if cpu and statistics.median(cpu) > 0 else None,
                     "identical": bool(same), "field": held})
    one = next((r for r in rows if r["workers"] == 1), None)
    for r in rows:
        r["speedup"] = one["median_s"] / r["median_s"] if one else None
    return rows


def bench_sweep(scene_path, overrides, params, counts, frames, size, work: Path) -> list:
    """A visibility sweep in this process, then on each cluster size."""
    from vizlf.cli.cmd_sweep import sweep
    from vizlf.evaluation import sweep as S

    tech = S.technique("visibility")
    grid = S.parse_grid(tech, params)
    rows, base = [], None
    for n in [None, *counts]:
        out = work / f"sweep-{n or 0}"
        t0 = time.perf_counter()
        res = sweep(scene_path, overrides, tech, grid, out, frames=frames, size=size,
                    plots=False, progress=lambda d, t: None, cluster=_spec(n))
        wall = time.perf_counter() - t0
        acc = [(r["id"], [r["values"].get(k) for k in SWEEP_ACCURACY])
               for r in res["points"]]
        base = acc if base is None else base
        rows.append({"what": "sweep", "setting": "in process" if n is None
                     else f"{n} worker{'s' if n > 1 else ''}", "workers": n,
                     "points": len(res["points"]), "wall_s": wall,
                     "busy_s": sum(r["worker"]["seconds"] for r in res["points"]),
                     "workers_used": len({r["worker"]["pid"] for r in res["points"]}),
                     "identical": acc == base})
    one = next((r for r in rows if r["workers"] == 1), None)
    for r in rows:
        r["speedup"] = one["wall_s"] / r["wall_s"] if one else None
        r["efficiency"] = r["busy_s"] / (r["wall_s"] * (r["workers"] or 1))
    return rows


def run(args) -> int:
    from vizlf.errors import VizlfError

    if args.repeats < 1 or args.frames < 1:
        raise VizlfError("--repeats and --frames: expected positive integers")
    counts = _counts(args.workers)
    scene = load_scene_args(args)
    overrides = parse_overrides(args.overrides)
    out = report_stream(args)  # --json -: stdout is the JSON alone
    load = os.getloadavg()
    print(f"load average before: {load[0]:.1f} on {os.cpu_count()} cores (parallel "
          f"speed-ups need idle cores)", file=out)
    with tempfile.TemporaryDirectory(prefix="vizlf-bench-distributed-") as tmp:
        rows = [] if args.no_build else bench_builds(scene, overrides, args.field, counts,
                                                     args.repeats, Path(tmp))
        if rows:
            print(f"scene {scene.name}: {args.field} build, {rows[0]['rays']:,} rays, "
                  f"median of {args.repeats} after a cold build (cold s); start s = cluster "
                  f"start; Mrays/cpu s = rays per CPU second of the workers (one core's "
                  f"rate with one thread each); busy = workers' casting time / (build s x "
                  f"workers); speed-up against 1 worker", file=out)
            print(format_table([
                ("setting", lambda r: r["setting"], ""),
                ("build s", lambda r: r["median_s"], ".2f"),
                ("cold s", lambda r: r["first_s"], ".2f"),
                ("start s", lambda r: r["startup_s"], ".2f"),
                ("Mrays/s", lambda r: r["rays_per_s"] / 1e6, ".3f"),
                ("Mrays/cpu s", lambda r: r["rays_per_cpu_s"] and r["rays_per_cpu_s"] / 1e6,
                 ".3f"),
                ("busy", lambda r: r["efficiency"], ".2f"),
                ("speed-up", lambda r: r["speedup"], ".2f"),
                ("bit-identical", lambda r: "yes" if r["identical"] else "NO", "")], rows),
                file=out)
        sweep_rows = []
        if args.sweep_param:
            sweep_rows = bench_sweep(resolve_scene(args.scene), overrides, args.sweep_param,
                                     counts, args.frames, args.size, Path(tmp))
            print(f"\nvisibility sweep of {sweep_rows[0]['points']} points, {args.frames} "
                  f"frames each; wall s includes the cluster start and each worker's "
                  f"first scene load; points s = sum of the points' times in their "
                  f"processes; busy = points s / (wall s x workers); speed-up against "
                  f"1 worker", file=out)
            print(format_table([
                ("setting", lambda r: r["setting"], ""),
                ("wall s", lambda r: r["wall_s"], ".1f"),
                ("processes", lambda r: r["workers_used"], "d"),
                ("points s", lambda r: r["busy_s"], ".1f"),
                ("busy", lambda r: r["efficiency"], ".2f"),
                ("speed-up", lambda r: r["speedup"], ".2f"),
                ("same accuracy", lambda r: "yes" if r["identical"] else "NO", "")],
                sweep_rows), file=out)
    if args.json:
        atomic_write_json(args.json, {"scene": scene.name, "field": args.field,
                                      "cores": os.cpu_count(), "load_before": load[0],
                                      "load_after": os.getloadavg()[0],
                                      "triangles": scene.n_triangles,
                                      "repeats": args.repeats, "builds": rows,
                                      "sweep_params": args.sweep_param,
                                      "sweep": sweep_rows})
    return 0
