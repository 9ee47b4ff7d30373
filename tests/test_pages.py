"""The results pages' generated numbers (vizlf.evaluation.pages): templates,
the issue-15 aims and the uv-sweep knee, on small hand-made bench JSON."""

import pytest

from vizlf.evaluation.pages import (PageError, aims, aims_with_options, band_split, expression, find_row, knee,
                                    knee_matches, machine, render)


def _row(method, recon, lights, de, p95, cpu, ref_cpu, parts, means):
    return {"method": method, "filter": "uvst", "reconstruction": recon, "lights": lights,
            "options": "none", "deltaE_mean": de, "deltaE_p95": p95, "cpu_ms_total": cpu,
            "cpu_ms_reference": ref_cpu, "ms_total": cpu / 2, "deltaE_part_by_distance": parts,
            "deltaE_by_distance": means}


def _bands(p02, rest):
    # Two bands are enough: the 0-2 px band and everything beyond.
    return {"0-2": p02, ">2": rest}


def _bench():
    # A0 meets ΔE (1.8 ≤ 2.0) and p95 (5 → 2, 0.4×) but not the time (1.6×).
    # A1.2 misses ΔE (3.0 > 2.5): 10 % of the pixels are band pixels at
    # ΔE 20 (part 2.0), the other 90 % average 1.0/0.9 = 1.11 (within 2.5).
    # A2.2 misses ΔE (5.0 > 4.0) with its interior at 4.44 (above the aim).
    rows = [
        _row("A0", "thesis", 0, 4.0, 5.0, 100.0, 200.0, _bands(2.0, 2.0), _bands(20, 2.2)),
        _row("A0", "depth", 0, 1.8, 2.0, 160.0, 200.0, _bands(1.0, 0.8), _bands(10, 0.89)),
        _row("A1.2", "thesis", 4, 6.0, 40.0, 100.0, 200.0, _bands(3, 3), _bands(30, 3.3)),
        _row("A1.2", "depth", 4, 3.0, 30.0, 120.0, 90.0, _bands(2.0, 1.0), _bands(20.0, 1.0)),
        _row("A1.2", "depth", 1, 2.0, 20.0, 100.0, 90.0, _bands(1.0, 1.0), _bands(10.0, 1.0)),
        _row("A2.2", "thesis", 4, 8.0, 50.0, 100.0, 200.0, _bands(4, 4), _bands(40, 4.4)),
        _row("A2.2", "depth", 4, 5.0, 20.0, 140.0, 400.0, _bands(1.0, 4.0), _bands(10.0, 4.44)),
    ]
    return {"knot-reconstructions": {"rows": rows, "machine": {
        "cores": 2, "cpu": "Xeon", "load_before": [0.5, 0, 0], "load_after": [1.5, 0, 0],
        "seconds": 90.0}}}


def test_aims_are_met_or_missed_from_the_rows():
    text = aims(_bench())
    a0, a12, a22 = text.splitlines()
    assert a0.startswith("- A0, ΔE mean ≤ 2: **met**, 1.80 (thesis 4.00)")
    assert "p95 at least halved: **met**, 5.0 → 2.0 (0.40×)" in a0
    assert "Time ≤ 1.5× the thesis reconstruction's: **missed**, 1.60×" in a0
    assert "Faster than the Embree reference of the same run: **met**, 0.80×" in a0
    assert "≤ 0.5× of it: **missed**" in a0
    assert "silhouette" not in a0  # a met aim is not split
    assert a12.startswith("- A1.2 with 4 lights, ΔE mean ≤ 2.5: **missed**, 3.00")
    # The 1-light row is another row, not the 4-light one.
    assert "(10.0 % of the counted pixels, ΔE 20.0 there) carry 2.00" in a12
    assert "beyond 2 px alone the mean is 1.11 (within the aim: the silhouette band" in a12
    assert "p95 at least halved: **missed**, 40.0 → 30.0 (0.75×)" in a12
    assert "Faster than the Embree reference of the same run: **missed**, 1.33×" in a12
    assert "**missed**, 5.00" in a22 and "above the aim too: the interior holds it back" in a22
    assert "≤ 0.5× of it: **met**" in a22  # 140 against 400 ms


def test_a_missing_row_is_an_error_not_met():
    data = _bench()
    data["knot-reconstructions"]["rows"] = [
        r for r in data["knot-reconstructions"]["rows"]
        if not (r["method"] == "A2.2" and r["reconstruction"] == "depth")]
    with pytest.raises(PageError, match="knot-reconstructions.json: no row 'A2.2 L4 uvst depth'"):
        aims(data)
    with pytest.raises(PageError, match="knot-reconstructions.json: missing"):
        aims({})
    row = dict(_bench()["knot-reconstructions"]["rows"][3], deltaE_part_by_distance=None)
    with pytest.raises(PageError, match="no deltaE_part_by_distance"):
        band_split(row)


