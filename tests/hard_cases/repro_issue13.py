"""Issue 13's original reproductions, re-run as the issue wrote them.

Each case runs ``vizlf`` in a child process (a fresh folder, its own
``VIZLF_CACHE``), and says what the issue saw, what happens now and whether
that is the behaviour the issue wants.  Prints a table and writes JSON::

    python -m tests.hard_cases.repro_issue13 [--json FILE] [CASE ...]

The tests of ``tests/hard_cases`` hold each class to its contract; this
script is the record that the reported commands themselves are fixed.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from tests._support import child_env
from tests.hard_cases.test_silent_nonsense import KEYFRAMES_SCENE, PLANES_SCENE

CASES = []


def case(issue_saw: str):
    def register(fn):
        CASES.append((fn.__name__, issue_saw, fn))
        return fn
    return register


class Ctx:
    def __init__(self, folder: Path):
        self.dir = folder
        self.env = child_env(extra={"VIZLF_CACHE": str(folder / "cache")})

    def vizlf(self, *args, stdin=None, timeout=600):
        return subprocess.run([sys.executable, "-m", "vizlf", *map(str, args)], cwd=self.dir,
                              env=self.env, capture_output=True, text=True, timeout=timeout,
                              stdin=stdin)

    def write(self, name, text) -> Path:
        path = self.dir / name
        path.write_text(text)
        return path


def last(r) -> str:
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    return lines[-1][:160] if lines else ""


def one_line_error(r, *fragments) -> bool:
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    return r.returncode == 2 and len(lines) == 1 and lines[0].startswith("vizlf: error: ") \
        and "Traceback" not in r.stderr and all(f in lines[0] for f in fragments)


SMALL = """
name = "{name}"
[[objects]]
generator = "sphere"
params = {{ radius = 0.5, resolution = 8 }}
grid = [2, 2, 2]
[[parameterizations]]
facing = [0.0, 0.0, 1.0]
up = [0.0, 1.0, 0.0]
uv = {{ resolution = [2, 2], distance = 8.0, scale = 8.0 }}
st = {{ resolution = [4, 4] }}
[camera_path]
size = [16, 16]
frames = 1
"""


# -- 1. outputs ------------------------------------------------------------

def _rebuild_over_notes(c, *args):
    """``args`` with ``--rebuild`` over a directory holding a user's notes."""
    (c.dir / "d").mkdir()
    (c.dir / "d" / "notes.txt").write_text("keep")
    r = c.vizlf(*args, "--rebuild")
    kept = (c.dir / "d" / "notes.txt").read_text() == "keep"
    return one_line_error(r, "not a vizlf field") and kept, f"{r.returncode} {last(r)}; notes kept {kept}"


@case("notes.txt deleted")
def build_out_dir_rebuild(c):
    return _rebuild_over_notes(c, "build", "default", "--out", "d")


@case("notes.txt deleted")
def build_lightfield_out_dir(c):
    return _rebuild_over_notes(c, "build", "default", "--field", "lightfield", "--out", "d")


@case("notes.txt deleted")
def relight_lf_field_dir_rebuild(c):
    return _rebuild_over_notes(c, "render", "default", "--mode", "relight", "--size", "16x16",
                               "--lf-field", "d", "--out", "x.png")


@case("f.txt turned into a field, original hidden as .f.txt.old-PID")
def build_out_regular_file(c):
    c.write("f.txt", "keep\n")
    r = c.vizlf("build", "default", "--out", "f.txt")
    ok = (c.dir / "f.txt").read_text() == "keep\n" and sorted(os.listdir(c.dir)) == ["cache", "f.txt"] \
        or sorted(os.listdir(c.dir)) == ["f.txt"]
    return one_line_error(r) and ok, f"{r.returncode} {last(r)}; f.txt intact {ok}"


@case("/dev/null replaced with a PNG (as root)")
def render_out_dev_null(c):
    r = c.vizlf("render", "default", "--size", "64x64", "--out", "/dev/null")
    dev = stat.S_ISCHR(os.stat("/dev/null").st_mode)
    return r.returncode == 0 and dev, f"{r.returncode} {last(r)}; /dev/null still a device {dev}"


@case("/dev/stdout symlink replaced, nothing on stdout")
def render_json_dev_stdout(c):
    r = c.vizlf("render", "default", "--size", "16x16", "--out", "x.png", "--json", "/dev/stdout")
    try:
        json.loads(r.stdout[r.stdout.index("{"):])
        printed = True
    except ValueError:
        printed = False
    link = os.path.islink("/dev/stdout")
    return r.returncode == 0 and printed and link, f"{r.returncode}; JSON on stdout {printed}; link kept {link}"


