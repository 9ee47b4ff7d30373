"""The command line: discovery, help, error handling, vizlf info, helpers."""

import argparse
import math
import re
import sys

import numpy as np
import pytest
from pathlib import Path

import vizlf.cli as cli
from vizlf.errors import MemoryLimitError, SceneError, VizlfError
from vizlf.cli import _common, cmd_info

from tests._support import run_cli


def test_help_lists_the_discovered_subcommands(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    modules = [m.__name__.rsplit("cmd_", 1)[1] for m in cli.discover("cmd_")]
    assert {"info", "bench"} <= set(modules)
    for name in modules:
        assert f"    {name} " in out or f"    {name}\n" in out


def test_bench_lists_benchmark_modules(capsys):
    assert cli.main(["bench", "--help"]) == 0
    out = capsys.readouterr().out
    for m in cli.discover("bench_"):
        assert m.__name__.rsplit("bench_", 1)[1] in out
    assert cli.main(["bench"]) == 2  # no benchmark named: usage, not success


def test_entry_point_help_and_bad_scene(tmp_path):
    proc = run_cli(["--help"])
    assert proc.returncode == 0 and "info" in proc.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text('[[objects]]\ngenerator = "box"\ngrid = [12, 0, 12]\n')
    proc = run_cli(["info", bad])
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("vizlf: error: bad.toml: objects[0].grid: expected 3 "
                                   "positive integers, got [12, 0, 12]")
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_usage_errors_exit_2(capsys):
    assert cli.main(["no-such-command"]) == 2
    assert cli.main(["info", "--set"]) == 2
    assert "usage:" in capsys.readouterr().err


def test_info_on_the_default_scene(capsys):
    assert cli.main(["info"]) == 0
    out = capsys.readouterr().out
    assert "objects: 3, 3,612 triangles" in out
    # The box is 4x4x4 cells: all but the 2x2x2 interior touch its surface.
    assert re.search(r"block +12 triangles +grid 4x4x4: 64 cells, 56 non-empty", out)
    assert "cells: 496 total" in out
    assert "front: 8x8 uv x 16x16 st = 16,384 samples" in out
    assert "lights: 2 (1 capture, 1 new)" in out
    # 16,384 samples x nmax 2 x 6 bytes.
    assert f"= {16384 * 2 * 6 / 2**20:,.2f} MiB" in out
    assert "light field: methods A0, A1.1, A2.2" in out


def test_plain_vizlf_prints_the_default_summary(capsys):
    assert cli.main([]) == 0
    assert "scene default" in capsys.readouterr().out


def test_info_with_overrides(capsys):
    assert cli.main(["info", "default", "--set", "objects[1].params.resolution=12",
                     "--set", "parameterizations[0].uv.resolution=[4, 4]"]) == 0
    out = capsys.readouterr().out
    assert "front: 4x4 uv x 16x16 st" in out
    assert "objects: 3, 3,204 triangles" in out  # 12-segment sphere: 120 triangles


def test_errors_are_one_line_exit_2(capsys, monkeypatch):
    def boom(args):
        raise SceneError("first line\nsecond line")
    monkeypatch.setattr(cmd_info, "run", boom)
    assert cli.main(["info"]) == 2
    assert capsys.readouterr().err == "vizlf: error: first line second line\n"


def test_keyboard_interrupt_exits_130_without_traceback(capsys, monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cmd_info, "run", interrupted)
    assert cli.main(["info"]) == 130
    assert "Traceback" not in capsys.readouterr().err


def test_resolve_scene(tmp_path):
    import vizlf
    from vizlf.scenes import bundled_scenes
    here = Path(vizlf.__file__).parent / "scenes" / "turtles.toml"
    assert _common.resolve_scene("turtles").resolve() == here.resolve()
    assert "default" in bundled_scenes()
    f = tmp_path / "mine.toml"
    f.write_text("")
    assert _common.resolve_scene(str(f)) == f
    with pytest.raises(SceneError, match="nope: no such bundled scene"):
        _common.resolve_scene("nope")
    with pytest.raises(SceneError, match=r"gone\.toml: scene file not found"):
        _common.resolve_scene(str(tmp_path / "gone.toml"))


def test_parse_overrides():
    got = _common.parse_overrides(["a.b=[1, 2]", "name=foo", "x=3.5", "q = true",
                                   "s='quoted'"])
    assert got == {"a.b": [1, 2], "name": "foo", "x": 3.5, "q": True, "s": "quoted"}
    with pytest.raises(SceneError, match="--set oops: expected KEY=VALUE"):
        _common.parse_overrides(["oops"])
    with pytest.raises(SceneError, match="not a dotted key"):
        _common.parse_overrides(["a..b=1"])


def test_parse_size():
    assert _common.parse_size("512x384") == (512, 384)
    assert _common.parse_size("64X64") == (64, 64)
    for bad in ("512", "0x5", "ax5", "5x"):
        with pytest.raises(VizlfError, match="size: expected WIDTHxHEIGHT"):
            _common.parse_size(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="size: expected WIDTHxHEIGHT"):
        _common.size_arg("5")


def test_image_size_limit():
    side, pixels = _common.MAX_IMAGE_SIDE, _common.MAX_IMAGE_PIXELS
    assert _common.parse_size(f"{side}x{pixels // side}") == (side, pixels // side)
    with pytest.raises(MemoryLimitError, match=r"^size 100000x100000: a side of 100,000 "
                                               r"pixels is beyond the render window's limit "
                                               r"of 16,384 pixels per side$"):
        _common.parse_size("100000x100000")
    with pytest.raises(MemoryLimitError, match=r"^size 16000x16000: an image this large "
                                               r"would need about 30\.5 GiB; the limit is "
                                               r"67,108,864 pixels in all$"):
        _common.parse_size("16000x16000")
    with pytest.raises(MemoryLimitError, match=f"size {side + 1}x1: "):
        _common.parse_size(f"{side + 1}x1")
    with pytest.raises(MemoryLimitError, match=f"--size {side}x{side}: "):
        _common.check_image_size((side, side), "--size")
    # argparse would make it a usage error: size_arg leaves the limit to the
    # command, which reports it on one line.
    assert _common.size_arg("100000x100000") == (100000, 100000)


def test_huge_size_is_one_line_before_loading(capsys, tmp_path):
    assert cli.main(["render", "default", "--size", "100000x100000",
                     "--out", str(tmp_path / "o.png")]) == 2
    assert capsys.readouterr().err.startswith(
        "vizlf: error: --size 100000x100000: a side of 100,000 pixels is beyond")
    assert cli.main(["render", "default", "--set", "camera_path.size=[20000, 8]",
                     "--out", str(tmp_path / "o.png")]) == 2
    assert capsys.readouterr().err.startswith("vizlf: error: image size 20000x8: ")
    assert not (tmp_path / "o.png").exists()


def test_optional_positive_options():
    assert _common.positive_int("--ratio", None) is None
    assert _common.positive_int("--ratio", np.int64(3)) == 3
    for bad in (0, -1, True, 2.0):
        with pytest.raises(VizlfError, match=f"^--ratio: expected a positive integer, "
                                             f"got {bad!r}$"):
            _common.positive_int("--ratio", bad)
    assert _common.positive_float("--depth-threshold", None) is None
    assert _common.positive_float("--depth-threshold", 0.25) == 0.25
    for bad in (math.nan, math.inf, 0.0, -1.0):
        with pytest.raises(VizlfError, match="^--depth-threshold: expected a finite positive "
                                             "number"):
            _common.positive_float("--depth-threshold", bad)


@pytest.mark.parametrize("extra, message", [
    (["--mode", "culled", "--ratio", "0"], "--ratio: expected a positive integer, got 0"),
    (["--mode", "culled", "--nmax", "0"], "--nmax: expected a positive integer, got 0"),
    (["--mode", "trace", "--ratio", "-2"], "--ratio: expected a positive integer, got -2"),
    (["--mode", "relight", "--n-lights", "-1"],
     "--n-lights: expected a positive integer, got -1"),
    (["--mode", "relight", "--depth-threshold", "nan"],
     "--depth-threshold: expected a finite positive number, got nan"),
])
def test_bad_render_options_are_refused_before_any_work(capsys, tmp_path, monkeypatch,
                                                        extra, message):
    # Zero and negative values used to be taken as "not given" (``or``) or
    # sliced the light list (``lights[:-1]``); NaN disabled the threshold.
    from vizlf.cli import _relight
    from vizlf import visibility as V

    def no_build(*a, **k):
        raise AssertionError("a field was built before the options were checked")
    monkeypatch.setattr(_relight, "load_lightfield", no_build)
    monkeypatch.setattr(V, "scene_visibility", no_build)
    assert cli.main(["render", "default", "--size", "8x8", "--out", str(tmp_path / "o.png"),
                     *extra]) == 2
    assert capsys.readouterr().err == f"vizlf: error: {message}\n"


def test_progress_callback_drives_a_bar(capsys):
    with _common.progress("work", disable=False) as callback:
        callback(3, 10)
        callback(10, 10)
    err = capsys.readouterr().err
    assert "work" in err and "10/10" in err


def test_quiet_and_verbose_before_or_after_the_command(tiny_scene_path, capsys):
    assert cli.main(["-v", "info", str(tiny_scene_path)]) == 0
    err = capsys.readouterr().err
    assert re.search(r"vizlf: loading .*tiny\.toml: \d+\.\d\d s", err)
    assert re.search(r"vizlf: cell grids: \d+\.\d\d s", err)
    assert cli.main(["info", str(tiny_scene_path), "-v", "-q"]) == 0
    out, err = capsys.readouterr()
    assert " s\n" not in err and "objects:" in out
    assert cli.main(["info", "-q", str(tiny_scene_path)]) == 0
    # Only the warning that the tiny scene's slab misses some object pixels.
    assert capsys.readouterr().err.startswith("vizlf: warning: ")
    assert _common.VERBOSITY == 0  # the next command starts from the default


def test_progress_bars_are_off_under_quiet(monkeypatch):
    monkeypatch.setattr(_common, "VERBOSITY", -1)
    with _common.progress("x") as cb:
        cb(1, 2)
    monkeypatch.setattr(_common, "VERBOSITY", 0)
    assert _common._bar_disabled() is None  # tqdm decides: only on a terminal


def test_shell_completion_scripts_list_the_commands(capsys):
    for shell in ("bash", "zsh"):
        assert cli.main(["--print-completion", shell]) == 0
        script = capsys.readouterr().out
        assert "vizlf" in script and "snapshot" in script and "--mode" in script


def test_tables_keep_their_columns_with_missing_cells():
    rows = [{"m": "A1.2", "x": 1.5, "n": 12345}, {"m": "A0", "x": None, "n": 7},
            {"m": "A2.2-long", "x": 123.25, "n": None}]
    text = _common.format_table([("method", lambda r: r["m"], ""),
                                 ("dE", lambda r: r["x"], ".2f"),
                                 ("rays", lambda r: r["n"], ",d")], rows)
    lines = text.splitlines()
    assert [c.strip() for c in lines[0].split("|")[1:-1]] == ["method", "dE", "rays"]
    assert re.fullmatch(r"\|[-:|]+\|", lines[1].replace(" ", ""))
    # Every pipe at the same column on every line, "-" cells included.
    assert len({tuple(i for i, ch in enumerate(ln) if ch == "|") for ln in lines}) == 1
    cells = [[c.strip() for c in ln.split("|")[1:-1]] for ln in lines[2:]]
    assert cells == [["A1.2", "1.50", "12,345"], ["A0", "-", "7"], ["A2.2-long", "123.25", "-"]]
    # Numbers align right: "7" and "-" end where "12,345" does.
    assert lines[3].rindex("7") == lines[2].rindex("5") == lines[4].rindex("-")


def test_render_json_dash_is_the_stats_alone_on_stdout(tiny_scene_path, tmp_path):
    import json

    proc = run_cli(["render", tiny_scene_path, "--mode", "full", "--out", tmp_path / "x.png",
                    "--json", "-"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    stats = json.loads(proc.stdout)
    assert stats["mode"] == "full" and "outside_pct" in stats
    assert "wrote " in proc.stderr and "mode=full" in proc.stderr
    assert not (tmp_path / "-").exists()


def test_the_readme_command_table_lists_every_command():
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    rows = re.findall(r"^\| `vizlf (\w+)", readme, flags=re.M)
    commands = [m.__name__.rsplit("cmd_", 1)[1] for m in cli.discover("cmd_")]
    assert sorted(set(rows)) == sorted(commands)
    benches = [m.__name__.rsplit("bench_", 1)[1] for m in cli.discover("bench_")]
    bench_row = next(ln for ln in readme.splitlines() if ln.startswith("| `vizlf bench"))
    assert all(f"`{b}`" in bench_row for b in benches), bench_row


class _Terminal:
    """A stderr that says it is a terminal (tqdm then draws), 100 columns."""

    def __init__(self):
        import io
        self.buffer, self.text = io.BytesIO(), io.StringIO()

    def isatty(self):
        return True

    def fileno(self):
        raise OSError("no descriptor")  # tqdm falls back to COLUMNS

    def write(self, s):
        return self.text.write(s)

    def flush(self):
        pass


def test_a_step_shows_its_elapsed_time_while_it_runs(monkeypatch):
    import time

    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    monkeypatch.setenv("COLUMNS", "100")
    monkeypatch.setattr(_common, "VERBOSITY", 0)
    with _common.step("processing mesh"):
        time.sleep(1.3)  # the work reports nothing; the bar ticks by itself
    assert "processing mesh: 00:01" in term.text.getvalue()
    monkeypatch.setattr(_common, "VERBOSITY", -1)
    quiet = _Terminal()
    monkeypatch.setattr(sys, "stderr", quiet)
    with _common.step("processing mesh"):
        pass
    assert quiet.text.getvalue() == ""


@pytest.mark.parametrize("argv", [
    ["bench", "raycast", "default", "--repeats", "1", "--samples", "16", "--size", "16x16"],
    ["bench", "relight", "sphere", "--set", "parameterizations[0].uv.resolution=[4, 4]",
     "--set", "parameterizations[0].st.resolution=[8, 8]", "--methods", "A0",
     "--filters", "none", "--frames", "1", "--size", "16x16", "--repeats", "1"],
], ids=["raycast", "relight"])
def test_bench_json_dash_is_the_rows_alone_on_stdout(argv, tmp_path):
    import json

    proc = run_cli([*argv, "--json", "-"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["rows"]
    assert "|" in proc.stderr  # the table went to stderr
    assert not (tmp_path / "-").exists()
