"""vizlf: two-plane light fields, visibility fields and relighting.

The core package (everything outside :mod:`vizlf.viz` and :mod:`vizlf.app`)
depends on numpy and Embree only; importing it never imports pyvista, vtk or Qt.
"""

__version__ = "0.1.0"
