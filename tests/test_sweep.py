"""Sweeps: grid, parsing, Pareto fronts, resumable storage, the visibility
adapter on an analytic occluder scene, plots and the command."""

import csv
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests._support import GRID, META, OCCLUDER, Fake
from vizlf.evaluation import sweep as S

VIS = S.technique("visibility")


ACCURACY = ("holes_pct", "missed_cells", "overdraw_cells", "cells", "cells_pct", "triangles",
            "trace_holes_pct")


@pytest.fixture(scope="module")
def occluder_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("occ") / "occluder.toml"
    p.write_text(OCCLUDER)
    return p


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------
# Parsing and the grid

def test_parse_param_values_are_canonical():
    assert S.parse_param(VIS, "uv=8,16x4") == ("uv", [[8, 8], [16, 4]])
    assert S.parse_param(VIS, "grid=12,6x6x3") == ("grid", [[12, 12, 12], [6, 6, 3]])
    assert S.parse_param(VIS, "filter=none,UVST") == ("filter", ["none", "uvst"])
    rl = S.technique("relight")
    assert S.parse_param(rl, "depth_threshold=none,0.05") == ("depth_threshold", [None, 0.05])
    assert S.parse_param(rl, "method=a2.2") == ("method", ["A2.2"])


@pytest.mark.parametrize("text, match", [
    ("uv", r"expected NAME=V1,V2"),
    ("=3", r"expected NAME=V1,V2"),
    ("bogus=1", r"bogus: not a visibility parameter"),
    ("uv=", r"uv: expected at least one value"),
    ("uv=8,8", r"value '8' given twice"),
    ("uv=0", r"uv: expected N or NxM with positive integers, got '0'"),
    ("uv=8x8x8", r"expected N or NxM"),
    ("grid=4x4", r"grid: expected N or NxMxK"),
    ("nmax=two", r"nmax: expected a positive integer, got 'two'"),
    ("filter=bilinear", r"filter: expected one of none, uv, st, uvst, got 'bilinear'"),
])
def test_parse_param_rejects(text, match):
    with pytest.raises(S.SweepError, match=match):
        S.parse_param(VIS, text)


def test_parse_float_or_none_rejects():
    with pytest.raises(S.SweepError, match=r"depth_threshold: expected a positive number "
                                           r"or none, got 'inf'"):
        S.parse_param(S.technique("relight"), "depth_threshold=inf")


def test_parse_grid_and_technique_rejections():
    with pytest.raises(S.SweepError, match=r"--param uv: given twice"):
        S.parse_grid(VIS, ["uv=4", "uv=8"])
    with pytest.raises(S.SweepError, match=r"expected at least one --param"):
        S.parse_grid(VIS, [])
    with pytest.raises(S.SweepError, match=r"technique: expected one of visibility, "
                                           r"lightfield, relight, got 'cows'"):
        S.technique("cows")
    with pytest.raises(S.SweepError, match=r"prefilter: not a visibility parameter"):
        S.normalize_grid(VIS, {"prefilter": [1]})
    with pytest.raises(S.SweepError, match=r"uv: expected at least one value"):
        S.normalize_grid(VIS, {"uv": []})
    with pytest.raises(S.SweepError, match=r"lights: not a visibility parameter"):
        S.points(VIS, {"lights": [1]})


def test_points_are_the_cartesian_product_build_parameters_slowest():
    grid = S.normalize_grid(VIS, {"filter": ["none", "uvst"], "uv": [4, 8], "ratio": [1, 2, 3]})
    pts = S.points(VIS, grid)
    assert len(pts) == 12
    assert len({S.point_id(p) for p in pts}) == 12
    assert list(pts[0]) == ["uv", "filter", "ratio"]
    # uv (a build parameter) changes once, in the middle only.
    changes = sum(a["uv"] != b["uv"] for a, b in zip(pts, pts[1:]))
    assert changes == 1
    assert {(p["uv"][0], p["filter"], p["ratio"]) for p in pts} == {
        (u, f, r) for u in (4, 8) for f in ("none", "uvst") for r in (1, 2, 3)}


@settings(max_examples=80, deadline=None)
@given(st.sampled_from(["uv", "grid", "nmax", "filter", "depth_threshold", "method"]),
       st.data())
