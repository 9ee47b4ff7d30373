"""Figures and tables of docs/results-relighting.md (run from the
repository root; ``regenerate.sh`` beside it runs the benchmarks first).

    .venv/bin/python docs/results-relighting/make_figures.py [sphere knot options timing page sizes]

Reads the bench JSON files written beside this script (see the page for the
commands) for the timing plot and the tables (``page`` rewrites every
generated table of the page; ``sizes`` also rebuilds the fields of the setup
table); renders every figure itself: each light-field image beside the same
view ray-traced through Embree with the same lights, materials and shading
function (:func:`vizlf.evaluation.frames.relight_frame`), and the per-pixel
CIEDE2000 map between them.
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
from vizlf.evaluation.frames import error_mask, relight_frame  # noqa: E402
from vizlf.evaluation.metrics import delta_e_2000  # noqa: E402
from vizlf.lightfield import channel_image, scene_bounds, scene_size, view_of  # noqa: E402
from vizlf.lightfield.display import box_distance_range  # noqa: E402
from vizlf.relighting import Illumination, RelightOptions, reference_render  # noqa: E402
from vizlf.scene import load_scene  # noqa: E402
from vizlf.session import Session  # noqa: E402
from vizlf.shading import encode_srgb8  # noqa: E402

OUT = Path(__file__).resolve().parent
PAGE = OUT.parent / "results-relighting.md"
DE_MAX = 20.0


def setup(name, methods, frame):
    """Scene, light field (with the depth channel, so that every
    reconstruction can be shown), report, camera, caster, illumination."""
    scene = load_scene(resolve_scene(name))
    session = Session(scene)
    lf, plan, report, built = load_lightfield(session, methods, reconstruction="depth")
    cam = scene.cameras()[frame]
    return scene, lf, report, cam, session.caster, Illumination.from_scene(scene)


def render_pair(scene, lf, cam, caster, illum, method, filt, lights, options=None):
    fr = relight_frame(lf, cam, method, lights, illum, caster=caster,
                       scene_size=scene_size(scene), filter=filt, options=options)
    return fr.result, fr.reference, fr.errors


def panel_row(axes, res, ref, err, label):
    de = delta_e_2000(res.image, ref.image, error_mask(res, ref))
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
    # Fig. 4.5: depth image (bright = near) beside the exact distance, both
    # on the distance scale of the scene's box seen from the camera.
    view = view_of(lf.twoplane, cam)
    bounds = scene_bounds(scene)
    depth = channel_image(lf, view, "depth", "none", bounds)
    ref = reference_render(caster, cam, illum, [])
    dist = np.linalg.norm(ref.point - cam.position, axis=-1)
    lo, hi = box_distance_range(cam.position, bounds)
    exact = np.where(ref.mask, np.clip(0.15 + 0.85 * (hi - dist) / (hi - lo), 0, 1), 0.0)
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
        for filt, recon, word in (("none", "thesis", "no interpolation"),
                                  ("uvst", "thesis", "uv+st (quadrilinear)"),
                                  ("uvst", "depth", "uv+st, depth-corrected")):
            res, ref, err = render_pair(scene, lf, cam, caster, illum, method, filt, new,
                                        RelightOptions(reconstruction=recon))
            rows.append((res, ref, err, f"{method}, {word}"))
        what = "no relighting" if method == "A0" else f"{method}, {len(new)} new lights"
        grid(rows, OUT / f"knot-{method.replace('.', '')}.png",
             f"Knot 24x24x48x48: {what} (Figs. {fig_no})")
    return report


def options_figure():
    scene, lf, report, cam, caster, illum = setup(
        "knot", ["A0", "A1.1", "A1.2", "A1.3", "A2.1", "A2.2", "A2.3"], 18)
    new = scene.new_lights()
    thr = 0.02 * scene_size(scene)
    rows = []
    for label, opts in (("A2.2 uvst", RelightOptions()),
                        ("A2.2 uvst, depth threshold 2%", RelightOptions(depth_threshold=thr)),
                        ("A2.2 uvst, interpolate after lighting",
                         RelightOptions(after_lighting=True)),
                        ("A2.2 uvst, after lighting, plane normals",
                         RelightOptions(after_lighting=True, normal_fit="plane")),
                        ("A2.2 uvst, threshold + after", RelightOptions(thr, True))):
        rows.append((*render_pair(scene, lf, cam, caster, illum, "A2.2", "uvst", new, opts),
                     label))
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


SIZES = (("sphere", ["A1.1"], "sphere, A1.1 only"), ("sphere", None, None),
         ("knot", None, None), ("knot", ["A2.2"], "knot, A2.2 only"))


def sizes():
    """The setup table: each field built and stored in a temporary file."""
    import tempfile

    from vizlf.lightfield import build_lightfield, plan_from_scene

    lines = ["| scene | field (uv × st) | prefilter | channels built | raw | stored | ratio "
             "| build |", "|---|---|---|---|--:|--:|--:|--:|"]
    for name, methods, label in SIZES:
        scene = load_scene(resolve_scene(name))
        plan = plan_from_scene(scene, methods)
        lf = build_lightfield(plan, scene.meshes)
        with tempfile.TemporaryDirectory() as d:
            rep = lf.save(Path(d) / "f.zarr", scene.hash)
        print(rep.summary())
        tp = plan.twoplane
        label = label or f"{name} ({', '.join(plan.methods)})"
        uv, st = ("×".join(map(str, r.resolution)) for r in (tp.uv, tp.st))
        lines.append(
            f"| {label} | {uv} × {st} "
            f"| {plan.prefilter} | {', '.join(plan.channels)} | {rep.raw_bytes / 1e6:.3f} MB | "
            f"{rep.stored_bytes / 1e6:.3f} MB | {rep.ratio:.1f}:1 | {lf.build_seconds:.1f} s "
            f"({plan.n_rays:,} rays) |")
    return "\n".join(lines)


def _cell(v, spec, scale=1.0):
    return "–" if v is None else format(scale * v, spec)


def _load(name):
    path = OUT / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _caption(name, data):
    return (f"**{name}** ({data['scene']}, {data['frames']} frames, {data['size'][0]}×"
            f"{data['size'][1]}, threads {data.get('threads') or 'all'}; "
            f"[{name}.json](results-relighting/{name}.json))")


def bench_table(name):
    """One bench JSON as the page's standard table."""
    data = _load(name)
    if data is None:
        return None
    lines = [_caption(name, data), "",
             "| method | filter | lights | options | ΔE mean | ΔE p95 | ΔE band | ΔE interior "
             "| PSNR | normal° mean | normal° p95 | point err % | coverage mismatch % "
             "| uncovered % | ms | ref ms | CPU ms | ref CPU ms |",
             "|---|---|---|---|" + "--:|" * 14]
    for r in data["rows"]:
        lines.append(
            f"| {r['method']} | {r['filter']} | {r['lights']} | {r['options']} | "
            f"{_cell(r['deltaE_mean'], '.2f')} | {_cell(r['deltaE_p95'], '.1f')} | "
            f"{_cell(r['deltaE_mean_band'], '.1f')} | "
            f"{_cell(r['deltaE_mean_interior'], '.2f')} | {_cell(r['psnr'], '.1f')} | "
            f"{_cell(r['normal_err_mean'], '.1f')} | {_cell(r['normal_err_p95'], '.1f')} | "
            f"{_cell(r['point_err_mean'], '.2f', 100)} | "
            f"{_cell(r['coverage_mismatch_frac'], '.2f', 100)} | "
            f"{_cell(r.get('uncovered_pct'), '.2f')} | "
            f"{r['ms_total']:.1f} | {r['ms_reference']:.1f} | {r['cpu_ms_total']:.1f} | "
            f"{r['cpu_ms_reference']:.1f} |")
    return "\n".join(lines)


