import json

from vizlf.cli import main


def test_bench_raycast_writes_rows(tmp_path, capsys):
    out = tmp_path / "rc.json"
    code = main(["bench", "raycast", "default", "--repeats", "1", "--samples", "32",
                 "--size", "32x24", "--json", str(out)])
    assert code == 0
    data = json.loads(out.read_text())
    sets = {(r["rays_set"], r["engine"]) for r in data["rows"]}
    assert ("camera", "vizlf") in sets and ("field", "embreex") in sets
    cam = [r for r in data["rows"] if r["rays_set"] == "camera"]
    assert all(r["rays"] == 32 * 24 for r in cam)
    assert all(r["rays"] == 32 * 81 for r in data["rows"] if r["rays_set"] == "field")
    assert "overhead" in capsys.readouterr().out


def test_bench_raycast_rejects_bad_repeats(capsys):
    assert main(["bench", "raycast", "default", "--repeats", "0"]) == 2
    assert "expected positive integers" in capsys.readouterr().err
