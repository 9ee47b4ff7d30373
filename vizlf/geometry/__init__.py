"""Geometry of the thesis: two-plane parameterizations, cameras, meshes, ray casting and cell grids."""
