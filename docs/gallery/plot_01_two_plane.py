"""
1. Lines and the two-plane parameterization
===========================================

A light field records the light travelling along *lines* of space.  To store
it in an array we need to name each line with a few numbers.  The
*two-plane parameterization* (2PP, thesis §2.4) does it with two rectangles:
a line is named by where it crosses the **uv** rectangle and where it crosses
the **st** rectangle, four numbers ``(u, v, s, t)`` in all.

Each rectangle is cut into a grid of samples, so a light field is a 4D array
indexed ``[iu, iv, is, it]``; one *sample* is the bundle of all lines through
one uv cell and one st cell.

This example places the two rectangles around a sphere, names a few lines,
and draws the bundle of lines of one sample.
"""

import os

import matplotlib.pyplot as plt
import numpy as np
import pyvista as pv

from vizlf.geometry.mesh import sphere
from vizlf.geometry.twoplane import TwoPlane
from vizlf.viz.views import (ST_COLOR, UV_COLOR, line_polydata, mesh_polydata,
                             rectangle_grid_polydata, sample_bundle_polydata)

QUICK = os.environ.get("VIZLF_GALLERY_QUICK") == "1"
WINDOW = (400, 300) if QUICK else (900, 650)

# %%
# Placing the planes
# ------------------
# The thesis recommends (after Levoy & Hanrahan) an st plane close to the
# object and about its size, and a uv plane far away and much larger.
# :meth:`vizlf.geometry.twoplane.TwoPlane.facing` does that placement from a bounding
# box: here the st plane touches the sphere on its ``+z`` side and the uv
# plane is 4 units further, 2.5 times larger (a real scene would push it
# further and make it larger still; this keeps the picture readable).

ball = sphere(radius=1.0, resolution=24 if QUICK else 48)
tp = TwoPlane.facing(ball.bounds, direction=(0, 0, 1), uv_distance=4.0,
                     uv_scale=2.5, uv_resolution=(6, 6), st_resolution=(8, 8))
print("field shape (nu, nv, ns, nt):", tp.shape)
print("st plane centre", tp.st.centre, "size", tp.st.width, "x", tp.st.height)
print("uv plane centre", tp.uv.centre, "size", tp.uv.width, "x", tp.uv.height)

# %%
# Naming lines
# ------------
# A camera between the two planes looks at the sphere.  Each of its rays is
# a line; :meth:`~vizlf.geometry.twoplane.TwoPlane.line_coords` intersects it with both
# planes *as a line* (the uv plane is behind the camera: its line parameter is
# negative) and returns continuous coordinates in sample units: sample ``i``
# covers ``[i, i + 1)``.  No trigonometry, a few multiplications and additions.

eye = np.array([0.6, 0.4, 3.0])
targets = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.5], [-0.6, 0.2, 0.3],
                    [0.2, -0.7, 0.4], [-0.9, -0.9, 0.0]])
directions = targets - eye
coords, valid = tp.line_coords(np.repeat(eye[None], len(targets), 0), directions)
for c, ok in zip(coords, valid):
    label = "sample [%d, %d, %d, %d]" % tuple(np.floor(c)) if ok else "outside"
    print("u=%5.2f v=%5.2f s=%5.2f t=%5.2f  ->  %s" % (*c, label))

# %%
# Going back: :meth:`~vizlf.geometry.twoplane.TwoPlane.coords_to_lines` turns the four
# numbers into a point on the uv plane and a unit direction; the same line
# comes back (the direction is parallel to the camera's ray).
p_uv, d = tp.coords_to_lines(coords[valid])
unit = directions[valid] / np.linalg.norm(directions[valid], axis=1, keepdims=True)
print("largest direction mismatch:", float(np.abs(np.abs(np.sum(d * unit, 1)) - 1).max()))

# %%
# The planes, the lines and one sample's bundle in 3D
# ---------------------------------------------------
# Blue: the uv rectangle and its 6×6 samples; orange: the st rectangle and
# its 8×8 samples.  Black: the five lines above, drawn from uv to just past
# st.  Green: the 81 lines of sample ``[2, 3, 4, 4]`` (3×3 positions on its
# uv cell times 3×3 on its st cell), the bundle a prefiltered light field
# averages and the visibility field ray casts.

pl = pv.Plotter(off_screen=True, window_size=WINDOW)
pl.set_background("white")
pl.add_mesh(mesh_polydata(ball), color=(0.85, 0.85, 0.8), smooth_shading=True)
pl.add_mesh(rectangle_grid_polydata(tp.uv), color=UV_COLOR, line_width=2)
pl.add_mesh(rectangle_grid_polydata(tp.st), color=ST_COLOR, line_width=2)
for c, ok, dd in zip(coords, valid, directions):
    if ok:
        pl.add_mesh(line_polydata(tp, eye, dd), color="black", line_width=3)
pl.add_mesh(sample_bundle_polydata(tp, (2, 3, 4, 4)), color=(0.1, 0.6, 0.2),
            line_width=1)
pl.add_mesh(pv.Sphere(radius=0.06, center=eye), color="red")
pl.camera_position = [(9.0, 3.0, 6.0), (0.0, 0.0, 2.5), (0.0, 1.0, 0.0)]
pl.reset_camera()
pl.camera.zoom(1.05)
pl.show()

# %%
# A sample's bundle seen from its coordinates
# -------------------------------------------
# The 81 lines of a sample land on a 3×3 grid inside its uv cell and another
# inside its st cell: plotted in sample coordinates they are two small
# squares.  Every line crossing both cells belongs to this sample.
o, d = tp.sample_lines(np.array([[2, 3, 4, 4]]), 3, 3)
c, ok = tp.line_coords(o, d)
fig, axes = plt.subplots(1, 2, figsize=(7, 3.4))
for ax, (i, j), rect, name, col in ((axes[0], (0, 1), tp.uv, "uv", UV_COLOR),
                                    (axes[1], (2, 3), tp.st, "st", ST_COLOR)):
    na, nb = rect.resolution
    ax.set_xticks(range(na + 1))
    ax.set_yticks(range(nb + 1))
    ax.grid(True, color="0.8")
    ax.scatter(c[ok, i], c[ok, j], s=12, color=col)
    ax.set_xlim(0, na)
    ax.set_ylim(0, nb)
    ax.set_aspect("equal")
    ax.set_title(f"{name} plane (sample units)")
fig.tight_layout()
plt.show()
