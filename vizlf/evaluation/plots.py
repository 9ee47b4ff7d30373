"""Plots of a sweep (matplotlib, Agg): accuracy against frame time and
against build time / memory with the Pareto front marked, and one plot per
parameter holding the others at the baseline.

Every function takes the ``results.json`` content of :mod:`vizlf.evaluation.sweep`
and writes one PNG atomically.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

from vizlf.evaluation import sweep as S

_DPI = 110
_PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
            "#17becf", "#bcbd22", "#7f7f7f")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path) -> Path:
    from vizlf._io import atomic_path
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=_DPI, format="png")
    _plt().close(fig)
    return path


def _varying(result: Mapping) -> list[str]:
    return [k for k, v in result["grid"].items() if len(v) > 1]


def _short(params: Mapping, names) -> str:
    return " ".join(f"{k}={S.format_value(params[k])}" for k in names) or "(single point)"


def _colour_param(result: Mapping) -> str | None:
    """The categorical parameter that colours the points: the filter or the
    method if it varies, else the varying parameter with the fewest values."""
    var = _varying(result)
    for k in ("method", "filter"):
        if k in var:
            return k
    return min(var, key=lambda k: len(result["grid"][k])) if var else None


def _axis_label(tech: S.Technique, name: str) -> str:
    m = tech.metric(name)
    return f"{m.label} ({m.unit})"


def _place_labels(ax, xs, ys, texts, *, fontsize, colour, taken, weight="normal"):
    """Put each text near its point where it overlaps no earlier label
    (greedy search over rings of offsets, in pixels), with a leader line."""
    from matplotlib.collections import LineCollection

    trans = ax.transData
    leaders = []
    char_w, h = 0.58 * fontsize * _DPI / 72, 1.3 * fontsize * _DPI / 72
    bbox = ax.get_window_extent()
    for x, y, text in zip(xs, ys, texts):
        px, py = trans.transform((x, y))
        w = char_w * len(text)
        best = None
        for radius in (6, 14, 24, 36, 50, 66):
            for ang in range(0, 360, 30):
                dx = radius * math.cos(math.radians(ang)) + (0 if ang in (90, 270) else
                                                             (0 if math.cos(math.radians(ang))
                                                              >= 0 else -w))
                dy = radius * math.sin(math.radians(ang)) - h / 2
                box = (px + dx, py + dy, px + dx + w, py + dy + h)
                inside = (box[0] >= bbox.x0 and box[2] <= bbox.x1 and box[1] >= bbox.y0
                          and box[3] <= bbox.y1)
                free = not any(box[0] < b[2] and box[2] > b[0] and box[1] < b[3]
                               and box[3] > b[1] for b in taken)
                if inside and free:
                    best = box
                    break
            if best:
                break
        if best is None:
            best = (px + 4, py + 2, px + 4 + w, py + 2 + h)
        taken.append(best)
        tx, ty = trans.inverted().transform((best[0], best[1] + h / 2))
        ax.text(tx, ty, text, fontsize=fontsize, color=colour, weight=weight, ha="left",
                va="center")
        leaders.append([(x, y), (tx, ty)])
    ax.add_collection(LineCollection(leaders, colors=colour, linewidths=0.4, alpha=0.6))


def _scatter_front(ax, result: Mapping, tech: S.Technique, cost: str, error: str,
                   front_ids, *, label_all: bool = True) -> None:
    recs = [r for r in result["points"]
            if r["values"].get(cost) is not None and r["values"].get(error) is not None]
    if not recs:
        ax.text(0.5, 0.5, "no finished points", ha="center", transform=ax.transAxes)
        return
    cparam = _colour_param(result)
    values = result["grid"].get(cparam, [None]) if cparam else [None]
    others = [k for k in _varying(result) if k != cparam]
    for i, v in enumerate(values):
        sel = [r for r in recs if cparam is None or r["params"][cparam] == v]
        ax.scatter([r["values"][cost] for r in sel], [r["values"][error] for r in sel],
                   s=22, color=_PALETTE[i % len(_PALETTE)], alpha=0.85, zorder=3,
                   label=f"{cparam}={S.format_value(v)}" if cparam else None)
    by_id = {r["id"]: r for r in recs}
    front = [by_id[i] for i in front_ids if i in by_id]
    fx = [r["values"][cost] for r in front]
    fy = [r["values"][error] for r in front]
    if front:
        ax.step(fx, fy, where="post", color="k", lw=1.0, alpha=0.7, zorder=2)
        ax.scatter(fx, fy, s=80, facecolors="none", edgecolors="k", lw=1.2, zorder=4,
                   label="Pareto front")
    xs = [r["values"][cost] for r in recs]
    ys = [r["values"][error] for r in recs]
    for vals, setter in ((xs, ax.set_xscale), (ys, ax.set_yscale)):
        if min(vals) > 0 and max(vals) / min(vals) > 30:
            setter("log")
    ax.set_xlabel(_axis_label(tech, cost))
    ax.set_ylabel(_axis_label(tech, error))
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="best")
    ax.figure.canvas.draw()
    # Labels keep off every marker, not only off each other.
    taken = [(px - 5, py - 5, px + 5, py + 5)
             for px, py in ax.transData.transform(list(zip(xs, ys)))]
    _place_labels(ax, fx, fy, [_short(r["params"], others) for r in front], fontsize=7,
                  colour="k", taken=taken, weight="bold")
    if label_all:
        rest = [r for r in recs if r["id"] not in set(front_ids)]
        _place_labels(ax, [r["values"][cost] for r in rest], [r["values"][error] for r in rest],
                      [_short(r["params"], others) for r in rest], fontsize=5.5,
                      colour="0.45", taken=taken)


def _title(result: Mapping, what: str) -> str:
    m = result["meta"]
    size = m.get("size")
    extra = f", {size[0]}x{size[1]}" if size else ""
    return (f"{m.get('scene', '?')} — {result['technique']}: {what} "
            f"({len(result['points'])} points, {m.get('frames', '?')} frames{extra})")


def plot_frame_pareto(result: Mapping, path) -> Path:
    """Headline error against ms per frame (left) and against the frame time
    in % of the reference renderer of the same run (right), Pareto fronts
    marked, every point labelled by the parameters that vary."""
    plt = _plt()
    tech = S.technique(result["technique"])
    fig, axes = plt.subplots(1, 2, figsize=(18, 7.5))
    many = len(result["points"]) > 40
    _scatter_front(axes[0], result, tech, tech.frame, tech.error, result["pareto_frame"],
                   label_all=not many)
    _budget_lines(axes[0])
    axes[0].set_title("vs ms per frame as measured (medians over frames)", fontsize=9)
    _scatter_front(axes[1], result, tech, "ms_norm", tech.error,
                   result.get("pareto_relative", []), label_all=not many)
    _budget_lines(axes[1])
    quiet = result.get("reference_quiet_ms")
    if quiet:
        axes[1].secondary_xaxis("top", functions=(lambda m: 100.0 * m / quiet,
                                                  lambda p: p * quiet / 100.0)
                                ).set_xlabel(tech.metric("rel_pct").unit, fontsize=8)
        axes[1].set_title(f"vs load-normalized ms: % of the reference renderer in the same "
                          f"run x its fastest run ({quiet:.1f} ms)", fontsize=9)
    fig.suptitle(_title(result, "accuracy vs frame time")
                 + ("" if not many else " — Pareto points labelled"), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _budget_lines(ax) -> None:
    lo, hi = ax.get_xlim()
    for b in S.BUDGETS_MS:
        if lo < b < hi:
            ax.axvline(b, color="0.6", ls=":", lw=0.8)
            ax.text(b, 0.0, f" {b:g} ms budget", transform=ax.get_xaxis_transform(),
                    fontsize=7, color="0.4", va="bottom", rotation=90)


def plot_build_pareto(result: Mapping, path) -> Path:
    """Headline error against build time and against field memory, each
    with its Pareto front."""
    plt = _plt()
    tech = S.technique(result["technique"])
    fig, axes = plt.subplots(1, 2, figsize=(15, 6.5))
    _scatter_front(axes[0], result, tech, tech.build, tech.error, result["pareto_build"],
                   label_all=False)
    _scatter_front(axes[1], result, tech, tech.memory, tech.error, result["pareto_memory"],
                   label_all=False)
    axes[0].set_title("vs build time (Pareto points labelled)", fontsize=9)
    axes[1].set_title("vs field memory (Pareto points labelled)", fontsize=9)
    fig.suptitle(_title(result, "accuracy vs precomputation"), fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _sort_key(v):
    if isinstance(v, list):
        return (0, math.prod(v), v)
    if isinstance(v, (int, float)):
        return (0, v, [])
    return (1, 0, []) if v is None else (2, 0, [])


def plot_param(result: Mapping, name: str, path) -> Path:
    """Parameter ``name`` swept with the others at the baseline: accuracy,
    ms per frame by stage, and build time / on-disk size."""
    plt = _plt()
    tech = S.technique(result["technique"])
    base = result["baseline"]
    recs = S.one_at_a_time(result["points"], name, base)
    order = {S.point_id(r["params"]): r for r in recs}
    vals = result["grid"][name]
    if all(isinstance(v, (int, float, list)) for v in vals):
        vals = sorted(vals, key=_sort_key)
    rows = [order.get(S.point_id({**base, name: v})) for v in vals]
    xs = list(range(len(vals)))
    ticks = [S.format_value(v) for v in vals]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))

    ax = axes[0]
    errs = (tech.error, *tech.accuracy_extra)
    twin = ax.twinx()
    for i, e in enumerate(errs):
        target = ax if i == 0 else twin
        ys = [r["values"].get(e) if r else None for r in rows]
        pts = [(x, y) for x, y in zip(xs, ys) if y is not None]
        if pts:
            target.plot(*zip(*pts), "o-" if i == 0 else "s--", color=_PALETTE[i],
                        label=_axis_label(tech, e))
    ax.set_ylabel(_axis_label(tech, tech.error), color=_PALETTE[0])
    twin.set_ylabel(" / ".join(tech.metric(e).label for e in errs[1:]), fontsize=8)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = twin.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="best")
    ax.set_title("accuracy", fontsize=9)

    ax = axes[1]
    bottom = [0.0] * len(xs)
    for i, st in enumerate(tech.stages):
        ys = [(r["values"].get(st) or 0.0) if r else 0.0 for r in rows]
        ax.bar(xs, ys, bottom=bottom, color=_PALETTE[(i + 2) % len(_PALETTE)],
               label=tech.metric(st).label)
        bottom = [b + y for b, y in zip(bottom, ys)]
    tot = [r["values"].get(tech.frame) if r else None for r in rows]
    ax.plot([x for x, t in zip(xs, tot) if t is not None], [t for t in tot if t is not None],
            "k_", ms=18, mew=2, label="median total")
    norm = [(x, r["values"].get("ms_norm")) for x, r in zip(xs, rows) if r]
    norm = [(x, y) for x, y in norm if y is not None]
    if norm:
        ax.plot(*zip(*norm), "D", color="k", mfc="w", ms=6, label="load-normalized total")
    if tech.reference:
        ref = [(x, r["values"].get(tech.reference)) for x, r in zip(xs, rows) if r]
        ref = [(x, y) for x, y in ref if y is not None]
        if ref:
            ax.plot(*zip(*ref), "x--", color="0.3", lw=0.8,
                    label=tech.metric(tech.reference).label)
    ax.set_ylim(0, 1.45 * max(ax.get_ylim()[1], 1e-9))
    ax.set_ylabel("ms per frame (medians)")
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    ax.set_title("frame time by stage", fontsize=9)

    ax = axes[2]
    w = 0.38
    bs = [(r["values"].get(tech.build) or 0.0) if r else 0.0 for r in rows]
    ds = [(r["values"].get(tech.disk) or 0.0) if r else 0.0 for r in rows]
    ax.bar([x - w / 2 for x in xs], bs, w, color=_PALETTE[4], label="build time (s)")
    ax.set_ylabel("build time (s)")
    twin = ax.twinx()
    twin.bar([x + w / 2 for x in xs], ds, w, color=_PALETTE[7], label="on disk (MiB)")
    twin.set_ylabel("field on disk (MiB)")
    ax.set_ylim(0, 1.3 * max(max(bs), 1e-9))
    twin.set_ylim(0, 1.3 * max(max(ds), 1e-9))
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = twin.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")
    ax.set_title("precomputation", fontsize=9)

    others = _short(base, [k for k in result["grid"] if k != name])
    for ax in axes:
        ax.set_xticks(xs, ticks)
        ax.set_xlabel(name)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(_title(result, f"{name} swept") + f"\nothers at {others}", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_all(result: Mapping, out_dir) -> list[Path]:
    """Every plot of a sweep into ``out_dir``: ``pareto_frame.png``,
    ``pareto_build.png`` and ``param_<name>.png`` per varying parameter."""
    out = Path(out_dir)
    paths = [plot_frame_pareto(result, out / "pareto_frame.png"),
             plot_build_pareto(result, out / "pareto_build.png")]
    paths += [plot_param(result, n, out / f"param_{n}.png") for n in _varying(result)]
    _forget_stale_plots(out, paths)
    return paths


PLOTS_MANIFEST = "plots.json"


def _forget_stale_plots(out: Path, paths) -> None:
    """Remove the plots an earlier run wrote here that this one did not (a
    parameter no longer swept), and record this run's.  Only files listed
    in the folder's manifest are removed: vizlf wrote those."""
    import json

    from vizlf._io import atomic_write_json

    manifest = out / PLOTS_MANIFEST
    keep = {Path(p).name for p in paths}
    try:
        before = json.loads(manifest.read_text(encoding="utf-8")).get("plots", [])
    except (OSError, ValueError, AttributeError):
        before = []
    for name in before:
        if isinstance(name, str) and name not in keep and Path(name).name == name \
                and name.endswith(".png"):
            (out / name).unlink(missing_ok=True)
    atomic_write_json(manifest, {"plots": sorted(keep)})
