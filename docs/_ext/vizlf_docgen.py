"""Pages generated from the code at build time (a small Sphinx extension).

``builder-inited`` writes include files under ``generated/`` of the Sphinx
source folder -- the staging folder of ``docs/build.py``, never ``docs/``
itself, so that the checkout may be read-only:

``cli.inc``
    ``vizlf --help`` and the help of every subcommand, taken from the argparse
    parser of :mod:`vizlf.cli` (``format_help()``, never a copy).
``api.inc``
    A table of every public module of the package (first paragraph of its
    docstring), grouped by layer, found by walking the package; one
    ``automodule`` page per module under ``gen_modules/``.
``readme-commands.inc``
    The shell blocks of the README (the two commands a newcomer runs), so
    that the getting-started page shows exactly what the README says.
``scenes.inc``
    The bundled scenes of ``data/scenes/`` with the comment block that opens
    each file.
``app-window.inc``
    A screenshot of the viewer (``vizlf snapshot``) for the app page.
``scene-format.inc``
    A toctree entry for ``docs/scene-format.md`` when it exists.
``results.inc``
    A toctree of the results pages present in ``docs/`` (written by the other
    parts of the project), in a fixed reading order.

Each file is rewritten only when its text changes, so an unchanged build
stays incremental.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import re
from pathlib import Path

# The checkout's docs/ (docs/build.py runs Sphinx on a copy of it).
DOCS = Path(os.environ.get("VIZLF_DOCS_SOURCE") or Path(__file__).resolve().parent.parent)

#: Pages the site's own toctrees already hold (stem paths relative to docs/).
OWN_PAGES = {"index", "getting-started", "api", "architecture", "scene-format",
             "sg_execution_times"}  # the last one is sphinx-gallery's (orphan) page
OWN_DIRS = {"user-guide", "auto_examples", "gallery", "gen_modules", "generated",
            "_build", "_ext", "_templates"}
#: Reading order of the results pages; anything else found comes after them.
RESULTS_ORDER = ("results-visibility", "results-relighting", "storage",
                 "accuracy-vs-time", "reliability")

LAYERS = (
    ("Core", "numpy + Embree; never imports pyvista, VTK or Qt.", ""),
    ("Visualization", "pyvista / VTK objects and views.", "viz"),
    ("Application", "the Qt application (PySide6 + pyvistaqt).", "app"),
    ("Command line", "the ``vizlf`` command.", "cli"),
)


def write_if_changed(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


# -- CLI ----------------------------------------------------------------------

def find_parser(cli) -> argparse.ArgumentParser:
    """The top-level parser of :mod:`vizlf.cli`, from its parser factory."""
    for name in ("build_parser", "make_parser", "get_parser", "create_parser"):
        factory = getattr(cli, name, None)
        if callable(factory):
            return factory()
    parser = getattr(cli, "parser", None)
    if isinstance(parser, argparse.ArgumentParser):
        return parser
    raise RuntimeError("vizlf.cli exposes no parser factory (build_parser()); the "
                       "CLI reference cannot be generated from --help")


def subcommands(parser: argparse.ArgumentParser):
    """``(name, parser)`` of each direct subcommand, in registration order."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield from action.choices.items()


def walk_commands(parser, path=()):
    """Every parser of the command tree, depth first: ``(path, parser)``."""
    yield path, parser
    for name, sub in subcommands(parser):
        yield from walk_commands(sub, path + (name,))


def literal(text: str) -> str:
    body = "\n".join(("   " + line).rstrip() for line in text.rstrip().splitlines())
    return f".. code-block:: text\n\n{body}\n"


def cli_reference() -> str:
    try:
        cli = importlib.import_module("vizlf.cli")
    except ImportError as exc:
        return (".. note::\n\n   The command-line package ``vizlf.cli`` could not be "
                f"imported when these pages were built ({exc}).\n")
    # argparse wraps help to $COLUMNS: fix it so the page does not depend on
    # the terminal of whoever builds the docs.
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "90"
    try:
        parser = find_parser(cli)
        out = []
        for path, p in walk_commands(parser):
            title = " ".join(("vizlf",) + path)
            out.append(f".. _cli-{'-'.join(path) or 'vizlf'}:\n")
            underline = "-" if len(path) <= 1 else "~"
            out.append(f"``{title}``\n{underline * (len(title) + 4)}\n")
            out.append(literal(p.format_help()))
        return "\n".join(out)
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