@case("a symlink given as --out replaced by a file")
def render_out_symlink(c):
    c.write("target.png", "old")
    os.symlink("target.png", c.dir / "link.png")
    r = c.vizlf("render", "default", "--size", "16x16", "--out", "link.png")
    ok = os.path.islink(c.dir / "link.png") and (c.dir / "target.png").read_bytes()[:4] == b"\x89PNG"
    return r.returncode == 0 and ok, f"{r.returncode} {last(r)}; link kept, target written {ok}"


@case("a FIFO given as --out replaced by a file")
def render_out_fifo(c):
    fifo = c.dir / "pipe.png"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()), daemon=True)
    reader.start()
    r = c.vizlf("render", "default", "--size", "16x16", "--out", fifo)
    reader.join(30)
    ok = stat.S_ISFIFO(os.stat(fifo).st_mode) and bool(got) and got[0][:4] == b"\x89PNG"
    return r.returncode == 0 and ok, f"{r.returncode} {last(r)}; still a FIFO, PNG read from it {ok}"


@case("--out equal to the scene file overwrote the input")
def render_out_is_the_scene(c):
    scene = c.write("s.toml", SMALL.format(name="s"))
    before = scene.read_text()
    r = c.vizlf("render", scene, "--size", "8x8", "--out", scene)
    return one_line_error(r, "input") and scene.read_text() == before, f"{r.returncode} {last(r)}"


# -- 2. scene names as paths -----------------------------------------------

@case('name = "../../escaped" wrote outside $VIZLF_CACHE; "\\u0000" a traceback')
def hostile_scene_names(c):
    (c.dir / "cache").mkdir()
    results = []
    for i, name in enumerate(["../../escaped", str(c.dir / "absolute"), "a/b", ".",
                              "new\\nline", "nul\\u0000", "x" * 300]):
        scene = c.write(f"n{i}.toml", SMALL.format(name=name))
        r = c.vizlf("build", scene)
        results.append(r.returncode == 0 and "Traceback" not in r.stderr)
    outside = sorted(set(os.listdir(c.dir)) - {"cache"} - {f"n{i}.toml" for i in range(7)})
    escaped = [p for p in (c.dir.parent / "escaped", c.dir / "absolute") if p.exists()]
    return all(results) and not outside and not escaped, \
        f"builds ok {results}; entries outside the cache {outside + escaped}"


# -- 4. tracebacks ---------------------------------------------------------

DEPTH = 600


@case("traceback, exit 1")
def deep_toml_in_scene(c):
    scene = c.write("deep.toml", "x = " + "[" * DEPTH + "]" * DEPTH + "\n")
    r = c.vizlf("info", scene)
    return one_line_error(r, "deep.toml", "nested too deeply"), f"{r.returncode} {last(r)}"


@case("traceback, exit 1")
def deep_toml_in_set(c):
    r = c.vizlf("info", "default", "--set", "name=" + "{a=" * DEPTH + "1" + "}" * DEPTH)
    return one_line_error(r, "--set name", "nested too deeply"), f"{r.returncode} {last(r)}"


@case("traceback, exit 1")
def deep_camera_json(c):
    cam = c.write("deep.json", '{"position": ' + "[" * 5000 + "]" * 5000 + ', "focal_point": [0, 0, 0]}')
    r = c.vizlf("render", "default", "--size", "8x8", "--camera", cam, "--out", "x.png")
    return one_line_error(r, "deep.json", "nested too deeply"), f"{r.returncode} {last(r)}"


@case("traceback, exit 1")
def huge_integer_in_camera_json(c):
    cam = c.write("big.json", '{"position": [' + "9" * 400 + ', 0, 5], "focal_point": [0, 0, 0]}')
    r = c.vizlf("render", "default", "--size", "8x8", "--camera", cam, "--out", "x.png")
    return one_line_error(r, "big.json", "out of range"), f"{r.returncode} {last(r)}"


@case("traceback, exit 1")
def build_out_dot_rebuild(c):
    r = c.vizlf("build", "default", "--out", ".", "--rebuild")
    return one_line_error(r), f"{r.returncode} {last(r)}"


# -- 5. bounds -------------------------------------------------------------

