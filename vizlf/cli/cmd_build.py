"""``vizlf build``: build (or reuse) a scene's precomputed field and report
its cost: build time, rays/s, memory, size on disk and compression ratio."""

from __future__ import annotations

from vizlf.cli._common import add_scene_argument, load_scene_args, progress


def _build_visibility(session, args) -> int:
    scene, cells = session.scene, session.cells
    with progress(f"{scene.name}: visibility field", "samples") as cb:
        sf = session.visibility(path=args.out, rebuild=args.rebuild, progress=cb)
    est = sf.estimate
    f = sf.fields[0]
    shapes = ", ".join("x".join(map(str, g.cells.shape)) for g in sf.fields)
    print(f"{scene.name}: visibility field {shapes} (nmax {f.nmax}, "
          f"{f.sub_uv}x{f.sub_uv} x {f.sub_st}x{f.sub_st} lines per sample), "
          f"{scene.n_triangles:,} triangles, {cells.n_nonempty:,} non-empty cells "
          f"of {cells.n_cells:,}")
    if sf.built:
        print(f"built in {sf.build_seconds:.2f} s: {est.rays:,} rays, "
              f"{sf.rays_per_second / 1e6:.2f} M rays/s")
    else:
        print(f"reused {sf.path} (scene and settings unchanged; --rebuild to rebuild)")
    print(f"memory: field {est.field_bytes / 2**20:.1f} MiB + build working set "
          f"{est.work_bytes / 2**20:.1f} MiB")
    print(f"on disk: {sf.report.stored_bytes / 2**20:.2f} MiB at {sf.path}, "
          f"compression {sf.report.ratio:.1f}:1 "
          f"({sf.report.raw_bytes / 2**20:.2f} MiB raw)")
    print(sf.report.summary())
    return 0


def _build_lightfield(session, args) -> int:
    from vizlf.cli._relight import build_command
    return build_command(session, args)


# Field kind -> builder(session, args); other fields register here.
FIELDS = {"visibility": _build_visibility, "lightfield": _build_lightfield}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "build", help="build or reuse a scene's precomputed field",
        description="Build the scene's field (or reuse its file if the scene and "
                    "settings are unchanged) and report build time, rays/s, memory, "
                    "size on disk and compression ratio.")
    add_scene_argument(p)
    p.add_argument("--field", choices=sorted(FIELDS), default="visibility",
                   help="which field (default %(default)s)")
    p.add_argument("--out", default=None, metavar="PATH",
                   help="field file (default: in the vizlf cache)")
    p.add_argument("--rebuild", action="store_true", help="build even if the file is valid")
    p.set_defaults(func=run)


def run(args) -> int:
    from vizlf.session import Session
    return FIELDS[args.field](Session(load_scene_args(args)), args)
