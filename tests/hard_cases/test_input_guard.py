"""Hostile input is one line and exit 2, never a traceback (issue 13, class 4).

Values nested hundreds deep (TOML arrays and inline tables, in the scene
file or in ``--set``; JSON in a camera file), integers too large for a
float, and type confusion in camera files all end in
``vizlf: error: <file>: ...``: the readers are wrapped by
:func:`vizlf._validation.parsing`, and :func:`vizlf.cli.main` guards
RecursionError/OverflowError that nothing else caught.
"""

from __future__ import annotations

import pytest

from vizlf.cli import main

DEPTH = 600


def cli(capsys, *args):
    code = main([str(a) for a in args])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    return code, err


def assert_one_line(result, *fragments):
    code, err = result
    assert code == 2 and len(err) == 1 and err[0].startswith("vizlf: error: "), err
    for frag in fragments:
        assert frag in err[0], (frag, err[0])


@pytest.mark.parametrize("value", ["[" * DEPTH + "]" * DEPTH,
                                   "{a=" * DEPTH + "1" + "}" * DEPTH])
def test_deeply_nested_scene_values(capsys, tmp_path, value):
    scene = tmp_path / "deep.toml"
    scene.write_text(f"x = {value}\n")
    assert_one_line(cli(capsys, "info", scene), "deep.toml", "nested too deeply")


@pytest.mark.parametrize("value", ["[" * DEPTH + "]" * DEPTH,
                                   "{a=" * DEPTH + "1" + "}" * DEPTH])
def test_deeply_nested_set_values(capsys, small_scene_path, value):
    assert_one_line(cli(capsys, "info", small_scene_path, "--set", f"name={value}"),
                    "--set name", "nested too deeply")


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("name, text, fragments", [
    ("deep.json", '{"position": ' + "[" * 5000 + "]" * 5000 + ', "focal_point": [0, 0, 0]}',
     ["deep.json", "nested too deeply"]),
    ("bigint.json", '{"position": [' + "9" * 400 + ', 0, 5], "focal_point": [0, 0, 0]}',
     ["bigint.json", "out of range"]),
    ("string.json", '{"position": [0, 0, 5], "focal_point": [0, 0, 0], "view_angle": "30"}',
     ["string.json", "view_angle: expected a number, got '30'"]),
    ("bool.json", '{"position": [0, 0, true], "focal_point": [0, 0, 0]}',
     ["bool.json", "position: expected numbers, got True"]),
    ("inf.json", '{"position": [1e400, 0, 5], "focal_point": [0, 0, 0]}',
     ["inf.json", "expected finite numbers"]),
])
def test_hostile_camera_files(capsys, small_scene_path, tmp_path, name, text, fragments):
    camera = write(tmp_path, name, text)
    assert_one_line(cli(capsys, "render", small_scene_path, "--size", "8x8", "--camera",
                        camera, "--out", tmp_path / "x.png"), *fragments)
    assert not (tmp_path / "x.png").exists()


def test_a_nul_in_the_scene_name_is_no_traceback(capsys, small_scene_path, tmp_path):
    scene = write(tmp_path, "nul.toml", small_scene_path.read_text().replace(
        'name = "hard"', 'name = "a\\u0000b"', 1))
    code, err = cli(capsys, "build", scene)
    assert code == 0, err


def test_the_cli_guards_what_no_reader_caught(capsys, monkeypatch):
    import vizlf.cli.cmd_info as info

    def deep(args):
        raise RecursionError("maximum recursion depth exceeded")

    def huge(args):
        raise OverflowError("int too large to convert to float")

    for fn, fragment in ((deep, "input nested too deeply to read"),
                         (huge, "a number in the input is out of range")):
        monkeypatch.setattr(info, "run", fn)
        assert_one_line(cli(capsys, "info"), fragment)


def test_a_huge_value_is_cut_in_the_message(capsys, small_scene_path):
    value = "x" * 2_000_000
    code, err = cli(capsys, "info", small_scene_path, "--set", f"cell_grid={value}")
    assert code == 2 and len(err) == 1 and len(err[0]) < 600, len(err[0])
