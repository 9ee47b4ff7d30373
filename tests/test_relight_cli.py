"""`vizlf plan`, `vizlf render --mode lightfield|relight`, `vizlf bench relight`,
and the light-field error paths not reached through the core tests."""

import json

import numpy as np
import pytest

from vizlf.errors import SceneError, VizlfError
from vizlf.cli import main
from vizlf.lightfield import (LightField, build_lightfield, display_image, plan_lightfield,
                              resample_channel, select_parameterization, view_of)
from vizlf.geometry.mesh import sphere
from vizlf.shading import Light, Material
from vizlf.geometry.twoplane import TwoPlane

SMALL = ["--set", "parameterizations[0].uv.resolution=[4, 4]",
         "--set", "parameterizations[0].st.resolution=[12, 12]"]


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("VIZLF_CACHE", str(tmp_path / "cache"))


def test_plan_prints_channels_rays_memory_and_terms(capsys):
    assert main(["plan", "sphere"]) == 0
    out = capsys.readouterr().out
    assert "15x15 uv x 30x30 st = 202500 samples" in out
    assert "rays to cast: 202500" in out
    assert "normal     int8 x3" in out
    assert "silhouette float16 (st samples)        0.405 MB" in out
    assert "silhouette: 10 more lines per st pair of a hit and an empty sample, 16 per st " \
           f"cell between them (at most {15 * 15 * (2 * 29 * 30 * 10 + 29 * 29 * 16):,};" in out
    assert "skipped: ambient, attenuation, spot" in out  # the capture light
    assert main(["plan", "sphere", "--methods", "A1.1"]) == 0
    out = capsys.readouterr().out
    assert "total" in out and "2.430 MB" in out  # the thesis's 2.025 + silhouette 0.405
    assert main(["plan", "sphere", "--methods", "A1.1", "--set",
                 "fields.lightfield.silhouette=false"]) == 0
    out = capsys.readouterr().out
    assert "2.025 MB" in out and "silhouette" not in out
    assert main(["plan", "sphere", "--methods", "A2.2"]) == 0
    assert "normal" not in capsys.readouterr().out.split("channels:")[1].split("capture")[0]


def test_plan_predicts_the_uv_sampling_rate(tmp_path, capsys):
    # sphere: radius 1 at the origin, st on the box's near face (10 from uv):
    # depths 10 .. 12, z_opt = 2 / (1/10 + 1/12); st 30 samples over 2.1.
    out_json = tmp_path / "plan.json"
    small = ["--set", "parameterizations[0].st.resolution=[8, 8]",
             "--set", "parameterizations[0].uv.resolution=[3, 3]"]
    assert main(["plan", "sphere", "--json", str(out_json)]) == 0
    out = capsys.readouterr().out
    assert "depths from the bounding box" in out and "z_opt" in out
    data = json.loads(out_json.read_text())["sampling"]
    assert data["z_min"] == pytest.approx(10.0) and data["z_max"] == pytest.approx(12.0)
    assert data["z_opt"] == pytest.approx(2 / (1 / 10 + 1 / 12))
    step = max(data["st_spacing"], data["pixel_spacing"])
    assert data["uv_spacing_max"] == pytest.approx(2 * step / (10 * (1 / 10 - 1 / 12)))
    assert data["sufficient"] is False and data["uv_resolution"] == [15, 15]
    # After a build the range comes from the depth channel: the visible front
    # half of the sphere only (10 .. 11 from uv), not the whole box.
    assert main(["build", "sphere", "--field", "lightfield", *small]) == 0
    capsys.readouterr()
    assert main(["plan", "sphere", "--json", str(out_json), *small]) == 0
    assert "depths from the depth channel" in capsys.readouterr().out
    data = json.loads(out_json.read_text())["sampling"]
    assert 10.0 <= data["z_min"] < 10.2 and 10.2 < data["z_max"] <= 11.0


