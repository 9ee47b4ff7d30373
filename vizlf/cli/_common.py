"""Helpers shared by the subcommands: scene argument, ``--set`` overrides,
sizes, progress bars."""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time
import tomllib
from dataclasses import dataclass, field

import numpy as np

from vizlf._io import not_a_file
from vizlf._validation import check_int, check_positive, format_bytes
from vizlf.errors import MemoryLimitError, SceneError, VizlfError


def resolve_scene(name_or_path: str):
    """A bundled scene name (``turtles``), a path to a ``.toml`` file, or a
    mesh (a file pymeshlab reads, or ``sample:NAME``) around which
    :func:`vizlf.scene.load_scene` builds a scene.  Paths come back as
    :class:`~pathlib.Path`, samples as the string."""
    from vizlf.scenes import scene_file

    text = str(name_or_path)
    if text.startswith("sample:"):
        return text
    p = scene_file(text)
    if not p.is_file():
        why = not_a_file(p)
        what = "scene file" if p.suffix.lower() == ".toml" else "file"
        raise SceneError(f"{name_or_path}: {what} not found" if why == "file not found"
                         else f"{name_or_path}: {why}")
    return p


def _bundled() -> list[str]:
    from vizlf.scenes import bundled_scenes
    return bundled_scenes()


def add_scene_argument(parser: argparse.ArgumentParser) -> None:
    """Optional positional ``SCENE`` (default ``default``) and repeatable
    ``--set KEY=VALUE``."""
    parser.add_argument("scene", nargs="?", default="default", metavar="SCENE",
                        help="bundled scene name (%(default)s, " + ", ".join(
                            n for n in _bundled() if n != "default")
                        + "), path to a scene .toml, or a mesh (any file pymeshlab "
                          "reads, or sample:NAME) to build a scene around")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override a scene value, e.g. --set objects[0].decimate=2000 "
                             "--set 'parameterizations[0].uv.resolution=[8, 8]' "
                             "(VALUE is TOML; repeatable)")


def add_cluster_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """``--workers N``, ``--scheduler ADDRESS`` and ``--threads-per-worker T``
    (:mod:`vizlf.distributed`); read them with :func:`cluster_spec`."""
    g = parser.add_argument_group("distributed (Dask; docs/scaling.md)")
    g.add_argument("--workers", type=int, default=1, metavar="N",
                   help=f"{what} on a local Dask cluster of N worker processes "
                        f"(default 1: in this process)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="send the work to an existing Dask cluster, e.g. "
                        "tcp://host:8786 (started with dask scheduler / dask worker)")
    g.add_argument("--threads-per-worker", type=int, default=1, metavar="T",
                   help="threads of each local worker process, used by its ray caster "
                        "(default %(default)s)")


def cluster_spec(args):
    """The validated :class:`vizlf.distributed.ClusterSpec` of ``args``."""
    from vizlf.distributed import check_cluster

    return check_cluster(args.workers, args.scheduler, args.threads_per_worker)


def parse_overrides(items) -> dict:
    """``["a.b=[1, 2]", "name=x"]`` -> ``{"a.b": [1, 2], "name": "x"}``.

    Values are parsed as TOML; one that is not valid TOML is taken as a
    string, so ``--set name=foo`` works without quotes.
    """
    from vizlf.scene import parse_key

    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SceneError(f"--set {item}: expected KEY=VALUE")
        parse_key(key)
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        except RecursionError:
            raise SceneError(f"--set {key}: value nested too deeply to read") from None
        out[key] = value
    return out


def load_scene_args(args):
    """The :class:`vizlf.scene.Scene` named by ``args.scene`` with
    ``args.overrides`` applied.

    Also refuses a ``--size`` (``args.size``) above the image limit, before
    anything is loaded: :func:`size_arg` cannot, since argparse turns every
    error of a type function into a usage error.
    """
    from vizlf.scene import load_scene

    if getattr(args, "size", None) is not None:
        check_image_size(args.size, "--size")
    source, overrides = resolve_scene(args.scene), parse_overrides(args.overrides)
    with step(f"loading {args.scene}"):
        return load_scene(source, overrides)


# Beyond these, the render window alone takes gigabytes and VTK aborts the
# process (std::bad_alloc) instead of raising.
MAX_IMAGE_SIDE = 16384
MAX_IMAGE_PIXELS = 1 << 26
# Per pixel: the rays (float64 origins and directions), their hits (point,
# distance, ids), the item buffer, the render window (colour and depth) and
# the image read back.
IMAGE_BYTES_PER_PIXEL = 128


def check_image_size(size, name: str = "size") -> tuple[int, int]:
    """Return ``size`` (width, height) or raise MemoryLimitError if it exceeds
    :data:`MAX_IMAGE_SIDE` per side or :data:`MAX_IMAGE_PIXELS` in all, with
    the memory estimate in the message."""
    w, h = (int(v) for v in size)
    if max(w, h) > MAX_IMAGE_SIDE:
        # A long thin image needs little memory, but VTK's window cannot be
        # wider or taller than this: say so rather than quote a tiny estimate.
        raise MemoryLimitError(
            f"{name} {w}x{h}: a side of {max(w, h):,} pixels is beyond the render "
            f"window's limit of {MAX_IMAGE_SIDE:,} pixels per side")
    if w * h > MAX_IMAGE_PIXELS:
        raise MemoryLimitError(
            f"{name} {w}x{h}: an image this large would need about "
            f"{format_bytes(w * h * IMAGE_BYTES_PER_PIXEL)}; the limit is "
            f"{MAX_IMAGE_PIXELS:,} pixels in all")
    return w, h


