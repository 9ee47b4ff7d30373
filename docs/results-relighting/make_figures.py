"""Figures and tables of docs/results-relighting.md (run from the
repository root; ``regenerate.sh`` beside it runs the benchmarks first).

    .venv/bin/python docs/results-relighting/make_figures.py [sphere knot options timing page sizes]

Reads the bench JSON files written beside this script (see the page for the
commands) for the timing plot and the page (``page`` writes
results-relighting.md from page.md.in, every table and every number of its
text from those files; ``sizes`` rebuilds the fields of the setup table into
sizes.json); renders every figure itself: each light-field image beside the same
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

from vizlf._io import atomic_write_json, atomic_write_text  # noqa: E402
from vizlf.cli._common import resolve_scene  # noqa: E402
from vizlf.cli._relight import load_lightfield  # noqa: E402
from vizlf.evaluation.frames import error_mask, relight_frame  # noqa: E402
from vizlf.evaluation.metrics import delta_e_2000  # noqa: E402
from vizlf.evaluation.pages import (PageError, aims, aims_with_options, machine,  # noqa: E402
                                    render)
from vizlf.lightfield import channel_image, scene_bounds, scene_size, view_of  # noqa: E402
from vizlf.lightfield.display import box_distance_range  # noqa: E402
from vizlf.relighting import Illumination, RelightOptions, reference_render  # noqa: E402
from vizlf.scene import load_scene  # noqa: E402
from vizlf.session import Session  # noqa: E402
from vizlf.shading import encode_srgb8  # noqa: E402

OUT = Path(__file__).resolve().parent
PAGE = OUT.parent / "results-relighting.md"
TEMPLATE = OUT / "page.md.in"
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


def _series(data, method, filt, key):
    rows = sorted((r for r in data["rows"] if r["method"] == method and r["filter"] == filt),
                  key=lambda r: r["lights"])
    return [r["lights"] for r in rows], [r[key] for r in rows]


def _slope(x, y):
    return float(np.polyfit(x, y, 1)[0]) if len(x) > 1 else 0.0


def timing_plot():
    data = json.loads((OUT / "knot-lights.json").read_text())
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.0))
    styles = {"A1.2": "o-", "A2.2": "s-"}
    for ax, key, ref_key, what in ((axes[0], "cpu_ms_total", "cpu_ms_reference", "CPU ms"),
                                   (axes[1], "ms_total", "ms_reference", "wall ms")):
        for method in ("A1.2", "A2.2"):
            for filt, alpha in (("none", 0.55), ("uvst", 1.0)):
                x, y = _series(data, method, filt, key)
                if x:
                    ax.plot(x, y, styles[method], alpha=alpha,
                            label=f"{method} {filt} ({_slope(x, y):+.1f} ms/light)")
        x, y = _series(data, "A2.2", "uvst", ref_key)
        if x:
            ax.plot(x, y, "k--", label=f"Embree reference ({_slope(x, y):+.1f} ms/light)")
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


def light_slopes(data):
    """The page's sentences on the lights sweep: CPU ms per added light of
    each method and filter (whether every one grows, as in the thesis), the
    reference's, and what approximating the normals (A2.2) costs over
    reading them (A1.2) at each light count."""
    d = data.get("knot-lights")
    if d is None:
        raise PageError("knot-lights.json: missing")
    slopes = {(m, f): _slope(*_series(d, m, f, "cpu_ms_total"))
              for m in ("A1.2", "A2.2") for f in ("none", "uvst")}
    flat = [f"{m} {f}" for (m, f), v in slopes.items() if v <= 0]
    text = ("Time grows with the number of lights for every method and filter, as in the "
            "thesis" if not flat else
            f"Time does not grow with the number of lights for {', '.join(flat)}")
    text += (": linear fits of the CPU time (one thread; the figure's legend) give "
             + "; ".join(f"{m} " + ", ".join(f"{f} {slopes[m, f]:+.1f}" for f in
                                             ("none", "uvst")) for m in ("A1.2", "A2.2"))
             + " ms per light (the Embree reference "
             + f"{_slope(*_series(d, 'A2.2', 'uvst', 'cpu_ms_reference')):+.1f})")
    for filt in ("uvst", "none"):
        (x, a), (_, b) = (_series(d, m, filt, "cpu_ms_total") for m in ("A1.2", "A2.2"))
        extra = [q - p for p, q in zip(a, b)]
        if extra:
            text += (f"; approximating the normals (A2.2) costs {min(extra):+.0f} to "
                     f"{max(extra):+.0f} ms CPU per frame over reading them (A1.2) with "
                     f"{filt} over {x[0]}–{x[-1]} lights")
    return text


SIZES = (("sphere", ["A1.1"], "sphere-A1.1", "sphere, A1.1 only"),
         ("sphere", None, "sphere", None), ("knot", None, "knot", None),
         ("knot", ["A2.2"], "knot-A2.2", "knot, A2.2 only"))


def sizes():
    """The setup table's fields, each built and stored in a temporary file:
    their sizes (per array too) into sizes.json, which the page reads."""
    import tempfile

    from vizlf.lightfield import build_lightfield, plan_from_scene

    rows = []
    for name, methods, key, label in SIZES:
        scene = load_scene(resolve_scene(name))
        plan = plan_from_scene(scene, methods)
        lf = build_lightfield(plan, scene.meshes)
        with tempfile.TemporaryDirectory() as d:
            rep = lf.save(Path(d) / "f.zarr", scene.hash)
        print(rep.summary())
        tp = plan.twoplane
        info = rep.to_dict()
        rows.append({"options": key, "label": label or f"{name} ({', '.join(plan.methods)})",
                     "uv": list(tp.uv.resolution), "st": list(tp.st.resolution),
                     "prefilter": plan.prefilter, "channels": list(plan.channels),
                     "raw_mb": rep.raw_bytes / 1e6, "stored_mb": rep.stored_bytes / 1e6,
                     "ratio": rep.ratio, "build_s": lf.build_seconds, "rays": plan.n_rays,
                     "arrays": info["arrays"]})
    atomic_write_json(OUT / "sizes.json", {"rows": rows})


def sizes_table(data):
    d = data.get("sizes")
    if d is None:
        raise PageError("sizes.json: missing (run make_figures.py sizes)")
    lines = ["| scene | field (uv × st) | prefilter | channels built | raw | stored | ratio "
             "| build |", "|---|---|---|---|--:|--:|--:|--:|"]
    for r in d["rows"]:
        lines.append(
            f"| {r['label']} | {'×'.join(map(str, r['uv']))} × {'×'.join(map(str, r['st']))} "
            f"| {r['prefilter']} | {', '.join(r['channels'])} | {r['raw_mb']:.3f} MB | "
            f"{r['stored_mb']:.3f} MB | {r['ratio']:.1f}:1 | {r['build_s']:.1f} s "
            f"({r['rays']:,} rays) |")
    return "\n".join(lines)


def _cell(v, spec, scale=1.0):
    return "–" if v is None else format(scale * v, spec)


def _load(name):
    path = OUT / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _need(data, name):
    if data.get(name) is None:
        raise PageError(f"{name}.json: missing (run its bench first)")
    return data[name]


def _caption(name, data):
    if "repeats" not in data:
        raise PageError(f"{name}.json: written before the bench recorded its repeats (run "
                        f"its bench again)")
    return (f"**{name}** ({data['scene']}, {data['frames']} frames, {data['size'][0]}×"
            f"{data['size'][1]}, threads {data.get('threads') or 'all'}, "
            f"{data['repeats']} timed render{'s' if data['repeats'] > 1 else ''} per frame; "
            f"[{name}.json](results-relighting/{name}.json))")


def bench_table(data, name):
    """One bench JSON as the page's standard table."""
    data = _need(data, name)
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


