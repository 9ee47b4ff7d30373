"""
8. Your own mesh, in a notebook
===============================

Everything in the previous examples starts from a bundled scene file.  To
look at a mesh of your own, no scene file is needed: :func:`vizlf.load_scene`
takes a mesh file (any format pymeshlab reads) or a sample shipped with
pymeshlab/pyvista, ``sample:NAME``, and builds a scene around it -- a cell
grid sized from the triangle count, a camera arc in front of the mesh, one
two-plane slab fitted so that every ray of that arc that reaches the mesh
crosses both of its rectangles, a capture light, a new light, and both
fields at modest resolutions (``docs/scene-format.md``, "A scene around a
bare mesh").

This page is written as notebook cells (``# %%``): run it in Jupyter
cell by cell, where ``scene.plot().show()`` is an interactive view.
"""

import os

import matplotlib.pyplot as plt

import vizlf

QUICK = os.environ.get("VIZLF_GALLERY_QUICK") == "1"
SIZE = (160, 160) if QUICK else (384, 384)

# %%
# A scene around a mesh
# ---------------------
# The Stanford bunny shipped with pymeshlab.  ``repr`` gives the scene in one
# line; overrides (the CLI's ``--set``) work as for a scene file, here a
# coarser slab in quick mode.

overrides = {"parameterizations[0].st.samples": 24} if QUICK else {}
scene = vizlf.load_scene("sample:bunny", overrides)
print(scene)
print("cell grid", scene.objects[0].grid, "for", f"{scene.n_triangles:,}", "triangles")
tp = scene.parameterizations[0]
print("slab", tp.name, "shape (nu, nv, ns, nt):", tp.shape)

# %%
# Looking at the setup
# --------------------
# :meth:`vizlf.scene.Scene.plot` returns a pyvista plotter with the mesh in
# its material colour, the uv rectangle (blue, near the cameras) and the st
# rectangle (orange, on the mesh) with their sample grids, the first
# camera's frustum (red), the lights (small cubes) and the non-empty cells.

plotter = scene.plot(window_size=(700, 500) if not QUICK else (360, 260))
plotter.show()

# %%
# Pictures as arrays
# ------------------
# :func:`vizlf.render` gives one view as an ``(height, width, 3)`` uint8
# array in the scene's colours.  ``full`` draws every triangle; ``culled``
# only the cells the visibility field marks for this camera (thesis ch. 3:
# where a cell was missed, the background shows through); ``relight`` is
# the light field relit by method A1.2 under the new light (ch. 4).  A
# :class:`vizlf.Session` keeps the cells, the ray caster and the fields in
# memory between calls; the fields are also stored in the vizlf cache, so a
# second run of this page builds nothing.

session = vizlf.Session(scene)
modes = ("full", "culled", "relight")
images = {m: vizlf.render(session, m, frame=6, size=SIZE) for m in modes}

fig, axes = plt.subplots(1, len(modes), figsize=(3.2 * len(modes), 3.4))
for ax, mode in zip(axes, modes):
    ax.imshow(images[mode])
    ax.set_title(mode)
    ax.axis("off")
fig.suptitle("vizlf.render(session, mode, frame=6)")
fig.tight_layout()

# %%
# Along the camera arc
# --------------------
# The slab was fitted to the whole arc: every frame's object pixels are
# covered (``vizlf info sample:bunny`` reports the share), so no frame's
# holes come from rays outside the parameterization.

frames = (0, 5, 11)
fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames), 3.4))
for ax, k in zip(axes, frames):
    ax.imshow(vizlf.render(session, "culled", frame=k, size=SIZE))
    ax.set_title(f"culled, frame {k}")
    ax.axis("off")
fig.tight_layout()
