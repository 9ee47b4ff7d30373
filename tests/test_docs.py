"""The documentation builds without a warning, and its generated pages say
what the code says.

The build runs in quick mode (``VIZLF_DOCS_QUICK=1``): every page, the API
reference from the docstrings and the gallery pages are built, but the
gallery scripts are not executed (``tests/test_gallery.py`` runs them and
checks their images).  ``-W`` turns every Sphinx, docutils, autodoc and
MyST warning into a failure.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

import vizlf_docgen  # noqa: E402

pytest.importorskip("sphinx")
pytest.importorskip("sphinx_gallery")
pytest.importorskip("myst_parser")


def _tree(root: Path) -> dict:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns
            for p in root.rglob("*") if not p.is_symlink()}


@pytest.fixture(scope="module")
def checkout(tmp_path_factory):
    """A read-only copy of what the docs build reads (docs, README, the
    package, the bundled scenes), and the listing of its files."""
    import shutil

    root = tmp_path_factory.mktemp("checkout")
    ignore = shutil.ignore_patterns("_build", "__pycache__", "generated", "gen_modules",
                                    "auto_examples", "sg_execution_times.rst", ".work")
    for name in ("docs", "vizlf", "data"):
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, root / name, ignore=ignore)
    shutil.copy(ROOT / "README.md", root / "README.md")
    for p in [root, *root.rglob("*")]:
        p.chmod(p.stat().st_mode & ~0o222)
    return root, _tree(root)


@pytest.fixture(scope="module")
def built(checkout, tmp_path_factory):
    root, _ = checkout
    out = tmp_path_factory.mktemp("site")
    # Root writes through the read-only bits; what Python and numba do in a
    # truly read-only checkout (no bytecode there, the numba cache elsewhere)
    # is said explicitly.
    env = dict(os.environ, VIZLF_DOCS_QUICK="1", MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1",
               NUMBA_CACHE_DIR=str(out / "numba"), VTK_DEFAULT_OPENGL_WINDOW="vtkEGLRenderWindow")
    proc = subprocess.run(
        [sys.executable, str(root / "docs" / "build.py"), str(out), "-W", "--keep-going",
         "-q"], env=env, capture_output=True, text=True, timeout=600)
    return proc, out / "html"


def test_the_build_writes_nothing_into_the_checkout(checkout, built):
    root, before = checkout
    proc, _ = built
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    after = _tree(root)
    assert sorted(set(after) - set(before)) == []
    assert [p for p in before if after[p] != before[p]] == []


def test_a_build_on_docs_itself_is_refused(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-q", "-b", "html", str(DOCS),
                           str(tmp_path / "html")], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ, VIZLF_DOCS_QUICK="1"))
    assert proc.returncode != 0
    assert "build the documentation with 'python docs/build.py [OUTDIR]'" in proc.stderr


def test_docs_build_without_warnings(built):
    proc, out = built
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    assert proc.stderr.strip() == "", proc.stderr[-4000:]


def page(out: Path, name: str) -> str:
    path = out / name
    assert path.exists(), f"{name} was not built"
    return path.read_text()


def test_every_section_of_the_site_is_built(built):
    _, out = built
    index = page(out, "index.html")
    for target in ("getting-started.html", "auto_examples/index.html",
                   "user-guide/index.html", "api.html", "architecture.html"):
        assert target in index, f"index does not link {target}"
    for name in ("user-guide/scenes.html", "user-guide/cli.html", "user-guide/app.html"):
        page(out, name)


def test_cli_page_is_the_parsers_help(built):
    from vizlf.cli import build_parser

    _, out = built
    html = page(out, "user-guide/cli.html")
    commands = [path for path, _ in vizlf_docgen.walk_commands(build_parser())]
    assert len(commands) > 1, "no subcommand found"
    for path in commands:
        # Each command's usage line appears, as argparse writes it.
        assert f"usage: {' '.join(('vizlf',) + path)}" in html, path


def test_cli_reference_text_matches_format_help(monkeypatch):
    from vizlf.cli import build_parser

    text = vizlf_docgen.cli_reference()
    monkeypatch.setenv("COLUMNS", "90")
    for path, parser in vizlf_docgen.walk_commands(build_parser()):
        first = parser.format_help().strip().splitlines()[0]
        assert "   " + first in text, path


def test_api_pages_hold_the_docstrings(built):
    _, out = built
    html = page(out, "gen_modules/vizlf.geometry.twoplane.html")
    # A method documented in twoplane.py, with a phrase of its docstring.
    assert "line_coords" in html and "Continuous" in html
    api = page(out, "api.html")
    for module in vizlf_docgen.public_modules():
        assert module in api, f"{module} missing from the API index"


def test_api_lists_core_modules_and_skips_private_ones():
    mods = vizlf_docgen.public_modules()
    for m in ("vizlf.geometry.twoplane", "vizlf.geometry.camera", "vizlf.visibility", "vizlf.viz.culling"):
        assert m in mods
    assert not [m for m in mods if "._" in m or m.endswith("__main__")]
    assert not [m for m in mods if m.startswith("vizlf.cli.")]


def test_gallery_pages_list_the_scripts(built):
    _, out = built
    index = page(out, "auto_examples/index.html")
    for script in sorted((DOCS / "gallery").glob("plot_*.py")):
        assert f"{script.stem}.html" in index, script.name
        page(out, f"auto_examples/{script.stem}.html")


def test_results_pages_found_in_reading_order(tmp_path):
    for name in ("storage.md", "results-relighting.md", "zeta-notes.md",
                 "results-visibility.md", "reliability.md", "architecture.md",
                 "scene-format.md", "index.rst", "sg_execution_times.rst"):
        (tmp_path / name).write_text("# x\n")
    (tmp_path / "accuracy-vs-time").mkdir()
    (tmp_path / "accuracy-vs-time" / "index.md").write_text("# x\n")
    (tmp_path / "accuracy-vs-time" / "turtles.md").write_text("# x\n")
    (tmp_path / "accuracy-vs-time" / "README.md").write_text("# x\n")
    (tmp_path / "accuracy-vs-time" / "cows").mkdir()
    (tmp_path / "accuracy-vs-time" / "cows" / "report.md").write_text("# x\n")
    (tmp_path / "results-visibility").mkdir()
    (tmp_path / "results-visibility" / "frames.md").write_text("# x\n")
    (tmp_path / ".work").mkdir()
    (tmp_path / ".work" / "hidden.md").write_text("# x\n")
    (tmp_path / "user-guide").mkdir()
    (tmp_path / "user-guide" / "cli.rst").write_text("x\n")
    assert vizlf_docgen.results_pages(tmp_path) == [
        "results-visibility", "results-visibility/frames", "results-relighting",
        "storage", "accuracy-vs-time/index", "accuracy-vs-time/README",
        "accuracy-vs-time/turtles", "accuracy-vs-time/cows/report", "reliability",
        "zeta-notes"]
    toc = vizlf_docgen.results_toctree(tmp_path)
    assert "   /results-visibility\n" in toc and "   /accuracy-vs-time/cows/report\n" in toc
    assert ".work" not in toc and "user-guide" not in toc


def test_no_results_page_gives_a_sentence_not_a_toctree(tmp_path):
    assert "toctree" not in vizlf_docgen.results_toctree(tmp_path)


def test_readme_commands_are_the_readmes_shell_blocks(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# vizlf\n\n```sh\n./setup run\n```\n\ntext\n\n```python\nx = 1\n"
                      "```\n\n```bash\n./setup test\n```\n")
    text = vizlf_docgen.readme_commands(readme)
    assert text.count(".. code-block:: bash") == 2
    assert "   ./setup run" in text and "   ./setup test" in text and "x = 1" not in text


def test_getting_started_example_runs():
    # The Python session on the getting-started page, executed as printed.
    rst = (DOCS / "getting-started.rst").read_text()
    m = re.search(r"\.\. code-block:: python\n\n((?:    .*\n|\n)+)", rst)
    code = "\n".join(line[4:] for line in m.group(1).splitlines())
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert re.search(r"\d+ of \d+ non-empty cells marked, \d+\.\d% of the object's",
                     proc.stdout), proc.stdout


def test_a_quick_build_renders_no_window_snapshot(built):
    # The quick build must not start the viewer (a minute under load): the
    # app page then says the picture comes from the full build.
    proc, out = built
    assert proc.returncode == 0
    assert "rendered by the full" in page(out, "user-guide/app.html")