def test_template_numbers_come_from_the_rows():
    data = _bench()
    text = render("A1.2 {{ [knot-reconstructions: A1.2 L4 depth: deltaE_mean] | .2f }}, "
                  "p95 {{ [knot-reconstructions: A1.2 L4 depth: deltaE_p95] / "
                  "[knot-reconstructions: A1.2 L4 thesis: deltaE_p95] | .2f }}×, "
                  "band {{ [knot-reconstructions: A0 depth: deltaE_by_distance.0-2] }}, "
                  "{{ 'lower' if [knot-reconstructions: A0 depth: deltaE_mean] < 2 else "
                  "'higher' }}; {{ machine }}.", data, {"machine": machine})
    assert text == ("A1.2 3.00, p95 0.75×, band 10, lower; 2 cores (Xeon), 1-minute load "
                    "average 0.5–1.5 during the runs (1.5 min of benchmarks).")
    assert find_row(data, "knot-reconstructions", "A0 depth")["deltaE_mean"] == 1.8


@pytest.mark.parametrize("placeholder, message", [
    ("[knot-reconstructions: A1.2 depth: deltaE_mean]", r"2 rows 'A1\.2 depth' \(they differ "
                                                         r"in lights\)"),
    ("[knot-reconstructions: A3 depth: deltaE_mean]", "no row 'A3 depth'"),
    ("[knot-reconstructions: A0 depth: psnr]", "no field 'psnr'"),
    ("[knot-methods: A0: deltaE_mean]", "knot-methods.json: missing"),
    ("[knot-reconstructions: A0 sharp: deltaE_mean]", "cannot read 'sharp'"),
    ("[knot-reconstructions: A0 depth: deltaE_mean] | .2q", "Unknown format code"),
    ("__import__('os')", "cannot evaluate"),
    ("1 +", "cannot read the expression"),
])
def test_a_placeholder_that_reads_nothing_is_an_error(placeholder, message):
    with pytest.raises(PageError, match=message):
        render("x {{ " + placeholder + " }} y", _bench(), {})


def test_a_value_that_was_not_measured_is_an_error():
    data = _bench()
    data["knot-reconstructions"]["rows"][0]["deltaE_p95"] = None
    with pytest.raises(PageError, match="deltaE_p95 was not measured"):
        expression(data, "[knot-reconstructions: A0 thesis: deltaE_p95]")
    with pytest.raises(PageError, match="recorded the machine"):
        machine({"old": {"rows": []}}, "old")


def test_knee_is_where_refining_stops_paying():
    # Falls steeply to 24, then within 10 % of the finest: knee 24.
    assert knee({6: 25.0, 12: 15.0, 24: 8.5, 48: 7.8}) == 24
    # 24 is 13 % above the finest: the knee is the next point.
    assert knee({6: 25.0, 12: 15.0, 24: 8.86, 32: 8.2, 48: 7.84}) == 32
    assert knee({6: 9.3, 12: 7.3, 24: 7.2, 48: 7.1}) == 12  # flat from 12 on
    # An error that rises again beyond a point does not make that point the knee.
    assert knee({6: 7.0, 12: 9.0, 24: 7.0}) == 24
    assert knee_matches(48, 41, [6, 12, 24, 32, 48])
    assert not knee_matches(32, 41, [6, 12, 24, 32, 48])
    assert not knee_matches(48, 64, [6, 12, 24, 48])
    with pytest.raises(PageError, match="at least two"):
        knee({24: 1.0})


def test_aims_with_other_normal_fits_are_judged_against_the_thesis_rows():
    data = _bench()
    fit = _row("A2.2", "depth", 4, 3.5, 20.0, 150.0, 400.0, _bands(1.0, 2.5), _bands(10, 2.8))
    data["knot-plane-normals"] = {"rows": [
        dict(fit, options="cloud", precompute_s=32.0),
        dict(fit, reconstruction="thesis", options="cloud")]}
    (line,) = aims_with_options(data, "knot-plane-normals knot-reconstructions").splitlines()
    assert line.startswith("- A2.2 with 4 lights, `cloud`, ΔE mean ≤ 4: **met**, 3.50 "
                           "(thesis 8.00)")
    assert "1.50×" in line and "p95 at least halved: **met**, 50.0 → 20.0" in line
    assert "32.0 s of per-field precomputation" in line
    data["knot-plane-normals"]["rows"] = [dict(fit, reconstruction="thesis")]
    with pytest.raises(PageError, match="no depth row for any aim's method"):
        aims_with_options(data, "knot-plane-normals knot-reconstructions")