# -- API ----------------------------------------------------------------------

def public_modules() -> list[str]:
    """Every importable public module of ``vizlf`` (no ``_private`` part,
    no ``__main__``, not the CLI's per-command modules)."""
    import vizlf

    names = []
    for info in pkgutil.walk_packages(vizlf.__path__, "vizlf."):
        parts = info.name.split(".")
        if any(p.startswith("_") for p in parts[1:]):
            continue
        if len(parts) > 2 and parts[1] == "cli":
            continue  # the CLI reference documents the commands
        names.append(info.name)
    return sorted(names)


def module_stub(name: str) -> str:
    title = f"``{name}``"
    return (f"{title}\n{'=' * len(title)}\n\n.. automodule:: {name}\n"
            "   :members:\n   :show-inheritance:\n")


def summary(module: str) -> str:
    """The first paragraph of a module's docstring, on one line (autosummary
    would cut it at the first full stop, "thesis ch." included)."""
    doc = importlib.import_module(module).__doc__ or ""
    para = doc.strip().split("\n\n")[0]
    return " ".join(para.split()) or "(no docstring)"


def api_reference(srcdir: Path) -> str:
    """Write one stub page per module under ``srcdir/gen_modules/`` and return
    the reST of the API index: per layer a summary table and a hidden
    toctree."""
    modules = public_modules()
    for name in modules:
        write_if_changed(srcdir / "gen_modules" / f"{name}.rst", module_stub(name))
    for old in (srcdir / "gen_modules").glob("*.rst"):
        if old.stem not in modules:
            old.unlink()
    subs = {layer[2] for layer in LAYERS if layer[2]}
    out = []
    for title, blurb, sub in LAYERS:
        if sub:
            group = [m for m in modules if m == f"vizlf.{sub}"
                     or m.startswith(f"vizlf.{sub}.")]
        else:
            group = [m for m in modules if m.split(".")[1] not in subs]
        if not group:
            continue
        out.append(f"{title}\n{'-' * len(title)}\n\n{blurb}\n")
        rows = "".join(f"   * - :mod:`{m}`\n     - {summary(m)}\n" for m in group)
        out.append(".. list-table::\n   :widths: 28 72\n\n" + rows)
        out.append(".. toctree::\n   :hidden:\n\n"
                   + "\n".join(f"   /gen_modules/{m}" for m in group) + "\n")
    return "\n".join(out)


# -- results pages ------------------------------------------------------------

def results_pages(docs: Path = DOCS) -> list[str]:
    """Doc names of the Markdown / reST pages in ``docs`` that the site's own
    toctrees do not hold, in :data:`RESULTS_ORDER`, then folder by folder
    (index and README first), then alphabetical order."""
    found = []
    for top, dirs, files in os.walk(docs):
        rel_top = Path(top).relative_to(docs)
        # Prune the site's own folders and hidden ones (field stores, caches).
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and not (rel_top == Path(".") and d in OWN_DIRS))
        for name in sorted(files):
            path = Path(top) / name
            if path.suffix not in (".md", ".rst"):
                continue
            stem = path.relative_to(docs).with_suffix("").as_posix()
            if stem not in OWN_PAGES:
                found.append(stem)
    # Every page is listed, even below a folder's index: the pages link each
    # other with plain Markdown links, which do not put them in a toctree, and
    # a page in no toctree is a warning.  (A page also listed by its own
    # folder's toctree is only an info message.)

    def key(stem: str):
        p = Path(stem)
        head = p.parts[0]
        rank = RESULTS_ORDER.index(head) if head in RESULTS_ORDER else len(RESULTS_ORDER)
        first = {"index": 0, "readme": 1}.get(p.name.lower(), 2)
        return rank, p.parent.as_posix(), first, stem
    return sorted(found, key=key)


def results_toctree(docs: Path = DOCS) -> str:
    pages = results_pages(docs)
    if not pages:
        return ("No results page was present when this site was built.\n")
    return (".. toctree::\n   :maxdepth: 1\n\n"
            + "\n".join(f"   /{p}" for p in pages) + "\n")


def scene_format_toctree() -> str:
    if (DOCS / "scene-format.md").exists():
        return ".. toctree::\n   :maxdepth: 2\n\n   /scene-format\n"
    return (".. note::\n\n   The key-by-key reference ``docs/scene-format.md`` was not "
            "present when these pages were built.\n")


