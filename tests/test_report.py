"""The report page: tables from sweep results, thesis figures beside ours,
and ``vizlf report --quick`` end to end (resumable)."""

import re

import pytest

from tests._support import GRID, META, OCCLUDER, Fake
from vizlf.evaluation import report as R
from vizlf.evaluation import sweep as S

VIS = S.technique("visibility")


@pytest.fixture()
def fake_result(tmp_path):
    d = tmp_path / "fake"
    return d, S.run_sweep(VIS, GRID, Fake(), d, meta=META)


def test_page_tables_follow_the_results(fake_result, tmp_path):
    d, res = fake_result
    page = R.write_report(tmp_path / "index.md",
                          [{"scene": "fake", "dir": d, "result": res, "title": "vis: fake"}])
    text = page.read_text()
    assert text.startswith("# Accuracy against time")
    assert "## fake" in text and "### vis: fake" in text
    # One Pareto row per front point, labelled by the varying parameters.
    front = [r for r in res["points"] if r["id"] in res["pareto_frame"]]
    for r in front:
        assert f"| uv={r['params']['uv'][0]} filter={r['params']['filter']} |" in text
    # Budgets: the fake frame time is 1 + n and its holes 100 / n, n = uv * (2 if
    # uvst); within 10 ms, n = 8 is best, first reached by uv=4 uvst in grid order.
    assert "| ≤ 10 ms | measured | uv=4 filter=uvst | 12.5 | 9.00 |" in text
    assert "| ≤ 100 ms | measured | uv=8 filter=uvst |" in text
    # Images are linked relative to the page and exist once plotted.
    from vizlf.evaluation.plots import plot_all
    plot_all(res, d)
    for link in re.findall(r"!\[[^]]*\]\(([^)]+)\)", text):
        assert (tmp_path / link).is_file(), link


def test_best_knob_is_the_largest_error_drop_per_ms(fake_result):
    _, res = fake_result
    k = R.best_knob(res)
    # From uv=4 none (holes 25, 5 ms): uv=8 gives 12.5 for +4 ms (3.125/ms),
    # uvst gives 12.5 for +4 ms too; uv=2 removes nothing.  Equal rates: the
    # first one listed wins.
    assert (k["param"], k["to"]) == ("uv", [8, 8])
    assert k["gain_per_ms"] == pytest.approx(12.5 / 4)


def test_thesis_tables_sit_beside_ours(tmp_path):
    grid = {"filter": ["none", "uv", "st", "uvst"], "nmax": [1, 5]}

    def measure(p):
        i = ["none", "uv", "st", "uvst"].index(p["filter"])
        return {"ms_total": 10.0 + i, "holes_pct": 5.0 - i, "cells_pct": 20.0 + i,
                "time_pct": 30.0 + p["nmax"]}
    res = S.run_sweep(VIS, grid, measure, tmp_path, meta=META)
    lines = R.thesis_visibility_table(res)
    row = next(x for x in lines if x.startswith("| st |"))
    # thesis cars 18.4 % cells / 42.4 % time, bunny 38.9 %; ours at nmax=1.
    assert row == "| st | 18.4 | 42.4 | 38.9 | 22.0 | 31.0 | 3.00 |"


def test_lights_table_gives_ms_per_added_light(tmp_path):
    rl = S.technique("relight")
    grid = {"method": ["A1.2", "A2.2"], "lights": [1, 2, 4]}

    def measure(p):
        extra = 3.0 if p["method"] == "A2.2" else 0.0
        return {"ms_total": 5.0 + extra + 2.0 * p["lights"], "deltaE_mean": 1.0}
    res = S.run_sweep(rl, grid, measure, tmp_path, meta=META)
    lines = R.thesis_lights_table(res)
    assert "| A1.2 | 1: 7.00  2: 9.00  4: 13.0 | 2.00 |" in lines
    assert "| A2.2 | 1: 10.0  2: 12.0  4: 16.0 | 2.00 |" in lines


