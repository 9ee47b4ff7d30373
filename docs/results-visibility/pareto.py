"""Holes vs time for the visibility field and visibility tracing, per scene,
from the benchmark JSON files beside this script (see run.sh)."""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

here = Path(__file__).parent
scenes = sys.argv[1:] or ["turtles", "turtles-st64", "cows", "city", "bunny-hd"]
ncols = min(3, len(scenes))
nrows = -(-len(scenes) // ncols)
fig, axes = plt.subplots(nrows, ncols, figsize=(5.5 * ncols, 4.6 * nrows), squeeze=False)
axes = axes.ravel()
for ax in axes[len(scenes):]:
    ax.axis("off")
for ax, name in zip(axes, scenes):
    d = json.loads((here / f"{name}.json").read_text())
    rows = [r for r in d["rows"] if r["method"] != "brute"]
    for method, marker in (("field", "o"), ("trace", "s")):
        pts = [r for r in rows if r["method"] == method]
        ax.scatter([r["holes_pct"] for r in pts], [r["time_pct"] for r in pts],
                   marker=marker, label=method)
        for r in pts:
            label = (f"{r['filter']} n{r['nmax']}" if method == "field"
                     else f"1:{r['ratio']}")
            ax.annotate(label, (r["holes_pct"], r["time_pct"]), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
    ax.axhline(100, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=1.0)
    ax.set_xlim(left=0)
    ax.set(title=f"{name} ({d['triangles']:,} tri.)", xlabel="hole pixels (% object, symlog)",
           ylabel="frame time (% of brute force)")
    ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(here / "pareto.png", dpi=90)
