"""Build the documentation without writing into the checkout.

``python docs/build.py [OUTDIR] [SPHINX OPTIONS...]`` (default OUTDIR
``docs/_build``) copies the sources to ``OUTDIR/_src`` (only files that
changed, with their times, so that Sphinx stays incremental; files removed
from ``docs/`` are removed there) and runs Sphinx on that copy, so that
everything generated (``generated/``, ``gen_modules/``, ``auto_examples/``,
``sg_execution_times.rst``, doctrees) lands under OUTDIR and ``docs/`` may be
read-only.  The HTML goes to ``OUTDIR/html`` (or ``OUTDIR/<builder>`` with
``-b BUILDER``).  A copy, not links: MyST resolves links between pages from
the files' real paths.  ``conf.py`` refuses to run on ``docs/`` itself.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
#: What a build writes into its source folder (never copied from docs/, nor
#: removed from the copy), this script and the output folder.
GENERATED = {"generated", "gen_modules", "auto_examples", "sg_execution_times.rst",
             "_build", "__pycache__", "build.py"}


def stage(folder: Path) -> Path:
    """``folder`` holding a copy of the sources of ``docs/`` (generated
    files left alone)."""
    import shutil

    def sources(root: Path) -> dict:
        out = {}
        for p in root.rglob("*"):
            rel = p.relative_to(root)
            if p.is_file() and rel.parts[0] not in GENERATED and "__pycache__" not in rel.parts:
                out[rel] = p
        return out

    folder.mkdir(parents=True, exist_ok=True)
    wanted, present = sources(DOCS), sources(folder)
    for rel, p in present.items():
        if rel not in wanted:
            p.unlink()
    for rel, src in wanted.items():
        dst = folder / rel
        s = src.stat()
        if rel in present and dst.stat().st_mtime_ns == s.st_mtime_ns \
                and dst.stat().st_size == s.st_size:
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
        dst.chmod(0o644 | (s.st_mode & 0o111))  # a read-only checkout's copy stays writable
    return folder


def main(argv=None) -> int:
    from sphinx.cmd.build import build_main

    args = list(sys.argv[1:] if argv is None else argv)
    out = Path(args.pop(0) if args and not args[0].startswith("-") else DOCS / "_build")
    if out.resolve() == DOCS or DOCS in out.resolve().parents and \
            out.resolve().relative_to(DOCS).parts[0] != "_build":
        raise SystemExit(f"docs/build.py: OUTDIR {out} is inside docs/ (only docs/_build is)")
    builder = args[args.index("-b") + 1] if "-b" in args else "html"
    src = stage(out / "_src")
    # conf.py and the docgen extension read the checkout (README, package,
    # results pages) from here, not from the copy's parent.
    os.environ["VIZLF_DOCS_SOURCE"] = str(DOCS)
    if "-b" not in args:
        args = ["-b", builder, *args]
    return build_main([*args, "-d", str(out / ".doctrees"), str(src), str(out / builder)])


if __name__ == "__main__":
    raise SystemExit(main())