def test_report_quick_end_to_end_and_resumed(tmp_path, capsys):
    from vizlf.cli import main

    scene = tmp_path / "occluder.toml"
    scene.write_text(OCCLUDER)
    out = tmp_path / "rep"
    assert main(["report", str(scene), "--quick", "--out", str(out), "--frames", "1"]) == 0
    page = (out / "index.md").read_text()
    assert "vizlf report --quick" in page and "### visibility: resolution" in page
    for link in re.findall(r"!\[[^]]*\]\(([^)]+)\)", page):
        assert (out / link).is_file() and (out / link).stat().st_size > 10_000
    points = sorted((out / "occluder" / "visibility-resolution" / "points").glob("*.json"))
    assert len(points) == 4
    stamps = [p.stat().st_mtime_ns for p in points]
    capsys.readouterr()
    assert main(["report", str(scene), "--quick", "--out", str(out), "--frames", "1"]) == 0
    assert [p.stat().st_mtime_ns for p in points] == stamps  # nothing measured again
    assert (out / "index.md").read_text() == page


def test_report_rejects_unknown_technique(tmp_path, capsys):
    from vizlf.cli import main

    scene = tmp_path / "occluder.toml"
    scene.write_text(OCCLUDER)
    assert main(["report", str(scene), "--out", str(tmp_path), "--only", "shadows"]) == 2
    assert "technique: expected one of visibility, lightfield, relight, got 'shadows'" in \
        capsys.readouterr().err


def test_size_table_uses_the_thesis_sample_layout(tmp_path):
    lf = S.technique("lightfield")
    grid = {"uv": [15, 4], "st": [30]}
    res = S.run_sweep(lf, grid, lambda p: {"ms_total": 1.0, "deltaE_mean": 1.0,
                                           "field_mib": 1.0, "disk_mib": 0.5},
                      tmp_path, meta=META)
    lines = R.thesis_size_table(res)
    # The thesis's sphere: 15x15x30x30 samples of 10 bytes = 2.025 MB.
    assert "| 15 x 30 | 2.02 | 1.05 | 0.524 |" in lines


def test_replotting_with_another_grid_leaves_no_stale_plot(tmp_path):
    from vizlf.evaluation.plots import plot_all

    d = tmp_path / "sweep"
    plot_all(S.run_sweep(VIS, GRID, Fake(), d, meta=META), d)
    assert {p.name for p in d.glob("param_*.png")} == {"param_uv.png", "param_filter.png"}
    mine = d / "param_notes.png"  # not written by vizlf: never removed
    mine.write_bytes(b"x")
    plot_all(S.run_sweep(VIS, {"uv": [4, 8], "filter": ["none"]}, Fake(), d, meta=META), d)
    assert {p.name for p in d.glob("param_*.png")} == {"param_uv.png", "param_notes.png"}
    assert (d / "pareto_frame.png").is_file() and mine.read_bytes() == b"x"


def test_the_report_says_shared_only_when_other_jobs_were_busy():
    from vizlf.cli.cmd_report import LoadMeter

    def meter(load):
        # 10 s of wall time, 10 s of this process's CPU: one core of its own.
        clock, cpu = iter([0.0, 10.0]), iter([0.0, 10.0])
        m = LoadMeter(loadavg=lambda: (load, 0.0, 0.0), cpu_seconds=lambda: next(cpu),
                      clock=lambda: next(clock))
        m.sample()
        return m.describe()

    assert meter(1.2).startswith("otherwise idle")  # the load is the report's own
    assert meter(3.0) == "shared with other jobs (up to 2.0 cores busy besides this report)"


def test_the_load_of_a_resumed_report_is_the_recorded_one(tmp_path):
    from vizlf.cli.cmd_report import LoadMeter

    first = LoadMeter(loadavg=lambda: (5.0, 0, 0), record=tmp_path / "load.json")
    first.sample()
    first.save()
    resumed = LoadMeter(loadavg=lambda: (0.0, 0, 0), record=tmp_path / "load.json")
    assert resumed.describe() == first.describe() and "shared" in first.describe()
