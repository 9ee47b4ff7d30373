"""Damaged, foreign and stale field files are detected, reported, rebuilt
on request and never used silently.

Cases: a chunk file deleted or cut short (truncated copy), one bit flipped
in a chunk, array metadata missing, another format version, another scene
(or other build settings), another kind of field, a non-field directory.
Defined results: ``load_field`` raises a one-line FieldFileError with
``reason`` in {"corrupt", "version", "stale", "kind", "foreign"};
``scene_visibility`` / ``load_or_build_lightfield`` rebuild missing,
corrupt, stale and old-version files and say why (``report.reason``), and
the data they return equals a fresh build; a foreign or other-kind
directory is never overwritten; ``on_stale="error"`` refuses stale files.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from vizlf import store
from vizlf import visibility as V
from vizlf.errors import FieldFileError
from vizlf.lightfield import load_or_build_lightfield, plan_from_scene
from vizlf.geometry.raycast import RayCaster
from vizlf.scene import load_scene

from tests._support import assert_one_line_error, run_cli


@pytest.fixture(scope="module")
def built(small_scene_path, tmp_path_factory):
    scene = load_scene(small_scene_path)
    caster, cells = RayCaster(scene.meshes, threads=1), scene.build_cells()
    path = tmp_path_factory.mktemp("fields") / "good.zarr"
    sf = V.scene_visibility(scene, caster, cells, path=path)
    assert sf.built
    return scene, caster, cells, path, [f.cells.copy() for f in sf.fields]


@pytest.fixture
def copy_of(built, tmp_path):
    path = tmp_path / "field.zarr"
    shutil.copytree(built[3], path)
    return path


def chunks(path):
    files = sorted(p for p in path.glob("cells_0/c.*") if p.is_file())
    assert files
    return files


def delete_chunk(path):
    chunks(path)[0].unlink()


def cut_chunk(path):
    f = chunks(path)[0]
    f.write_bytes(f.read_bytes()[: max(1, f.stat().st_size // 2)])


def flip_bit(path):
    f = chunks(path)[-1]
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0x10
    f.write_bytes(bytes(data))


def drop_array_metadata(path):
    (path / "cells_0" / "zarr.json").unlink()


def edit_root(path, **attrs):
    meta = json.loads((path / "zarr.json").read_text())
    meta["attributes"].update(attrs)
    (path / "zarr.json").write_text(json.dumps(meta))


DAMAGE = {"deleted-chunk": (delete_chunk, "corrupt", "chunk files missing"),
          "truncated-chunk": (cut_chunk, "corrupt", "corrupted"),
          "flipped-bit": (flip_bit, "corrupt", "corrupted"),
          "no-array-metadata": (drop_array_metadata, "corrupt", "missing or has no readable"),
          "other-version": (lambda p: edit_root(p, format_version=999), "version",
                            "written by format version 999")}


def fresh_hash(built):
    scene = built[0]
    cfg = V.scene_settings(scene)
    return V.field_hash(scene.hash, cfg["nmax"], *cfg["supersampling"])


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_damage_is_detected_reported_and_rebuilt(built, copy_of, case):
    scene, caster, cells, _, good = built
    damage, reason, fragment = DAMAGE[case]
    damage(copy_of)
    with pytest.raises(FieldFileError) as info:
        store.load_field(copy_of, kind=V.KIND, scene_hash=fresh_hash(built))
    assert info.value.reason == reason
    assert fragment in str(info.value) and str(copy_of) in str(info.value)
    assert "\n" not in str(info.value)
    sf = V.scene_visibility(scene, caster, cells, path=copy_of)
    assert sf.built and sf.report.reason.startswith("built: ") and fragment in sf.report.reason
    for f, g in zip(sf.fields, good):
        np.testing.assert_array_equal(f.cells, g)
    # The rebuilt file is valid and reused next time.
    again = V.scene_visibility(scene, caster, cells, path=copy_of)
    assert not again.built and again.report.reason == "reused"


def test_other_scene_is_stale_and_rebuilt(built, copy_of):
    scene, caster, cells, _, good = built
    other = load_scene(scene.path, {"objects[0].translate": [0.3, 0.0, 0.45]})
    with pytest.raises(FieldFileError) as info:
        store.load_field(copy_of, kind=V.KIND, scene_hash=V.field_hash(other.hash, 2, 1, 1))
    assert info.value.reason == "stale"
    sf = V.scene_visibility(other, RayCaster(other.meshes, threads=1), other.build_cells(),
                            path=copy_of)
    assert sf.built and "built for another scene" in sf.report.reason
    # Other build settings (nmax) of the same scene are stale too.
    sf = V.scene_visibility(scene, caster, cells, path=copy_of, nmax=1)
    assert sf.built and sf.fields[0].nmax == 1


def test_stale_file_can_be_refused_instead(built, copy_of):
    with pytest.raises(FieldFileError, match="built for another scene"):
        store.load_or_build(copy_of, kind=V.KIND, scene_hash="0" * 64,
                            build=lambda: pytest.fail("must not build"), on_stale="error")
    edit_root(copy_of, format_version=0)
    with pytest.raises(FieldFileError, match="format version 0"):
        store.load_or_build(copy_of, kind=V.KIND, scene_hash=fresh_hash(built),
                            build=lambda: pytest.fail("must not build"), on_stale="error")


def test_rebuild_on_request(built, copy_of):
    scene, caster, cells, _, good = built
    sf = V.scene_visibility(scene, caster, cells, path=copy_of, rebuild=True)
    assert sf.built and sf.report.reason == "built: rebuild requested"


@pytest.mark.parametrize("what", ["other-kind", "not-a-field", "plain-file"])
def test_foreign_data_is_reported_and_never_overwritten(built, copy_of, what):
    scene, caster, cells, _, _ = built
    if what == "other-kind":
        edit_root(copy_of, kind="lightfield")
        match, reason = "holds a 'lightfield' field", "kind"
    elif what == "not-a-field":
        shutil.rmtree(copy_of)
        copy_of.mkdir()
        (copy_of / "thesis.txt").write_text("someone's data")
        match, reason = "not a vizlf field", "foreign"
    else:
        shutil.rmtree(copy_of)
        copy_of.write_text("a file")
        match, reason = "is not a directory", "missing"
    before = sorted(p.name for p in copy_of.iterdir()) if copy_of.is_dir() else None
    with pytest.raises(FieldFileError, match=match) as info:
        store.load_field(copy_of, kind=V.KIND)
    assert info.value.reason == reason
    if reason != "missing":
        with pytest.raises(FieldFileError, match=match):
            V.scene_visibility(scene, caster, cells, path=copy_of)
        assert sorted(p.name for p in copy_of.iterdir()) == before


def test_light_field_file_damage_is_rebuilt(small_scene_path, tmp_path):
    scene = load_scene(small_scene_path)
    plan = plan_from_scene(scene)
    path = tmp_path / "lf.zarr"
    lf, report, built = load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    assert built
    f = sorted(p for p in path.glob("radiance/c.*") if p.is_file())[0]
    data = bytearray(f.read_bytes())
    data[-1] ^= 0x01
    f.write_bytes(bytes(data))
    lf2, report, built = load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    assert built and "corrupted" in report.reason
    for name in lf.channels:
        np.testing.assert_array_equal(lf2.channels[name], lf.channels[name])
    # A plan with other methods is other inputs: stale, rebuilt.
    plan_a0 = plan_from_scene(scene, methods=["A0"])
    _, report, built = load_or_build_lightfield(plan_a0, scene.meshes, path, scene.hash)
    assert built and "another scene or older inputs" in report.reason


def test_cli_build_reports_and_rebuilds_a_damaged_file(small_scene_path, tmp_path):
    out = tmp_path / "cli.zarr"
    first = run_cli(["build", small_scene_path, "--out", out])
    assert first.returncode == 0, first.stderr
    flip_bit(out)
    second = run_cli(["build", small_scene_path, "--out", out])
    assert second.returncode == 0, second.stderr
    assert "built in" in second.stdout and "corrupted" in second.stdout
    third = run_cli(["build", small_scene_path, "--out", out])
    assert third.returncode == 0 and "reused" in third.stdout


def test_damaged_root_metadata_is_reported_and_rebuilt_on_request(built, copy_of):
    """Unreadable root metadata cannot be told from someone else's data, so
    it is reported (never overwritten) until a rebuild is requested."""
    scene, caster, cells, _, good = built
    root = copy_of / "zarr.json"
    root.write_bytes(root.read_bytes()[:40])
    with pytest.raises(FieldFileError, match="not a vizlf field") as info:
        V.scene_visibility(scene, caster, cells, path=copy_of)
    assert info.value.reason == "foreign"
    sf = V.scene_visibility(scene, caster, cells, path=copy_of, rebuild=True)
    assert sf.built
    np.testing.assert_array_equal(sf.fields[0].cells, good[0])
    assert not V.scene_visibility(scene, caster, cells, path=copy_of).built


# Bug cli-5 (fixed): a traceback for outputs that cannot be written.
def test_unwritable_output_is_one_line(small_scene_path):
    proc = run_cli(["build", small_scene_path, "--out", "/proc/x.zarr"])
    assert_one_line_error(proc, "/proc/x.zarr")


# Bug store-1 (fixed): root metadata and the stored parameterization were
# used without a check.
def test_flipped_bit_in_root_metadata_is_not_used(small_scene_path, tmp_path):
    scene = load_scene(small_scene_path)
    plan = plan_from_scene(scene)
    path = tmp_path / "lf.zarr"
    lf, _, built = load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    assert built
    root = path / "zarr.json"
    text = root.read_text()
    width = json.loads(text)["attributes"]["params"]["twoplane"]["st"]["width"]
    i = text.index(json.dumps(width))
    root.write_text(text[:i] + chr(ord(text[i]) ^ 0x04) + text[i + 1:])
    lf2, report, built2 = load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    assert built2 or lf2.twoplane.st.width == lf.twoplane.st.width


def test_parameterization_shape_is_checked_against_the_arrays(small_scene_path, tmp_path):
    import numpy as np

    from vizlf.relighting import Illumination, relight

    scene = load_scene(small_scene_path)
    plan = plan_from_scene(scene)
    path = tmp_path / "lf.zarr"
    load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    root = path / "zarr.json"
    meta = json.loads(root.read_text())
    meta["attributes"]["params"]["twoplane"]["st"]["resolution"] = [60, 60]
    root.write_text(json.dumps(meta))
    lf, _, built = load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    assert built or lf.channels["radiance"].shape[:4] == lf.shape
    res = relight("A0", lf, scene.cameras()[0], (), Illumination.from_scene(scene))
    assert np.isfinite(res.image).all()
