"""``vizlf plan SCENE``: what a light-field build would compute, and the
sampling rate the scene needs.

Prints the plan derived from the scene's requested methods and lights:
channels (and their storage), rays to cast, memory, and the shading terms
evaluated at capture and at render time.  Builds compute nothing else.
Then the plenoptic-sampling prediction (Chai et al. 2000): from the scene's
depth range along the slab (the bounding box before a build, the stored
depth channel after one), the largest alias-free uv spacing at the st
resolution and image size, the optimal focal depth, and whether the
parameterization's uv resolution is above or below it.
"""

from __future__ import annotations

from vizlf.cli._common import add_scene_argument, load_scene_args, size_arg


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plan", help="light field plan: channels, rays, memory, shading terms, sampling rate",
        description="Derive the light-field plan of a scene from its requested methods "
                    "and lights (fields.lightfield) and print it, with the "
                    "plenoptic-sampling prediction of the uv resolution it needs.")
    add_scene_argument(p)
    p.add_argument("--methods", default=None, metavar="M1,M2",
                   help="methods to plan for instead of the scene's (comma-separated)")
    p.add_argument("--parameterization", default=None, metavar="NAME|INDEX",
                   help="plan this parameterization (default: the scene's)")
    p.add_argument("--size", type=size_arg, default=None, metavar="WxH",
                   help="image size of the pixel footprint on st (default: the camera "
                        "path's)")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="write the plan summary and the prediction as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from vizlf._io import atomic_write_json
    from vizlf.errors import VizlfError
    from vizlf.lightfield import plan_from_scene, scene_bounds
    from vizlf.lightfield.cache import stored_lightfield
    from vizlf.lightfield.sampling import (box_depth_range, field_depth_range,
                                           pixel_footprint, plenoptic_sampling)

    scene = load_scene_args(args)
    which = args.parameterization
    if which is not None and which.isdigit():
        which = int(which)
    plan = plan_from_scene(scene, args.methods, parameterization=which)
    print(f"scene {scene.name}  hash {scene.hash[:16]}")
    print(plan.describe(scene.new_lights()))
    tp = plan.twoplane
    lf = stored_lightfield(scene, plan) if "depth" in plan.channels else None
    if lf is not None:
        (z0, z1), source = field_depth_range(lf), "depth channel"
    else:
        (z0, z1), source = box_depth_range(tp, *scene_bounds(scene)), "bounding box"
    cam = scene.cameras()[0]
    if args.size is not None:
        cam = cam.with_size(args.size)
    summary = {"scene": scene.name, "parameterization": tp.name, "shape": list(plan.shape),
               "channels": list(plan.channels), "bytes": plan.total_bytes,
               "rays": plan.n_rays}
    try:
        pred = plenoptic_sampling(tp, z0, z1, pixel_spacing=pixel_footprint(tp, cam),
                                  source=source)
    except VizlfError:
        # The scene reaches the uv plane: no spacing is alias-free.
        print(f"plenoptic sampling: undefined, the scene's depth range from uv "
              f"({z0:.4g} .. {z1:.4g}, {source}) reaches the uv plane")
        summary["sampling"] = None
    else:
        print(pred.describe())
        summary["sampling"] = pred.to_dict()
    if args.json:
        atomic_write_json(args.json, summary)
    return 0
