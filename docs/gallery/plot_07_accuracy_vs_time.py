"""
7. What accuracy costs in time
==============================

Every parameter of the two techniques trades accuracy for time or memory:
finer st and uv grids give fewer holes and sharper relit images, but take
longer to build, more bytes to store, and sometimes more time per frame.
This example runs a small sweep on the default scene and plots error
against milliseconds — a miniature of the project's accuracy-versus-time
results (``vizlf`` has commands for the full sweeps).

Times are medians of a few repeats on whatever machine built this page;
read them as ratios between settings, not as absolute numbers.
"""

import os
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import vizlf
from vizlf.lightfield import build_lightfield, plan_from_scene, view_of
from vizlf.evaluation.metrics import delta_e_2000, hole_pixels
from vizlf.geometry.raycast import RayCaster
from vizlf.relighting import Illumination, reference_lights, reference_render, relight
from vizlf.scene import load_scene
from vizlf.visibility import build_visibility, item_buffer, mark_field
from vizlf.viz.culling import CulledRenderer

QUICK = os.environ.get("VIZLF_GALLERY_QUICK") == "1"
SCENES = Path(vizlf.__file__).resolve().parents[1] / "data" / "scenes"
SIZE = (96, 96) if QUICK else (256, 256)
REPEATS = 1 if QUICK else 3
ST_VIS = (4, 8) if QUICK else (4, 8, 16, 32)
ST_LF = (8, 16) if QUICK else (16, 32, 64, 96)


def median_ms(fn):
    """Median wall time of ``fn()`` in ms, and its last result."""
    times, out = [], None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        out = fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times)), out


def scene_at(st, uv):
    return load_scene(SCENES / "default.toml", overrides={
        "parameterizations[0].uv.resolution": [uv, uv],
        "parameterizations[0].st.resolution": [st, st]})


base = scene_at(8, 4)
cells = base.build_cells()
caster = RayCaster(base.meshes)
cameras = [c.with_size(SIZE) for c in base.cameras()[::4]]
exact = [item_buffer(caster, cells, c).cell for c in cameras]

# %%
# Visibility field: holes against resolution and frame time
# ---------------------------------------------------------
# For each st resolution (uv fixed at 8×8) the field is built once with
# ``n_max = 2``; then each camera marks its cells at 1:2 with the nearest
# sample and with the 16-sample union, and the marked cells' triangles are
# rendered (:class:`vizlf.viz.culling.CulledRenderer`).  Holes are the
# object pixels whose visible cell was not marked; the frame time is
# marking + triangle list + z-buffer render, against drawing everything
# (the dashed line: the culled frame only pays when it is below it).
# This scene is small, so a frame is mostly fixed cost and the times are
# close and noisy; the holes are not.  Culling pays on scenes with many
# hidden triangles — the results pages measure it on the thesis's scenes.

renderer = CulledRenderer(base.meshes, cells, SIZE)
brute_ms = float(np.mean([median_ms(lambda: renderer.frame(c))[0] for c in cameras]))


def culled_frame(fields, cam, filt):
    frame = mark_field(fields, cam, cells.n_cells, ratio=2, filter=filt)
    renderer.frame(cam, frame.marks)
    return frame


vis_rows = []
for st in ST_VIS:
    tp = scene_at(st, 8).parameterizations
    t0 = time.perf_counter()
    fields = build_visibility(caster, cells, tp, nmax=2)
    build_s = time.perf_counter() - t0
    for filt in ("none", "uvst"):
        holes, ms, pct = [], [], []
        for cam, ex in zip(cameras, exact):
            t, frame = median_ms(lambda: culled_frame(fields, cam, filt))
            holes.append(hole_pixels(ex, frame.marks)[1])
            pct.append(100.0 * frame.marks.sum() / cells.n_nonempty)
            ms.append(t)
        vis_rows.append((st, filt, build_s, float(np.mean(ms)), float(np.mean(holes)),
                         float(np.mean(pct))))
renderer.close()