def _split_size(text: str) -> tuple[int, int]:
    w, sep, h = str(text).lower().partition("x")
    try:
        size = (int(w), int(h))
    except ValueError:
        size = None
    if not sep or size is None or min(size) < 1:
        raise VizlfError(f"size: expected WIDTHxHEIGHT with positive integers, got {text!r}")
    return size


def parse_size(text: str) -> tuple[int, int]:
    """``"512x384"`` -> ``(512, 384)`` (width, height), within the image limit
    (:func:`check_image_size`)."""
    return check_image_size(_split_size(text))


def size_arg(text: str) -> tuple[int, int]:
    """:func:`parse_size` for ``argparse`` (``type=size_arg``): the message
    survives as the usage error.  The image limit is left to
    :func:`load_scene_args` (or :func:`check_image_size`), so that it is the
    one-line MemoryLimitError of every other memory limit."""
    try:
        return _split_size(text)
    except VizlfError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def positive_int(name: str, value) -> int | None:
    """An optional command-line integer (``None``: not given) that must be >= 1."""
    if value is None:
        return None
    return check_int(name, value, error=VizlfError)


def positive_float(name: str, value) -> float | None:
    """An optional command-line number (``None``: not given) that must be
    finite and > 0 (argparse's ``float`` accepts ``nan`` and ``inf``)."""
    return None if value is None else check_positive(name, value, error=VizlfError)


# -q (-1): results only; 0: progress bars (on a terminal) and notes; -v (1):
# also each step's duration.  Set by vizlf.cli.main.
VERBOSITY = 0


def set_verbosity(level: int) -> None:
    global VERBOSITY
    VERBOSITY = int(level)


def note(message: str, *, level: int = 0) -> None:
    """``vizlf: message`` on stderr when the verbosity is at least ``level``."""
    if VERBOSITY >= level:
        print(f"vizlf: {message}", file=sys.stderr, flush=True)


def warn(message: str) -> None:
    """``vizlf: warning: message`` on stderr, whatever the verbosity: a
    warning says the result is not what the user probably wants."""
    print(f"vizlf: warning: {message}", file=sys.stderr, flush=True)


def report_stream(args):
    """Where a command prints its human-readable lines: stderr when its
    ``--json`` goes to stdout (``--json -``), so that stdout is the JSON
    alone, else stdout."""
    from vizlf._io import STREAMS

    return sys.stderr if STREAMS.get(str(getattr(args, "json", None))) == "stdout" \
        else sys.stdout


def _bar_disabled() -> bool | None:
    # None: tqdm shows the bar only when stderr is a terminal.
    return True if VERBOSITY < 0 else None


@contextlib.contextmanager
def progress(desc: str, unit: str = "it", disable: bool | None = None):
    """A tqdm bar on stderr, yielding the ``progress(done, total)`` callback
    that core functions take.  ``disable=None`` hides it when stderr is not a
    terminal, and always under ``-q``."""
    from tqdm import tqdm

    bar = tqdm(desc=desc, unit=unit, disable=_bar_disabled() if disable is None else disable,
               dynamic_ncols=True)

    def callback(done, total):
        if total is not None and bar.total != total:
            bar.total = total
            bar.refresh()
        bar.update(done - bar.n)

    try:
        yield callback
    finally:
        bar.close()


@contextlib.contextmanager
def step(desc: str):
    """A step without a count (loading and processing meshes, cell grids):
    a tqdm line with the elapsed time, refreshed twice a second from a
    thread since the work itself reports nothing; under ``-v`` the duration
    is printed when it ends."""
    from tqdm import tqdm

    t0 = time.perf_counter()
    bar = tqdm(desc=desc, bar_format="{desc}: {elapsed}", disable=_bar_disabled(),
               dynamic_ncols=True)
    done = threading.Event()

    def tick():
        while not done.wait(0.5):
            bar.refresh()

    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    try:
        yield
    finally:
        done.set()
        ticker.join()
        bar.close()
    note(f"{desc}: {time.perf_counter() - t0:.2f} s", level=1)


def format_table(columns, rows) -> str:
    """A Markdown table (pipes, so it pastes into the docs), aligned by rich
    whatever the cell widths.

    ``columns``: ``(header, value, spec)`` triples, ``value(row)`` giving a
    cell's value and ``spec`` its format (``",d"``, ``".2f"``; ``""`` for
    text).  ``None`` prints as ``-``.  Numbers align right, text left.
    """
    import io

    from rich import box
    from rich.console import Console
    from rich.table import Table

    table = Table(box=box.MARKDOWN)
    cells = [[col[1](r) for col in columns] for r in rows]
    for j, (header, _, spec) in enumerate(columns):
        numeric = bool(spec) and any(isinstance(c[j], (int, float, np.number)) for c in cells)
        table.add_column(header, justify="right" if numeric else "left", no_wrap=True)
    for row in cells:
        table.add_row(*("-" if v is None else format(v, spec)
                        for v, (_, _, spec) in zip(row, columns)))
    out = io.StringIO()
    Console(file=out, width=100_000, color_system=None, force_terminal=False,
            highlight=False).print(table)
    return "\n".join(line.rstrip() for line in out.getvalue().splitlines()).strip("\n")


@dataclass
class RenderOutput:
    """A mode's result: the image, JSON-able stats, and for geometry modes the
    rendered cells (enables --side-out and --holes-out)."""

    image: np.ndarray
    stats: dict
    marks: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