def test_written_values_read_back_the_same(name, data):
    # CSV cells and labels use format_value; parsing one gives the value back.
    rl = S.technique("relight")
    tech = VIS if name in VIS.params else rl
    spec = tech.params[name]
    n = st.integers(1, 4096)
    value = {"res2": st.lists(n, min_size=2, max_size=2),
             "res3": st.lists(n, min_size=3, max_size=3), "int": n,
             "choice": st.sampled_from(spec.choices),
             "float_or_none": st.none() | st.floats(1e-6, 1e6)}[spec.kind]
    v = data.draw(value)
    assert S.parse_param(tech, f"{name}={S.format_value(v)}")[1] == [
        v if not isinstance(v, float) else float(f"{v:g}")]


def test_point_id_ignores_key_order():
    assert S.point_id({"a": 1, "b": [2, 2]}) == S.point_id({"b": [2, 2], "a": 1})
    assert S.point_id({"a": 1}) != S.point_id({"a": 2})


def test_baseline_defaults_to_first_values_and_checks_given():
    grid = {"uv": [[16, 16], [8, 8]], "filter": ["none", "uvst"]}
    assert S.baseline_of(grid) == {"uv": [16, 16], "filter": "none"}
    assert S.baseline_of(grid, {"filter": "uvst"})["filter"] == "uvst"
    with pytest.raises(S.SweepError, match=r"baseline filter=st: not among the swept"):
        S.baseline_of(grid, {"filter": "st"})


def test_scene_overrides_reach_the_scene(occluder_path):
    from vizlf.scene import load_scene

    base = load_scene(occluder_path)
    params = {"uv": [2, 3], "st": [5, 6], "grid": [3, 2, 1], "nmax": 4, "sub": 1,
              "filter": "uv", "ratio": 2}
    ov = S.scene_overrides(base, VIS, params)
    scene = load_scene(occluder_path, ov)
    tp = scene.parameterizations[0]
    assert tp.uv.resolution == (2, 3) and tp.st.resolution == (5, 6)
    assert [o.grid for o in scene.objects] == [(3, 2, 1), (3, 2, 1)]
    assert scene.fields["visibility"]["nmax"] == 4
    assert tuple(scene.fields["visibility"]["supersampling"]) == (1, 1)
    # Runtime parameters leave the scene alone.
    assert S.scene_overrides(base, VIS, {"filter": "uv", "ratio": 2, "temporal": 3}) == {}
    rl = S.technique("relight")
    ov = S.scene_overrides(base, rl, {"prefilter": 2, "method": "A2.2", "lights": 3})
    assert ov == {"fields.lightfield.prefilter": 2, "fields.lightfield.methods": ["A2.2"]}


# --------------------------------------------------------------------------
# Pareto fronts and budgets

@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 20), st.integers(0, 20)), min_size=1, max_size=30))
def test_pareto_front_is_exactly_the_undominated_points(pts):
    costs, errs = zip(*pts)
    mask = S.pareto_front(costs, errs)
    for (c, e), m in zip(pts, mask):
        dominated = any(c2 <= c and e2 <= e and (c2, e2) != (c, e) for c2, e2 in pts)
        assert m == (not dominated)
    # The cheapest of the most accurate points is always on the front.
    best = min(pts, key=lambda p: (p[1], p[0]))
    assert mask[pts.index(best)]


def _rec(i, ms, holes, build=1.0, **params):
    return {"id": f"p{i}", "params": params or {"k": i},
            "values": {"ms_total": ms, "holes_pct": holes, "build_s": build,
                       "field_mib": build}}


def test_pareto_ids_and_budgets():
    recs = [_rec(0, 5, 50), _rec(1, 8, 20), _rec(2, 9, 30), _rec(3, 40, 2), _rec(4, 120, 0)]
    assert S.pareto_ids(VIS, recs, "ms_total") == ["p0", "p1", "p3", "p4"]
    assert S.best_within(VIS, recs, 10)["id"] == "p1"
    assert S.best_within(VIS, recs, 100)["id"] == "p3"
    assert S.best_within(VIS, recs, 4) is None
    # PSNR is higher-is-better: the front flips.
    lf = S.technique("lightfield")
    r2 = [{"id": "a", "values": {"ms_total": 1, "psnr": 30}},
          {"id": "b", "values": {"ms_total": 2, "psnr": 20}}]
    assert S.pareto_ids(lf, r2, "ms_total", "psnr") == ["a"]