def reconstruction_tables(data):
    """The reconstructions (and plane-normal) runs: errors and CPU, then ΔE
    by distance from the silhouette."""
    rows = [r for name in ("knot-reconstructions", "knot-plane-normals")
            for r in _need(data, name)["rows"]]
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


def clipped_table(data):
    data = _need(data, "sphere-a13-clipped")["by_key"]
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


BENCHES = ("knot-reconstructions", "knot-plane-normals", "knot-methods", "sphere-methods",
           "knot-options", "knot-lights")


def load_all():
    """Every JSON file the page reads, by name; the A1.3 clipping run also
    as rows (its keys ``x1-8bit-thesis``... as reconstruction and option
    ``x1-8bit``), so the page's references reach it like a bench's."""
    data = {name: _load(name) for name in (*BENCHES, "sizes")}
    clipped = _load("sphere-a13-clipped")
    if clipped is not None:
        data["sphere-a13-clipped"] = {"by_key": clipped, "rows": [
            {"method": "A1.3", "filter": "uvst", "reconstruction": key.rsplit("-", 1)[1],
             "options": key.rsplit("-", 1)[0], **v} for key, v in clipped.items()]}
    return data


def commands(data, names=""):
    """The bench commands of regenerate.sh (those writing ``names``, a
    space-separated list, when given), as the page lists them."""
    import shlex

    lines = []
    for line in (OUT / "regenerate.sh").read_text().splitlines():
        if line.startswith("bench "):
            name, *args = shlex.split(line)[1:]
            if names and name not in names.split():
                continue
            lines.append(f"vizlf bench relight {' '.join(args)} --json "
                         f"docs/results-relighting/{name}.json")
    return "\n".join(lines)


def field(data, name):
    f = _need(data, name)["field"]
    return (f"{'×'.join(map(str, f['shape'][:2]))} × {'×'.join(map(str, f['shape'][2:]))}, "
            f"{', '.join(f['channels'])}: {f['raw_mb']:.3f} MB raw, {f['stored_mb']:.3f} MB "
            f"stored ({f['ratio']:.1f}:1)")


def table(data, name):
    if name == "sizes":
        return sizes_table(data)
    if name == "sphere-a13-clipped":
        return clipped_table(data)
    if name.startswith("knot-reconstructions"):
        return reconstruction_tables(data)[name.endswith("-bands")]
    return bench_table(data, name)


SNIPPETS = {"table": table, "aims": aims, "aims_with_options": aims_with_options,
            "machine": machine, "light_slopes": light_slopes, "commands": commands,
            "field": field}


def page():
    """Write results-relighting.md from page.md.in: every ``{{ ... }}`` of
    the template replaced from the JSON files beside this script
    (:mod:`vizlf.evaluation.pages`); a reference to anything they do not
    hold stops with its message and leaves the page as it was."""
    text = render(TEMPLATE.read_text(), load_all(), SNIPPETS)
    atomic_write_text(PAGE, "<!-- Written by docs/results-relighting/make_figures.py page from "
                            "docs/results-relighting/page.md.in: edit that file. -->\n" + text)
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
    if "sizes" in which:
        sizes()
    if "page" in which:
        try:
            page()
        except PageError as e:
            raise SystemExit(f"{TEMPLATE}: {e}") from None
