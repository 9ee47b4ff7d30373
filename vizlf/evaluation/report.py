"""The accuracy-vs-time report: a Markdown page over finished sweeps, with
their plots, Pareto and budget tables, one-knob effects and, where the
thesis gives numbers, the thesis's figures beside ours.

The page only reads ``results.json`` files (:mod:`vizlf.evaluation.sweep`); running
the sweeps is the job of ``vizlf report`` (:mod:`vizlf.cli.cmd_report`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

from vizlf.evaluation import sweep as S
from vizlf._io import atomic_write_text
from vizlf.vocabulary import FILTERS

# Thesis Tables 3.1 (cars, 60,064 triangles, 1,364 cells, uv 12x12, st 48x48,
# one cell per sample, brute force 457 ms) and 3.2 (bunny, 235 cells).
THESIS_TABLE_3_1 = {"none": (231.4, 17.0, 142.0, 31.1), "uv": (283.8, 20.8, 181.0, 39.6),
                    "st": (251.6, 18.4, 194.0, 42.4), "uvst": (341.4, 25.0, 385.0, 84.2)}
THESIS_TABLE_3_2 = {"none": (91.2, 38.8), "uv": (104.9, 44.6), "st": (91.3, 38.9),
                    "uvst": (104.5, 44.5)}
THESIS_NOTES = {
    "turtles": "Thesis (§3.5, turtles: 6 x 38,510 = 231,060 triangles, 12³ cells per turtle, "
               "10,368 cells of which 4,680 non-empty, uv 16x16, st 16x16): brute force "
               "3.3 s per frame on the 1998 SGI; typically fewer than 800 of the 4,680 "
               "non-empty cells marked (< 20 %); a speed-up when resampling at 1:3 even "
               "with uv+st postfiltering, none at full image resolution.  Holes were only "
               "shown in figures (3.6-3.8), never counted.",
    "knot": "Thesis (§4.6, knot: uv 24x24, st 48x48, radiance under about ten lights, "
            "relit with A1.2 and A2.2, Figs. 4.9-4.14): no error figures; render time "
            "linear in the number of new lights, approximated normals a constant extra "
            "cost (Fig. 4.15).  The thesis's sphere field (15x15x30x30) took 2.025 MB.",
}


# Frame-time differences between points are read on the load-normalized
# time: raw milliseconds on a shared machine move more with its load than
# with the parameters.
FRAME_COST = "ms_norm"


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        a = abs(v)
        if a == 0:
            return "0"
        if a >= 1e4 or a < 1e-3:
            return f"{v:.3g}"
        return f"{v:.1f}" if a >= 10 else (f"{v:.2f}" if a >= 1 else f"{v:.3g}")
    return str(v)


def _table(head: Sequence[str], rows: Sequence[Sequence]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_fmt(c) if not isinstance(c, str) else c for c in r) + " |"
            for r in rows]
    return out + [""]


def _varying(result: Mapping) -> list[str]:
    return [k for k, v in result["grid"].items() if len(v) > 1]


def _plabel(r: Mapping, names) -> str:
    return " ".join(f"{k}={S.format_value(r['params'][k])}" for k in names) or "–"


def pareto_table(result: Mapping) -> list[str]:
    """The Pareto front of headline error against ms per frame."""
    tech = S.technique(result["technique"])
    by_id = {r["id"]: r for r in result["points"]}
    cols = (tech.error, *tech.accuracy_extra, tech.frame, "rel_pct", "ms_norm", tech.build,
            tech.disk)
    rows = [[_plabel(by_id[i], _varying(result)), *(by_id[i]["values"].get(c) for c in cols)]
            for i in result["pareto_frame"]]
    return _table(["point", *(f"{c} ({tech.metric(c).unit})" for c in cols)], rows)


def budget_table(result: Mapping) -> list[str]:
    """The most accurate point within 10, 30 and 100 ms per frame, by the
    measured and by the load-normalized frame time."""
    tech = S.technique(result["technique"])
    by_id = {r["id"]: r for r in result["points"]}
    rows = []
    for key, cost in (("budgets", tech.frame), ("budgets_normalized", "ms_norm")):
        for b, pid in result.get(key, {}).items():
            r = by_id.get(pid) if pid else None
            rows.append([f"≤ {float(b):g} ms", "measured" if cost == tech.frame else
                         "load-normalized", _plabel(r, _varying(result)) if r else
                         "nothing this fast", r["values"][tech.error] if r else None,
                         r["values"][cost] if r else None])
    return _table(["budget", "frame time", "best point", tech.error, "ms"], rows)


def effects_table(result: Mapping) -> list[str]:
    """One knob at a time from the baseline: what it buys and costs."""
    tech = S.technique(result["technique"])
    eff = S.knob_effects(tech, result["points"], result["grid"], result["baseline"],
                         cost=FRAME_COST)
    rows = [[f"{e['param']} {S.format_value(e['from'])} → {S.format_value(e['to'])}",
             e["error"], e["error_gain"], e["ms_added"], e["gain_per_ms"], e["build_s_added"]]
            for e in eff]
    return _table(["knob (others at baseline)", tech.error,
                   f"{tech.error} removed", "ms/frame added (load-normalized)",
                   "removed per ms", "build s added"], rows)


def best_knob(result: Mapping) -> dict | None:
    """The one-knob change that removes the most error per added ms of frame
    time (only changes that remove error and add time count)."""
    tech = S.technique(result["technique"])
    eff = [e for e in S.knob_effects(tech, result["points"], result["grid"],
                                     result["baseline"], cost=FRAME_COST)
           if e["gain_per_ms"] is not None and e["error_gain"] > 0]
    return max(eff, key=lambda e: e["gain_per_ms"]) if eff else None


def thesis_visibility_table(result: Mapping) -> list[str]:
    """Cells % and time % per filter (one cell per sample at the baseline
    otherwise), beside the thesis's Tables 3.1 and 3.2."""
    base = dict(result["baseline"])
    if "filter" not in result["grid"]:
        return []
    if "nmax" in base:
        if 1 not in result["grid"]["nmax"]:
            return []
        base["nmax"] = 1
    recs = {r["params"]["filter"]: r for r in S.one_at_a_time(result["points"], "filter", base)}
    rows = []
    for f in FILTERS:
        t1, t2, r = THESIS_TABLE_3_1[f], THESIS_TABLE_3_2[f], recs.get(f)
        v = r["values"] if r else {}
        rows.append([f, t1[1], t1[3], t2[1], v.get("cells_pct"), v.get("time_pct"),
                     v.get("holes_pct")])
    return (["Per filter, one cell per sample (ours: the other parameters at the "
             "baseline):", ""]
            + _table(["filter", "thesis cars % cells", "thesis cars % time",
                      "thesis bunny % cells", "ours % cells", "ours % time",
                      "ours holes %"], rows))