def test_knob_effects_against_the_baseline():
    grid = {"uv": [8, 4, 16], "filter": ["none", "uvst"]}
    recs = [_rec(i, ms, h, uv=u, filter=f) for i, (u, f, ms, h) in enumerate([
        (8, "none", 10, 30), (4, "none", 10, 50), (16, "none", 10.5, 10),
        (8, "uvst", 14, 20), (4, "uvst", 14, 40), (16, "uvst", 14, 5)])]
    eff = {(e["param"], e["to"]): e for e in
           S.knob_effects(VIS, recs, grid, {"uv": 8, "filter": "none"})}
    assert set(eff) == {("uv", 4), ("uv", 16), ("filter", "uvst")}
    assert eff[("uv", 16)]["error_gain"] == 20 and eff[("uv", 16)]["gain_per_ms"] == 40
    assert eff[("uv", 4)]["gain_per_ms"] is None  # no added time: not a rate
    assert eff[("filter", "uvst")]["gain_per_ms"] == pytest.approx(2.5)


# --------------------------------------------------------------------------
# The engine with a deterministic fake measurement

def test_run_sweep_writes_one_finite_row_per_point(tmp_path):
    res = S.run_sweep(VIS, GRID, Fake(), tmp_path, meta=META)
    rows = read_csv(tmp_path / "results.csv")
    assert len(rows) == 6 == len(res["points"])
    assert [r["uv"] for r in rows] == ["4", "4", "2", "2", "8", "8"]
    for r in rows:
        for k, v in r.items():
            if k not in ("id", "uv", "filter") and v != "":
                assert math.isfinite(float(v))
    assert rows[0]["cells_pct"] == ""  # not applicable stays empty, never NaN
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["pareto_frame"] == res["pareto_frame"]
    assert on_disk["baseline"] == {"uv": [4, 4], "filter": "none"}
    assert on_disk["budgets"]["10.0"] is not None
    # Same-run ratio against brute force, and its load-normalized ms: with a
    # brute force time equal everywhere, the normalized time is the measured one.
    for r in res["points"]:
        v = r["values"]
        assert v["rel_pct"] == pytest.approx(100 * v["ms_total"] / 20.0)
        assert v["ms_norm"] == pytest.approx(v["ms_total"])
    assert on_disk["budgets_normalized"] == on_disk["budgets"]


def test_load_normalized_time_uses_the_quiet_reference(tmp_path):
    def loaded(p):
        # The machine is twice as loaded while uv=8 is measured: both its
        # frame and its brute-force times double, its ratio does not.
        load = 2.0 if p["uv"] == [8, 8] else 1.0
        return {"ms_total": 10.0 * load, "ms_brute": 40.0 * load, "holes_pct": 1.0}
    res = S.run_sweep(VIS, {"uv": [4, 8], "filter": ["none"]}, loaded, tmp_path, meta=META)
    assert res["reference_quiet_ms"] == 40.0
    assert [r["values"]["ms_norm"] for r in res["points"]] == [10.0, 10.0]
    again = S.write_results(tmp_path, VIS, res["grid"], res["points"], res["meta"],
                            res["baseline"], reference_ms=20.0)
    assert [r["values"]["ms_norm"] for r in again["points"]] == [5.0, 5.0]


def test_interrupted_sweep_resumes_without_recomputing(tmp_path):
    full = S.run_sweep(VIS, GRID, Fake(), tmp_path / "full", meta=META)

    class Stop(Exception):
        pass

    def stop_after(k):
        def cb(done, total):
            if done >= k:
                raise Stop
        return cb

    part = tmp_path / "part"
    first = Fake()
    with pytest.raises(Stop):
        S.run_sweep(VIS, GRID, first, part, meta=META, progress=stop_after(4))
    assert len(first.calls) == 4 and len(read_csv(part / "results.csv")) == 4
    second = Fake()
    seen = []
    res = S.run_sweep(VIS, GRID, second, part, meta=META,
                      progress=lambda d, t: seen.append((d, t)))
    assert len(second.calls) == 2
    assert seen[0] == (4, 6) and seen[-1] == (6, 6)
    assert [S.point_id(p) for p in first.calls + second.calls] == \
        [r["id"] for r in full["points"]]
    assert (part / "results.csv").read_text() == (tmp_path / "full" / "results.csv").read_text()
    # The same records but for who measured them (and how long it took).
    assert [{k: v for k, v in r.items() if k != "worker"} for r in res["points"]] == \
        [{k: v for k, v in r.items() if k != "worker"} for r in full["points"]]
    assert all(r["worker"]["worker"] == "local" and r["worker"]["seconds"] >= 0
               for r in res["points"])
    third = Fake()
    S.run_sweep(VIS, GRID, third, part, meta=META)
    assert third.calls == []


