"""Visualization layer: pyvista objects, VTK rendering and the views."""
