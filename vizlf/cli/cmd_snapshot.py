"""``vizlf snapshot [SCENE] --out FILE.png [--size WxH]``: the whole viewer
window rendered offscreen (under a private Xvfb when there is no display)."""

from __future__ import annotations

from vizlf.appstate import (FILTERS, METHODS, MODES, RENDER_CHANNELS, SLICE_CHANNELS,
                            SLICE_LAYOUTS)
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
    parser.add_argument("--filter", choices=FILTERS, default=None,
                        help="postfilter (visibility union / light-field interpolation)")
    parser.add_argument("--channel", choices=RENDER_CHANNELS, default=None,
                        help="light-field channel of the 'lightfield' mode")
    parser.add_argument("--method", choices=METHODS, default=None,
                        help="relighting method of the 'relight' and 'deltae' modes")
    parser.add_argument("--nmax", type=int, default=None, help="cells per sample")
    parser.add_argument("--slice-channel", choices=SLICE_CHANNELS, default=None,
                        help="channel of the uv/st slices (default cells)")
    parser.add_argument("--slice-layout", choices=SLICE_LAYOUTS, default=None,
                        help="one slice or a 5x5 mosaic")
    parser.add_argument("--no-select", action="store_true",
                        help="do not select the centre pixel")
    parser.set_defaults(func=run)


def run(args) -> int:
    import sys

    from vizlf.app.main import snapshot

    scene = load_scene_args(args)
    options = {k: v for k, v in (("filter", args.filter), ("channel", args.channel),
                                 ("method", args.method), ("n_max", args.nmax))
               if v is not None}
    w, h = snapshot(scene, args.out, args.size, mode=args.mode, options=options,
                    slice_channel=args.slice_channel, slice_layout=args.slice_layout,
                    select_centre=not args.no_select,
                    announce=lambda d: print(f"vizlf: no display, started Xvfb on {d}",
                                             file=sys.stderr))
    print(f"wrote {args.out} ({w}x{h})")
    return 0
