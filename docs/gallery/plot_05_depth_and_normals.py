"""
5. The extended light field: depth and normal channels
======================================================

To relight a light field we need a little geometry in every sample (thesis
§4.2, Fig. 4.2).  An *extended* sample stores, besides (or instead of) its
colour:

* ``kd`` — the diffuse colour of the surface the sample's lines hit, cast
  without illumination (synthetic scenes only);
* ``depth`` — the **signed** distance from the uv plane along the sample's
  line to that surface (it can lie before, between or behind the planes);
* ``normal`` — the surface normal, three signed bytes;
* ``object`` — which object was hit (to look up its material).

:func:`vizlf.lightfield.plan_from_scene` derives the channels from the
relighting methods wanted (``A1.2`` reads kd, depth, normal and object), and
:func:`vizlf.lightfield.build_lightfield` ray casts them.  Here we look at
them in one st-image, then resampled for a new camera and compared with
the exact values (:func:`vizlf.relighting.reference_render`).
"""

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import vizlf
from vizlf.lightfield import (build_lightfield, plan_from_scene, resample_channel,
                              scatter, view_of)
from vizlf.evaluation.metrics import angular_error_deg
from vizlf.geometry.raycast import RayCaster
from vizlf.relighting import Illumination, reference_render
from vizlf.scene import load_scene
from vizlf.viz.channels import (colour_rgb, false_color_ids, field_channel_rgb,
                                resampled_rgb)

QUICK = os.environ.get("VIZLF_GALLERY_QUICK") == "1"
SCENES = Path(vizlf.__file__).resolve().parents[1] / "data" / "scenes"
UV, ST = ((4, 4), (16, 16)) if QUICK else ((8, 8), (64, 64))
SIZE = (96, 96) if QUICK else (256, 256)

scene = load_scene(SCENES / "default.toml", overrides={
    "parameterizations[0].uv.resolution": list(UV),
    "parameterizations[0].st.resolution": list(ST),
})
plan = plan_from_scene(scene, methods=["A1.2"])
print(plan.describe())
lf = build_lightfield(plan, scene.meshes)


def show(ax, img, title):
    # A stored slice is indexed [a, b], a to the right and b up.
    ax.imshow(np.flipud(np.swapaxes(img, 0, 1)), interpolation="nearest")
    ax.set_title(title)
    ax.set_axis_off()


# %%
# The channels of one st-image
# ----------------------------
# The st-image of the central uv sample.  Depth is drawn bright where near
# (as the thesis's Fig. 4.5); each normal component as a grey ramp from -1
# (black) to +1 (white); empty samples are black.
nu, nv = lf.shape[:2]
u, v = nu // 2, nv // 2
channels = [("kd", colour_rgb(lf.channels["kd"])[u, v]),
            ("depth", field_channel_rgb("depth", lf)[u, v]),
            ("normal x", field_channel_rgb("normal_x", lf)[u, v]),
            ("normal y", field_channel_rgb("normal_y", lf)[u, v]),
            ("normal z", field_channel_rgb("normal_z", lf)[u, v]),
            ("object", false_color_ids(lf.channels["object"][u, v]))]
fig, axes = plt.subplots(1, 6, figsize=(15, 2.9))
for ax, (name, img) in zip(axes, channels):
    show(ax, img, name)
fig.tight_layout()

dep = lf.uv_depth()[~lf.empty()]
print(f"stored depths (distance from the uv plane along each line): "
      f"{dep.min():.2f} .. {dep.max():.2f}")

# %%
# Resampled for a camera
# ----------------------
# The same channels for the rays of a new camera
# (:func:`vizlf.lightfield.resample_channel`, quadrilinear filter), next to
# the exact depth and normal from ray casting.  Normals and depths are only
# interpolated over non-empty neighbours; at a silhouette the neighbours
# belong to different surfaces and the interpolated depth lands between
# them — the root of the artefacts of the next example.

camera = scene.cameras()[0].with_size(SIZE)
view = view_of(lf.twoplane, camera)
caster = RayCaster(scene.meshes)
illum = Illumination.from_scene(scene)
ref = reference_render(caster, camera, illum, [])
caster.close()

depth, ok_d = resample_channel(lf, view, "depth", "uvst")
normal, ok_n = resample_channel(lf, view, "normal", "uvst")
# The reference's distance from the uv plane along each ray, as the field stores it.
p_uv, _ = lf.twoplane.coords_to_lines(view.coords)
ref_depth = np.linalg.norm(ref.point.reshape(-1, 3)[view.sel] - p_uv, axis=1)
ref_ok = ref.mask.reshape(-1)[view.sel]


def image(name, values, valid):
    return scatter(view, resampled_rgb(name, values, valid), 0)


lo, hi = float(ref_depth[ref_ok].min()), float(ref_depth[ref_ok].max())
fig, axes = plt.subplots(2, 4, figsize=(12, 6.4))
panels = [
    ("depth, resampled", scatter(view, resampled_rgb("depth", np.clip(depth, lo, hi), ok_d), 0)),
    ("normal x, resampled", image("normal_x", normal, ok_n)),
    ("normal y, resampled", image("normal_y", normal, ok_n)),
    ("normal z, resampled", image("normal_z", normal, ok_n)),
    ("depth, exact", image("depth", ref_depth[:, None], ref_ok)),
    ("normal x, exact", image("normal_x", ref.normal.reshape(-1, 3)[view.sel], ref_ok)),
    ("normal y, exact", image("normal_y", ref.normal.reshape(-1, 3)[view.sel], ref_ok)),
    ("normal z, exact", image("normal_z", ref.normal.reshape(-1, 3)[view.sel], ref_ok)),
]
for ax, (title, img) in zip(axes.ravel(), panels):
    ax.imshow(img)
    ax.set_title(title)
    ax.set_axis_off()
fig.tight_layout()

# %%
# How far off the interpolated normals are
# ----------------------------------------
# Angle between the resampled and the exact normal per pixel
# (:func:`vizlf.evaluation.metrics.angular_error_deg`), where both exist.
both = ok_n & ref_ok
n_ref = ref.normal.reshape(-1, 3)[view.sel]
# The field's normals face the uv side, the reference's face the viewer:
# compare directions up to that sign.
flip = np.sum(normal * n_ref, axis=1) < 0
err = angular_error_deg(np.where(flip[:, None], -normal, normal), n_ref, both)
print(f"normal error: mean {err.mean:.1f} deg, 95th percentile {err.p95:.1f} deg")
fig, ax = plt.subplots(figsize=(5, 4.4))
im = ax.imshow(scatter(view, np.where(both, err.per_pixel, 0.0)[:, None], 0)[..., 0],
               cmap="magma", vmin=0, vmax=max(float(err.p95), 1.0))
fig.colorbar(im, ax=ax, label="degrees")
ax.set_title("resampled vs exact normal")
ax.set_axis_off()
plt.show()
