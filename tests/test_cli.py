"""The command line: discovery, help, error handling, vizlf info, helpers."""

import argparse
import re
import subprocess
import sys

import pytest

import vizlf.cli as cli
from vizlf._validation import SceneError, VizlfError
from vizlf.cli import _common, cmd_info


def run_cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "vizlf", *args], capture_output=True,
                          text=True, timeout=300, **kw)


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
    proc = run_cli("--help")
    assert proc.returncode == 0 and "info" in proc.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text('[[objects]]\ngenerator = "box"\ngrid = [12, 0, 12]\n')
    proc = run_cli("info", str(bad))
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
    assert _common.resolve_scene("turtles") == _common.SCENES_DIR / "turtles.toml"
    assert "default" in _common.bundled_scenes()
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


def test_progress_callback_drives_a_bar(capsys):
    with _common.progress("work", disable=False) as callback:
        callback(3, 10)
        callback(10, 10)
    err = capsys.readouterr().err
    assert "work" in err and "10/10" in err
