"""
2. uv-images and st-images
==========================

A light field is a 4D array ``L[iu, iv, is, it]``; we cannot look at it all
at once, but we can look at 2D *slices* of it (thesis §2.4, Figs. 2.3 and
2.4):

* fix ``(u, v)`` and let ``(s, t)`` vary: an **st-image**.  All its lines
  leave the same small uv cell, so it is a picture of the scene seen from
  (about) one point of the uv plane — a small ordinary photograph;
* fix ``(s, t)`` and let ``(u, v)`` vary: a **uv-image**.  All its lines go
  through the same small st cell, so it shows how one small patch of the
  scene looks from every direction the uv plane covers — something like a
  sampled BRDF, with the shading and the parallax of what is in front.

Here we ray cast a small light field of the default scene (a knot, a ball
and a block) with :func:`vizlf.lightfield.build_lightfield` and draw 5×5
mosaics of both kinds of slice with :func:`vizlf.viz.views.mosaic`.
"""

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import vizlf
from vizlf.lightfield import build_lightfield, plan_from_scene
from vizlf.scene import load_scene
from vizlf.viz.views import mosaic

QUICK = os.environ.get("VIZLF_GALLERY_QUICK") == "1"
SCENES = Path(vizlf.__file__).resolve().parents[1] / "data" / "scenes"
UV, ST = ((6, 6), (16, 16)) if QUICK else ((12, 12), (48, 48))

# %%
# Build the light field
# ---------------------
# The scene file places an st plane in front of the objects and a large uv
# plane far behind the cameras.  We only lower the resolutions (any key of a
# scene file can be overridden this way) and ask for the plain radiance
# light field (method ``A0``), one line per sample.

scene = load_scene(SCENES / "default.toml", overrides={
    "parameterizations[0].uv.resolution": list(UV),
    "parameterizations[0].st.resolution": list(ST),
    "background": [1.0, 1.0, 1.0],
})
plan = plan_from_scene(scene, methods=["A0"])
print(plan.describe())
lf = build_lightfield(plan, scene.meshes)
radiance = lf.channels["radiance"]          # (nu, nv, ns, nt, 3) uint8 sRGB
print("radiance array:", radiance.shape, radiance.dtype,
      f"built in {lf.build_seconds:.2f} s")


def show(ax, img, title):
    # A slice is indexed [a, b] with a to the right and b up: transpose and
    # flip so that imshow's rows run top to bottom.
    ax.imshow(np.flipud(np.swapaxes(img, 0, 1)), interpolation="nearest")
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])


# %%
# st-images (Fig. 2.3)
# --------------------
# Tile ``(i, j)`` is the st-image at the i-th fixed u and j-th fixed v, spread
# over the uv plane.  Neighbouring tiles see the scene from neighbouring
# points: the ball and the block shift against the knot (parallax), which is
# exactly the information a light field renderer interpolates.

st_mosaic, fixed = mosaic(radiance, "st", tiles=5)
fig, ax = plt.subplots(figsize=(7, 7))
show(ax, st_mosaic, "25 st-images: (u, v) fixed in each tile")
fig.tight_layout()

# %%
# uv-images (Fig. 2.4)
# --------------------
# Tile ``(i, j)`` is the uv-image at one fixed st cell.  Each pixel is a
# direction: a tile that sees one surface shows its shading over all those
# directions; a tile on an edge shows the objects in front sliding across it.

uv_mosaic, _ = mosaic(radiance, "uv", tiles=5)
fig, ax = plt.subplots(figsize=(7, 7))
show(ax, uv_mosaic, "25 uv-images: (s, t) fixed in each tile")
fig.tight_layout()

# %%
# One of each, side by side
# -------------------------
# The st-image from the middle of the uv plane, and the uv-image of the st
# cell at the centre of the picture.
nu, nv, ns, nt = lf.shape
fig, axes = plt.subplots(1, 2, figsize=(8, 4))
show(axes[0], radiance[nu // 2, nv // 2], f"st-image at (u, v) = ({nu // 2}, {nv // 2})")
show(axes[1], radiance[:, :, ns // 2, nt // 2],
     f"uv-image at (s, t) = ({ns // 2}, {nt // 2})")
fig.tight_layout()
plt.show()
