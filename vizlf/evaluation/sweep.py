"""Parameter sweeps: what accuracy costs in time (issue 6).

A sweep measures every point of the cartesian product of a few parameter
values.  The measurement itself is injected (``measure(params) -> dict``):
the command line passes adapters around the benchmark functions of
``vizlf bench visibility`` and ``vizlf bench relight``, so a sweep point is
measured exactly like a benchmark row (same frames, same medians).  This
module owns what is common to every technique: the parameter vocabulary and
how each parameter maps onto the scene file, the grid, resumable storage
(one atomically written JSON file per finished point), ``results.csv`` /
``results.json``, Pareto fronts, budgets and one-parameter-at-a-time
effects.

A sweep directory holds::

    sweep.json          what was swept (technique, scene hash, frames, size)
    points/<id>.json    one finished point each, written atomically
    results.csv         one row per finished point, in grid order
    results.json        the same plus the Pareto fronts and budget choices

An interrupted sweep run again with the same settings measures only the
points without a file; finished points are never recomputed or lost.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

from vizlf._io import atomic_write_json, atomic_write_text
from vizlf.errors import SweepError
from vizlf.vocabulary import FILTERS, METHODS, RECONSTRUCTIONS


# --------------------------------------------------------------------------
# Vocabulary: parameters and metrics of each technique.

@dataclass(frozen=True)
class ParamSpec:
    """One sweepable parameter.

    Attributes
    ----------
    kind : how values are parsed: ``int``, ``res2`` (``16`` or ``16x8``),
        ``res3`` (``12`` or ``12x12x8``), ``float_or_none``, or ``choice``.
    build : True when the value changes what is precomputed (the field is
        rebuilt); False when it only changes how frames are rendered.
    choices : the allowed values of a ``choice`` parameter.
    """

    name: str
    kind: str
    build: bool
    help: str
    choices: tuple = ()


@dataclass(frozen=True)
class Metric:
    """One measured column: a cost (time, memory) or an accuracy figure."""

    name: str
    role: str  # "cost" or "accuracy"
    unit: str
    label: str
    higher_is_better: bool = False


@dataclass(frozen=True)
class Technique:
    """What a technique sweeps and measures.

    Attributes
    ----------
    error : the headline accuracy metric (lower is better) of the plots.
    frame : the ms-per-frame column; ``stages`` its parts.
    build, memory, disk : the precomputation cost columns.
    accuracy_extra : secondary accuracy columns drawn in the one-parameter plots.
    reference : the ms per frame of the baseline renderer (brute force, ray
        tracing) measured in the same run.
    """

    name: str
    params: Mapping[str, ParamSpec]
    metrics: tuple[Metric, ...]
    error: str
    frame: str
    stages: tuple[str, ...]
    build: str
    memory: str
    disk: str
    accuracy_extra: tuple[str, ...] = field(default=())
    reference: str | None = None  # ms per frame of the baseline renderer

    def metric(self, name: str) -> Metric:
        for m in self.metrics:
            if m.name == name:
                return m
        raise KeyError(name)



_RES = {
    "uv": ParamSpec("uv", "res2", True, "uv resolution (16 or 16x8), every parameterization"),
    "st": ParamSpec("st", "res2", True, "st resolution (16 or 16x8), every parameterization"),
}
_VIS_PARAMS = {
    **_RES,
    "nmax": ParamSpec("nmax", "int", True, "cells kept per sample (N_max)"),
    "sub": ParamSpec("sub", "int", True, "supersampling sub-grid k: k x k lines on uv "
                     "and on st (3 = the thesis's 81 rays)"),
    "grid": ParamSpec("grid", "res3", True, "cell grid per object (12 or 12x12x8)"),
    "filter": ParamSpec("filter", "choice", False, "resampling filter", FILTERS),
    "ratio": ParamSpec("ratio", "int", False, "resampling ratio 1:R"),
    "temporal": ParamSpec("temporal", "int", False, "keep the marks of the last N frames"),
}
#: What any field costs to build and keep.
_FIELD_COSTS = (
    Metric("build_s", "cost", "s", "field build time"),
    Metric("field_mib", "cost", "MiB", "field size in memory"),
    Metric("disk_mib", "cost", "MiB", "field size on disk (compressed)"),
)
_VIS_METRICS = (
    *_FIELD_COSTS,
    Metric("cells_s", "cost", "s", "cell grid build time"),
    Metric("rays", "cost", "rays", "rays cast to build the field"),
    Metric("ms_lookup", "cost", "ms", "resample + mark"),
    Metric("ms_list", "cost", "ms", "triangle list"),
    Metric("ms_render", "cost", "ms", "VTK render + read-back"),
    Metric("ms_total", "cost", "ms", "ms per frame"),
    Metric("ms_brute", "cost", "ms", "brute force ms per frame"),
    Metric("time_pct", "cost", "%", "% of brute force time"),
    Metric("ms_trace", "cost", "ms", "visibility tracing ms per frame (same ratio)"),
    Metric("rel_pct", "cost", "% of brute force", "frame time against brute force "
           "(same run)"),
    Metric("ms_norm", "cost", "ms", "ms per frame, load-normalized"),
    Metric("holes_pct", "accuracy", "% of object pixels", "hole pixels"),
    Metric("missed_cells", "accuracy", "cells", "missed visible cells per frame"),
    Metric("overdraw_cells", "accuracy", "cells", "marked hidden cells per frame"),
    Metric("cells", "accuracy", "cells", "cells marked per frame"),
    Metric("cells_pct", "accuracy", "%", "% of non-empty cells marked"),
    Metric("triangles", "accuracy", "triangles", "triangles sent per frame"),
    Metric("trace_holes_pct", "accuracy", "% of object pixels",
           "visibility tracing hole pixels (same ratio)"),
)
_LF_PARAMS = {
    **_RES,
    "prefilter": ParamSpec("prefilter", "int", True, "prefilter k (k x k lines on uv and "
                           "on st per sample; 1 = point sampling)"),
    "filter": ParamSpec("filter", "choice", False, "resampling filter", FILTERS),
}
_RELIGHT_PARAMS = {
    **_LF_PARAMS,
    "method": ParamSpec("method", "choice", True, "relighting method (Table 4.1); the "
                        "field holds only the channels it needs", METHODS),
    "depth_threshold": ParamSpec("depth_threshold", "float_or_none", False,
                                 "reject neighbours whose depth differs by more than "
                                 "this times the scene diagonal (none = off)"),
    "lights": ParamSpec("lights", "int", False, "number of new lights"),
    "reconstruction": ParamSpec("reconstruction", "choice", True, "which samples a ray "
                                "reads (the depth reconstruction needs the depth channel)",
                                RECONSTRUCTIONS),
}
_LF_METRICS = (
    *_FIELD_COSTS,
    Metric("ms_rays", "cost", "ms", "camera rays"),
    Metric("ms_resample", "cost", "ms", "resample"),
    Metric("ms_intersection", "cost", "ms", "intersection"),
    Metric("ms_normal", "cost", "ms", "normal"),
    Metric("ms_shading", "cost", "ms", "shading"),
    Metric("ms_total", "cost", "ms", "ms per frame"),
    Metric("ms_reference", "cost", "ms", "Embree ray-traced reference ms per frame"),
    Metric("rel_pct", "cost", "% of ray tracing", "frame time against the ray-traced "
           "reference (same run)"),
    Metric("ms_norm", "cost", "ms", "ms per frame, load-normalized"),
    Metric("deltaE_mean", "accuracy", "ΔE00", "CIEDE2000 mean"),
    Metric("deltaE_p95", "accuracy", "ΔE00", "CIEDE2000 95th percentile"),
    Metric("deltaE_mean_band", "accuracy", "ΔE00", "CIEDE2000 mean, silhouette band"),
    Metric("deltaE_mean_interior", "accuracy", "ΔE00", "CIEDE2000 mean, interior"),
    Metric("psnr", "accuracy", "dB", "PSNR", higher_is_better=True),
    Metric("normal_err_mean", "accuracy", "deg", "normal error mean"),
    Metric("normal_err_p95", "accuracy", "deg", "normal error 95th percentile"),
    Metric("point_err_mean", "accuracy", "of scene size", "intersection error mean"),
    Metric("point_err_p95", "accuracy", "of scene size", "intersection error 95th pct."),
    Metric("coverage_mismatch_pct", "accuracy", "% of pixels", "coverage mismatch"),
    Metric("uncovered_pct", "accuracy", "% of object pixels",
           "object pixels outside the light field's overlap (counted as errors)"),
)
_LF_STAGES = ("ms_rays", "ms_resample", "ms_intersection", "ms_normal", "ms_shading")

TECHNIQUES: dict[str, Technique] = {
    "visibility": Technique("visibility", _VIS_PARAMS, _VIS_METRICS, "holes_pct", "ms_total",
                            ("ms_lookup", "ms_list", "ms_render"), "build_s", "field_mib",
                            "disk_mib", ("missed_cells", "overdraw_cells"), "ms_brute"),
    "lightfield": Technique("lightfield", _LF_PARAMS, _LF_METRICS, "deltaE_mean", "ms_total",
                            _LF_STAGES, "build_s", "field_mib", "disk_mib",
                            ("deltaE_p95", "psnr"), "ms_reference"),
    "relight": Technique("relight", _RELIGHT_PARAMS, _LF_METRICS, "deltaE_mean", "ms_total",
                         _LF_STAGES, "build_s", "field_mib", "disk_mib",
                         ("deltaE_p95", "normal_err_mean"), "ms_reference"),
}


def technique(name: str) -> Technique:
    """The :class:`Technique` called ``name``."""
    if name not in TECHNIQUES:
        raise SweepError(f"technique: expected one of {', '.join(TECHNIQUES)}, got {name!r}")
    return TECHNIQUES[name]


# --------------------------------------------------------------------------
# Parsing ``NAME=V1,V2,...``.

def _parse_value(spec: ParamSpec, text: str):
    t = text.strip().lower()
    try:
        if spec.kind == "int":
            v = int(t)
            if v < 1:
                raise ValueError
            return v
        if spec.kind in ("res2", "res3"):
            n = 2 if spec.kind == "res2" else 3
            parts = [int(x) for x in t.split("x")]
            if len(parts) == 1:
                parts = parts * n
            if len(parts) != n or min(parts) < 1:
                raise ValueError
            return parts
        if spec.kind == "float_or_none":
            if t in ("none", "off"):
                return None
            v = float(t)
            if not math.isfinite(v) or v <= 0:
                raise ValueError
            return v
    except ValueError:
        pass
    else:
        if spec.kind == "choice":
            for c in spec.choices:
                if c.lower() == t:
                    return c
    expected = {"int": "a positive integer", "res2": "N or NxM with positive integers",
                "res3": "N or NxMxK with positive integers",
                "float_or_none": "a positive number or none",
                "choice": "one of " + ", ".join(spec.choices)}[spec.kind]
    raise SweepError(f"--param {spec.name}: expected {expected}, got {text.strip()!r}")


def parse_param(tech: Technique, text: str) -> tuple[str, list]:
    """``"uv=8,16x8"`` -> ``("uv", [[8, 8], [16, 8]])`` (values validated)."""
    name, sep, values = str(text).partition("=")
    name = name.strip()
    if not sep or not name:
        raise SweepError(f"--param {text}: expected NAME=V1,V2,...")
    if name not in tech.params:
        raise SweepError(f"--param {name}: not a {tech.name} parameter (expected one of "
                         f"{', '.join(tech.params)})")
    items = [v for v in values.split(",") if v.strip()]
    if not items:
        raise SweepError(f"--param {name}: expected at least one value")
    out = []
    for v in items:
        p = _parse_value(tech.params[name], v)
        if p in out:
            raise SweepError(f"--param {name}: value {v.strip()!r} given twice")
        out.append(p)
    return name, out


def parse_grid(tech: Technique, items: Sequence[str]) -> dict[str, list]:
    """Several ``--param`` texts -> ``{name: values}`` (each name once)."""
    grid: dict[str, list] = {}
    for text in items:
        name, values = parse_param(tech, text)
        if name in grid:
            raise SweepError(f"--param {name}: given twice")
        grid[name] = values
    if not grid:
        raise SweepError("expected at least one --param NAME=V1,V2,...")
    return grid


def normalize_grid(tech: Technique, grid: Mapping[str, Sequence]) -> dict[str, list]:
    """``grid`` with each value in its canonical form (``16`` -> ``[16, 16]``
    for a resolution), validated like command-line values."""
    out = {}
    for name, values in grid.items():
        if name not in tech.params:
            raise SweepError(f"{name}: not a {tech.name} parameter (expected one of "
                             f"{', '.join(tech.params)})")
        out[name] = [_parse_value(tech.params[name], format_value(v)) for v in values]
        if not out[name]:
            raise SweepError(f"{name}: expected at least one value")
    return out


def format_value(v) -> str:
    """A parameter value as it is written in CSV cells and labels."""
    if v is None:
        return "none"
    if isinstance(v, list):
        return str(v[0]) if len(set(v)) == 1 else "x".join(str(x) for x in v)
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def label(params: Mapping) -> str:
    """``uv=16 st=32 filter=none``: a point named by its parameters."""
    return " ".join(f"{k}={format_value(v)}" for k, v in params.items())


# --------------------------------------------------------------------------
# The grid.

def points(tech: Technique, grid: Mapping[str, list]) -> list[dict]:
    """The cartesian product, build parameters varying slowest so that
    consecutive points share a precomputed field."""
    for name in grid:
        if name not in tech.params:
            raise SweepError(f"{name}: not a {tech.name} parameter")
    names = sorted(grid, key=lambda n: (not tech.params[n].build, list(grid).index(n)))
    return [dict(zip(names, combo)) for combo in itertools.product(*(grid[n] for n in names))]


def build_key(tech: Technique, params: Mapping) -> tuple:
    """The part of a point that decides the precomputed field."""
    return tuple((k, json.dumps(v)) for k, v in params.items() if tech.params[k].build)


def point_id(params: Mapping) -> str:
    """A stable file name for a point (independent of the key order)."""
    text = json.dumps(dict(params), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def baseline_of(grid: Mapping[str, list], given: Mapping | None = None) -> dict:
    """The point the one-parameter plots hold fixed: the first listed value
    of each parameter unless ``given``."""
    base = {k: v[0] for k, v in grid.items()}
    for k, v in (given or {}).items():
        if k not in grid or v not in grid[k]:
            raise SweepError(f"baseline {k}={format_value(v)}: not among the swept values")
        base[k] = v
    return base


def scene_overrides(scene, tech: Technique, params: Mapping) -> dict:
    """Dotted-key overrides (:func:`vizlf.scene.load_scene`) that give the
    scene of a point; runtime parameters change nothing in the scene."""
    out: dict = {}
    for k, v in params.items():
        if k in ("uv", "st"):
            for i in range(len(scene.parameterizations)):
                out[f"parameterizations[{i}].{k}.resolution"] = list(v)
        elif k == "grid":
            if scene.cell_grid == "scene":
                out["scene_grid"] = list(v)
            else:
                for i in range(len(scene.objects)):
                    out[f"objects[{i}].grid"] = list(v)
        elif k == "nmax" and tech.name == "visibility":
            out["fields.visibility.nmax"] = v
        elif k == "sub":
            out["fields.visibility.supersampling"] = [v, v]
        elif k == "prefilter":
            out["fields.lightfield.prefilter"] = v
        elif k == "method":
            out["fields.lightfield.methods"] = [v]
    if tech.name == "lightfield":
        # Plain light field rendering: the field holds A0's channels only.
        out["fields.lightfield.methods"] = ["A0"]
    return out


# --------------------------------------------------------------------------
# Running and storing.

def _check_values(tech: Technique, params, values: Mapping) -> dict:
    out = {}
    for m in tech.metrics:
        v = values.get(m.name)
        if v is None:
            out[m.name] = None  # not applicable to this point (e.g. normals of A0)
            continue
        v = float(v)
        if not math.isfinite(v):
            raise SweepError(f"{label(params)}: {m.name} is {v} (measurements must be "
                             f"finite)")
        out[m.name] = v
    return out


def _read_point(path: Path) -> dict | None:
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or not {"id", "params", "values"} <= rec.keys():
        return None
    return rec


def _check_meta(out: Path, meta: Mapping) -> None:
    path = out / "sweep.json"
    if path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = None
        if old != dict(meta):
            diff = sorted(k for k in set(meta) | set(old or {})
                          if (old or {}).get(k) != meta.get(k))
            raise SweepError(f"{out}: holds a sweep with other settings ({', '.join(diff)} "
                             f"differ); use another --out directory or --restart")
    else:
        atomic_write_json(path, dict(meta))


def finished(out_dir) -> dict[str, dict]:
    """The finished points of a sweep directory, by id."""
    d = Path(out_dir) / "points"
    recs = {}
    for p in sorted(d.glob("*.json")) if d.is_dir() else ():
        rec = _read_point(p)
        if rec is not None and rec["id"] == p.stem:
            recs[rec["id"]] = rec
    return recs


def measure_point(measure: Callable[[dict], Mapping], params: dict) -> tuple[dict, dict]:
    """One point's measurements and who measured them
    (:func:`vizlf.distributed.worker_info`, plus ``seconds``: the point's
    wall time in that process): the task of a distributed sweep."""
    import time

    from vizlf.distributed import worker_info

    t0 = time.perf_counter()
    values = dict(measure(dict(params)))
    return values, {**worker_info(), "seconds": time.perf_counter() - t0}


def run_sweep(tech: Technique, grid: Mapping[str, list],
              measure: Callable[[dict], Mapping], out_dir, *, meta: Mapping,
              baseline: Mapping | None = None,
              progress: Callable[[int, int], None] | None = None,
              client=None) -> dict:
    """Measure every point of ``grid`` not yet finished in ``out_dir``.

    Parameters
    ----------
    tech : the technique (:data:`TECHNIQUES`).
    grid : ``{name: [values]}``.
    measure : ``measure(params) -> {metric: value}`` for one point (missing
        or None = not applicable; any other value must be finite).
    out_dir : the sweep directory (created).
    meta : JSON-able description of what stays fixed (scene hash, frames,
        size ...); a directory holding another sweep is refused.
    baseline : the point held fixed by one-parameter views (default: first
        values).
    progress : ``progress(done, total)``, called once before the first
        measurement and after each one.  An exception raised anywhere
        (including in ``progress``) keeps every point finished so far.
    client : a ``distributed.Client``: the points run as parallel tasks on
        its cluster (``measure`` must then be picklable, e.g.
        :class:`vizlf.cli.cmd_sweep.PointMeasure`); finished points are
        written here, by this process, as they arrive; an exception cancels
        the others (:func:`vizlf.distributed.run_tasks`).  None: one after
        the other in this process.

    Each point's record names the worker, host, process and threads that
    measured it (``worker``).

    Returns
    -------
    dict : the ``results.json`` content.
    """
    out = Path(out_dir)
    grid = normalize_grid(tech, grid)
    full_meta = {**dict(meta), "technique": tech.name}
    _check_meta(out, full_meta)
    todo = points(tech, grid)
    base = baseline_of(grid, None if baseline is None else
                       {k: normalize_grid(tech, {k: [v]})[k][0] for k, v in baseline.items()})
    recs = finished(out)
    ids = [point_id(p) for p in todo]
    done = sum(i in recs for i in ids)
    if progress is not None:
        progress(done, len(todo))
    pending = [(pid, params) for pid, params in zip(ids, todo) if pid not in recs]

    def finish(j: int, result: tuple[dict, dict]) -> None:
        nonlocal done
        pid, params = pending[j]
        values, worker = result
        rec = {"id": pid, "params": params, "label": label(params),
               "values": _check_values(tech, params, values), "worker": worker}
        atomic_write_json(out / "points" / f"{pid}.json", rec)
        recs[pid] = rec
        done += 1
        write_results(out, tech, grid, [recs[i] for i in ids if i in recs], full_meta, base)
        if progress is not None:
            progress(done, len(todo))

    if client is None:
        for j, (_, params) in enumerate(pending):
            finish(j, measure_point(measure, params))
    else:
        from functools import partial

        from vizlf.distributed import run_tasks
        # Points of one build key on one worker: it builds their field once.
        run_tasks(client, partial(measure_point, measure), [p for _, p in pending], finish,
                  groups=[build_key(tech, p) for _, p in pending])
    return write_results(out, tech, grid, [recs[i] for i in ids], full_meta, base)


def relative_time(tech: Technique, values: Mapping) -> float | None:
    """Frame time in % of the reference renderer measured in the same run:
    steadier than milliseconds on a shared machine, whose load moves both."""
    f, ref = values.get(tech.frame), values.get(tech.reference) if tech.reference else None
    return 100.0 * f / ref if f is not None and ref else None


def write_results(out_dir, tech: Technique, grid: Mapping[str, list], records: list,
                  meta: Mapping, baseline: Mapping, *, reference_ms: float | None = None
                  ) -> dict:
    """Write ``results.csv`` and ``results.json`` atomically; returns the latter.

    ``reference_ms`` is the quiet reference time of the load-normalized
    frame times (default: the fastest reference run among ``records``; a
    report passes the fastest over all its sweeps of the same scene).
    """
    out = Path(out_dir)
    for r in records:
        r["values"]["rel_pct"] = relative_time(tech, r["values"])
    # Every point renders the reference's same workload (same frames, size and
    # scene), so its fastest measurement is the least disturbed by the load of
    # the machine; scaling each point's same-run ratio by it gives a frame time
    # that the load of the moment moves much less than raw milliseconds.
    refs = [r["values"].get(tech.reference) for r in records] if tech.reference else []
    refs = [v for v in refs if v]
    quiet = reference_ms if reference_ms is not None else (min(refs) if refs else None)
    for r in records:
        rel = r["values"]["rel_pct"]
        r["values"]["ms_norm"] = None if rel is None or quiet is None else rel * quiet / 100.0
    atomic_write_text(out / "results.csv", to_csv(tech, grid, records))
    front = pareto_ids(tech, records, tech.frame)
    result = {"meta": dict(meta), "technique": tech.name,
              "grid": {k: list(v) for k, v in grid.items()},
              "baseline": dict(baseline),
              "metrics": {m.name: {"role": m.role, "unit": m.unit, "label": m.label,
                                   "higher_is_better": m.higher_is_better}
                          for m in tech.metrics},
              "points": records,
              "pareto_frame": front,
              "pareto_relative": pareto_ids(tech, records, "rel_pct"),
              "pareto_build": pareto_ids(tech, records, tech.build),
              "pareto_memory": pareto_ids(tech, records, tech.memory),
              "reference_quiet_ms": quiet,
              "budgets": _budgets(tech, records, tech.frame),
              "budgets_normalized": _budgets(tech, records, "ms_norm")}
    atomic_write_json(out / "results.json", result)
    return result


def _budgets(tech: Technique, records: list, cost: str) -> dict:
    return {str(b): (r["id"] if r else None)
            for b, r in ((b, best_within(tech, records, b, cost=cost)) for b in BUDGETS_MS)}


def to_csv(tech: Technique, grid: Mapping[str, list], records: list) -> str:
    """One row per record: id, the parameters, then every metric."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(points(tech, {k: v[:1] for k, v in grid.items()})[0])
    w.writerow(["id", *names, *(m.name for m in tech.metrics)])
    for r in records:
        vals = r["values"]
        w.writerow([r["id"], *(format_value(r["params"][n]) for n in names),
                    *("" if vals.get(m.name) is None else repr(vals[m.name])
                      for m in tech.metrics)])
    return buf.getvalue()


