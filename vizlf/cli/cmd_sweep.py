"""``vizlf sweep``: measure a cartesian product of parameter values (issue 6).

Each point is measured by the benchmark function of the technique
(:func:`vizlf.cli.bench_visibility.measure`, the relighting benchmark's
``measure``), on the same camera frames as ``vizlf bench``; the sweep
engine, its resumable storage and the plots are in :mod:`vizlf.evaluation.sweep` and
:mod:`vizlf.evaluation.plots`.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from vizlf.errors import VizlfError
from vizlf.cli._common import add_cluster_arguments, add_scene_argument, cluster_spec, size_arg


def register(subparsers) -> None:
    import argparse

    from vizlf.evaluation.sweep import TECHNIQUES

    lines = ["parameters (NAME=V1,V2,...):"]
    for t in TECHNIQUES.values():
        lines.append(f"  {t.name}:")
        lines += [f"    {p.name:<16}{p.help}" + (f": {', '.join(p.choices)}" if p.choices else "")
                  for p in t.params.values()]
    p = subparsers.add_parser(
        "sweep", help="accuracy against cost over a grid of parameter values",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog="\n".join(lines),
        description="Measure every combination of the given parameter values like the\n"
                    "benchmark commands (same camera frames, medians over frames) and write\n"
                    "results.csv, results.json and PNG plots: accuracy vs frame time and vs\n"
                    "build time/memory with the Pareto front, one plot per parameter.\n"
                    "Resumable: run the same command again after an interruption and only\n"
                    "the missing points are measured.")
    add_scene_argument(p)
    p.add_argument("--technique", required=True, choices=sorted(TECHNIQUES))
    p.add_argument("--param", action="append", default=[], metavar="NAME=V1,V2,..",
                   help="a swept parameter and its values (repeatable); the first value "
                        "is the baseline of the one-parameter plots")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep directory")
    p.add_argument("--frames", type=int, default=4, metavar="N",
                   help="camera path frames per point, chosen as the technique's bench "
                        "command does: visibility spreads them over the views where st "
                        "projects inside uv, light fields over the whole path "
                        "(default %(default)s)")
    p.add_argument("--size", type=size_arg, default=None, metavar="WxH",
                   help="image size (default: the camera path's)")
    p.add_argument("--restart", action="store_true",
                   help="discard the finished points of DIR and start again")
    p.add_argument("--no-plots", action="store_true", help="only the CSV and JSON")
    add_cluster_arguments(p, "measure points in parallel")
    p.set_defaults(func=run)


def run(args) -> int:
    from vizlf.evaluation import sweep as S
    from vizlf.cli._common import parse_overrides, resolve_scene

    tech = S.technique(args.technique)
    grid = S.parse_grid(tech, args.param)
    spec = cluster_spec(args)
    out = Path(args.out)
    if args.restart:
        for name in ("points", "sweep.json", "results.csv", "results.json"):
            target = out / name
            if target.is_dir():
                shutil.rmtree(target)
            elif target.exists():
                target.unlink()
    result = sweep(resolve_scene(args.scene), parse_overrides(args.overrides), tech, grid,
                   out, frames=args.frames, size=args.size, plots=not args.no_plots,
                   cluster=spec)
    print(summary(result))
    print(f"wrote {out / 'results.csv'} and {out / 'results.json'}")
    return 0


def sweep(scene_path, overrides, tech, grid, out, *, frames, size, plots=True,
          progress=None, baseline=None, cluster=None) -> dict:
    """Run (or continue) one sweep into ``out`` with a progress bar; returns
    ``results.json``.  ``progress(done, total)`` replaces the bar.
    ``cluster`` (:class:`vizlf.distributed.ClusterSpec`) runs the points on
    Dask workers (default: in this process)."""
    from vizlf import distributed as D
    from vizlf.evaluation import sweep as S

    cluster = cluster or D.ClusterSpec()
    measure = PointMeasure(tech.name, str(scene_path),
                           json.dumps(dict(overrides or {}), sort_keys=True), frames,
                           None if size is None else tuple(size), str(Path(out) / ".work"))
    here = measure.adapter()  # the fixed settings (meta), checked before any work
    try:
        with D.connect(cluster) as client:
            if client is not None:
                print(D.describe(client), file=sys.stderr)
            kw = dict(meta=here.meta, baseline=baseline, client=client)
            if progress is None:
                with _bar(f"sweep {here.scene_name} {tech.name}") as cb:
                    result = S.run_sweep(tech, grid, measure, out, progress=cb, **kw)
            else:
                result = S.run_sweep(tech, grid, measure, out, progress=progress, **kw)
    finally:
        close_adapters()
        shutil.rmtree(Path(out) / ".work", ignore_errors=True)
    if plots:
        from vizlf.evaluation.plots import plot_all
        plot_all(result, out)
    return result


class _bar:
    """A tqdm bar that starts at the points already finished, so that its
    rate and remaining-time estimate count only the points measured now."""

    def __init__(self, desc: str):
        self.desc = desc
        self.bar = None

    def __enter__(self):
        return self.update

    def update(self, done: int, total: int) -> None:
        from tqdm import tqdm
        if self.bar is None:
            self.bar = tqdm(desc=self.desc, unit="point", total=total, initial=done,
                            dynamic_ncols=True)
            return
        self.bar.update(done - self.bar.n)

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()
        return False


def summary(result: dict) -> str:
    """The Pareto points and the budget choices, as text."""
    from vizlf.evaluation import sweep as S

    tech = S.technique(result["technique"])
    by_id = {r["id"]: r for r in result["points"]}
    e, f, b = tech.error, tech.frame, tech.build
    lines = [f"{result['meta'].get('scene')} {tech.name}: {len(result['points'])} points; "
             f"Pareto front of {e} against {f}:"]
    for pid in result["pareto_frame"]:
        v = by_id[pid]["values"]
        lines.append(f"  {v[f]:9.2f} ms  {e}={v[e]:.4g}  build {v.get(b) or 0:.2f} s  "
                     f"{by_id[pid]['label']}")
    for key, how in (("budgets", "measured"), ("budgets_normalized", "load-normalized")):
        for budget, pid in result.get(key, {}).items():
            lines.append(f"best within {float(budget):g} ms ({how}): "
                         + (f"{by_id[pid]['label']} ({e}={by_id[pid]['values'][e]:.4g})"
                            if pid else "none"))
    return "\n".join(lines)


# --------------------------------------------------------------------------
# Measurement adapters: one point -> the benchmark function's numbers.

def make_measure(tech, scene_path, overrides, *, frames, size, workdir, threads=None):
    """The ``measure(params) -> dict`` adapter of a technique; ``threads``
    bounds its ray caster and kernels (default: all cores)."""
    cls = VisibilityMeasure if tech.name == "visibility" else LightFieldMeasure
    return cls(tech, scene_path, overrides, frames=frames, size=size, workdir=workdir,
               threads=threads)


_ADAPTERS: dict = {}


@dataclass(frozen=True)
class PointMeasure:
    """A picklable ``measure(params)`` for :func:`vizlf.evaluation.sweep.run_sweep`:
    what a sweep measures, by content (scene path, overrides, frames, size).

    Each process (this one or a Dask worker) builds its adapter
    (:func:`make_measure`) once, with its own work directory under
    ``workdir`` and the worker's thread count, and keeps it for the next
    points (consecutive points of one build key reuse its field).
    """

    technique: str
    scene_path: str
    overrides: str  # JSON
    frames: int | None
    size: tuple | None
    workdir: str

    def adapter(self):
        import os
        import socket

        from vizlf.distributed import worker_threads
        from vizlf.evaluation.sweep import technique

        a = _ADAPTERS.get(self)
        if a is None:
            close_adapters()
            a = make_measure(technique(self.technique), self.scene_path,
                             json.loads(self.overrides), frames=self.frames, size=self.size,
                             workdir=Path(self.workdir) / f"{socket.gethostname()}-"
                                                          f"{os.getpid()}",
                             threads=worker_threads())
            _ADAPTERS[self] = a
        return a

    def __call__(self, params: dict) -> dict:
        return self.adapter()(params)


def close_adapters() -> None:
    """Close this process's adapters (their work directories go)."""
    for a in _ADAPTERS.values():
        a.close()
    _ADAPTERS.clear()


