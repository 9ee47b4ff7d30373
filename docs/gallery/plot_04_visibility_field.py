"""
4. The visibility field: holes and postfiltering
================================================

The visibility field (thesis ch. 3) uses the two-plane parameterization for
a different job: not to store colours, but to store *which part of the
scene each line sees*, so that a z-buffer renderer can be sent only the
(approximately) visible geometry.

* Each object is cut by its own 3D grid of **cells**
  (:class:`vizlf.geometry.cellgrid.SceneCells`); a triangle is listed in every cell
  it overlaps.
* **Build** (§3.2.2): for each sample, 81 lines (3×3 positions on the uv
  cell × 3×3 on the st cell) are ray cast; the ``n_max`` cells hit most
  often are kept (:func:`vizlf.visibility.build_visibility`).
* **Render** (§3.3, Fig. 3.3): the camera's rays are named by ``(u, v, s, t)``
  at a reduced resolution (here one ray per 2×2 pixels), the field gives
  their cells, which are marked (:func:`vizlf.visibility.mark_field`), and
  only the marked cells' triangles are drawn
  (:class:`vizlf.viz.culling.CulledRenderer`).

The answer is approximate.  Drawing a hidden triangle costs a little time;
*missing* a visible one leaves a **hole**.  Two remedies: keep more cells per
sample (``n_max``), and **postfilter** — take the union of the cells of the
4 or 16 neighbouring samples instead of the nearest one (§3.3.1).  Here both
are measured against the exact item buffer (one Embree ray per pixel,
:func:`vizlf.visibility.item_buffer`) on two objects, a ball in front of a
knot.
"""

import os

import matplotlib.pyplot as plt
import numpy as np

from vizlf.geometry.camera import Camera
from vizlf.geometry.cellgrid import SceneCells
from vizlf.geometry.mesh import sphere, torus_knot, transform
from vizlf.evaluation.metrics import hole_pixels
from vizlf.geometry.raycast import RayCaster
from vizlf.geometry.twoplane import TwoPlane
from vizlf.visibility import build_visibility, item_buffer, mark_field
from vizlf.viz.culling import CulledRenderer

QUICK = os.environ.get("VIZLF_GALLERY_QUICK") == "1"
SIZE = (120, 120) if QUICK else (360, 360)
UV, ST = ((4, 4), (8, 8)) if QUICK else ((8, 8), (16, 16))
GRID = (6, 6, 6) if QUICK else (10, 10, 10)

# %%
# Two occluding objects, their cells, the field
# ---------------------------------------------
ball = transform(sphere(radius=0.6, resolution=24 if QUICK else 48, name="ball"),
                 translate=(0.35, 0.15, 0.9))
knot = transform(torus_knot(R=1.0, r=0.4, tube=0.18,
                            resolution=(128, 12) if QUICK else (384, 16), name="knot"),
                 translate=(0.0, 0.0, -0.4))
meshes = [ball, knot]
cells = SceneCells(meshes, [GRID, GRID])
print(f"{sum(m.n_triangles for m in meshes)} triangles, {cells.n_cells} cells, "
      f"{cells.n_nonempty} non-empty")

lo = np.min([m.bounds[0] for m in meshes], axis=0)
hi = np.max([m.bounds[1] for m in meshes], axis=0)
tp = TwoPlane.facing((lo, hi), direction=(0, 0, 1), uv_distance=10.0, uv_scale=8.0,
                     uv_resolution=UV, st_resolution=ST)
caster = RayCaster(meshes)
# Built once with n_max = 3; the first cell of each sample is the n_max = 1
# field (the cells are stored by decreasing hit count).
field3, = build_visibility(caster, cells, [tp], nmax=3)
field1 = field3.truncated(1)
print(f"field {tp.shape}: {field3.cells.nbytes / 1024:.0f} KiB of cell ids")

camera = Camera.create((1.2, 0.8, 5.0), (0.0, 0.0, 0.0), (0, 1, 0), 32.0, SIZE)
assert tp.st_inside_uv(camera)
exact = item_buffer(caster, cells, camera)

# %%
# Culled renders and their holes
# ------------------------------
# Magenta: object pixels whose visible cell was not marked.  With one cell
# per sample and the nearest sample, many small holes; the 16-sample union
# (``uvst``) or three cells per sample close most of them, and the two
# combine.

configs = [("n_max=1, nearest", field1, "none"), ("n_max=1, uv+st", field1, "uvst"),
           ("n_max=3, nearest", field3, "none"), ("n_max=3, uv+st", field3, "uvst")]
renderer = CulledRenderer(meshes, cells, SIZE)
full = renderer.frame(camera)
images, rows = [], []
for title, field, filt in configs:
    marks = mark_field([field], camera, cells.n_cells, ratio=2, filter=filt).marks
    holes, pct = hole_pixels(exact.cell, marks)
    frame = renderer.frame(camera, marks)
    img = frame.image.copy()
    img[holes] = (255, 0, 255)
    images.append((f"{title}\nholes {pct:.1f}%", img))
    rows.append((title, int(marks.sum()), 100 * marks.sum() / cells.n_nonempty,
                 frame.triangles, pct))

print(f"{'':18s} {'cells':>6s} {'% non-empty':>12s} {'triangles':>10s} {'holes %':>8s}")
print(f"{'all (brute force)':18s} {cells.n_nonempty:6d} {100.0:12.1f} "
      f"{full.triangles:10d} {0.0:8.2f}")
for title, n, pc, tris, pct in rows:
    print(f"{title:18s} {n:6d} {pc:12.1f} {tris:10d} {pct:8.2f}")

fig, axes = plt.subplots(1, 5, figsize=(15, 3.6))
axes[0].imshow(full.image)
axes[0].set_title(f"all {full.triangles} triangles")
for ax, (title, img) in zip(axes[1:], images):
    ax.imshow(img)
    ax.set_title(title)
for ax in axes:
    ax.set_axis_off()
fig.tight_layout()

# %%
# What the camera would draw, seen from the side
# ----------------------------------------------
# As the thesis's Figs. 3.9 and 3.11: from a second camera, only the
# triangles of the cells marked for the front camera (red frustum).  The
# back of the knot and the part hidden behind the ball are not sent.

marks = mark_field([field1], camera, cells.n_cells, ratio=2, filter="uvst").marks
renderer.frame(camera, marks)
side = renderer.side_view(camera)
renderer.set_triangles(None)
side_all = renderer.side_view(camera)
fig, axes = plt.subplots(1, 2, figsize=(9, 4.4))
for ax, (title, img) in zip(axes, (("every triangle", side_all),
                                   ("triangles sent for the red camera", side))):
    ax.imshow(img)
    ax.set_title(title)
    ax.set_axis_off()
fig.tight_layout()
renderer.close()
caster.close()
plt.show()
