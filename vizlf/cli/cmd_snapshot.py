"""``vizlf snapshot [SCENE] --out FILE.png [--size WxH] [--frame K | --camera FILE]
[--panel NAME] [--deterministic]``: the viewer window (or one panel) rendered
offscreen (under a private Xvfb when there is no display)."""

from __future__ import annotations

from vizlf.appstate import PANELS, RENDER_CHANNELS, SLICE_CHANNELS, SLICE_LAYOUTS
from vizlf.cli._common import add_scene_argument, load_scene_args, note, size_arg
from vizlf.vocabulary import FILTERS, METHODS, VIEWER_MODES


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "snapshot", help="render the whole viewer window to a PNG, headless",
        description="Open the viewer offscreen, wait until the fields the view needs "
                    "are built (or read from the cache) and every view is drawn (by "
                    "default the views show every field the scene builds), select "
                    "the centre pixel of the render view, and save a screenshot of the "
                    "whole window or one panel.  Without a display an Xvfb server is "
                    "started for the command and stopped afterwards.  With "
                    "--deterministic two runs write byte-identical PNGs.")
    add_scene_argument(parser)
    parser.add_argument("--out", required=True, metavar="FILE.png",
                        help="PNG file to write (atomically)")
    parser.add_argument("--size", type=size_arg, default=(1360, 700), metavar="WxH",
                        help="window size, or the panel's with --panel (default "
                             "1360x700, fits a 1366x768 screen)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--frame", type=int, default=None, metavar="K",
                       help="camera K (from 0) of the scene's camera path (default 0)")
    where.add_argument("--camera", default=None, metavar="FILE.json",
                       help="camera file (JSON with position, focal_point, view_up, "
                            "view_angle), as for 'vizlf render'")
    parser.add_argument("--panel", choices=PANELS, default=None,
                        help="write this panel alone, --size large (default: the whole "
                             "window)")
    parser.add_argument("--deterministic", action="store_true",
                        help="hide the timings (and anything else that varies between "
                             "runs), so that two runs write the same bytes")
    parser.add_argument("--mode", choices=VIEWER_MODES, default=None,
                        help="render-view mode (default: culled when the scene builds a "
                             "visibility field, else full)")
    parser.add_argument("--filter", choices=FILTERS, default=None,
                        help="postfilter (default: the scene's first)")
    parser.add_argument("--channel", choices=RENDER_CHANNELS, default=None,
                        help="light-field channel of the 'lightfield' mode")
    parser.add_argument("--method", choices=METHODS, default=None,
                        help="relighting method of the 'relight' and 'deltae' modes "
                             "(default: the scene's first)")
    parser.add_argument("--nmax", type=int, default=None,
                        help="cells per sample (default: the scene's)")
    parser.add_argument("--slice-channel", choices=SLICE_CHANNELS, default=None,
                        help="channel of the uv/st slices (default: radiance when the "
                             "scene builds a light field, else cells)")
    parser.add_argument("--slice-layout", choices=SLICE_LAYOUTS, default=None,
                        help="one slice or a 5x5 mosaic")
    parser.add_argument("--no-select", action="store_true",
                        help="do not select the centre pixel")
    parser.set_defaults(func=run)


def run(args) -> int:
    import argparse

    from vizlf.app.main import snapshot
    from vizlf.cli.cmd_render import camera_of

    scene = load_scene_args(args)
    camera = None if args.camera is None else camera_of(
        argparse.Namespace(camera=args.camera, frame=None, size=None), scene)
    _warn_outside(scene, camera, args.frame)
    options = {k: v for k, v in (("filter", args.filter), ("channel", args.channel),
                                 ("method", args.method), ("n_max", args.nmax))
               if v is not None}
    # SIGINT or SIGTERM raise out of it once the window and Xvfb are closed
    # (nothing written): the CLI exits 130/143 (vizlf._signals).
    w, h = snapshot(scene, args.out, args.size, mode=args.mode, options=options,
                    slice_channel=args.slice_channel, slice_layout=args.slice_layout,
                    select_centre=not args.no_select, frame=args.frame, camera=camera,
                    panel=args.panel, deterministic=args.deterministic,
                    announce=lambda d: note(f"no display, started Xvfb on {d}"),
                    note=note)
    print(f"wrote {args.out} ({w}x{h})")
    return 0


def _warn_outside(scene, camera, frame) -> None:
    """Warn when object pixels of the shown view fall outside every
    parameterization (what to change included)."""
    from vizlf.cli._common import warn
    from vizlf.geometry.coverage import check_scene
    from vizlf.geometry.raycast import RayCaster

    if camera is None:
        cams, k = scene.cameras(), frame or 0
        if not 0 <= k < len(cams):
            return  # the snapshot refuses the frame, in one line
        camera = cams[k]
    caster = RayCaster(scene.meshes)
    try:
        message = check_scene(scene, caster, [camera], "this view")[1]
    finally:
        caster.close()
    if message:
        warn(message)