@case("grew past 9.5 GB")
def a_billion_lights(c):
    t0 = time.monotonic()
    r = c.vizlf("render", "default", "--mode", "relight", "--n-lights", "1000000000",
                "--size", "64x64", "--out", "x.png")
    return one_line_error(r, "lights") and not (c.dir / "x.png").exists(), \
        f"{r.returncode} in {time.monotonic() - t0:.1f} s: {last(r)}"


@case("unbounded (4^k triangles)")
def subdivision_bound(c):
    r = c.vizlf("info", "default", "--set", "objects[0].subdivide=10")
    return one_line_error(r, "subdivi"), f"{r.returncode} {last(r)}"


@case("snapshot succeeded where build refuses")
def snapshot_memory_limit(c):
    env = {k: v for k, v in c.env.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkXOpenGLRenderWindow"
    r = subprocess.run([sys.executable, "-m", "vizlf", "snapshot", "default", "--set",
                        "fields.visibility.memory_limit_mib=0.001", "--out", "s.png"],
                       cwd=c.dir, env=env, capture_output=True, text=True, timeout=600)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("vizlf: error:")]
    return r.returncode == 2 and lines and "memory" in lines[0] and not (c.dir / "s.png").exists(), \
        f"{r.returncode} {lines[0][:160] if lines else last(r)}"


# -- 6. signals ------------------------------------------------------------