def reconstruction_tables():
    """The reconstructions (and plane-normal) runs: errors and CPU, then ΔE
    by distance from the silhouette."""
    rows = []
    for name in ("knot-reconstructions", "knot-plane-normals"):
        data = _load(name)
        if data is not None:
            rows += [r for r in data["rows"] if name == "knot-reconstructions"
                     or r["options"] != "none"]
    if not rows:
        return None, None
    head = ("| method, lights | reconstruction | options | ΔE mean | ΔE p95 | PSNR "
            "| normal° mean | cov. mismatch % | CPU ms | ray-traced CPU ms |")
    main = [head, "|---|---|---|" + "--:|" * 7]
    bands = ["| method, lights | reconstruction | options | "
             + " | ".join(rows[0]["deltaE_by_distance"]) + " |",
             "|---|---|---|" + "--:|" * len(rows[0]["deltaE_by_distance"])]
    for r in rows:
        what = r["method"] if r["method"] == "A0" else f"{r['method']}, {r['lights']}"
        main.append(f"| {what} | {r['reconstruction']} | {r['options']} | "
                    f"{_cell(r['deltaE_mean'], '.2f')} | {_cell(r['deltaE_p95'], '.1f')} | "
                    f"{_cell(r['psnr'], '.1f')} | {_cell(r['normal_err_mean'], '.2f')} | "
                    f"{_cell(r['coverage_mismatch_frac'], '.2f', 100)} | "
                    f"{r['cpu_ms_total']:.0f} | {r['cpu_ms_reference']:.0f} |")
        bands.append(f"| {what} | {r['reconstruction']} | {r['options']} | "
                     + " | ".join(_cell(v, ".2f") for v in r["deltaE_by_distance"].values())
                     + " |")
    return "\n".join(main), "\n".join(bands)


