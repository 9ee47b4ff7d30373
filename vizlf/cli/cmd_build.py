"""``vizlf build``: build (or reuse) a scene's precomputed field and report
its cost: build time, rays/s, memory, size on disk and compression ratio."""

from __future__ import annotations

import sys

from vizlf.cli._common import (
    add_cluster_arguments, add_scene_argument, cluster_spec, load_scene_args,
    parse_overrides, progress)


def _build_visibility(session, args, builder=None) -> int:
    scene, cells = session.scene, session.cells
    with progress(f"{scene.name}: visibility field", "samples") as cb:
        sf = session.visibility(path=args.out, rebuild=args.rebuild, progress=cb,
                                builder=builder)
    est = sf.estimate
    f = sf.fields[0]
    # From the parameterization, not the arrays: a distributed build leaves
    # the field on disk, and a complete one has no fixed array.
    shapes = ", ".join("x".join(map(str, (*g.parameterization.shape, max(g.nmax, 1))))
                       for g in sf.fields)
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


def _build_lightfield(session, args, builder=None) -> int:
    from vizlf.cli._relight import build_command
    return build_command(session, args, builder=builder)


# Field kind -> command(session, args, builder) and the distributed builder
# class (vizlf.distributed) of that field; other fields register here.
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
    add_cluster_arguments(p, "cast blocks of samples (one zarr chunk each; an interrupted "
                             "build resumes from its finished blocks)")
    p.set_defaults(func=run)


def run(args) -> int:
    spec = cluster_spec(args)
    from vizlf.session import Session

    session = Session(load_scene_args(args))
    scene = session.scene
    if spec.in_process:
        return FIELDS[args.field](session, args)
    from vizlf import distributed as D

    out = args.out
    if out is None:
        out = _default_path(scene, args.field)
        args.out = out
    make = {"visibility": D.visibility_builder, "lightfield": D.lightfield_builder}
    with D.connect(spec) as client:
        print(D.describe(client), file=sys.stderr)
        # load=False: the field goes from the blocks to its file, never whole
        # into this process's memory.
        builder = make[args.field](client, D.SceneRef.of(scene, parse_overrides(
            args.overrides)), out, load=False)
        code = FIELDS[args.field](session, args, builder)
        st = builder.stats
        if st.blocks:
            print(f"blocks: {st.blocks} ({st.computed} cast on the cluster, {st.reused} "
                  f"reused from an interrupted build)")
        builder.finish()
    return code


def _default_path(scene, field: str):
    """The field file of a build without ``--out``: where the one-process
    build puts it, so both reuse each other's files."""
    if field == "visibility":
        from vizlf.visibility import default_field_path, scene_settings
        return default_field_path(scene, scene_settings(scene)["variant"])
    from vizlf.lightfield import default_lightfield_path, plan_from_scene
    return default_lightfield_path(scene, plan_from_scene(scene))