@case("ignored SIGTERM sent to the process alone; finished 45 s later, exit 0")
def sigterm_to_snapshot_alone(c):
    env = {k: v for k, v in c.env.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(VTK_DEFAULT_OPENGL_WINDOW="vtkXOpenGLRenderWindow", PYTHONUNBUFFERED="1")
    err = open(c.dir / "err.txt", "w+")
    p = subprocess.Popen([sys.executable, "-m", "vizlf", "snapshot", "default", "--out", "s.png"],
                         cwd=c.dir, env=env, stdout=err, stderr=err, start_new_session=True)
    deadline = time.monotonic() + 120
    while "snapshot: getting" not in (c.dir / "err.txt").read_text() and p.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    t0 = time.monotonic()
    os.kill(p.pid, signal.SIGTERM)
    code = p.wait(60)
    took = time.monotonic() - t0
    text = (c.dir / "err.txt").read_text()
    return code == 143 and took <= 1.0 and "Traceback" not in text, \
        f"exit {code} {took:.2f} s after the kill (load {os.getloadavg()[0]:.1f})"


# -- 7. silent nonsense and misleading messages ------------------------------

@case("black image, exit 0, psnr=100 deltaE_mean=0")
def tiny_scale_mesh(c):
    scene = c.write("tiny.toml", """
[[objects]]
generator = "sphere"
scale = 1e-12
[[parameterizations]]
facing = [0.0, 0.0, 1.0]
up = [0.0, 1.0, 0.0]
uv = { resolution = [3, 3] }
st = { resolution = [6, 6] }
""")
    r = c.vizlf("render", scene, "--size", "32x32", "--out", "x.png")
    if r.returncode != 0:
        return False, f"{r.returncode} {last(r)}"
    import numpy as np
    from PIL import Image

    lit = int((np.asarray(Image.open(c.dir / "x.png").convert("RGB")).max(axis=2) > 40).sum())
    return lit > 20, f"exit 0, {lit} lit pixels of 1024"


@case("an empty field built silently")
def planes_a_hair_apart(c):
    scene = c.write("planes.toml", PLANES_SCENE)
    r = c.vizlf("build", scene, "--out", "f.zarr")
    return one_line_error(r, "apart") and not (c.dir / "f.zarr").exists(), f"{r.returncode} {last(r)}"


@case('"file not found"')
def mesh_path_directory_fifo_device(c):
    (c.dir / "m.obj").mkdir()
    os.mkfifo(c.dir / "p.obj")
    out = []
    for mesh, word in (("m.obj", "is a directory"), ("p.obj", "is a FIFO"),
                       ("/dev/zero", "is a character device")):
        scene = c.write("s.toml", f'[[objects]]\nmesh = "{mesh}"\n[[parameterizations]]\n'
                                  'facing = [0, 0, 1]\nuv = { resolution = [2, 2] }\n'
                                  'st = { resolution = [2, 2] }\n')
        r = c.vizlf("info", scene)
        out.append(one_line_error(r, word) and "not found" not in r.stderr)
    return all(out), f"directory, FIFO, device say what they are: {out}"


@case("the message named an internal temporary")
def out_dir_message(c):
    (c.dir / "d").mkdir()
    r = c.vizlf("render", "default", "--size", "8x8", "--out", "d")
    return one_line_error(r, "d: is a directory") and ".tmp" not in r.stderr, f"{r.returncode} {last(r)}"


@case("disk-full errors named no path")
def disk_full_names_the_output(c):
    r = c.vizlf("render", "default", "--size", "16x16", "--out", "/dev/full")
    return one_line_error(r, "/dev/full") and ".tmp" not in r.stderr, f"{r.returncode} {last(r)}"


@case("an error echoed a 12 MB value")
def huge_value_in_an_error(c):
    scene = c.write("huge.toml", SMALL.format(name="h") + f'\ncell_grid = "{"x" * 12_000_000}"\n')
    r = c.vizlf("info", scene)
    return r.returncode == 2 and len(r.stderr) < 1000 and "Traceback" not in r.stderr, \
        f"{r.returncode}, {len(r.stderr)} characters of stderr"


@case("interpolated-keyframe errors named no file or key")
def degenerate_keyframe(c):
    scene = c.write("kf.toml", KEYFRAMES_SCENE)
    r = c.vizlf("info", scene)
    return one_line_error(r, "kf.toml", "keyframes[0]", "view_up"), f"{r.returncode} {last(r)}"


@case('"would need about 0.0 GB"')
def size_100000x1(c):
    r = c.vizlf("render", "default", "--size", "100000x1", "--out", "x.png")
    return one_line_error(r, "100,000") and "0.0 GB" not in r.stderr, f"{r.returncode} {last(r)}"


@case("--out x.jpg silently wrote PNG data")
def jpeg_suffix(c):
    r = c.vizlf("render", "default", "--size", "16x16", "--out", "x.jpg")
    head = (c.dir / "x.jpg").read_bytes()[:3] if (c.dir / "x.jpg").exists() else b""
    jpeg = head == b"\xff\xd8\xff"
    return r.returncode == 0 and jpeg, f"{r.returncode}; JPEG magic {jpeg}"


@case("duplicate light names accepted")
def duplicate_light_names(c):
    r = c.vizlf("info", "default", "--set", 'lights[1].name="key"')
    return one_line_error(r, "two lights are named"), f"{r.returncode} {last(r)}"


@case('camera JSON accepted "30" and true')
def camera_json_types(c):
    out = []
    for name, text, frag in (("s.json", '{"position": [0, 0, 5], "focal_point": [0, 0, 0], '
                              '"view_angle": "30"}', "view_angle"),
                             ("b.json", '{"position": [0, 0, true], "focal_point": [0, 0, 0]}',
                              "position")):
        cam = c.write(name, text)
        r = c.vizlf("render", "default", "--size", "8x8", "--camera", cam, "--out", "x.png")
        out.append(one_line_error(r, name, frag))
    return all(out), f"refused: {out}"


@case('report --frames 0 meant "default"')
def report_frames_0(c):
    r = c.vizlf("report", "default", "--frames", "0", "--out", "r")
    return one_line_error(r, "--frames") and not (c.dir / "r").exists(), f"{r.returncode} {last(r)}"


@case("intensity 1e308 leaked a numpy RuntimeWarning")
def huge_intensity(c):
    r = c.vizlf("render", "default", "--mode", "relight", "--size", "16x16", "--set",
                "lights[0].intensity=1e308", "--out", "r.png")
    return r.returncode == 0 and "RuntimeWarning" not in r.stderr, \
        f"{r.returncode}; RuntimeWarning {'RuntimeWarning' in r.stderr}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", help="names of the cases to run (default all)")
    parser.add_argument("--json", default=None, help="write the results here")
    args = parser.parse_args(argv)
    rows = []
    for name, saw, fn in CASES:
        if args.cases and name not in args.cases:
            continue
        with tempfile.TemporaryDirectory(prefix="vizlf-repro-") as tmp:
            t0 = time.monotonic()
            try:
                ok, now = fn(Ctx(Path(tmp)))
            except Exception as exc:  # noqa: BLE001 - a case that breaks is a finding
                ok, now = False, f"the case itself failed: {type(exc).__name__}: {exc}"[:200]
        rows.append({"case": name, "issue saw": saw, "now": now, "fixed": bool(ok),
                     "seconds": round(time.monotonic() - t0, 1)})
        print(f"{'ok  ' if ok else 'FAIL'} {name}: {now}  (issue: {saw})", flush=True)
    print(f"{sum(r['fixed'] for r in rows)} of {len(rows)} reproductions behave as the issue asks")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0 if all(r["fixed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
