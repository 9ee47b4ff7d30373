"""The gallery's image scraper, shared by ``docs/conf.py`` and ``tests/test_gallery.py``.

PyVista's scraper saves *every* plotter alive after a code block, then closes
them all.  Some vizlf objects own an off-screen plotter as their rendering
window (:class:`vizlf.viz.culling.CulledRenderer`): it is not a figure, and
closing it between two code blocks would break the next block.  This
scraper hides the plotters owned by vizlf objects of the example's namespace
from PyVista's scraper and leaves them open, and those marked
``_vizlf_owned`` (a renderer made and closed inside a call such as
``vizlf.render``: while a gallery builds, pyvista keeps closed plotters).
"""

from __future__ import annotations


def library_plotter_keys(namespace: dict) -> list[str]:
    """Registry keys of the plotters held as ``.plotter`` by vizlf objects
    of ``namespace`` or marked ``_vizlf_owned``."""
    import pyvista as pv
    from pyvista.plotting import plotter as pv_plotter

    owned = set()
    for value in list(namespace.values()):
        if not type(value).__module__.startswith("vizlf."):
            continue
        p = getattr(value, "plotter", None)
        if isinstance(p, pv.BasePlotter):
            owned.add(id(p))
    return [k for k, p in pv_plotter._ALL_PLOTTERS.items()
            if id(p) in owned or getattr(p, "_vizlf_owned", False)]


class hidden_library_plotters:
    """Context manager: take the library-owned plotters out of PyVista's
    registry, put them back afterwards."""

    def __init__(self, namespace: dict):
        self.namespace = namespace

    def __enter__(self):
        from pyvista.plotting import plotter as pv_plotter

        registry = pv_plotter._ALL_PLOTTERS
        self.kept = {k: registry.pop(k) for k in library_plotter_keys(self.namespace)}
        return self

    def __exit__(self, *exc):
        from pyvista.plotting import plotter as pv_plotter

        pv_plotter._ALL_PLOTTERS.update(self.kept)


class PyvistaScraper:
    """PyVista's sphinx-gallery scraper without the library-owned plotters."""

    def __repr__(self) -> str:  # sphinx-gallery caches on the repr
        return "vizlf_gallery.PyvistaScraper()"

    def __call__(self, block, block_vars, gallery_conf):
        from pyvista.plotting.utilities.sphinx_gallery import Scraper

        with hidden_library_plotters(block_vars.get("example_globals", {})):
            return Scraper()(block, block_vars, gallery_conf)
