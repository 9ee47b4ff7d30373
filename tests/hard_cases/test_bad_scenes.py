"""Fuzzing the TOML scene loader: every failure is a one-line SceneError
naming the file and the key, never another exception; on the CLI, exit 2,
one stderr line, no traceback.

Mutations start from a valid scene (``conftest.SMALL_SCENE``): replace any
value or table by a hostile value, delete any key, add an unknown key, or
replace the whole file by random text.  The mutated data is written back as
TOML (a small serializer below) so that the real file path is exercised.
Integers stay within [-3, 40] and floats below 1e6 here: larger sizes in
generator parameters are bug scene-1 (pending_scene.py).
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import tomllib
import warnings

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from vizlf.errors import SceneError
from vizlf.cli import main
from vizlf.scene import load_scene

from tests._support import SMALL_SCENE, assert_one_line_error, run_cli

BASE = tomllib.loads(SMALL_SCENE)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(data: dict) -> str:
    return "\n".join(f"{k} = {toml_value(v)}" for k, v in data.items()) + "\n"


def paths(node, prefix=()):
    """Every key path of the data, tables and leaves (list items too)."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for k, v in items:
        p = prefix + (k,)
        out.append(p)
        if isinstance(v, (dict, list)):
            out += paths(v, p)
    return out


def show(path) -> str:
    s = ""
    for t in path:
        s += f"[{t}]" if isinstance(t, int) else (f".{t}" if s else t)
    return s


ALL_PATHS = paths(BASE)
KEY_PATHS = [p for p in ALL_PATHS if isinstance(p[-1], str)]

text = st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=12)
scalar = st.one_of(
    st.integers(-3, 40), st.booleans(), text,
    st.sampled_from([float("nan"), float("inf"), float("-inf"), -1.0, 0.0, 5e-324,
                     1e-300, 0.5, 1.0, 3.7, 1e6, "sphere", "box", "point", "A9",
                     "sample:nope", "missing.obj", "none", "uvst"]))
value = st.recursive(scalar, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.sampled_from(["a", "radius", "resolution", "kind", "x"]), inner,
                    max_size=3)), max_leaves=6)


def set_path(data, path, v):
    node = data
    for t in path[:-1]:
        node = node[t]
    node[path[-1]] = v


def del_path(data, path):
    node = data
    for t in path[:-1]:
        node = node[t]
    del node[path[-1]]


mutation = st.one_of(
    st.tuples(st.just("set"), st.sampled_from(ALL_PATHS), value),
    st.tuples(st.just("delete"), st.sampled_from(KEY_PATHS), st.none()),
    st.tuples(st.just("add"), st.sampled_from([()] + [p for p in ALL_PATHS
                                                     if isinstance(p[-1], int)]
                                              + [p for p in KEY_PATHS]),
              st.tuples(st.from_regex(r"[a-z_]{1,8}", fullmatch=True), scalar)),
)


def check_failure(exc: BaseException, touched: list[str]) -> None:
    """A SceneError of one line naming the file and (the top-level section
    of) one of the keys the mutations touched."""
    assert isinstance(exc, SceneError), f"{type(exc).__name__}: {exc}"
    msg = str(exc)
    assert "\n" not in msg
    assert msg.startswith("fuzz.toml: "), msg
    tops = {t.split(".")[0].split("[")[0] for t in touched}
    assert any(f": {top}" in msg for top in tops), (touched, msg)


def load_and_cli(path, touched):
    try:
        load_scene(path)
    except Exception as exc:  # noqa: BLE001 - the property is about the type
        check_failure(exc, touched)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["info", str(path)])
        lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
        assert code == 2 and len(lines) == 1 and lines[0].startswith("vizlf: error: ")
        return False
    return True


@settings(deadline=None, max_examples=150,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations=st.lists(mutation, min_size=1, max_size=3))
def test_mutated_scenes_fail_only_with_a_scene_error_naming_the_key(tmp_path, mutations):
    data = copy.deepcopy(BASE)
    touched = []
    for op, path, arg in mutations:
        try:
            if op == "set":
                set_path(data, path, arg)
                where = path
            elif op == "delete":
                del_path(data, path)
                where = path
            else:
                key, v = arg
                node = data
                for t in path:
                    node = node[t]
                assume(isinstance(node, dict))
                node[key] = v
                where = path + (key,)
        except (KeyError, IndexError, TypeError):
            assume(False)
        touched.append(show(where))
    # Processing through pymeshlab costs a child process per example.
    assume("decimate" not in to_toml(data) and "subdivide" not in to_toml(data))
    path = tmp_path / "fuzz.toml"
    path.write_text(to_toml(data))
    load_and_cli(path, touched)