def test_plan_reports_bad_methods_in_one_line(capsys):
    assert main(["plan", "sphere", "--methods", "A9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vizlf: error: lightfield.methods: unknown method 'A9'")


def test_render_relight_writes_an_image_and_errors(tmp_path, capsys):
    out, js = tmp_path / "r.png", tmp_path / "r.json"
    assert main(["render", "sphere", *SMALL, "--mode", "relight", "--method", "A2.2",
                 "--filter", "uvst", "--size", "48x40", "--out", str(out),
                 "--json", str(js)]) == 0
    stats = json.loads(js.read_text())
    assert out.is_file() and stats["method"] == "A2.2" and stats["lights"] == 3
    for key in ("deltaE_mean", "psnr", "normal_err_mean", "ms_total", "ms_reference",
                "coverage_mismatch"):
        assert np.isfinite(stats[key])
    from PIL import Image
    assert np.asarray(Image.open(out)).shape == (40, 48, 3)
    assert main(["render", "sphere", *SMALL, "--mode", "relight", "--method", "A1.1",
                 "--channel", "normal_z", "--n-lights", "2", "--depth-threshold", "0.05",
                 "--after-lighting", "--size", "32x32", "--out", str(out)]) == 0


def test_render_lightfield_channels(tmp_path, capsys):
    from PIL import Image
    for ch in ("radiance", "depth", "kd", "normal_x", "point_y"):
        out = tmp_path / f"{ch}.png"
        assert main(["render", "sphere", *SMALL, "--mode", "lightfield", "--channel", ch,
                     "--size", "32x32", "--out", str(out)]) == 0
        img = np.asarray(Image.open(out))
        assert img.shape == (32, 32, 3) and img.max() > 0
    assert main(["render", "sphere", *SMALL, "--mode", "lightfield", "--channel", "alpha",
                 "--size", "32x32", "--out", str(tmp_path / "x.png")]) == 2
    assert "--channel: expected one of radiance, kd, depth" in capsys.readouterr().err


def test_bench_relight_rows(tmp_path, capsys):
    js = tmp_path / "b.json"
    assert main(["bench", "relight", "sphere", *SMALL, "--methods", "A0,A1.2,A2.1",
                 "--filters", "none,uvst", "--lights", "1,2", "--options", "none,thr=0.05",
                 "--frames", "1", "--size", "32x32", "--threads", "1", "--repeats", "1",
                 "--json", str(js)]) == 0
    data = json.loads(js.read_text())
    rows = data["rows"]
    # A0: one row per filter; the others: filters x light counts x option sets.
    assert len(rows) == 2 + 2 * 2 * 2 * 2
    for r in rows:
        for key in ("method", "filter", "lights", "deltaE_mean", "deltaE_p95", "psnr",
                    "normal_err_mean", "normal_err_p95", "ms_total", "ms_reference"):
            assert key in r
        assert r["ms_total"] > 0 and r["ms_reference"] > 0
    a12 = [r for r in rows if r["method"] == "A1.2"]
    assert all(r["normal_err_mean"] is not None for r in a12)
    assert all(r["ms_resample"] > 0 and r["ms_shading"] > 0 for r in a12)
    assert "A2.1" in capsys.readouterr().out


def test_bench_relight_reconstructions(tmp_path, capsys):
    # Rows per reconstruction, with the whole-image numbers; depth needs the
    # depth channel, which the field then has even for A0 alone.
    js = tmp_path / "r.json"
    assert main(["bench", "relight", "sphere", *SMALL, "--methods", "A0,A2.2",
                 "--filters", "uvst", "--lights", "1", "--reconstructions",
                 "thesis,focal,depth", "--frames", "1", "--size", "32x32", "--repeats", "1",
                 "--options", "none,cubic", "--json", str(js)]) == 0
    data = json.loads(js.read_text())
    assert "depth" in data["field"]["channels"]
    rows = data["rows"]
    # Every option set for every method (A0 too: it reads the st kernel).
    assert [(r["method"], r["reconstruction"], r["options"]) for r in rows] == [
        (m, rc, o) for m in ("A0", "A2.2") for rc in ("thesis", "focal", "depth")
        for o in ("none", "cubic")]
    by = {(r["method"], r["reconstruction"], r["options"]): r for r in rows}
    for m in ("A0", "A2.2"):  # the cubic taps are the depth reconstruction's only
        assert by[m, "thesis", "cubic"]["deltaE_mean"] == by[m, "thesis", "none"]["deltaE_mean"]
        assert by[m, "depth", "cubic"]["deltaE_mean"] != by[m, "depth", "none"]["deltaE_mean"]
    for r in rows:
        assert 0.0 <= r["uncovered_pct"] <= 100.0 and r["clamped_pixels"] >= 0
        assert set(r["deltaE_by_distance"]) == {"0-2", "2-5", "5-10", "10-20", ">20"}
        # The bands' parts of the mean (what a results page splits a missed
        # aim by) add up to it.
        assert sum(r["deltaE_part_by_distance"].values()) == pytest.approx(r["deltaE_mean"])
    assert data["repeats"] == 1
    m = data["machine"]  # what the page prints as the machine and its load
    assert m["cores"] >= 1 and m["cpu"] and m["seconds"] > 0
    assert len(m["load_before"]) == len(m["load_after"]) == 3
    assert "recon" in capsys.readouterr().out
    assert main(["bench", "relight", "sphere", *SMALL, "--size", "8x8",
                 "--reconstructions", "sharp"]) == 2
    assert "--reconstructions: expected one of thesis, focal, depth, got 'sharp'" in \
        capsys.readouterr().err


def test_bench_relight_times_the_cloud_normals_apart(tmp_path, capsys):
    # normal_fit = "cloud" is fitted once per field: its seconds are a row
    # key and a line of their own, not part of the per-frame times.
    js = tmp_path / "r.json"
    assert main(["bench", "relight", "sphere", *SMALL, "--methods", "A1.2,A2.2",
                 "--filters", "uvst", "--lights", "1", "--reconstructions", "depth",
                 "--options", "none,cloud", "--frames", "1", "--size", "32x32",
                 "--repeats", "1", "--json", str(js)]) == 0
    rows = {(r["method"], r["options"]): r for r in json.loads(js.read_text())["rows"]}
    assert rows["A2.2", "cloud"]["precompute_s"] > 0
    assert rows["A2.2", "none"]["precompute_s"] is None
    assert rows["A1.2", "cloud"]["precompute_s"] is None  # stored normals: nothing to fit
    assert "per-field precomputation (not in the per-frame times): cloud normals" in \
        capsys.readouterr().out


def test_render_with_a_reconstruction(tmp_path, capsys):
    out = tmp_path / "r.png"
    js = tmp_path / "r.json"
    assert main(["render", "sphere", *SMALL, "--mode", "relight", "--method", "A2.2",
                 "--reconstruction", "depth", "--normal-fit", "cloud", "--size", "32x32",
                 "--out", str(out), "--json", str(js)]) == 0
    stats = json.loads(js.read_text())
    assert stats["reconstruction"] == "depth" and "uncovered_pct" in stats
    assert stats["st_kernel"] == "bilinear"
    # Keys's cubic st taps: another image of the same view.
    cubic, js2 = tmp_path / "c.png", tmp_path / "c.json"
    assert main(["render", "sphere", *SMALL, "--mode", "relight", "--method", "A1.2",
                 "--reconstruction", "depth", "--st-kernel", "cubic", "--filter", "uvst",
                 "--size", "32x32",
                 "--out", str(cubic), "--json", str(js2)]) == 0
    assert main(["render", "sphere", *SMALL, "--mode", "relight", "--method", "A1.2",
                 "--reconstruction", "depth", "--filter", "uvst", "--size", "32x32",
                 "--out", str(out)]) == 0
    assert json.loads(js2.read_text())["st_kernel"] == "cubic"
    from PIL import Image
    assert not np.array_equal(np.asarray(Image.open(cubic)), np.asarray(Image.open(out)))


@pytest.mark.parametrize("channel", ["radiance", "depth", "normal_z", "kd"])
def test_lightfield_images_follow_the_reconstruction(tmp_path, channel):
    # render --mode lightfield reads the samples --reconstruction names
    # (the channel images' accuracy is tested in test_reconstruction.py).
    from PIL import Image

    images = {}
    for name in ("thesis", "focal", "depth"):
        out, js = tmp_path / f"{name}.png", tmp_path / f"{name}.json"
        assert main(["render", "sphere", *SMALL, "--mode", "lightfield", "--channel", channel,
                     "--filter", "uvst", "--reconstruction", name, "--size", "48x48",
                     "--out", str(out), "--json", str(js)]) == 0
        assert json.loads(js.read_text())["reconstruction"] == name
        images[name] = np.asarray(Image.open(out))
    assert not np.array_equal(images["thesis"], images["focal"])
    assert not np.array_equal(images["thesis"], images["depth"])


@pytest.mark.parametrize("argv, message", [
    (["--methods", "A9"], "--methods: expected one of A0, A1.1, A1.2, A1.3, A2.1, A2.2, A2.3, got 'A9'"),
    (["--methods", ","], "--methods: expected a comma-separated list"),
    (["--lights", "-1"], "--lights: expected non-negative integers"),
    (["--lights", "two"], "--lights: cannot read 'two'"),
    (["--filters", "cubic"], "--filters: expected one of none, uv, st, uvst, got 'cubic'"),
    (["--options", "fast"], "--options: unknown option 'fast'"),
    (["--options", "thr=x"], "--options: bad threshold in 'thr=x'"),
    (["--options", "thr=0"], "--options: threshold must be positive in 'thr=0'"),
    (["--frames", "0"], "--frames: expected a positive integer"),
    (["--threads", "999"], "--threads: expected 1 .. "),
    (["--repeats", "0"], "--repeats: expected a positive integer"),
])
def test_bench_relight_rejects_bad_arguments(argv, message, capsys):
    assert main(["bench", "relight", "sphere", *SMALL, "--size", "8x8", *argv]) == 2
    assert message in capsys.readouterr().err


def _tiny():
    m = sphere(radius=1.0, resolution=16)
    tp = TwoPlane.facing(m.bounds, (0, 0, 1), uv_distance=5, uv_resolution=(2, 2),
                         st_resolution=(6, 6))
    lt = Light("point", np.ones(3), np.array([0, 0, 4.0]), np.zeros(3), np.zeros(3),
               role="capture")
    return m, tp, Material(np.ones(3)), lt


def test_light_field_error_paths():
    m, tp, mat, lt = _tiny()
    p = plan_lightfield(tp, [mat], [lt], methods=["A0"])
    with pytest.raises(VizlfError, match=r"meshes: expected 1 \(one per material\), got 2"):
        build_lightfield(p, [m, m])
    lf = build_lightfield(p, [m])
    with pytest.raises(VizlfError, match="no depth, object or coverage channel: emptiness"):
        lf.empty()
    with pytest.raises(VizlfError, match="A1.2: the light field has no kd, depth, normal"):
        lf.require("kd", "depth", "normal", method="A1.2")
    from vizlf.geometry.camera import Camera
    view = view_of(tp, Camera.create((0, 0, 4.0), (0, 0, 0), size=(8, 8)))
    lf2 = build_lightfield(plan_lightfield(tp, [mat], [lt], methods=["A1.1"]), [m])
    with pytest.raises(VizlfError, match="channel: expected one of radiance, kd"):
        resample_channel(lf2, view, "alpha")
    with pytest.raises(VizlfError, match="channel: expected one of radiance, kd"):
        display_image("alpha", np.zeros((0, 3)), np.zeros(0, bool), view, np.zeros(3))
    assert isinstance(lf2, LightField)


def test_parameterization_selection_errors():
    class S:
        parameterizations = ()

    with pytest.raises(SceneError, match="parameterizations: the scene defines none"):
        select_parameterization(S(), 0)
    S.parameterizations = (_tiny()[1],)
    with pytest.raises(SceneError, match="no parameterization named 'side'"):
        select_parameterization(S(), "side")
    with pytest.raises(SceneError, match=r"index 3 out of range \(the scene has 1\)"):
        select_parameterization(S(), 3)
    assert select_parameterization(S(), "2pp") is S.parameterizations[0]


def test_build_lightfield_builds_then_reuses(tmp_path, capsys):
    out = tmp_path / "lf.zarr"
    assert main(["build", "sphere", *SMALL, "--field", "lightfield", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "built in" in text and "channels radiance, kd, depth, normal, object" in text
    assert out.is_dir()
    assert main(["build", "sphere", *SMALL, "--field", "lightfield", "--out", str(out)]) == 0
    assert "reused the stored field" in capsys.readouterr().out


def test_render_and_bench_report_the_same_relight_frame(tmp_path):
    # Both go through evaluation.frames.relight_frame: frame 0, the scene's
    # lights, the same numbers.
    js, bj = tmp_path / "r.json", tmp_path / "b.json"
    common = [*SMALL, "--size", "32x32"]
    assert main(["render", "sphere", *common, "--mode", "relight", "--method", "A1.2",
                 "--filter", "uvst", "--out", str(tmp_path / "r.png"), "--json", str(js)]) == 0
    assert main(["bench", "relight", "sphere", *common, "--methods", "A1.2", "--filters", "uvst",
                 "--frames", "1", "--repeats", "1", "--json", str(bj)]) == 0
    stats, row = json.loads(js.read_text()), json.loads(bj.read_text())["rows"][0]
    for k in ("deltaE_mean", "deltaE_p95", "psnr", "uncovered_pct", "normal_err_mean"):
        assert stats[k] == pytest.approx(row[k], rel=1e-12), k
    assert stats["cpu_ms_total"] > 0 and stats["ms_reference"] > 0


def test_bench_relight_times_its_rows_in_rounds(tmp_path, monkeypatch):
    # On a shared machine a ratio is only fair between renders of the same
    # moment: per frame, every round renders each row once (here thesis,
    # depth, thesis, depth), not one row's repeats back to back.
    import vizlf.relighting as R

    calls = []
    real = R.relight

    def recording(method, lf, camera, *args, staged=False, options=None, **kw):
        if not staged:
            calls.append((options.reconstruction, camera.position.tobytes()))
        return real(method, lf, camera, *args, staged=staged, options=options, **kw)

    monkeypatch.setattr(R, "relight", recording)
    assert main(["bench", "relight", "sphere", *SMALL, "--methods", "A1.2", "--filters",
                 "uvst", "--lights", "1", "--reconstructions", "thesis,depth", "--frames",
                 "2", "--size", "16x16", "--repeats", "2", "--threads", "1", "--json",
                 str(tmp_path / "b.json")]) == 0
    timed = calls[-8:]
    assert [r for r, _ in timed] == ["thesis", "depth"] * 4
    frames = [f for _, f in timed]
    assert len(set(frames[:4])) == 1 and len(set(frames[4:])) == 1 and frames[0] != frames[4]