def test_sweep_directory_of_other_settings_is_refused(tmp_path):
    S.run_sweep(VIS, {"uv": [4], "filter": ["none"]}, Fake(), tmp_path, meta=META)
    with pytest.raises(S.SweepError, match=r"holds a sweep with other settings "
                                           r"\(frames differ\)"):
        S.run_sweep(VIS, {"uv": [4], "filter": ["none"]}, Fake(), tmp_path,
                    meta={**META, "frames": 3})


def test_non_finite_measurement_is_refused(tmp_path):
    def bad(p):
        return {"ms_total": 1.0, "holes_pct": float("nan")}
    with pytest.raises(S.SweepError, match=r"uv=4 filter=none: holes_pct is nan"):
        S.run_sweep(VIS, {"uv": [4], "filter": ["none"]}, bad, tmp_path, meta=META)
    assert not list((tmp_path / "points").glob("*.json"))


def test_unreadable_point_file_is_measured_again(tmp_path):
    S.run_sweep(VIS, {"uv": [4, 8], "filter": ["none"]}, Fake(), tmp_path, meta=META)
    victim = sorted((tmp_path / "points").glob("*.json"))[0]
    victim.write_text("{not json")
    again = Fake()
    S.run_sweep(VIS, {"uv": [4, 8], "filter": ["none"]}, again, tmp_path, meta=META)
    assert [S.point_id(p) for p in again.calls] == [victim.stem]


def test_load_results_reports_missing_file(tmp_path):
    with pytest.raises(S.SweepError, match=r"cannot read sweep results"):
        S.load_results(tmp_path)


# --------------------------------------------------------------------------
# The real visibility measurement (bench visibility's function)

def _vis_sweep(path, out, progress=None, grid=None):
    from vizlf.cli.cmd_sweep import sweep
    grid = grid or {"uv": [2, 8], "st": [4, 16], "filter": ["none"]}
    return sweep(path, {}, VIS, grid, out, frames=2, size=(40, 40), plots=False,
                 progress=progress or (lambda d, t: None))


def test_visibility_sweep_rows_finite_and_resolution_lowers_holes(occluder_path, tmp_path):
    res = _vis_sweep(occluder_path, tmp_path / "a")
    rows = read_csv(tmp_path / "a" / "results.csv")
    assert len(rows) == 4
    for r in rows:
        for m in VIS.metrics:
            assert r[m.name] != "" and math.isfinite(float(r[m.name])), m.name
    by = {(p["params"]["uv"][0], p["params"]["st"][0]): p["values"] for p in res["points"]}
    assert by[(8, 16)]["holes_pct"] < by[(2, 4)]["holes_pct"]
    assert by[(8, 16)]["missed_cells"] < by[(2, 4)]["missed_cells"]
    assert by[(8, 16)]["rays"] == 8 * 8 * 16 * 16 * 16  # 2x2 sub-grid on each plane
    assert by[(8, 16)]["field_mib"] > by[(2, 4)]["field_mib"]
    assert all(v["build_s"] > 0 and v["ms_total"] > 0 for v in by.values())
    assert not (tmp_path / "a" / ".work").exists()  # the field files are cleaned up


def test_visibility_sweep_resumed_equals_uninterrupted(occluder_path, tmp_path):
    class Stop(Exception):
        pass

    def cb(done, total):
        if done >= 2:
            raise Stop
    with pytest.raises(Stop):
        _vis_sweep(occluder_path, tmp_path / "part", progress=cb)
    assert len(read_csv(tmp_path / "part" / "results.csv")) == 2
    resumed = _vis_sweep(occluder_path, tmp_path / "part")
    whole = _vis_sweep(occluder_path, tmp_path / "whole")
    a = [(r["params"], {k: r["values"][k] for k in ACCURACY}) for r in resumed["points"]]
    b = [(r["params"], {k: r["values"][k] for k in ACCURACY}) for r in whole["points"]]
    assert a == b