def thesis_lights_table(result: Mapping) -> list[str]:
    """ms per frame against the number of lights (thesis Fig. 4.15 claims
    linear growth), per method, the others at the baseline."""
    if "lights" not in result["grid"]:
        return []
    out = []
    methods = result["grid"].get("method", [result["baseline"].get("method")])
    for m in methods:
        base = {**result["baseline"], **({"method": m} if "method" in result["grid"] else {})}
        recs = sorted(S.one_at_a_time(result["points"], "lights", base),
                      key=lambda r: r["params"]["lights"])
        if len(recs) >= 2:
            n0, n1 = recs[0]["params"]["lights"], recs[-1]["params"]["lights"]
            slope = (recs[-1]["values"]["ms_total"] - recs[0]["values"]["ms_total"]) / (n1 - n0)
            out.append([m or "–", "  ".join(f"{r['params']['lights']}: "
                                              f"{_fmt(r['values']['ms_total'])}"
                                              for r in recs), slope])
    if not out:
        return []
    return (["Render time against the number of new lights (thesis Fig. 4.15: linear, "
             "approximated normals a constant extra):", ""]
            + _table(["method", "ms per frame by number of lights", "ms per added light"],
                     out))


THESIS_SAMPLE_BYTES = 10  # Fig. 4.2: r, g, b (8 bits each), float depth, 3 x 8-bit normal


def thesis_size_table(result: Mapping) -> list[str]:
    """Field sizes against the thesis's sample layout (Fig. 4.2, 10 bytes a
    sample: 15x15x30x30 gives its 2.025 MB sphere), for sweeps of uv and st."""
    if not {"uv", "st"} <= set(result["grid"]):
        return []
    base = result["baseline"]
    rows = []
    for uv in result["grid"]["uv"]:
        for st in result["grid"]["st"]:
            rec = [r for r in S.one_at_a_time(result["points"], "st", {**base, "uv": uv})
                   if r["params"]["st"] == st]
            if not rec:
                continue
            v = rec[0]["values"]
            n = uv[0] * uv[1] * st[0] * st[1]
            rows.append([f"{S.format_value(uv)} x {S.format_value(st)}",
                         THESIS_SAMPLE_BYTES * n / 1e6, v["field_mib"] * 2**20 / 1e6,
                         v["disk_mib"] * 2**20 / 1e6])
    if not rows:
        return []
    return (["Field sizes (MB = 10⁶ bytes) against the thesis's layout of 10 bytes a "
             "sample (Fig. 4.2; its 15x15x30x30 sphere: 2.025 MB); ours hold only the "
             "channels the method needs:", ""]
            + _table(["uv x st", "thesis layout MB", "ours in memory MB",
                      "ours on disk MB"], rows))


