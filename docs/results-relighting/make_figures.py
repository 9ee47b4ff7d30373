"""Figures of docs/results-relighting.md (run from the repository root).

    .venv/bin/python docs/results-relighting/make_figures.py

Reads the bench JSON files written beside this script (see the page for the
commands) for the timing plot; renders every other figure itself: each
light-field image beside the same view ray-traced through Embree with the
same lights, materials and shading function, and the per-pixel CIEDE2000
map between them.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vizlf.cli._common import resolve_scene  # noqa: E402
from vizlf.cli._relight import load_lightfield  # noqa: E402
from vizlf.lightfield import scene_size, view_of  # noqa: E402
from vizlf.relighting import channel_image  # noqa: E402
from vizlf.evaluation.metrics import delta_e_2000  # noqa: E402
from vizlf.geometry.raycast import RayCaster  # noqa: E402
from vizlf.relighting import (Illumination, compare_to_reference, reference_lights,  # noqa: E402
                              reference_render, relight)
from vizlf.scene import load_scene  # noqa: E402
from vizlf.shading import encode_srgb8  # noqa: E402

OUT = Path(__file__).resolve().parent
DE_MAX = 20.0


def setup(name, methods, frame):
    scene = load_scene(resolve_scene(name))
    lf, plan, report, built = load_lightfield(scene, methods)
    cam = scene.cameras()[frame]
    return scene, lf, report, cam, RayCaster(scene.meshes), Illumination.from_scene(scene)


def render_pair(scene, lf, cam, caster, illum, method, filt, lights):
    res = relight(method, lf, cam, lights, illum, filter=filt)
    L, H = reference_lights(method, illum, lights)
    ref = reference_render(caster, cam, illum, L, highlights=H)
    err = compare_to_reference(res, ref, scene_size(scene))
    return res, ref, err


def panel_row(axes, res, ref, err, label):
    union = ref.mask | (ref.mask if res.mask is None else res.mask)
    de = delta_e_2000(res.image, ref.image, union)
    axes[0].imshow(encode_srgb8(res.image))
    axes[0].set_title(label, fontsize=9)
    axes[1].imshow(encode_srgb8(ref.image))
    axes[1].set_title("Embree reference", fontsize=9)
    im = axes[2].imshow(de.per_pixel, cmap="inferno", vmin=0, vmax=DE_MAX)
    axes[2].set_title(f"ΔE00 mean {err['deltaE_mean']:.2f}, p95 {err['deltaE_p95']:.1f}",
                      fontsize=9)
    for a in axes:
        a.set_axis_off()
    return im


def grid(rows, path, title):
    fig, axes = plt.subplots(len(rows), 3, figsize=(9.6, 3.2 * len(rows)), squeeze=False)
    im = None
    for ax, (res, ref, err, label) in zip(axes, rows):
        im = panel_row(ax, res, ref, err, label)
    fig.colorbar(im, ax=axes[:, 2].tolist(), shrink=0.8, label="CIEDE2000")
    fig.suptitle(title, fontsize=11)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {path}")


def sphere_figures():
    scene, lf, report, cam, caster, illum = setup("sphere", None, 18)
    new = scene.new_lights()
    rows = []
    for n in (1, 2, 3):
        res, ref, err = render_pair(scene, lf, cam, caster, illum, "A1.1", "none", new[:n])
        names = ", ".join(lt.name for lt in new[:n])
        rows.append((res, ref, err, f"A1.1, no interpolation: + {names}"))
    grid(rows, OUT / "sphere-a11-lights.png",
         "Sphere 15x15x30x30, stored radiance + 1, 2, 3 new point lights (A1.1)")
    # Fig. 4.5: depth image (bright = near) beside the exact distance.
    view = view_of(lf.twoplane, cam)
    depth = channel_image(lf, view, "depth", "none")
    ref = reference_render(caster, cam, illum, [])
    dist = np.linalg.norm(ref.point - cam.position, axis=-1)
    exact = np.zeros(dist.shape)
    if ref.mask.any():
        lo, hi = dist[ref.mask].min(), dist[ref.mask].max()
        exact[ref.mask] = 0.15 + 0.85 * (hi - dist[ref.mask]) / max(hi - lo, 1e-12)
    fig, axes = plt.subplots(1, 2, figsize=(6.4, 3.4))
    axes[0].imshow(depth)
    axes[0].set_title("light field depth (no interpolation)", fontsize=9)
    axes[1].imshow(exact, cmap="gray", vmin=0, vmax=1)
    axes[1].set_title("Embree distance", fontsize=9)
    for a in axes:
        a.set_axis_off()
    fig.suptitle("Sphere: depth image, bright = near (Fig. 4.5)", fontsize=11)
    fig.savefig(OUT / "sphere-depth.png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {OUT / 'sphere-depth.png'}")
    return report


def knot_figures():
    scene, lf, report, cam, caster, illum = setup(
        "knot", ["A0", "A1.1", "A1.2", "A1.3", "A2.1", "A2.2", "A2.3"], 18)
    new = scene.new_lights()
    for method, fig_no in (("A0", "4.9/4.10"), ("A1.2", "4.11/4.12"), ("A2.2", "4.13/4.14")):
        rows = []
        for filt, word in (("none", "no interpolation"), ("uvst", "uv+st interpolation")):
            res, ref, err = render_pair(scene, lf, cam, caster, illum, method, filt, new)
            rows.append((res, ref, err, f"{method}, {word}"))
        what = "no relighting" if method == "A0" else f"{method}, {len(new)} new lights"
        grid(rows, OUT / f"knot-{method.replace('.', '')}.png",
             f"Knot 24x24x48x48: {what} (Figs. {fig_no})")
    return report


def options_figure():
    from vizlf.relighting import RelightOptions

    scene, lf, report, cam, caster, illum = setup(
        "knot", ["A0", "A1.1", "A1.2", "A1.3", "A2.1", "A2.2", "A2.3"], 18)
    new = scene.new_lights()
    thr = 0.02 * scene_size(scene)
    rows = []
    for label, opts in (("A2.2 uvst", RelightOptions()),
                        ("A2.2 uvst, depth threshold 2%", RelightOptions(depth_threshold=thr)),
                        ("A2.2 uvst, interpolate after lighting",
                         RelightOptions(after_lighting=True)),
                        ("A2.2 uvst, threshold + after", RelightOptions(thr, True))):
        res = relight("A2.2", lf, cam, new, illum, filter="uvst", options=opts)
        L, _ = reference_lights("A2.2", illum, new, opts)
        ref = reference_render(caster, cam, illum, L)
        rows.append((res, ref, compare_to_reference(res, ref, scene_size(scene)), label))
    grid(rows, OUT / "knot-options.png", "Knot: the silhouette options the thesis proposed")


def timing_plot():
    data = json.loads((OUT / "knot-lights.json").read_text())
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.0))
    styles = {"A1.2": "o-", "A2.2": "s-"}
    for ax, key, ref_key, what in ((axes[0], "cpu_ms_total", "cpu_ms_reference", "CPU ms"),
                                   (axes[1], "ms_total", "ms_reference", "wall ms")):
        for method in ("A1.2", "A2.2"):
            for filt, alpha in (("none", 0.55), ("uvst", 1.0)):
                rows = sorted((r for r in data["rows"] if r["method"] == method
                               and r["filter"] == filt), key=lambda r: r["lights"])
                if not rows:
                    continue
                x = [r["lights"] for r in rows]
                y = [r[key] for r in rows]
                slope = np.polyfit(x, y, 1)[0] if len(x) > 1 else 0.0
                ax.plot(x, y, styles[method], alpha=alpha,
                        label=f"{method} {filt} (+{slope:.1f} ms/light)")
        ref = sorted({(r["lights"], r[ref_key]) for r in data["rows"]
                      if r["method"] == "A2.2" and r["filter"] == "uvst"})
        if ref:
            slope = np.polyfit([a for a, _ in ref], [b for _, b in ref], 1)[0]
            ax.plot([a for a, _ in ref], [b for _, b in ref], "k--",
                    label=f"Embree reference (+{slope:.1f} ms/light)")
        ax.set_xlabel("number of new lights")
        ax.set_ylabel(f"{what} per frame (median over frames)")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    w, h = data["size"]
    fig.suptitle(f"Knot, {w}x{h}, {data.get('threads') or 'all'} thread(s): render time vs "
                 f"number of new lights (Fig. 4.15)", fontsize=10)
    fig.savefig(OUT / "knot-time-vs-lights.png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {OUT / 'knot-time-vs-lights.png'}")


def sizes():
    """Build each field of the setup table and store it in a temporary file."""
    import tempfile

    from vizlf.lightfield import build_lightfield, plan_from_scene

    for name, methods in (("sphere", "A1.1"), ("sphere", None), ("knot", None),
                          ("knot", "A2.2")):
        scene = load_scene(resolve_scene(name))
        plan = plan_from_scene(scene, methods)
        lf = build_lightfield(plan, scene.meshes)
        with tempfile.TemporaryDirectory() as d:
            rep = lf.save(Path(d) / "f.zarr", scene.hash)
        print(f"{name} {','.join(plan.methods)}: {','.join(plan.channels)}; build "
              f"{lf.build_seconds:.2f} s for {plan.n_rays} rays; {rep.raw_bytes / 1e6:.3f} MB "
              f"raw -> {rep.stored_bytes / 1e6:.3f} MB stored ({rep.ratio:.1f}:1)")
        print(rep.summary())


def _cell(v, spec):
    return "–" if v is None else format(v, spec)


def tables():
    """Markdown tables of the bench JSON files (printed, pasted in the page)."""
    for name in ("knot-methods", "sphere-methods", "knot-options", "knot-lights",
                 "knot-aims-1thread", "knot-aims"):
        path = OUT / f"{name}.json"
        if not path.exists():
            continue
        data = json.loads(path.read_text())
        print(f"\n### {name} ({data['scene']}, {data['frames']} frames, "
              f"{data['size'][0]}x{data['size'][1]}, threads {data.get('threads') or 'all'})\n")
        print("| method | filter | lights | options | ΔE mean | ΔE p95 | ΔE band | ΔE interior "
              "| PSNR | normal° mean | normal° p95 | point err % | coverage mismatch % "
              "| ms | ref ms | CPU ms | ref CPU ms |")
        print("|" + "---|" * 17)
        for r in data["rows"]:
            pe = None if r["point_err_mean"] is None else 100 * r["point_err_mean"]
            print(f"| {r['method']} | {r['filter']} | {r['lights']} | {r['options']} | "
                  f"{_cell(r['deltaE_mean'], '.2f')} | {_cell(r['deltaE_p95'], '.1f')} | "
                  f"{_cell(r['deltaE_mean_band'], '.1f')} | "
                  f"{_cell(r['deltaE_mean_interior'], '.2f')} | {_cell(r['psnr'], '.1f')} | "
                  f"{_cell(r['normal_err_mean'], '.1f')} | {_cell(r['normal_err_p95'], '.1f')} | "
                  f"{_cell(pe, '.2f')} | {100 * r['coverage_mismatch_frac']:.2f} | "
                  f"{r['ms_total']:.1f} | {r['ms_reference']:.1f} | {r['cpu_ms_total']:.1f} | "
                  f"{r['cpu_ms_reference']:.1f} |")


if __name__ == "__main__":
    import sys

    which = set(sys.argv[1:]) or {"sphere", "knot", "options", "timing", "tables"}
    if "sphere" in which:
        r = sphere_figures()
        print(f"sphere field: {r.raw_bytes / 1e6:.3f} MB raw, {r.stored_bytes / 1e6:.3f} MB "
              f"stored ({r.ratio:.1f}:1)")
    if "knot" in which:
        r = knot_figures()
        print(f"knot field: {r.raw_bytes / 1e6:.3f} MB raw, {r.stored_bytes / 1e6:.3f} MB "
              f"stored ({r.ratio:.1f}:1)")
    if "options" in which:
        options_figure()
    if "timing" in which:
        timing_plot()
    if "tables" in which:
        tables()
    if "sizes" in which:
        sizes()
