"""``vizlf info [SCENE]``: what a scene holds and what its fields would cost."""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping

import numpy as np

from vizlf.cli._common import add_scene_argument, load_scene_args, step, warn


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "info", help="summarize a scene: objects, cells, 2PPs, lights, field sizes",
        description="Load a scene and print its objects (triangle counts), cells "
                    "(total / non-empty), parameterizations, lights, camera path, the "
                    "share of object pixels the parameterizations cover, and the memory "
                    "each field would take.")
    add_scene_argument(parser)
    parser.add_argument("--json", nargs="?", const="-", default=None, metavar="FILE",
                        help="write the summary as JSON to FILE (default, or '-': stdout) "
                             "instead of the text")
    parser.set_defaults(func=run)


def run(args) -> int:
    from vizlf._io import atomic_write_json

    scene = load_scene_args(args)
    data, message = describe(scene)
    if args.json is None:
        print("\n".join(summary(scene, data)))
    elif args.json == "-":
        json.dump(data, sys.stdout, indent=1)
        print()
    else:
        atomic_write_json(args.json, data)
    if message:
        warn(message)
    return 0


def describe(scene) -> tuple[dict, str | None]:
    """The scene summary as JSON-able data (``vizlf info --json``), and the
    warning when object pixels of the camera path fall outside every
    parameterization."""
    from vizlf.geometry.coverage import check_scene, path_ratio
    from vizlf.geometry.raycast import RayCaster

    with step("cell grids"):
        cells = scene.build_cells()
    cams = scene.cameras()
    with step("coverage of the camera path"):
        caster = RayCaster(scene.meshes)
        try:
            ratio = path_ratio(cams)
            cov, message = check_scene(scene, caster, cams, ratio=ratio)
        finally:
            caster.close()
    per_object = cells.per_object_nonempty
    cp = scene.camera_path
    return {
        "scene": scene.name, "path": str(scene.path), "hash": scene.hash,
        "bounds": scene.bounds.tolist(), "triangles": scene.n_triangles,
        "objects": [{"name": o.name, "triangles": o.mesh.n_triangles, "grid": list(o.grid),
                     "cells_nonempty": int(per_object[k])}
                    for k, o in enumerate(scene.objects)],
        "cells": {"total": cells.n_cells, "nonempty": cells.n_nonempty,
                  "mode": scene.cell_grid, "scene_grid": list(scene.scene_grid)},
        "parameterizations": [
            {"name": tp.name, "shape": list(tp.shape), "samples": tp.n_samples,
             "views_st_inside_uv": int(sum(tp.st_inside_uv(c) for c in cams)),
             **{label: {"centre": r.centre.tolist(), "normal": r.normal.tolist(),
                        "width": r.width, "height": r.height}
                for label, r in (("uv", tp.uv), ("st", tp.st))}}
            for tp in scene.parameterizations],
        "lights": [{"name": lt.name, "role": lt.role, "kind": lt.kind,
                    "position": lt.position.tolist(), "direction": lt.direction.tolist(),
                    "color": lt.color.tolist(), "cutoff": lt.cutoff} for lt in scene.lights],
        "ambient": scene.ambient.tolist(),
        "camera_path": {"kind": cp.kind, "views": len(cams), "size": list(cp.size),
                        "view_angle": cp.view_angle},
        "coverage": {"object_pixels": cov.object_pixels, "outside": cov.outside,
                     "outside_pct": 100.0 * cov.share_outside, "miss_st": cov.miss_st,
                     "miss_uv": cov.miss_uv, "side": cov.side.tolist(), "ratio": ratio},
        "fields": _field_data(scene),
    }, message


def _mib(n: int) -> str:
    return f"{n / 2**20:,.2f} MiB"


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in np.asarray(v)) + ")"