def section(result: Mapping, rel_dir: str, title: str) -> list[str]:
    """The Markdown of one sweep; plots are referenced relative to the page."""
    tech = S.technique(result["technique"])
    m = result["meta"]
    grid = ", ".join(f"{k} ∈ {{{', '.join(S.format_value(v) for v in vs)}}}"
                     for k, vs in result["grid"].items())
    base = " ".join(f"{k}={S.format_value(v)}" for k, v in result["baseline"].items())
    lines = [f"### {title}", "",
             f"{len(result['points'])} points: {grid}; baseline {base}; "
             f"{m.get('frames')} frames at {m['size'][0]}x{m['size'][1]}.  "
             f"Headline accuracy: {tech.metric(tech.error).label} "
             f"({tech.metric(tech.error).unit}, lower is better).  "
             f"[results.csv]({rel_dir}/results.csv) · [results.json]({rel_dir}/results.json)",
             "", f"![accuracy vs frame time]({rel_dir}/pareto_frame.png)", "",
             "Pareto front (no other point is both faster and more accurate):", ""]
    lines += pareto_table(result)
    lines += budget_table(result)
    k = best_knob(result)
    if k:
        lines += [f"Most accuracy per millisecond from the baseline: **{k['param']} "
                  f"{S.format_value(k['from'])} → {S.format_value(k['to'])}** "
                  f"({tech.error} {_fmt(k['error_gain'])} lower for "
                  f"{_fmt(k['ms_added'])} load-normalized ms more).", ""]
    eff = effects_table(result)
    if len(eff) > 3:
        lines += eff
    if tech.name == "visibility":
        lines += thesis_visibility_table(result)
    else:
        lines += thesis_lights_table(result)
        lines += thesis_size_table(result)
    lines += [f"![accuracy vs build time and memory]({rel_dir}/pareto_build.png)", ""]
    for name in _varying(result):
        lines += [f"![{name} swept]({rel_dir}/param_{name}.png)", ""]
    return lines


def pooled_summary(items: Sequence[Mapping]) -> list[str]:
    """Every sweep of one scene and technique pooled: the Pareto front of
    the headline error against the load-normalized frame time and the best
    setting within each budget.  Parameters a sweep did not vary are at the
    scene's own values."""
    tech = S.technique(items[0]["result"]["technique"])
    recs = []
    for e in items:
        name = e["title"].split(": ", 1)[-1]
        for r in e["result"]["points"]:
            recs.append({**r, "id": f"{name}/{r['id']}", "label": f"{name}: {r['label']}"})
    by_id = {r["id"]: r for r in recs}
    front = S.pareto_ids(tech, recs, FRAME_COST)
    rows = [[by_id[i]["label"], by_id[i]["values"][tech.error], by_id[i]["values"][FRAME_COST],
             by_id[i]["values"].get("rel_pct")] for i in front]
    lines = [f"### {tech.name}: all sweeps pooled", "",
             f"{len(recs)} measured points; unswept parameters at the scene's values.  "
             f"Pareto front of {tech.error} against the load-normalized ms per frame:", ""]
    lines += _table(["sweep: point", tech.error, "ms (load-normalized)", "rel_pct"], rows)
    brows = []
    for b in S.BUDGETS_MS:
        r = S.best_within(tech, recs, b, cost=FRAME_COST)
        brows.append([f"≤ {b:g} ms", r["label"] if r else "nothing this fast",
                      r["values"][tech.error] if r else None,
                      r["values"][FRAME_COST] if r else None])
    return lines + _table(["budget (load-normalized)", "best setting", tech.error, "ms"],
                          brows)


def write_report(path, entries: Sequence[Mapping], *, title: str = "Accuracy against time",
                 intro: str = "") -> Path:
    """Write the Markdown page ``path``.

    entries : dicts with ``scene``, ``title``, ``dir`` (the sweep
        directory) and ``result`` (its ``results.json`` content), in page
        order.
    """
    path = Path(path)
    lines = [f"# {title}", ""]
    if intro:
        lines += [intro, ""]
    scenes: dict[str, list] = {}
    for e in entries:
        scenes.setdefault(e["scene"], []).append(e)
    for scene, items in scenes.items():
        lines += [f"## {scene}", ""]
        if scene in THESIS_NOTES:
            lines += [f"> {THESIS_NOTES[scene]}", ""]
        techs: dict[str, list] = {}
        for e in items:
            techs.setdefault(e["result"]["technique"], []).append(e)
        for group in techs.values():
            if len(group) > 1:
                lines += pooled_summary(group)
        for e in items:
            rel = os.path.relpath(Path(e["dir"]), path.parent).replace(os.sep, "/")
            lines += section(e["result"], rel, e["title"])
    atomic_write_text(path, "\n".join(lines).rstrip() + "\n")
    return path
