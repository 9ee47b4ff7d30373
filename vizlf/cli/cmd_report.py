"""``vizlf report``: the default sweeps of some scenes and a Markdown page
over them (plots, Pareto and budget tables, the thesis's numbers beside
ours).  ``--quick`` is small enough for tests; ``--full`` is what
``docs/accuracy-vs-time/`` holds.  Like ``vizlf sweep``, it resumes: run it
again after an interruption and only the missing points are measured.
"""

from __future__ import annotations

import os
import resource
import time
from pathlib import Path

from vizlf.cli._common import positive_int, size_arg

# (name, technique, {param: values}); the first value of each is the baseline.
# A scene gets the visibility sweeps if it declares [fields.visibility], the
# light field and relighting sweeps if it declares [fields.lightfield].
QUICK = {
    "visibility": [("resolution", {"uv": [4, 8], "st": [8], "filter": ["none", "uvst"]})],
    "lightfield": [("resolution", {"uv": [4, 8], "st": [8], "filter": ["none", "uvst"]})],
    "relight": [("methods", {"uv": [4], "st": [8], "method": ["A1.2", "A2.2"],
                             "lights": [1, 2]})],
}
FULL = {
    "visibility": [
        ("resolution", {"uv": [16, 8, 32], "st": [16, 32], "nmax": [1, 5],
                        "filter": ["none", "uvst"]}),
        ("render", {"nmax": [1, 5], "filter": ["none", "uv", "st", "uvst"],
                    "ratio": [3, 1, 10]}),
        ("cells", {"grid": [12, 6, 24], "sub": [3, 1, 2]}),
        ("temporal", {"filter": ["none", "uvst"], "temporal": [1, 2, 4]}),
    ],
    "lightfield": [
        ("resolution", {"uv": [24, 12, 48], "st": [48, 24, 96],
                        "filter": ["none", "uvst"]}),
        ("prefilter", {"prefilter": [1, 2, 3], "filter": ["none", "uvst"]}),
    ],
    "relight": [
        ("methods", {"method": ["A1.2", "A2.2", "A1.1", "A2.1"], "filter": ["none", "uvst"],
                     "lights": [2, 1, 4, 8]}),
        ("threshold", {"method": ["A2.2", "A1.2"], "filter": ["uvst"],
                       "depth_threshold": [None, 0.05, 0.2]}),
        ("resolution", {"method": ["A2.2"], "uv": [24, 12, 48], "st": [48, 24, 96],
                        "filter": ["uvst"]}),
    ],
}
MODES = {"quick": {"sweeps": QUICK, "frames": 2, "size": (64, 64)},
         "full": {"sweeps": FULL, "frames": 4, "size": (256, 256)}}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="default sweeps of scenes and a Markdown report page",
        description="Run the default sweeps (vizlf sweep) of each scene -- visibility "
                    "sweeps for scenes with [fields.visibility], light field and "
                    "relighting sweeps for scenes with [fields.lightfield] -- and write "
                    "DIR/index.md with the plots, Pareto and budget tables and the "
                    "thesis's figures beside ours.  Resumable.")
    p.add_argument("scenes", nargs="+", metavar="SCENE",
                   help="bundled scene names or paths to scene .toml files")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="report folder: DIR/index.md and one sweep folder per scene and "
                        "sweep (DIR/SCENE/TECHNIQUE-SWEEP); an existing one is resumed")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--quick", dest="mode", action="store_const", const="quick",
                      help="tiny sweeps (2 frames, 64x64; for tests)")
    mode.add_argument("--full", dest="mode", action="store_const", const="full",
                      help="the documentation's sweeps (4 frames, 256x256; the default)")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="frames per point (default: the mode's)")
    p.add_argument("--size", type=size_arg, default=None, metavar="WxH",
                   help="image size (default: the mode's)")
    p.add_argument("--only", default=None, metavar="TECHNIQUE,..",
                   help="restrict to these techniques (visibility, lightfield, relight)")
    p.set_defaults(func=run, mode="full")


def techniques_of(scene) -> list[str]:
    """The techniques a scene's default sweeps cover."""
    out = []
    if "visibility" in scene.fields:
        out.append("visibility")
    if "lightfield" in scene.fields:
        out += ["lightfield", "relight"]
    return out