def load_results(out_dir) -> dict:
    """``results.json`` of a sweep directory."""
    path = Path(out_dir) / "results.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SweepError(f"{path}: cannot read sweep results ({exc})") from None


# --------------------------------------------------------------------------
# Reading the results.

BUDGETS_MS = (10.0, 30.0, 100.0)


def _value(r: Mapping, name: str) -> float | None:
    return r["values"].get(name)


def pareto_front(costs: Sequence[float], errors: Sequence[float]) -> list[bool]:
    """Which points no other point dominates (lower or equal cost *and*
    error, one of them strictly lower).  Both are minimized."""
    pts = list(zip(costs, errors))
    return [not any(c2 <= c and e2 <= e and (c2 < c or e2 < e) for c2, e2 in pts)
            for c, e in pts]


def pareto_ids(tech: Technique, records: list, cost: str, error: str | None = None
               ) -> list[str]:
    """Ids of the Pareto-optimal records for ``cost`` against ``error``
    (default the technique's headline error), in increasing cost."""
    error = error or tech.error
    sign = -1.0 if tech.metric(error).higher_is_better else 1.0
    use = [r for r in records if _value(r, cost) is not None and _value(r, error) is not None]
    mask = pareto_front([_value(r, cost) for r in use], [sign * _value(r, error) for r in use])
    front = [r for r, m in zip(use, mask) if m]
    return [r["id"] for r in sorted(front, key=lambda r: (_value(r, cost), r["id"]))]