def readme_commands(readme: Path = DOCS.parent / "README.md") -> str:
    """The README's shell code blocks as reST code blocks."""
    if not readme.exists():
        return ".. note::\n\n   ``README.md`` was not present when these pages were built.\n"
    fence = re.compile(r"^```(sh|bash|shell|console)?[^\n]*\n(.*?)^```", re.M | re.S)
    blocks = [m.group(2) for m in fence.finditer(readme.read_text())
              if m.group(1) is not None]
    if not blocks:
        return ".. note::\n\n   The README holds no shell code block.\n"
    return "\n".join(".. code-block:: bash\n\n"
                     + "\n".join(("   " + line).rstrip() for line in b.rstrip().splitlines())
                     + "\n" for b in blocks)


def bundled_scenes(folder: Path = DOCS.parent / "data" / "scenes") -> str:
    """A definition list: each bundled scene and its opening comment."""
    out = []
    for path in sorted(folder.glob("*.toml")):
        lines = []
        for line in path.read_text().splitlines():
            if not line.startswith("#"):
                break
            lines.append(line.lstrip("#").strip())
        text = " ".join(x for x in lines if x) or "(no description)"
        # Comments are plain text, not reST: escape the inline markup.
        text = re.sub(r"([\\*`|_])", r"\\\1", text)
        out.append(f"``{path.stem}``\n   {text}\n")
    return "\n".join(out) if out else "No bundled scene was found.\n"


def app_screenshot(quick: bool, generated: Path, logger=None) -> str:
    """The viewer window as the app page's picture.

    A full build renders it with ``vizlf snapshot`` (off-screen, Xvfb started
    by the command) whenever the app or viz sources are newer than the PNG;
    a quick build only shows a PNG left by an earlier full build.
    """
    png = generated / "app-window.png"
    sources = [p for d in ("app", "viz") for p in (DOCS.parent / "vizlf" / d).glob("*.py")]
    stale = not png.exists() or any(p.stat().st_mtime > png.stat().st_mtime for p in sources)
    if stale and not quick:
        import subprocess
        import sys

        proc = subprocess.run([sys.executable, "-m", "vizlf", "snapshot", "default",
                               "--out", str(png), "--size", "1500x950"],
                              capture_output=True, text=True, timeout=600)
        if proc.returncode != 0 and logger is not None:
            logger.warning("vizlf snapshot failed: %s", proc.stderr.strip()[-500:])
    if not png.exists():
        text = (".. note::\n\n   A picture of the window is rendered by the full "
                "documentation build (``vizlf snapshot``).\n")
    else:
        text = (".. figure:: /generated/app-window.png\n   :width: 100%\n"
                "   :alt: the viewer window\n\n"
                "   The window on the default scene, rendered off-screen by\n"
                "   ``vizlf snapshot`` when these pages were built.\n")
    shots = sorted((DOCS / "screenshots").glob("*.png"))
    if shots:
        readme = (DOCS / "screenshots" / "README.md").exists()
        text += ("\nThe screenshots committed in ``docs/screenshots/``"
                 + (" (:doc:`/screenshots/README` gives the command behind each)"
                    if readme else "") + ":\n")
        for shot in shots:
            text += (f"\n.. figure:: /screenshots/{shot.name}\n   :width: 100%\n"
                     f"   :alt: {shot.stem}\n\n   ``{shot.name}``\n")
    return text


def generate(app) -> None:
    from sphinx.util import logging

    srcdir = Path(app.srcdir)
    generated = srcdir / "generated"
    # conf.py's quick mode (sphinx-gallery turns its "False" into a bool by
    # now, so the environment is the one reliable signal).
    quick = os.environ.get("VIZLF_DOCS_QUICK", "") not in ("", "0")
    write_if_changed(generated / "app-window.inc",
                     app_screenshot(quick, generated, logging.getLogger(__name__)))
    write_if_changed(generated / "scenes.inc", bundled_scenes())
    write_if_changed(generated / "readme-commands.inc", readme_commands())
    write_if_changed(generated / "cli.inc", cli_reference())
    write_if_changed(generated / "api.inc", api_reference(srcdir))
    write_if_changed(generated / "results.inc", results_toctree())
    write_if_changed(generated / "scene-format.inc", scene_format_toctree())


def setup(app):
    app.connect("builder-inited", generate)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