class _Measure:
    """What every adapter shares: the base scene, the benchmark frames, the
    fixed settings (``meta``) and a cache of the current point's build."""

    def __init__(self, tech, scene_path, overrides, *, frames, size, workdir, threads=None):
        from vizlf.scene import load_scene

        if frames is not None and frames < 1:
            raise VizlfError(f"--frames: expected a positive number, got {frames}")
        self.tech = tech
        self.threads = threads
        self.path = Path(scene_path)
        self.overrides = dict(overrides or {})
        self.base = load_scene(self.path, self.overrides)
        cams = self.base.cameras()
        if size is not None:
            cams = [c.with_size(tuple(size)) for c in cams]
        self.n_frames = frames
        self.size = list(cams[0].size)
        self.workdir = Path(workdir)
        self.key = None
        self.built: dict = {}
        # The last point's session and its cells' build time: the geometry
        # (cells, caster) that the next build key may share.
        self.built_geometry = None
        self.warm = False
        # The scene's hash, not its path, identifies it: a sweep directory
        # stays usable from another checkout.
        self.meta = {"scene": self.base.name,
                     "scene_hash": self.base.hash, "overrides": self.overrides,
                     "size": self.size, **self.frames_meta(cams)}

    @property
    def scene_name(self) -> str:
        return self.base.name

    def scene_for(self, params):
        from vizlf.scene import load_scene
        from vizlf.evaluation.sweep import scene_overrides
        return load_scene(self.path, {**self.overrides,
                                      **scene_overrides(self.base, self.tech, params)})

    def frames_meta(self, cams) -> dict:
        """The frames a point is measured on: those of ``vizlf bench
        visibility`` (views where st projects inside uv)."""
        from vizlf.cli.bench_visibility import select_frames

        self.frames, _ = select_frames(cams, self.base.parameterizations, all_frames=False,
                                       n=self.n_frames)
        return {"frames": len(self.frames), "frame_indices": self.frames}

    def cameras(self, scene):
        cams = scene.cameras()
        return [cams[i].with_size(tuple(self.size)) for i in self.frames]

    def __call__(self, params: dict) -> dict:
        from vizlf.evaluation.sweep import build_key
        key = build_key(self.tech, params)
        if key != self.key:
            # Forget the old build first: if preparing the new one fails, a
            # later call must not measure the old field under the new key.
            self.key, self.built = None, {}
            self.built = self.prepare(params)
            self.key = key
        return self.measure(params)

    def close(self) -> None:
        shutil.rmtree(self.workdir, ignore_errors=True)


