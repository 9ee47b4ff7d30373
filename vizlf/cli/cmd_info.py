"""``vizlf info [SCENE]``: what a scene holds and what its fields would cost."""

from __future__ import annotations

import numpy as np

from vizlf.cli._common import add_scene_argument, load_scene_args


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "info", help="summarize a scene: objects, cells, 2PPs, lights, field sizes",
        description="Load a scene and print its objects (triangle counts), cells "
                    "(total / non-empty), parameterizations, lights, camera path and "
                    "the memory each field would take.")
    add_scene_argument(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    scene = load_scene_args(args)
    print("\n".join(summary(scene)))
    return 0


def _mib(n: int) -> str:
    return f"{n / 2**20:,.2f} MiB"


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in np.asarray(v)) + ")"


def summary(scene) -> list[str]:
    """The lines ``vizlf info`` prints."""
    out = [f"scene {scene.name}  ({scene.path})  hash {scene.hash[:16]}",
           f"bounds {_vec(scene.bounds[0])} .. {_vec(scene.bounds[1])}", ""]
    cells = scene.build_cells()
    per_object = cells.per_object_nonempty
    out.append(f"objects: {len(scene.objects)}, {scene.n_triangles:,} triangles")
    for k, o in enumerate(scene.objects):
        line = f"  {o.name:<16} {o.mesh.n_triangles:>10,} triangles"
        if scene.cell_grid == "object":
            nx, ny, nz = o.grid
            line += f"   grid {nx}x{ny}x{nz}: {nx * ny * nz:,} cells, {per_object[k]:,} non-empty"
        out.append(line)
    mode = "one grid per object" if scene.cell_grid == "object" else \
        "one grid over the scene " + "x".join(map(str, scene.scene_grid))
    out.append(f"cells: {cells.n_cells:,} total, {cells.n_nonempty:,} non-empty "
               f"({100.0 * cells.n_nonempty / cells.n_cells:.1f}%), {mode}")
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
    cp = scene.camera_path
    cams = scene.cameras()
    out.append("")
    out.append(f"camera path: {cp.kind}, {len(cams)} views, {cp.size[0]}x{cp.size[1]} pixels, "
               f"view angle {cp.view_angle:g} deg")
    for tp in scene.parameterizations:
        inside = sum(tp.st_inside_uv(c) for c in cams)
        out.append(f"  views with st inside uv ({tp.name}): {inside}/{len(cams)}")
    out.append("")
    out += _field_lines(scene)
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
        for tp in scene.parameterizations:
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
