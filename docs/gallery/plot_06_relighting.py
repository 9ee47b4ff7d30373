"""
6. Relighting: A0 → A1.2 → A2.2, and the silhouettes
====================================================

With depth and normals in every sample, new lights can be applied after the
light field was made (thesis ch. 4).  Table 4.1 of the thesis names the
variants; three of them show the progression:

``A0``
    plain light-field rendering: the captured radiance, resampled.  The
    lighting is the one of the capture and cannot change.
``A1.2``
    stored ``kd``, stored depth and **stored normals**: for each pixel the
    intersection point is estimated by interpolating the neighbours' depths
    along the query ray (§4.2.5), the normal by interpolating their normals
    (§4.2.7), and eq. 4.1 is evaluated with the *new* lights only.
``A2.2``
    the same without stored normals: the normal is **approximated from the
    depths** of four neighbouring samples,
    ``N = (P11 − P00) × (P01 − P10)`` normalized.

Each is compared with the exact image ray-traced under the lights it
approximates (:func:`vizlf.relighting.reference_render`).  Errors gather
along silhouettes, where neighbouring samples hit different surfaces and the
linear interpolation of depth invents points between them (Fig. 4.4); the
thesis suggested rejecting neighbours whose depth differs too much, which
:class:`vizlf.relighting.RelightOptions` offers as ``depth_threshold``.
"""

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import vizlf
from vizlf.lightfield import build_lightfield, plan_from_scene, scene_size, view_of
from vizlf.evaluation.metrics import delta_e_2000, silhouette_band
from vizlf.geometry.raycast import RayCaster
from vizlf.relighting import (Illumination, RelightOptions, reference_lights,
                              reference_render, relight)
from vizlf.scene import load_scene
from vizlf.shading import encode_srgb8

QUICK = os.environ.get("VIZLF_GALLERY_QUICK") == "1"
SCENES = Path(vizlf.__file__).resolve().parents[1] / "data" / "scenes"
UV, ST = ((4, 4), (16, 16)) if QUICK else ((8, 8), (64, 64))
SIZE = (96, 96) if QUICK else (300, 300)
METHODS = ("A0", "A1.2", "A2.2")

scene = load_scene(SCENES / "default.toml", overrides={
    "parameterizations[0].uv.resolution": list(UV),
    "parameterizations[0].st.resolution": list(ST),
})
lf = build_lightfield(plan_from_scene(scene, methods=list(METHODS)), scene.meshes)
illum = Illumination.from_scene(scene)
new = scene.new_lights()
print("capture lights:", [lt.name for lt in illum.capture_lights],
      " new lights:", [lt.name for lt in new])

camera = scene.cameras()[-1].with_size(SIZE)
view = view_of(lf.twoplane, camera)
caster = RayCaster(scene.meshes)

# %%
# Three methods and their references
# ----------------------------------
# Top: the light field rendered by each method (quadrilinear filter).
# Bottom: the exact image under the same lights.  A0 keeps the capture's
# key light; A1.2 and A2.2 replace it by the scene's new light.

rendered, refs, errs = {}, {}, {}
for m in METHODS:
    rendered[m] = relight(m, lf, view, new, illum, filter="uvst")
    lights, highlights = reference_lights(m, illum, new)
    refs[m] = reference_render(caster, camera, illum, lights, highlights=highlights)
    # Over the whole image: object pixels the light field misses are errors.
    errs[m] = delta_e_2000(rendered[m].image, refs[m].image, refs[m].mask | rendered[m].mask)

fig, axes = plt.subplots(2, 3, figsize=(10, 7))
for j, m in enumerate(METHODS):
    axes[0, j].imshow(encode_srgb8(rendered[m].image))
    axes[0, j].set_title(f"{m}: mean dE00 {errs[m].mean:.2f}")
    axes[1, j].imshow(encode_srgb8(refs[m].image))
    axes[1, j].set_title(f"exact, lights of {m}")
for ax in axes.ravel():
    ax.set_axis_off()
fig.tight_layout()

# %%
# Where the error is: silhouettes
# -------------------------------
# :func:`vizlf.evaluation.metrics.silhouette_band` splits the image into a band a few
# pixels wide around the exact object outline and the object's interior.
# The per-pixel ΔE maps and the two means show where each method loses.

band, interior = silhouette_band(refs["A0"].mask, 3)
print(f"{'method':8s} {'dE00 mean':>10s} {'silhouette band':>16s} {'interior':>9s}")
for m in METHODS:
    e = errs[m].per_pixel
    print(f"{m:8s} {errs[m].mean:10.2f} {e[band].mean():16.2f} {e[interior].mean():9.2f}")

fig, axes = plt.subplots(1, 4, figsize=(14, 3.6), layout="constrained")
axes[0].imshow(np.where(band, 1.0, np.where(interior, 0.5, 0.0)), cmap="gray")
axes[0].set_title("silhouette band / interior")
vmax = max(float(np.percentile(errs[m].per_pixel, 99)) for m in METHODS) or 1.0
for ax, m in zip(axes[1:], METHODS):
    im = ax.imshow(errs[m].per_pixel, cmap="magma", vmin=0, vmax=vmax)
    ax.set_title(f"{m}: dE00 per pixel")
for ax in axes:
    ax.set_axis_off()
fig.colorbar(im, ax=axes, shrink=0.8)

# %%
# Rejecting neighbours from other surfaces
# ----------------------------------------
# With ``depth_threshold`` a neighbour whose depth along the query ray
# differs from the main neighbour's by more than the threshold is left out
# of the interpolation.  Whether that pays depends on the threshold and on
# the scene: the numbers printed below say what it does here (the thesis
# suggested the heuristic but did not measure it).

size = scene_size(scene)
options = RelightOptions(depth_threshold=0.05 * size)
fig, axes = plt.subplots(1, 3, figsize=(10, 3.6))
for ax, m in zip(axes[:2], ("A1.2", "A2.2")):
    r = relight(m, lf, view, new, illum, filter="uvst", options=options)
    e = delta_e_2000(r.image, refs[m].image, refs[m].mask | r.mask)
    print(f"{m} with depth threshold {options.depth_threshold:.3f}: mean dE00 "
          f"{e.mean:.2f} (band {e.per_pixel[band].mean():.2f}) instead of {errs[m].mean:.2f}")
    ax.imshow(encode_srgb8(r.image))
    ax.set_title(f"{m} + depth threshold: dE {e.mean:.2f}")
axes[2].imshow(encode_srgb8(refs["A2.2"].image))
axes[2].set_title("exact")
for ax in axes:
    ax.set_axis_off()
fig.tight_layout()
caster.close()
plt.show()