def run(args) -> int:
    from vizlf.evaluation import sweep as S
    from vizlf.cli._common import resolve_scene
    from vizlf.cli.cmd_sweep import summary, sweep
    from vizlf.evaluation.report import write_report
    from vizlf.scene import load_scene

    mode = MODES[args.mode]
    # 0 is refused as by every other command, not read as "the default".
    frames = positive_int("--frames", args.frames) or mode["frames"]
    size = args.size or mode["size"]
    only = None if args.only is None else {t.strip() for t in args.only.split(",")}
    if only is not None:
        for t in only:
            S.technique(t)
    out = Path(args.out)
    entries = []
    load = LoadMeter(record=out / LoadMeter.RECORD)
    for name in args.scenes:
        path = resolve_scene(name)
        scene = load_scene(path)
        for tname in techniques_of(scene):
            if only is not None and tname not in only:
                continue
            tech = S.technique(tname)
            mine = []
            for sname, grid in mode["sweeps"][tname]:
                d = out / scene.name / f"{tname}-{sname}"
                before = _points_of(d)
                result = sweep(path, {}, tech, grid, d, frames=frames, size=size)
                if _points_of(d) != before:  # measured something: the load counts
                    load.sample()
                mine.append({"scene": scene.name, "dir": d, "result": result,
                             "title": f"{tname}: {sname}"})
            _same_quiet_reference(tech, mine)
            for e in mine:
                print(summary(e["result"]))
            entries += mine
    load.save()
    page = write_report(out / "index.md", entries,
                        intro=_intro(args.mode, frames, size, load.describe()))
    print(f"wrote {page}")
    return 0


def _same_quiet_reference(tech, entries) -> None:
    """Normalize every sweep of a scene and technique by the same quiet
    reference time: the fastest reference run over all of them (the
    reference renders the same frames in each)."""
    from vizlf.evaluation import sweep as S
    from vizlf.evaluation.plots import plot_all

    refs = [r["values"].get(tech.reference) for e in entries for r in e["result"]["points"]]
    refs = [v for v in refs if v]
    if not refs:
        return
    quiet = min(refs)
    for e in entries:
        res = e["result"]
        if res.get("reference_quiet_ms") != quiet:
            e["result"] = S.write_results(e["dir"], tech, res["grid"], res["points"],
                                          res["meta"], res["baseline"], reference_ms=quiet)
            plot_all(e["result"], e["dir"])


class LoadMeter:
    """Whether other jobs shared the machine while the report measured: the
    1-minute load average less the cores this process and its children kept
    busy, sampled after each sweep that measured points (the load average
    trails by about a minute).  The peak is kept in the report folder
    (``record``), so a resumed report that measures nothing says the same."""

    #: Other jobs' load below this (in cores) counts as an idle machine.
    IDLE = 0.5
    RECORD = "machine-load.json"

    def __init__(self, loadavg=os.getloadavg, cpu_seconds=None, clock=time.monotonic,
                 record=None):
        self._loadavg, self._clock = loadavg, clock
        self._cpu = cpu_seconds or _own_cpu_seconds
        self._t, self._c = clock(), self._cpu()
        self._record = None if record is None else Path(record)
        self.others: list[float] = [self._recorded()]

    def _recorded(self) -> float:
        import json

        try:
            peak = json.loads(self._record.read_text(encoding="utf-8"))["others_peak"]
            return float(peak) if float(peak) >= 0 else 0.0
        except (AttributeError, OSError, ValueError, KeyError, TypeError):
            return 0.0

    def sample(self) -> None:
        t, c = self._clock(), self._cpu()
        own = (c - self._c) / max(t - self._t, 1e-9)
        self._t, self._c = t, c
        self.others.append(max(0.0, self._loadavg()[0] - own))

    def save(self) -> None:
        from vizlf._io import atomic_write_json

        if self._record is not None:
            atomic_write_json(self._record, {"others_peak": round(max(self.others), 1)})

    def describe(self) -> str:
        """``"shared with other jobs (...)"`` or ``"otherwise idle (...)"``."""
        peak = round(max(self.others), 1)
        if peak >= self.IDLE:
            return f"shared with other jobs (up to {peak:.1f} cores busy besides this report)"
        return f"otherwise idle (under {self.IDLE:g} cores busy besides this report)"


def _points_of(folder: Path) -> set:
    return {p.name for p in (folder / "points").glob("*.json")}


def _own_cpu_seconds() -> float:
    me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _intro(mode: str, frames: int, size, load: str) -> str:
    return (f"Generated by `vizlf report --{mode}` ({frames} camera-path frames per point, "
            f"{size[0]}x{size[1]} images, on a machine with {os.cpu_count()} cores, {load}).  "
            f"Every point is measured like `vizlf bench`: counts are "
            f"means over the frames, times medians; the brute-force renderer and the "
            f"Embree reference run in the same measurement.")