print(f"brute force: {base.n_triangles} triangles, {brute_ms:.1f} ms per frame")
print(f"{'st':>4s} {'filter':>6s} {'build s':>8s} {'frame ms':>9s} {'cells %':>8s} "
      f"{'holes %':>8s}")
for st, filt, b, ms, h, pc in vis_rows:
    print(f"{st:4d} {filt:>6s} {b:8.2f} {ms:9.2f} {pc:8.1f} {h:8.2f}")

fig, axes = plt.subplots(1, 2, figsize=(10, 4))
for filt, marker in (("none", "o"), ("uvst", "s")):
    rows = [r for r in vis_rows if r[1] == filt]
    axes[0].plot([r[0] for r in rows], [r[4] for r in rows], marker=marker, label=filt)
    axes[1].plot([r[3] for r in rows], [r[4] for r in rows], marker=marker, label=filt)
    for r in rows:
        axes[1].annotate(f"st {r[0]}", (r[3], r[4]), fontsize=8,
                         textcoords="offset points", xytext=(4, 4))
axes[1].axvline(brute_ms, color="0.4", ls="--", label="all triangles")
axes[0].set_xscale("log", base=2)
axes[0].set_xlabel("st resolution (per side)")
axes[1].set_xlabel("ms per frame: mark + list + render (median)")
for ax in axes:
    ax.set_ylabel("hole pixels (% of object pixels)")
    ax.grid(True, alpha=0.3)
    ax.legend()
fig.suptitle("visibility field: holes vs resolution and frame time")
fig.tight_layout()

# %%
# Relighting: colour error against resolution and frame time
# ----------------------------------------------------------
# The A1.2 light field at several st resolutions (uv 8×8), rendered with the
# nearest sample and with the quadrilinear filter; the error is the mean
# CIEDE2000 against the ray-traced image under the same new light.

scene = scene_at(16, 8)
illum = Illumination.from_scene(scene)
new = scene.new_lights()
lights, highlights = reference_lights("A1.2", illum, new)
cam = cameras[len(cameras) // 2]
lf_rows = []
for st in ST_LF:
    s = scene_at(st, 8)
    t0 = time.perf_counter()
    lf = build_lightfield(plan_from_scene(s, methods=["A1.2"]), s.meshes, caster=caster)
    build_s = time.perf_counter() - t0
    view = view_of(lf.twoplane, cam)
    ref = reference_render(caster, cam, illum, lights, highlights=highlights)
    for filt in ("none", "uvst"):
        ms, r = median_ms(lambda: relight("A1.2", lf, view, new, illum, filter=filt))
        e = delta_e_2000(r.image, ref.image, view.inside.reshape(view.shape))
        mb = sum(a.nbytes for a in lf.channels.values()) / 1e6
        lf_rows.append((st, filt, build_s, ms, e.mean, mb))

print(f"{'st':>4s} {'filter':>6s} {'MB':>6s} {'build s':>8s} {'frame ms':>9s} {'dE00':>6s}")
for st, filt, b, ms, e, mb in lf_rows:
    print(f"{st:4d} {filt:>6s} {mb:6.2f} {b:8.2f} {ms:9.2f} {e:6.2f}")

fig, axes = plt.subplots(1, 2, figsize=(10, 4))
for filt, marker in (("none", "o"), ("uvst", "s")):
    rows = [r for r in lf_rows if r[1] == filt]
    axes[0].plot([r[2] for r in rows], [r[4] for r in rows], marker=marker, label=filt)
    axes[1].plot([r[3] for r in rows], [r[4] for r in rows], marker=marker, label=filt)
    for r in rows:
        axes[1].annotate(f"st {r[0]}", (r[3], r[4]), fontsize=8,
                         textcoords="offset points", xytext=(4, 4))
axes[0].set_xlabel("build time (s)")
axes[1].set_xlabel("ms per relit frame (median)")
for ax in axes:
    ax.set_ylabel("mean dE00 against ray tracing")
    ax.grid(True, alpha=0.3)
    ax.legend(title="filter")
fig.suptitle("relighting A1.2: colour error vs build and frame time")
fig.tight_layout()
caster.close()
plt.show()
