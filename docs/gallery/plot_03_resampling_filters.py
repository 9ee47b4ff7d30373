"""
3. Resampling filters: blur against aliasing
=============================================

To render a new view from a light field, each pixel's ray is named by its
continuous ``(u, v, s, t)`` and the field is *resampled* there (thesis
§2.4.3).  The four filters differ in how many stored samples they blend:

==========  =====================================  =======
filter      samples blended                        count
==========  =====================================  =======
``none``    the sample containing the coordinates  1
``uv``      bilinear on the uv plane               4
``st``      bilinear on the st plane               4
``uvst``    quadrilinear on both planes            16
==========  =====================================  =======

A coarse light field makes the trade-off visible: nearest-sample lookup is
sharp but blocky, and the objects that are not on the st plane break up into
copies (aliasing: each uv sample shows them from a different point).
Interpolating on st smooths the blocks; interpolating on uv blends the copies
into a blur.  We render one view with each filter
(:func:`vizlf.relighting.relight` with method ``A0``: plain light-field
rendering) and compare it with the same view ray-traced directly
(:func:`vizlf.relighting.reference_render`) using the CIEDE2000 colour
difference (:func:`vizlf.evaluation.metrics.delta_e_2000`).
"""

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import vizlf
from vizlf.geometry.camera import Camera
from vizlf.lightfield import build_lightfield, plan_from_scene, view_of
from vizlf.evaluation.metrics import delta_e_2000
from vizlf.geometry.raycast import RayCaster
from vizlf.relighting import Illumination, reference_lights, reference_render, relight
from vizlf.scene import load_scene
from vizlf.shading import encode_srgb8

QUICK = os.environ.get("VIZLF_GALLERY_QUICK") == "1"
SCENES = Path(vizlf.__file__).resolve().parents[1] / "data" / "scenes"
UV, ST = ((4, 4), (12, 12)) if QUICK else ((8, 8), (32, 32))
SIZE = (96, 96) if QUICK else (320, 320)
FILTERS = ("none", "uv", "st", "uvst")

scene = load_scene(SCENES / "default.toml", overrides={
    "parameterizations[0].uv.resolution": list(UV),
    "parameterizations[0].st.resolution": list(ST),
})
lf = build_lightfield(plan_from_scene(scene, methods=["A0"]), scene.meshes)
# One view of the scene's camera path, with a narrower lens so that the
# objects fill the picture.
path_cam = scene.cameras()[len(scene.cameras()) // 2]
camera = Camera.create(path_cam.position, path_cam.focal_point, path_cam.view_up,
                       view_angle=20.0, size=SIZE)

# %%
# The reference and the four filters
# ----------------------------------
# The reference is ray traced over the whole image; errors are taken over
# every pixel, so an object pixel outside the projected overlap of the two
# rectangles counts as the background the light field shows there.

illum = Illumination.from_scene(scene)
lights, highlights = reference_lights("A0", illum, [])
caster = RayCaster(scene.meshes)
view = view_of(lf.twoplane, camera)
ref = reference_render(caster, camera, illum, lights, highlights=highlights)

results = {f: relight("A0", lf, view, filter=f) for f in FILTERS}
errors = {f: delta_e_2000(r.image, ref.image) for f, r in results.items()}
for f in FILTERS:
    e = errors[f]
    print(f"{f:5s}  mean dE00 {e.mean:5.2f}   95th percentile {e.p95:5.2f}   "
          f"resample {1000 * results[f].timings['resample']:6.1f} ms")

fig, axes = plt.subplots(1, 5, figsize=(14, 3.4))
axes[0].imshow(encode_srgb8(ref.image))
axes[0].set_title("ray traced")
for ax, f in zip(axes[1:], FILTERS):
    ax.imshow(encode_srgb8(results[f].image))
    ax.set_title(f"{f}: dE {errors[f].mean:.2f}")
for ax in axes:
    ax.set_axis_off()
fig.tight_layout()

# %%
# Where the errors are
# --------------------
# The per-pixel ΔE maps: nearest lookup errs along every edge (blocks and
# doubled contours), quadrilinear interpolation errs less but everywhere a
# little (blur).  Interpolating on st only is often the cheap compromise:
# the st plane is close to the objects, so its samples are what the picture
# resolves.

fig, axes = plt.subplots(1, 4, figsize=(13, 3.4), layout="constrained")
vmax = max(float(np.percentile(errors[f].per_pixel, 99)) for f in FILTERS) or 1.0
for ax, f in zip(axes, FILTERS):
    im = ax.imshow(errors[f].per_pixel, cmap="magma", vmin=0, vmax=vmax)
    ax.set_title(f"{f}: dE00 per pixel")
    ax.set_axis_off()
fig.colorbar(im, ax=axes, shrink=0.8)

# %%
# A closer look
# -------------
# The centre of the image, enlarged: nearest (left) against quadrilinear
# (right).
rows, cols = view.shape
crop = (slice(rows // 4, 3 * rows // 4), slice(cols // 4, 3 * cols // 4))
fig, axes = plt.subplots(1, 3, figsize=(10, 3.6))
for ax, (title, img) in zip(axes, (("nearest", results["none"].image),
                                   ("ray traced", ref.image),
                                   ("quadrilinear", results["uvst"].image))):
    ax.imshow(encode_srgb8(img)[crop], interpolation="nearest")
    ax.set_title(title)
    ax.set_axis_off()
fig.tight_layout()
caster.close()
plt.show()