def best_within(tech: Technique, records: list, budget_ms: float,
                error: str | None = None, cost: str | None = None) -> dict | None:
    """The most accurate record whose frame time (``cost``, default the
    technique's ms per frame) is within ``budget_ms`` (ties: the faster
    one); None if none is."""
    error = error or tech.error
    cost = cost or tech.frame
    sign = -1.0 if tech.metric(error).higher_is_better else 1.0
    ok = [r for r in records if _value(r, cost) is not None
          and _value(r, error) is not None and _value(r, cost) <= budget_ms]
    if not ok:
        return None
    return min(ok, key=lambda r: (sign * _value(r, error), _value(r, cost)))


def one_at_a_time(records: list, name: str, baseline: Mapping) -> list[dict]:
    """The records equal to ``baseline`` except for parameter ``name``, in
    the order of the swept values (the baseline itself included)."""
    out = [r for r in records
           if all(r["params"][k] == v for k, v in baseline.items() if k != name)]
    return out


def knob_effects(tech: Technique, records: list, grid: Mapping[str, list],
                 baseline: Mapping, error: str | None = None, cost: str | None = None
                 ) -> list[dict]:
    """For each parameter and each of its non-baseline values, holding the
    others at the baseline: the change of error and of frame and build time.

    ``gain_per_ms`` is the error removed per added millisecond of frame time
    (positive = the knob buys accuracy; only defined when the frame gets
    slower by more than 0.05 ms).  ``cost`` is the frame time column
    (default the technique's measured ms per frame).
    """
    error = error or tech.error
    cost = cost or tech.frame
    sign = -1.0 if tech.metric(error).higher_is_better else 1.0
    by_id = {point_id(r["params"]): r for r in records}
    base = by_id.get(point_id(baseline))
    rows = []
    if base is None:
        return rows
    for name, values in grid.items():
        for v in values:
            if v == baseline[name]:
                continue
            r = by_id.get(point_id({**baseline, name: v}))
            if r is None:
                continue
            de = sign * (_value(base, error) - _value(r, error))
            if _value(r, cost) is None or _value(base, cost) is None:
                continue
            dms = _value(r, cost) - _value(base, cost)
            dbuild = (_value(r, tech.build) or 0.0) - (_value(base, tech.build) or 0.0)
            rows.append({"param": name, "from": baseline[name], "to": v,
                         "error": _value(r, error), "error_gain": de, "ms": _value(r, cost),
                         "ms_added": dms, "build_s_added": dbuild,
                         "gain_per_ms": de / dms if dms > 0.05 else None})
    return rows
