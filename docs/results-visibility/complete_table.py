"""Markdown tables of the complete-field runs (complete-<scene>.json), as
pasted into docs/results-visibility.md: python complete_table.py."""

import json
from pathlib import Path

HERE = Path(__file__).parent
CAUSES = ("outside", "resampling", "truncation", "never_sampled")


def label(r):
    if r["method"] == "field":
        cap = f"n{r['nmax']}" if r["nmax"] else "all"
        return f"{r['variant']} {r['filter']} {cap}"
    return "brute force" if r["method"] == "brute" else f"trace 1:{r['ratio']}"


for scene in ("turtles", "cows", "city", "turtles-hd"):
    path = HERE / f"complete-{scene}.json"
    if not path.exists():
        continue
    d = json.loads(path.read_text())
    print(f"\n### {scene} ({d['triangles']:,} triangles, {d['frames']} frames, "
          f"{d['size'][0]}x{d['size'][1]}, resampling 1:2)\n")
    print("| row | cells | triangles | holes % (cell) | pixel holes % | outside % | "
          "ms lookup | ms render | ms total | % time | pixel holes by cause: outside / "
          "resampling / truncation / never sampled |")
    print("|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|---|")
    for r in d["rows"]:
        c = r.get("causes", {}).get("pixels")
        split = " / ".join(f"{c[k]:.3f}" for k in CAUSES) if c else "-"
        print(f"| {label(r)} | {r['cells']:.0f} | {r['triangles']:,.0f} | "
              f"{r['holes_pct']:.2f} | {r['pixel_holes_pct']:.3f} | {r['outside_pct']:.2f} | "
              f"{r['ms_lookup']:.1f} | {r['ms_render']:.1f} | {r['ms_total']:.1f} | "
              f"{r['time_pct']:.1f} | {split} |")
    for v, f in d["fields"].items():
        extra = ""
        if v == "complete":
            extra = (f"; {f['entries']:,} entries, largest set {f['nmax_largest_set']} "
                     f"(a fixed array of that width: {f['fixed_layout_bytes'] / 2**20:.1f} MiB); "
                     f"new cells per round {f['new_cells_per_round']}")
        built = (f"build {f['build_seconds']:.1f} s ({f['rays_per_second'] / 1e6:.2f} M lines/s)"
                 if f["built"] else "reused from an earlier build")
        print(f"\n{v}: {f['samples']:,} samples, {f['lines_per_sample']:.0f} lines/sample, "
              f"{built}, "
              f"{f['raw_bytes'] / 2**20:.2f} MiB raw, {f['stored_bytes'] / 2**20:.2f} MiB stored "
              f"({f['compression_ratio']:.1f}:1){extra}")
