"""``vizlf bench raycast SCENE``: rays/s of the vizlf wrapper against bare embreex."""

from __future__ import annotations

import numpy as np

from vizlf._io import atomic_write_json
from vizlf.cli._common import (add_scene_argument, format_table, load_scene_args,
                               report_stream, size_arg)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "raycast", help="rays/s of the Embree wrapper vs bare embreex",
        description="Cast the camera rays of the scene's first view (coherent) and "
                    "the visibility-field lines of its first parameterization "
                    "(incoherent) through the vizlf wrapper and through bare embreex, "
                    "single- and multi-threaded; medians over repeats.")
    add_scene_argument(parser)
    parser.add_argument("--size", type=size_arg, default=None, metavar="WxH",
                        help="image size of the camera rays (default: the scene's)")
    parser.add_argument("--samples", type=int, default=4096, metavar="N",
                        help="field samples whose 81 lines are cast (default %(default)s)")
    parser.add_argument("--repeats", type=int, default=5, metavar="R")
    parser.add_argument("--json", metavar="FILE",
                        help="write the rows as JSON to FILE ('-': stdout; the table then "
                             "goes to stderr)")
    parser.set_defaults(func=run)


def ray_sets(scene, size, samples: int, seed: int = 0) -> dict:
    """The benchmark's rays: ``{"camera": (o, d), "field": (o, d)}``."""
    cam = scene.cameras()[0]
    if size is not None:
        cam = cam.with_size(size)
    o, d, _ = cam.rays(1)
    sets = {"camera": (o, d)}
    tp = scene.parameterizations[0]
    rng = np.random.default_rng(seed)
    idx = tp.sample_index_grid()
    idx = idx[rng.choice(len(idx), size=min(samples, len(idx)), replace=False)]
    sets["field"] = tp.sample_lines(idx, 3, 3)
    return sets


def run(args) -> int:
    from vizlf.errors import VizlfError
    from vizlf.geometry.raycast import benchmark

    if args.repeats < 1 or args.samples < 1:
        raise VizlfError("--repeats and --samples: expected positive integers")
    scene = load_scene_args(args)
    rows = []
    for name, (o, d) in ray_sets(scene, args.size, args.samples).items():
        for row in benchmark(scene.meshes, o, d, repeats=args.repeats):
            rows.append({"rays_set": name, **row})
    out = report_stream(args)
    print(f"scene {scene.name}: {scene.n_triangles:,} triangles, "
          f"median of {args.repeats} repeats", file=out)
    print(format_table([
        ("rays", lambda r: r["rays_set"], ""), ("engine", lambda r: r["engine"], ""),
        ("threads", lambda r: r["threads"], "d"), ("rays", lambda r: r["rays"], ",d"),
        ("ms", lambda r: 1e3 * r["median_s"], ".1f"),
        ("Mrays/s", lambda r: r["rays_per_s"] / 1e6, ".2f"),
        ("overhead", lambda r: r.get("overhead"), ".2f")], rows), file=out)
    if args.json:
        atomic_write_json(args.json, {"scene": scene.name, "triangles": scene.n_triangles,
                                      "repeats": args.repeats, "rows": rows})
    return 0
