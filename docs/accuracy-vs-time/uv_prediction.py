"""The README's section "knot: uv resolution against the plenoptic-sampling
prediction", written from the uv sweep's results.json and ``vizlf plan knot
--json`` (both in the sweep directory; ``regenerate-uv.sh`` makes them):

    python docs/accuracy-vs-time/uv_prediction.py SWEEP_DIR README.md

The table lists every point; the reading states, from the numbers, where
each reconstruction's error stops falling (the knee,
:func:`vizlf.evaluation.pages.knee`) and whether that is where the
prediction (Chai et al. 2000, *Plenoptic Sampling*) puts it.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from vizlf._io import atomic_write_text
from vizlf.evaluation.pages import KNEE_TOLERANCE, PageError, knee, knee_matches

START, END = "<!-- generated: uv-prediction -->", "<!-- end generated -->"


def section(sweep: dict, plan: dict, load: dict | None) -> str:
    s = plan["sampling"]
    need = max(s["uv_resolution_needed"])
    have = s["uv_resolution"]
    order = ["thesis", "focal", "depth"]
    pts = sorted(sweep["points"], key=lambda p: (p["params"]["uv"][0],
                                                 order.index(p["params"]["reconstruction"])))
    if not pts:
        raise PageError("the sweep has no finished point")
    meta = sweep["meta"]
    recons = sorted({p["params"]["reconstruction"] for p in pts},
                    key=order.index)
    uvs = sorted({p["params"]["uv"][0] for p in pts})
    out = [
        '"Is this artefact sampling, or a bug?"  `vizlf plan knot` answers from the '
        "scene's depth range along the slab (Chai et al. 2000, *Plenoptic Sampling*; "
        f"`vizlf.lightfield.sampling`): depths {s['z_min']:g} .. {s['z_max']:g} from uv "
        f"({s['source']}; uv->st {s['slab']:g}), optimal focal depth z_opt = 2 / (1/z_min + "
        f"1/z_max) = {s['z_opt']:.2f}, st spacing {s['st_spacing']:.4f}, and a largest "
        f"alias-free uv spacing of {s['uv_spacing_max']:.3f}, i.e. **uv "
        f"{'x'.join(map(str, s['uv_resolution_needed']))}**; the scene's "
        f"{'x'.join(map(str, have))} (spacing {s['uv_spacing']:.2f}) is "
        + ("above" if s["sufficient"] else
           f"below the prediction by {s['uv_spacing'] / s['uv_spacing_max']:.2f}x")
        + f".  The sweep below measures {pts[0]['params']['method']}, filter "
        f"{pts[0]['params']['filter']}, over uv = {', '.join(map(str, uvs))} (st "
        f"{'x'.join(map(str, plan['shape'][2:]))}) with "
        + " and ".join({"thesis": "the thesis's quadrilinear reconstruction",
                        "focal": "the focal-plane one", "depth":
                        "the depth-corrected one (Gortler et al. 1996)"}[r] for r in recons)
        + f", {meta['frames']} frames at {meta['size'][0]}x{meta['size'][1]}, errors over "
        "the whole ray-traced image.  Regenerated, table and reading, by "
        "`sh docs/accuracy-vs-time/regenerate-uv.sh` (part of "
        "`docs/results-relighting/regenerate.sh`):",
        "",
        "```",
        f"vizlf sweep knot --technique relight --param uv={','.join(map(str, uvs))} "
        f"--param reconstruction={','.join(recons)} \\",
        f"    --param method={pts[0]['params']['method']} --param "
        f"filter={pts[0]['params']['filter']} --frames {meta['frames']} --size "
        f"{meta['size'][0]}x{meta['size'][1]} \\",
        "    --out docs/accuracy-vs-time/knot/relight-uv-prediction",
        "```",
        "",
        "| uv | reconstruction | ΔE mean | ΔE p95 | ΔE interior | ΔE band | coverage mismatch % "
        "| ms (wall) | ray-traced ms | × ray-traced | build s |",
        "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|"]
    for p in pts:
        v = p["values"]
        out.append(f"| {p['params']['uv'][0]} | {p['params']['reconstruction']} | "
                   f"{v['deltaE_mean']:.2f} | {v['deltaE_p95']:.1f} | "
                   f"{v['deltaE_mean_interior']:.2f} | {v['deltaE_mean_band']:.2f} | "
                   f"{v['coverage_mismatch_pct']:.2f} | {v['ms_total']:.0f} | "
                   f"{v['ms_reference']:.0f} | {v['ms_total'] / v['ms_reference']:.2f} | "
                   f"{v['build_s']:.1f} |")
    out += ["", "![uv swept](knot/relight-uv-prediction/param_uv.png)", ""]
    reading = []
    for r in recons:
        err = {p["params"]["uv"][0]: p["values"]["deltaE_mean"] for p in pts
               if p["params"]["reconstruction"] == r}
        k = knee(err)
        lo, hi = min(err), max(err)
        where = ("matches the prediction" if knee_matches(k, need, err) else
                 f"lies below the predicted {need}" if k < need else
                 f"lies above the predicted {need}")
        reading.append(
            f"with `{r}` ΔE falls from {err[lo]:.2f} (uv {lo}) to {err[hi]:.2f} (uv {hi}); "
            f"it is within {100 * KNEE_TOLERANCE:.0f} % of the finest from uv **{k}** on "
            f"(a further {100 * (1 - err[hi] / err[k]):.0f} % from uv {k} to {hi}), "
            f"which {where} (" + (f"the first measured uv at or above {need} is "
                                  f"{min(u for u in err if u >= need)}" if max(err) >= need
                                  else f"no uv at or above {need} was measured") + ")")
    text = "Reading (from the numbers above): " + "; ".join(reading) + "."
    if "depth" in recons and knee({p["params"]["uv"][0]: p["values"]["deltaE_mean"]
                                   for p in pts if p["params"]["reconstruction"] == "depth"}) < need:
        text += ("  A knee below the prediction with `depth` is what depth correction is "
                 "for: each neighbour is read through the estimated surface point, which "
                 "removes the uv aliasing the prediction is about; what remains there is "
                 "not uv sampling (the silhouette band and, for A2.x, the approximated "
                 "normals).")
    if load:
        text += (f"  The machine's 1-minute load average was {load['before']:.1f} at the "
                 f"start and {load['after']:.1f} at the end: wall times move with it, the "
                 "ratio to the ray-traced reference of the same point less.")
    out.append(text)
    return "\n".join(out)


def main(sweep_dir: str, readme: str) -> None:
    d = Path(sweep_dir)
    sweep = json.loads((d / "results.json").read_text())
    plan = json.loads((d / "plan.json").read_text())
    load = json.loads((d / "load.json").read_text()) if (d / "load.json").exists() else None
    path = Path(readme)
    text = path.read_text()
    pattern = re.compile(re.escape(START) + r"\n.*?\n" + re.escape(END), re.S)
    if not pattern.search(text):
        raise SystemExit(f"{path}: no {START} ... {END} block")
    new = section(sweep, plan, load)
    atomic_write_text(path, pattern.sub(lambda m: f"{START}\n{new}\n{END}", text))
    print(f"wrote {path}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__.split("\n\n")[1].strip())
    main(*sys.argv[1:])
