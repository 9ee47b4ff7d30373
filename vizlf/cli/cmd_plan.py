"""``vizlf plan SCENE``: what a light-field build would compute.

Prints the plan derived from the scene's requested methods and lights:
channels (and their storage), rays to cast, memory, and the shading terms
evaluated at capture and at render time.  Builds compute nothing else.
"""

from __future__ import annotations

from vizlf.cli._common import add_scene_argument, load_scene_args


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plan", help="light field plan: channels, rays, memory, shading terms",
        description="Derive the light-field plan of a scene from its requested methods "
                    "and lights (fields.lightfield) and print it.")
    add_scene_argument(p)
    p.add_argument("--methods", default=None, metavar="M1,M2",
                   help="methods to plan for instead of the scene's (comma-separated)")
    p.add_argument("--parameterization", default=None, metavar="NAME|INDEX",
                   help="plan this parameterization (default: the scene's)")
    p.set_defaults(func=run)


def run(args) -> int:
    from vizlf.lightfield import plan_from_scene

    scene = load_scene_args(args)
    which = args.parameterization
    if which is not None and which.isdigit():
        which = int(which)
    plan = plan_from_scene(scene, args.methods, parameterization=which)
    print(f"scene {scene.name}  hash {scene.hash[:16]}")
    print(plan.describe(scene.new_lights()))
    return 0
