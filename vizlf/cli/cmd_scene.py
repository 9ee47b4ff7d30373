"""``vizlf scene MESH --out scene.toml``: write the scene that the other
commands build around a mesh, as a file to edit."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from vizlf.errors import SceneError
from vizlf.cli._common import parse_overrides, step


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "scene", help="write the scene built around a mesh as an editable .toml",
        description="Build the scene that 'vizlf info|build|render|snapshot|app MESH' use "
                    "for a bare mesh (cell grid from the triangle count, a parameterization "
                    "covering the default camera arc, a capture and a new light, both "
                    "fields at modest resolutions), check it, and write it as a scene "
                    "file.  The mesh path in it is relative to the file's folder.")
    p.add_argument("mesh", metavar="MESH",
                   help="a mesh file (any format pymeshlab reads) or sample:NAME")
    p.add_argument("--out", required=True, metavar="FILE.toml",
                   help="scene file to write (atomically; '-' for stdout)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a value of the scene before writing "
                                             "it (VALUE is TOML; repeatable)")
    p.set_defaults(func=run)


def run(args) -> int:
    import tomlkit

    from vizlf._io import atomic_write_text
    from vizlf.geometry import mesh as meshlib
    from vizlf.scene import apply_overrides, mesh_memo_key, mesh_scene_data, scene_from_data

    source = str(args.mesh)
    to_stdout = args.out == "-"
    if not source.startswith("sample:") and not Path(source).is_file():
        raise SceneError(f"{source}: mesh file not found")
    if not to_stdout and Path(args.out).suffix.lower() != ".toml":
        raise SceneError(f"--out {args.out}: expected a .toml file name (the commands "
                         f"read any other suffix as a mesh)")
    overrides = parse_overrides(args.overrides)
    with step(f"loading {source}"):
        mesh = meshlib.load_mesh(source)
    if source.startswith("sample:"):
        written = source
    else:
        folder = Path.cwd() if to_stdout else Path(args.out).resolve().parent
        written = Path(os.path.relpath(Path(source).resolve(), folder)).as_posix()
    data = apply_overrides(mesh_scene_data(written, mesh), overrides, "scene")
    # Validate what will be written, with the mesh found the way the file
    # will find it.
    target = source if source.startswith("sample:") else str(Path(source).resolve())
    check = apply_overrides(data, {"objects[0].mesh": target}, "scene")
    scene_from_data(check, path=Path(args.out if not to_stdout else "scene.toml"),
                    memo={mesh_memo_key(target, None, 0): mesh})
    text = (f"# The scene vizlf builds around {source}, written by 'vizlf scene'.\n"
            f"# Every key: docs/scene-format.md.  Try: vizlf info {args.out}\n\n"
            + tomlkit.dumps(data))
    if to_stdout:
        sys.stdout.write(text)
    else:
        atomic_write_text(args.out, text)
        print(f"wrote {args.out}")
    return 0
