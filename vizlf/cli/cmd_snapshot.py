"""``vizlf snapshot [SCENE] --out FILE.png [--size WxH]``: the whole viewer
window rendered offscreen (under a private Xvfb when there is no display)."""

from __future__ import annotations

from vizlf.appstate import MODES
from vizlf.cli._common import add_scene_argument, load_scene_args, size_arg


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "snapshot", help="render the whole viewer window to a PNG, headless",
        description="Open the viewer offscreen, wait until its fields are built and "
                    "every view is drawn, select the centre pixel of the render view, "
                    "and save a screenshot of the whole window.  Without a display an "
                    "Xvfb server is started for the command and stopped afterwards.")
    add_scene_argument(parser)
    parser.add_argument("--out", required=True, metavar="FILE.png",
                        help="PNG file to write (atomically)")
    parser.add_argument("--size", type=size_arg, default=(1500, 950), metavar="WxH",
                        help="window size (default 1500x950)")
    parser.add_argument("--mode", choices=MODES, default=None,
                        help="render-view mode (default: the app's, 'full')")
    parser.add_argument("--no-select", action="store_true",
                        help="do not select the centre pixel")
    parser.set_defaults(func=run)


def run(args) -> int:
    import sys

    from vizlf.app.main import snapshot

    scene = load_scene_args(args)
    w, h = snapshot(scene, args.out, args.size, mode=args.mode,
                    select_centre=not args.no_select,
                    announce=lambda d: print(f"vizlf: no display, started Xvfb on {d}",
                                             file=sys.stderr))
    print(f"wrote {args.out} ({w}x{h})")
    return 0