# --------------------------------------------------------------------------
# The command

def test_sweep_command_writes_results_and_plots(occluder_path, tmp_path, capsys):
    from matplotlib.image import imread

    from vizlf.cli import main

    out = tmp_path / "cli"
    code = main(["sweep", str(occluder_path), "--technique", "visibility", "--param",
                 "uv=2,4", "--param", "filter=none,uvst", "--out", str(out), "--frames", "1",
                 "--size", "32x32"])
    assert code == 0
    text = capsys.readouterr().out
    assert "Pareto front of holes_pct against ms_total" in text
    assert len(read_csv(out / "results.csv")) == 4
    pngs = sorted(out.glob("*.png"))
    assert [p.name for p in pngs] == ["param_filter.png", "param_uv.png", "pareto_build.png",
                                      "pareto_frame.png"]
    for p in pngs:
        assert p.stat().st_size > 20_000
        img = (imread(p)[..., :3] * 255).astype(np.uint32)
        assert img.shape[0] > 300
        packed = (img[..., 0] << 16) | (img[..., 1] << 8) | img[..., 2]
        assert len(np.unique(packed)) > 50  # not a blank or single-colour image
    code = main(["sweep", str(occluder_path), "--technique", "visibility", "--param",
                 "uv=2,4", "--param", "filter=none,uvst", "--out", str(out), "--frames", "2",
                 "--size", "32x32"])
    assert code == 2
    assert "holds a sweep with other settings (frame_indices, frames differ)" in \
        capsys.readouterr().err
    code = main(["sweep", str(occluder_path), "--technique", "visibility", "--param",
                 "uv=2", "--out", str(out), "--frames", "2", "--size", "32x32", "--restart",
                 "--no-plots"])
    assert code == 0
    assert len(read_csv(out / "results.csv")) == 1
    assert len(list((out / "points").glob("*.json"))) == 1  # the old points are gone
    assert json.loads((out / "sweep.json").read_text())["frames"] == 2


def test_sweep_command_user_errors(occluder_path, tmp_path, capsys):
    from vizlf.cli import main

    base = ["sweep", str(occluder_path), "--technique", "visibility", "--out",
            str(tmp_path / "x")]
    assert main(base + ["--param", "uv=0"]) == 2
    assert "vizlf: error: --param uv: expected N or NxM" in capsys.readouterr().err
    assert main(base + ["--param", "uv=2", "--frames", "0"]) == 2
    assert "--frames: expected a positive number, got 0" in capsys.readouterr().err


# --------------------------------------------------------------------------
# The relighting measurement (bench relight itself)

LIGHTS = """
[[lights]]
name = "key"
role = "capture"
kind = "point"
position = [3.0, 4.0, 5.0]

[[lights]]
name = "added"
role = "new"
kind = "point"
position = [-3.0, 1.0, 4.0]

[fields.lightfield]
methods = ["A0"]
"""


def test_relight_sweep_measures_through_bench_relight(tmp_path):
    from vizlf.cli.cmd_sweep import sweep

    path = tmp_path / "lf.toml"
    path.write_text(OCCLUDER + LIGHTS)
    rl = S.technique("relight")
    res = sweep(path, {}, rl, {"method": ["A2.2", "A1.2"], "uv": [4], "st": [8]},
                tmp_path / "rl", frames=1, size=(32, 32), plots=False,
                progress=lambda d, t: None)
    by = {r["params"]["method"]: r["values"] for r in res["points"]}
    for v in by.values():
        for k in ("build_s", "field_mib", "disk_mib", "ms_total", "ms_reference", "deltaE_mean",
                  "psnr", "normal_err_mean", "point_err_mean", "coverage_mismatch_pct"):
            assert v[k] is not None and math.isfinite(v[k]), k
    # A1.2 stores normals, A2.2 does not: each field holds only its method's channels.
    assert by["A1.2"]["field_mib"] > by["A2.2"]["field_mib"]
    lf = sweep(path, {}, S.technique("lightfield"), {"filter": ["none"], "uv": [4], "st": [8]},
               tmp_path / "lf", frames=1, size=(32, 32), plots=False,
               progress=lambda d, t: None)
    v = lf["points"][0]["values"]
    assert v["deltaE_mean"] is not None and v["normal_err_mean"] is None  # A0: no normals
