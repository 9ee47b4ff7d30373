"""``vizlf app [SCENE]``: the Qt viewer (linked scene, render, side and slice
views)."""

from __future__ import annotations

from vizlf.cli._common import add_scene_argument, load_scene_args


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "app", help="open the Qt viewer on a scene",
        description="Open the viewer: scene view (meshes, uv/st planes and grids, "
                    "camera frustum, lights, cells), render view (full, culled, "
                    "tracing, light field, relit, hole and ΔE maps), side view, "
                    "uv/st slices, stats and the sample inspector (click a pixel).  "
                    "SIGINT/SIGTERM close it.  The window layout is saved.  "
                    "Needs a display (see 'vizlf snapshot' "
                    "for headless use).")
    add_scene_argument(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from vizlf.app.xvfb import have_display
    from vizlf.errors import VizlfError

    scene = load_scene_args(args)
    if not have_display():
        raise VizlfError("app: no X display (DISPLAY is unset); use 'vizlf snapshot "
                         "SCENE --out FILE.png' to render the window headless")
    import sys

    from vizlf.app.main import run_app

    # Closed by SIGINT/SIGTERM, it raises: the CLI exits 130/143 at once
    # (vizlf._signals).
    return run_app(scene, announce=lambda text: print(text, file=sys.stderr, flush=True))