def _one_sample(tp):
    """``tp`` with one sample on each plane (for warm-up builds)."""
    import dataclasses

    return dataclasses.replace(tp, uv=dataclasses.replace(tp.uv, resolution=(1, 1)),
                               st=dataclasses.replace(tp.st, resolution=(1, 1)))


class VisibilityMeasure(_Measure):
    """A visibility point: build the field of its scene (once per build
    key, timed), then :func:`vizlf.cli.bench_visibility.measure` with its
    filter, nmax, ratio and temporal n (tracing at the same ratio)."""

    def prepare(self, params):
        from vizlf import visibility as V
        from vizlf.session import Session

        session = Session(self.scene_for(params), threads=self.threads)
        scene = session.scene
        last = self.built_geometry
        if last is not None and session.share_geometry(last[0]):
            # Same objects as the previous build key: its cells and caster
            # serve (``cells_s`` stays what they took to build).
            cells, cells_s = session.cells, last[1]
        else:
            t0 = time.perf_counter()
            cells = session.cells
            cells_s = time.perf_counter() - t0
        self.built_geometry = (session, cells_s)
        if not self.warm:
            # A one-sample build first, so that no point's build time holds the
            # compilation of the build's kernels or Embree's first call.
            cfg = session.settings("visibility")
            V.build_visibility(session.caster, cells, [_one_sample(scene.parameterizations[0])],
                               nmax=int(cfg["nmax"]), sub_uv=int(cfg["supersampling"][0]),
                               sub_st=int(cfg["supersampling"][1]))
            self.warm = True
        sf = session.visibility(path=self.workdir / "visibility.zarr", rebuild=True)
        return {"session": session, "sf": sf, "cameras": self.cameras(scene),
                "cells_s": cells_s}

    def measure(self, params):
        from vizlf.cli.bench_visibility import measure

        b = self.built
        cfg = b["session"].settings("visibility")
        ratio = params.get("ratio", int(cfg["ratio"]))
        filt = params.get("filter", cfg["filters"][0])
        session = b["session"]
        res = measure(session.scene, session.cells, session.caster, b["sf"].fields,
                      b["cameras"],
                      filters=[filt], ratio=ratio, nmaxes=[b["sf"].fields[0].nmax],
                      temporal=params.get("temporal", 1), trace_ratios=[ratio])
        rows = {r["method"]: r for r in res["rows"]}
        field, brute, trace = rows["field"], rows["brute"], rows["trace"]
        sf = b["sf"]
        return {"build_s": sf.build_seconds, "cells_s": b["cells_s"],
                "rays": float(sf.estimate.rays), "field_mib": sf.report.raw_bytes / 2**20,
                "disk_mib": sf.report.stored_bytes / 2**20,
                **{k: field[k] for k in ("ms_lookup", "ms_list", "ms_render", "ms_total",
                                         "time_pct", "holes_pct", "missed_cells",
                                         "overdraw_cells", "cells", "cells_pct",
                                         "triangles")},
                "ms_brute": brute["ms_total"], "ms_trace": trace["ms_total"],
                "trace_holes_pct": trace["holes_pct"]}