def summary(scene, data: dict | None = None) -> list[str]:
    """The lines ``vizlf info`` prints (``data``: :func:`describe`'s)."""
    d = describe(scene)[0] if data is None else data
    out = [f"scene {scene.name}  ({scene.path})  hash {scene.hash[:16]}",
           f"bounds {_vec(scene.bounds[0])} .. {_vec(scene.bounds[1])}", ""]
    out.append(f"objects: {len(scene.objects)}, {scene.n_triangles:,} triangles")
    for o in d["objects"]:
        line = f"  {o['name']:<16} {o['triangles']:>10,} triangles"
        if scene.cell_grid == "object":
            nx, ny, nz = o["grid"]
            line += (f"   grid {nx}x{ny}x{nz}: {nx * ny * nz:,} cells, "
                     f"{o['cells_nonempty']:,} non-empty")
        out.append(line)
    cells = d["cells"]
    mode = "one grid per object" if scene.cell_grid == "object" else \
        "one grid over the scene " + "x".join(map(str, scene.scene_grid))
    out.append(f"cells: {cells['total']:,} total, {cells['nonempty']:,} non-empty "
               f"({100.0 * cells['nonempty'] / cells['total']:.1f}%), {mode}")
    out.append("")
    out.append(f"parameterizations: {len(scene.parameterizations)}")
    for tp in scene.parameterizations:
        out.append(f"  {tp.name}: {tp.shape[0]}x{tp.shape[1]} uv x {tp.shape[2]}x{tp.shape[3]} "
                   f"st = {tp.n_samples:,} samples")
        for label, r in (("uv", tp.uv), ("st", tp.st)):
            out.append(f"    {label}: centre {_vec(r.centre)} normal {_vec(r.normal)} "
                       f"{r.width:.4g} x {r.height:.4g}")
    out.append("")
    out.append(f"lights: {len(scene.lights)} ({len(scene.capture_lights())} capture, "
               f"{len(scene.new_lights())} new); global ambient {_vec(scene.ambient)}")
    for lt in scene.lights:
        where = {"point": f"at {_vec(lt.position)}", "directional": f"towards {_vec(lt.direction)}",
                 "spot": f"at {_vec(lt.position)} towards {_vec(lt.direction)} "
                         f"cutoff {lt.cutoff:g} deg"}[lt.kind]
        out.append(f"  {lt.name:<12} {lt.role:<7} {lt.kind:<11} {where}  colour {_vec(lt.color)}")
    cp = d["camera_path"]
    out.append("")
    out.append(f"camera path: {cp['kind']}, {cp['views']} views, {cp['size'][0]}x{cp['size'][1]} "
               f"pixels, view angle {cp['view_angle']:g} deg")
    for p in d["parameterizations"]:
        out.append(f"  views with st inside uv ({p['name']}): {p['views_st_inside_uv']}/"
                   f"{cp['views']}")
    cov = d["coverage"]
    out.append(f"  object pixels inside a parameterization: "
               f"{100.0 - cov['outside_pct']:.1f}% of {cov['object_pixels']:,} "
               f"(one ray per {cov['ratio']}x{cov['ratio']} pixels)")
    out.append("")
    out += _field_lines(scene)
    return out


def _plain(value):
    """Scene settings (read-only mappings, tuples) as JSON values."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _field_data(scene) -> dict:
    out = {}
    vis = scene.fields.get("visibility")
    if vis is not None:
        from vizlf.visibility import estimate_build

        su, ss = vis["supersampling"]
        out["visibility"] = {
            **_plain(vis),
            "per_parameterization": [
                {"name": tp.name, "field_bytes": est.field_bytes, "rays": est.rays}
                for tp in scene.parameterizations
                for est in [estimate_build([tp], vis["nmax"], su, ss)]]}
    lf = scene.fields.get("lightfield")
    if lf is not None:
        from vizlf.lightfield import plan_from_scene

        plans = [plan_from_scene(scene, parameterization=k)
                 for k in range(len(scene.parameterizations))]
        out["lightfield"] = {
            "methods": list(lf["methods"]), "prefilter": lf["prefilter"], "hdr": lf["hdr"],
            "per_parameterization": [
                {"name": tp.name, "channel_bytes": dict(plan.channel_bytes()),
                 "total_bytes": plan.total_bytes}
                for tp, plan in zip(scene.parameterizations, plans)]}
    return out


def _field_lines(scene) -> list[str]:
    out = []
    vis = scene.fields.get("visibility")
    if vis is not None:
        from vizlf.visibility import estimate_build

        su, ss = vis["supersampling"]
        out.append(f"visibility field: nmax {vis['nmax']}, supersampling {su}x{su} x {ss}x{ss} "
                   f"= {su**2 * ss**2} rays/sample, filters {', '.join(vis['filters'])}, "
                   f"resampling 1:{vis['ratio']}")
        complete = vis.get("variant") == "complete"
        if complete:
            from vizlf.visibility import Adaptive, estimate_complete

            adaptive = Adaptive(**dict(vis.get("adaptive", {})))
            out.append(f"  variant complete: every cell any line hits, adaptive sampling up "
                       f"to {adaptive.max_lines} lines/sample; nmax caps the lookup")
        for tp in scene.parameterizations:
            if complete:
                est = estimate_complete([tp], su, ss, adaptive)
                out.append(f"  {tp.name}: {tp.n_samples:,} samples; at most "
                           f"{_mib(est.field_bytes)} and {est.rays:,} rays (every sample at "
                           f"its line cap)")
                continue
            est = estimate_build([tp], vis["nmax"], su, ss)
            out.append(f"  {tp.name}: {tp.n_samples:,} samples x {vis['nmax']} x (4 + 2) B = "
                       f"{_mib(est.field_bytes)}; build casts {est.rays:,} rays")
    lf = scene.fields.get("lightfield")
    if lf is not None:
        from vizlf.lightfield import plan_from_scene

        out.append(f"light field: methods {', '.join(lf['methods'])}, prefilter "
                   f"{lf['prefilter']}, {'HDR float16' if lf['hdr'] else '8-bit'}")
        for k, tp in enumerate(scene.parameterizations):
            plan = plan_from_scene(scene, parameterization=k)
            parts = ", ".join(f"{c} {_mib(b)}" for c, b in plan.channel_bytes().items())
            out.append(f"  {tp.name}: {parts}; total {_mib(plan.total_bytes)}")
    if not out:
        out.append("fields: none requested")
    return out