@settings(deadline=None, max_examples=60,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(body=st.one_of(st.text(max_size=200), st.binary(max_size=200).map(
    lambda b: b.decode("latin-1"))))
def test_random_text_is_a_scene_error(tmp_path, body):
    path = tmp_path / "fuzz.toml"
    path.write_bytes(body.encode("utf-8", "surrogatepass"))
    with pytest.raises(SceneError, match=r"^fuzz\.toml: |^.*fuzz\.toml: "):
        load_scene(path)


def test_serializer_round_trips_the_base_scene():
    assert tomllib.loads(to_toml(BASE)) == BASE


def test_invalid_utf8_and_missing_file(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"\xff\xfe name = 1")
    with pytest.raises(SceneError, match="cannot read scene file"):
        load_scene(path)
    with pytest.raises(SceneError, match="scene file not found"):
        load_scene(tmp_path / "none.toml")


@pytest.mark.parametrize("mutate, fragments", [
    (lambda d: d["objects"][1].update(grid=[12, 0, 12]),
     ["objects[1].grid: expected 3 positive integers, got [12, 0, 12]"]),
    (lambda d: d.update(colour=[1, 2, 3]), ["colour: unknown key"]),
    (lambda d: d["lights"][0].update(kind="laser"), ["lights[0].kind: expected one of"]),
    (lambda d: d["objects"][0].update(mesh="missing.obj"),
     ["objects[0]: expected exactly one of mesh or generator"]),
])
def test_cli_reports_one_line_exit_2(tmp_path, mutate, fragments):
    data = copy.deepcopy(BASE)
    mutate(data)
    path = tmp_path / "cli.toml"
    path.write_text(to_toml(data))
    proc = run_cli(["info", path])
    assert_one_line_error(proc, "cli.toml", *fragments)


def test_cli_reports_invalid_toml_and_bad_override(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("name = [unclosed\n")
    assert_one_line_error(run_cli(["info", path]), "broken.toml: invalid TOML")
    good = tmp_path / "good.toml"
    good.write_text(SMALL_SCENE)
    assert_one_line_error(run_cli(["info", good, "--set", "objects[5].grid=[1, 1, 1]"]),
                          "objects[5]: index out of range")


def test_overflowing_margin_names_its_parameterization(small_scene_path):
    """A margin of 1e308 makes the st plane infinite: the error names the
    parameterization the margin belongs to, without an overflow warning."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SceneError, match=r"^hard\.toml: parameterizations\[0\]\.st\.width"):
            load_scene(small_scene_path, {"parameterizations[0].margin": 1e308})


override_key = st.one_of(
    st.text(max_size=30),
    st.sampled_from(["objects[0]", "objects[0].grid", "objects", "lights[1].kind",
                     "objects[99999999999999999999].x", "a..b", "objects[-1].x", "[0]",
                     "objects[0][0]", "fields.visibility", "camera_path.orbit"]))
override_value = st.one_of(
    st.text(max_size=20),
    st.sampled_from(["1", "[1, 2]", "{a = 1}", "nan", "inf", "-1", "true", '"x"', "[[1]]",
                     "1e999", "99999999999999999999"]))


@settings(deadline=None, max_examples=80,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=override_key, value=override_value)
def test_any_set_override_is_accepted_or_one_line(small_scene_path, key, value):
    """``vizlf info --set KEY=VALUE`` with arbitrary text: exit 0, or exit 2
    with one ``vizlf: error:`` line (argparse's own usage errors, e.g. a key
    that looks like an option, print the usage line first)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["info", str(small_scene_path), "--set", f"{key}={value}"])
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    assert code in (0, 2)
    if code == 2 and lines[0].startswith("usage: "):
        assert len(lines) == 2 and ": error: " in lines[1], lines
    elif code == 2:
        assert len(lines) == 1 and lines[0].startswith("vizlf: error: "), lines


# Bugs scene-1 .. scene-3 (fixed): huge sizes escaped as raw numpy errors,
# overflows named a derived key, absurd frame counts hung or crashed.
@pytest.mark.parametrize("value", [2**40, 2**63 - 1, 10**30])
def test_huge_generator_resolution_is_a_scene_error(small_scene_path, value):
    with pytest.raises(SceneError, match=r"objects\[0\]\.params\.resolution"):
        load_scene(small_scene_path, {"objects[0].params.resolution": value})


@pytest.mark.parametrize("key, value", [
    ("objects[1].params.size", [1e308, 1e308, 1e308]),
    ("objects[0].scale", 1e308),
    ("objects[0].translate", [1e308, 0.0, 0.0]),
])
def test_overflow_names_the_given_key(small_scene_path, key, value):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SceneError) as info:
            load_scene(small_scene_path, {key: value})
    assert key.split(".")[0] in str(info.value).split(": ")[1]


def test_absurd_frame_count_is_a_scene_error(small_scene_path):
    proc = run_cli(["info", small_scene_path, "--set",
                    "camera_path.frames=1000000000000000000"])
    assert_one_line_error(proc, "camera_path.frames")
