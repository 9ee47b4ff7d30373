"""Every teaching-gallery script runs (quick mode) and produces real images.

Each ``docs/gallery/plot_*.py`` runs in its own process, as sphinx-gallery
runs it: split into code blocks by sphinx-gallery's own parser, executed in
one namespace with ``pyvista.BUILDING_GALLERY`` on, off-screen, Agg backend.
After each block the images it left are collected the way the docs' scrapers
do (every open matplotlib figure; every pyvista plotter through pyvista's own
``generate_images``, which also closes them, minus the plotters vizlf objects
own, see ``docs/_ext/vizlf_gallery.py``) and saved as PNGs; the test then reads them back and
requires each to be non-blank: more than a handful of distinct colours and
a spread of values, so that an empty plot, a black render or a figure with
only axes fails.

Run one script by hand with ``python tests/test_gallery.py SCRIPT OUTDIR``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
GALLERY = ROOT / "docs" / "gallery"
SCRIPTS = sorted(GALLERY.glob("plot_*.py"))

# Blank-image thresholds: a rendered scene or a plot of data has hundreds of
# colours; a cleared window or empty axes has one to a few.
MIN_COLOURS = 16
MIN_STD = 8.0


def run_script(script: Path, outdir: Path) -> list[Path]:
    """Execute ``script`` here, code block by code block as sphinx-gallery
    does, and save the images each block leaves (child side)."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyvista as pv
    from pyvista.plotting.utilities.sphinx_gallery import generate_images
    from sphinx_gallery.py_source_parser import split_code_and_text_blocks

    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    from vizlf_gallery import hidden_library_plotters

    pv.OFF_SCREEN = True
    pv.BUILDING_GALLERY = True
    plt.show = lambda *a, **k: None  # sphinx-gallery replaces show() too
    os.chdir(script.parent)
    sys.path.insert(0, str(script.parent))
    outdir.mkdir(parents=True, exist_ok=True)
    namespace = {"__name__": "__main__", "__file__": str(script)}
    _, blocks = split_code_and_text_blocks(script)
    saved = []
    for k, block in enumerate(blocks):
        if block.type != "code":
            continue
        exec(compile(block.content, f"{script.name}:{block.lineno}", "exec"), namespace)
        for num in plt.get_fignums():
            path = outdir / f"{script.stem}_b{k:02d}_mpl{num:02d}.png"
            plt.figure(num).savefig(path, dpi=60)
            saved.append(path)
        plt.close("all")
        names = (str(outdir / f"{script.stem}_b{k:02d}_pv{i:02d}.png") for i in range(1000))
        with hidden_library_plotters(namespace):
            saved += [Path(p) for p in generate_images(names)]
    return saved


def image_stats(path: Path) -> tuple[int, float]:
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    rgb = np.round(np.asarray(img)[..., :3] * 255).astype(np.uint8)
    colours = len(np.unique(rgb.reshape(-1, 3), axis=0))
    return colours, float(rgb.std())


# Each script is a few seconds (numba compiles on a cold cache); the eight
# together pass a minute on a loaded machine.
@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=[s.stem for s in SCRIPTS])
def test_gallery_script_makes_images(script, tmp_path):
    env = dict(os.environ, VIZLF_GALLERY_QUICK="1", MPLBACKEND="Agg",
               VTK_DEFAULT_OPENGL_WINDOW="vtkEGLRenderWindow", PYTHONHASHSEED="0")
    proc = subprocess.run([sys.executable, __file__, str(script), str(tmp_path)],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    images = sorted(tmp_path.glob("*.png"))
    assert images, f"{script.name} produced no image"
    for img in images:
        colours, std = image_stats(img)
        assert colours >= MIN_COLOURS and std >= MIN_STD, \
            f"{img.name} looks blank: {colours} colours, std {std:.1f}"


def test_gallery_has_the_eight_steps():
    # The order of ideas, one script per step, numbered; the eighth is
    # the notebook-style tour of the Python API on a mesh of one's own.
    assert [s.name[:7] for s in SCRIPTS] == [f"plot_{i:02d}" for i in range(1, 9)]


def test_blank_images_are_rejected(tmp_path):
    # The check itself must catch a blank render and pass a real one.
    import matplotlib.image as mpimg

    blank = np.full((40, 60, 3), 0.3)
    mpimg.imsave(tmp_path / "blank.png", blank)
    colours, std = image_stats(tmp_path / "blank.png")
    assert colours < MIN_COLOURS and std < MIN_STD
    rng = np.random.default_rng(0)
    mpimg.imsave(tmp_path / "noise.png", rng.random((40, 60, 3)))
    colours, std = image_stats(tmp_path / "noise.png")
    assert colours >= MIN_COLOURS and std >= MIN_STD


if __name__ == "__main__":
    for p in run_script(Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()):
        print(p)
