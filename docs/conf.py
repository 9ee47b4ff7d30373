"""Sphinx configuration of the vizlf documentation.

Quick mode (``VIZLF_DOCS_QUICK=1``, used by ``tests/test_docs.py``) builds
every page but does not execute the gallery scripts: ``tests/test_gallery.py``
runs each of them and checks its images, so running them twice would only
double the build time.

Build with ``python docs/build.py [OUTDIR]``: it copies the sources to
``OUTDIR/_src`` and runs Sphinx there, so every generated file (below,
sphinx-gallery's ``auto_examples/``, the doctrees) stays under OUTDIR and the
checkout may be read-only.  Run on ``docs/`` itself, this file stops.

Some pages are generated here, at configuration time, so that they can never
go stale:

* ``generated/cli.inc``: the text of ``vizlf --help`` and of every
  ``vizlf <command> --help``, read from the parser of :mod:`vizlf.cli`;
* ``generated/api.inc`` and ``gen_modules/*.rst``: the API reference, one
  page per module found by walking the package (a module added later
  appears without editing a page);
* ``generated/results.inc``: the toctree of the results pages the other
  parts of the project write (``docs/results-*.md``, ``docs/storage.md``,
  ``docs/accuracy-vs-time/``, ``docs/reliability.md``, ...), listing only
  those present at build time.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

# Off-screen VTK through EGL, and a headless matplotlib, before anything
# imports pyvista or pyplot.
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
os.environ.setdefault("MPLBACKEND", "Agg")

import pyvista  # noqa: E402

pyvista.OFF_SCREEN = True
pyvista.BUILDING_GALLERY = True

if not os.environ.get("VIZLF_DOCS_SOURCE"):
    # Sphinx and sphinx-gallery write their generated pages into the source
    # folder: build docs/build.py's copy of it, so that docs/ stays clean
    # (and may be read-only).
    from sphinx.errors import ConfigError

    raise ConfigError("build the documentation with 'python docs/build.py [OUTDIR]' "
                      "(it copies the sources under OUTDIR), not on docs/ itself")
DOCS = Path(os.environ["VIZLF_DOCS_SOURCE"])  # the checkout's docs/, not the copy
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_ext"))

from vizlf_gallery import PyvistaScraper  # noqa: E402

QUICK = os.environ.get("VIZLF_DOCS_QUICK", "") not in ("", "0")

project = "vizlf"
author = "the vizlf authors"
copyright = "2026, the vizlf authors"
release = "0.1.0"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
    "vizlf_docgen",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# Hidden folders hold the results pages' working files (field stores).
exclude_patterns = ["_build", ".*", "**/.*", "generated/*.inc", "gallery/README.txt",
                    "auto_examples/*.ipynb", "auto_examples/*.py",
                    "auto_examples/*.zip", "auto_examples/*.md5"]

# Markdown pages (architecture, scene format, results) use fenced code,
# tables and $math$.
myst_enable_extensions = ["colon_fence", "dollarmath", "deflist"]
myst_heading_anchors = 3

# The docstrings are numpydoc.  ``Attributes`` sections become ``:ivar:``
# fields: as attribute entries their shape-and-dtype "types" would become
# cross-references, and names like ``shape`` are ambiguous across modules.
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_ivar = True
napoleon_use_rtype = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"
# Members defined in each module only: a package re-exporting its modules' names
# in __all__ would document every class twice (ambiguous cross-references).
autodoc_default_options = {"members": True, "show-inheritance": True,
                           "ignore-module-all": True}

html_theme = "alabaster"
html_title = "vizlf"
html_static_path: list[str] = []
html_theme_options = {
    "description": "Two-plane light fields: visibility fields and relighting, measured",
    "fixed_sidebar": False,
    "page_width": "1100px",
    "sidebar_width": "230px",
}

sphinx_gallery_conf = {
    "examples_dirs": "gallery",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    # PyVista's scraper, minus the plotters vizlf objects own (vizlf_gallery).
    "image_scrapers": (PyvistaScraper(), "matplotlib"),
    "within_subsection_order": "FileNameSortKey",
    "plot_gallery": "False" if QUICK else "True",
    "download_all_examples": False,
    "remove_config_comments": True,
    "reset_modules": ("matplotlib",),
    "matplotlib_animations": False,
}