def clipped_table():
    data = _load("sphere-a13-clipped")
    if data is None:
        return None
    bands = next(iter(data.values()))["by_distance"]
    lines = ["| capture light | radiance storage | reconstruction | clipped pixels "
             "| ΔE at the clipped pixels | ΔE mean (whole image) | "
             + " | ".join(f"ΔE {b} px" for b in bands) + " | clamped pixels |",
             "|---|---|---|" + "--:|" * (4 + len(bands))]
    for key, v in data.items():
        scale, store, recon = key.split("-")
        lines.append(f"| {scale[1:]}× | "
                     f"{'8-bit sRGB' if store == '8bit' else 'float16 (`hdr = true`)'} | "
                     f"{recon} | {v['clipped_pixels']:,} | {_cell(v['deltaE_clipped'], '.2f')} | "
                     f"{v['deltaE_mean']:.2f} | "
                     + " | ".join(_cell(x, ".2f") for x in v["by_distance"].values())
                     + f" | {v['clamped_pixels']:,} |")
    return "\n".join(lines)


def page(with_sizes: bool):
    """Rewrite every generated table of results-relighting.md (between
    ``<!-- table: NAME -->`` and ``<!-- end table -->``) from the JSON files
    beside this script (and, with ``with_sizes``, the fields' sizes)."""
    import re

    recon, bands = reconstruction_tables()
    tables = {name: bench_table(name) for name in (
        "knot-methods", "sphere-methods", "knot-options", "knot-lights", "knot-aims-1thread",
        "knot-aims")}
    tables.update({"knot-reconstructions": recon, "knot-reconstructions-bands": bands,
                   "sphere-a13-clipped": clipped_table()})
    if with_sizes:
        tables["sizes"] = sizes()
    text = PAGE.read_text()
    for name, table in tables.items():
        if table is None:
            continue
        pattern = re.compile(rf"(<!-- table: {re.escape(name)} -->\n).*?(\n<!-- end table -->)",
                             re.S)
        if not pattern.search(text):
            raise SystemExit(f"{PAGE}: no marker for table {name}")
        text = pattern.sub(lambda m: m.group(1) + table + m.group(2), text)
    PAGE.write_text(text)
    print(f"wrote {PAGE}")


if __name__ == "__main__":
    import sys

    which = set(sys.argv[1:]) or {"sphere", "knot", "options", "timing", "page"}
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
    if "page" in which or "sizes" in which:
        page(with_sizes="sizes" in which)