class LightFieldMeasure(_Measure):
    """A light field (A0) or relighting point, measured by ``vizlf bench
    relight`` itself: its parser and handler run with the point's method,
    filter, light count and depth threshold, the point's scene overrides as
    ``--set`` and ``--json``, and the row is read back.  The field is built
    (``--rebuild``, timed by the benchmark) once per build key and reused
    from its file for the other points of the key.

    The relighting benchmark keeps its measurement inside its command
    handler; a ``measure()`` function there would let this adapter call it
    without going through the command line.
    """

    def frames_meta(self, cams) -> dict:
        # bench relight takes --frames N evenly spaced frames of the whole path.
        return {"frames": min(self.n_frames, len(cams)) if self.n_frames else len(cams)}

    def prepare(self, params):
        return {"field": None}

    def measure(self, params):
        from vizlf.evaluation.sweep import scene_overrides

        ov = {**self.overrides, **scene_overrides(self.base, self.tech, params)}
        if not self.warm:
            # A one-sample build first, so that no point's build time holds the
            # compilation of the build's kernels.
            tiny = scene_overrides(self.base, self.tech, {"uv": [1, 1], "st": [1, 1]})
            self._bench(params, {**ov, **tiny}, "warm-up.zarr", rebuild=True)
            self.warm = True
        first = self.built["field"] is None
        data = self._bench(params, ov, "lightfield.zarr", rebuild=first)
        if first:
            self.built["field"] = data["field"]
        f, row = self.built["field"], data["rows"][0]
        stages = ("ms_rays", "ms_resample", "ms_intersection", "ms_normal", "ms_shading",
                  "ms_total", "ms_reference")
        acc = ("deltaE_mean", "deltaE_p95", "deltaE_mean_band", "deltaE_mean_interior",
               "psnr", "normal_err_mean", "normal_err_p95", "point_err_mean",
               "point_err_p95", "uncovered_pct")
        cov = row.get("coverage_mismatch_frac")
        return {"build_s": f.get("build_s"), "field_mib": f["raw_mb"] * 1e6 / 2**20,
                "disk_mib": f["stored_mb"] * 1e6 / 2**20,
                **{k: row.get(k) for k in stages + acc},
                "coverage_mismatch_pct": None if cov is None else 100.0 * cov}

    def _bench(self, params, overrides, field_name, *, rebuild):
        import argparse
        import contextlib
        import io
        import json

        from vizlf.cli import bench_relight

        parser = argparse.ArgumentParser(prog="vizlf bench")
        bench_relight.register(parser.add_subparsers())
        method = params.get("method", "A0") if self.tech.name == "relight" else "A0"
        thr = params.get("depth_threshold")
        out = self.workdir / "bench-relight.json"
        argv = ["relight", str(self.path), "--methods", method,
                "--filters", params.get("filter", "none"),
                "--options", "-" if thr is None else f"thr={thr!r}",
                "--size", f"{self.size[0]}x{self.size[1]}", "--json", str(out),
                "--lf-field", str(self.workdir / field_name)]
        if self.n_frames:
            argv += ["--frames", str(self.n_frames)]
        if "lights" in params:
            argv += ["--lights", str(params["lights"])]
        if "reconstruction" in params:
            argv += ["--reconstructions", params["reconstruction"]]
        if self.threads is not None:
            argv += ["--threads", str(self.threads)]
        for k, v in overrides.items():
            argv += ["--set", f"{k}={json.dumps(v)}"]
        if rebuild:
            argv.append("--rebuild")
        args = parser.parse_args(argv)
        self.workdir.mkdir(parents=True, exist_ok=True)
        with contextlib.redirect_stdout(io.StringIO()):
            args.func(args)
        return json.loads(out.read_text(encoding="utf-8"))
