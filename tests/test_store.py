"""Field files: round trips, compression, and every way a file can be bad."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from vizlf import store
from vizlf.errors import FieldFileError, VizlfError
from vizlf.store import FORMAT_VERSION, load_field, load_or_build, save_field

HASH = "0123456789abcdef" * 4


def _arrays():
    rng = np.random.default_rng(7)
    return {
        "cells": rng.integers(-1, 5000, size=(4, 3, 5, 6, 2), dtype=np.int32),
        "counts": rng.integers(0, 60000, size=(4, 3, 5, 6), dtype=np.uint16),
        "normal": rng.integers(-128, 128, size=(4, 3, 5, 6, 3)).astype(np.int8),
        "rgb": rng.integers(0, 256, size=(4, 3, 5, 6, 3), dtype=np.uint8),
        "hdr": np.concatenate([rng.normal(0, 100, 357), [65504.0, -65504.0, 6e-8]]
                              ).astype(np.float16).reshape(4, 3, 5, 6),
        "depth": rng.normal(0, 1e6, size=(4, 3, 5, 6)).astype(np.float32),
        "valid": rng.random((4, 3)) > 0.5,
    }


def _save(path, arrays=None, **kw):
    args = {"kind": "visibility", "params": {"nmax": 5, "sub": [3, 3]}, "scene_hash": HASH}
    args.update(kw)
    return save_field(path, _arrays() if arrays is None else arrays, **args)


def _chunk_files(path: Path, name: str) -> list[Path]:
    return sorted((path / name).glob("c.*"))


def _no_strays(parent: Path, name: str) -> bool:
    return not [p for p in parent.iterdir() if p.name.startswith(f".{name}.")]


# --- round trips and sizes -------------------------------------------------

def test_round_trip_is_bit_identical(tmp_path):
    path = tmp_path / "f.zarr"
    original = _arrays()
    _save(path, original, chunks={"cells": (1, 2, 5, 6, 2)})
    arrays, params, report = load_field(path, kind="visibility", scene_hash=HASH)
    assert set(arrays) == set(original)
    for name, a in original.items():
        assert arrays[name].dtype == a.dtype, name
        assert arrays[name].shape == a.shape, name
        assert arrays[name].tobytes() == a.tobytes(), name
    assert params == {"nmax": 5, "sub": [3, 3]}
    assert report.operation == "read"
    assert report.arrays["cells"].chunks == (1, 2, 5, 6, 2)
    assert len(_chunk_files(path, "cells")) == 4 * 2


def test_big_endian_input_reads_back_equal(tmp_path):
    a = np.arange(24, dtype=">i4").reshape(2, 3, 4)
    _save(tmp_path / "f.zarr", {"x": a})
    back, _, _ = load_field(tmp_path / "f.zarr", kind="visibility")
    assert np.array_equal(back["x"], a) and back["x"].dtype == np.dtype("<i4")


def test_empty_array_round_trips(tmp_path):
    _save(tmp_path / "f.zarr", {"none": np.zeros((0, 5), np.int32)})
    back, _, _ = load_field(tmp_path / "f.zarr", kind="visibility")
    assert back["none"].shape == (0, 5)


def test_repeated_neighbours_compress_and_report_is_consistent(tmp_path):
    # Cell ids constant over 4x4 blocks of (s, t), like a visibility field.
    s = np.arange(32)[:, None] // 4
    t = np.arange(32)[None, :] // 4
    cells = np.broadcast_to((s * 8 + t).astype(np.int32), (8, 8, 32, 32)).copy()
    report = _save(tmp_path / "f.zarr", {"cells": cells})
    a = report.arrays["cells"]
    assert a.raw_bytes == cells.nbytes
    assert report.raw_bytes == cells.nbytes
    on_disk = sum(p.stat().st_size for p in (tmp_path / "f.zarr").rglob("*") if p.is_file())
    assert report.stored_bytes == on_disk
    assert report.ratio == pytest.approx(cells.nbytes / on_disk)
    assert report.ratio > 10
    assert report.seconds > 0
    d = report.to_dict()
    assert d["arrays"]["cells"]["ratio"] == pytest.approx(a.ratio)
    json.dumps(d, allow_nan=False)
    assert "total" in report.summary()


def test_random_data_does_not_compress(tmp_path):
    # Guards against a ratio computed from the wrong sizes.
    noise = np.random.default_rng(0).integers(0, 256, size=(4, 4, 32, 32), dtype=np.uint8)
    report = _save(tmp_path / "f.zarr", {"noise": noise})
    assert report.ratio < 1.05


def test_default_chunks_tile_uv_and_keep_st_whole():
    assert store.default_chunks((16, 16, 16, 16, 5), 4) == (8, 8, 16, 16, 5)
    assert store.default_chunks((15, 15, 30, 30, 3), 1) == (15, 15, 30, 30, 3)
    assert store.default_chunks((3_000_000,), 4) == (250_000,)
    c = store.default_chunks((48, 48, 48, 48), 4)
    assert c[2:] == (48, 48) and c[0] == c[1]
    assert c[0] * c[1] * 48 * 48 * 4 <= store.TARGET_CHUNK_BYTES


# --- bad input on save --------------------------------------------------------

@pytest.mark.parametrize("arrays, match", [
    ({}, "non-empty dict of arrays"),
    ({"a/b": np.zeros(3)}, "not an identifier"),
    ({"x": np.array(["a", "b"])}, "only bool, integer and float"),
    ({"x": np.array([object(), 1], dtype=object)}, "only bool, integer and float"),
    ({"x": np.float32(1.0)}, "is a scalar"),
    ({"x": np.array([1.0, np.nan])}, "contains NaN or inf"),
    ({"x": np.array([np.inf], np.float16)}, "contains NaN or inf"),
])
def test_save_rejects_bad_arrays(tmp_path, arrays, match):
    with pytest.raises(FieldFileError, match=match):
        _save(tmp_path / "f.zarr", arrays)
    assert not (tmp_path / "f.zarr").exists()


def test_save_rejects_bad_params_kind_hash_chunks(tmp_path):
    p = tmp_path / "f.zarr"
    with pytest.raises(FieldFileError, match="params are not JSON-able"):
        _save(p, params={"x": object()})
    with pytest.raises(FieldFileError, match="params are not JSON-able"):
        _save(p, params={"x": float("nan")})
    with pytest.raises(FieldFileError, match="kind must be a non-empty string"):
        _save(p, kind="")
    with pytest.raises(FieldFileError, match="scene_hash must be a non-empty string"):
        _save(p, scene_hash=None)
    with pytest.raises(FieldFileError, match=r"chunks for 'cells' must be 5 positive"):
        _save(p, chunks={"cells": (1, 1)})
    with pytest.raises(FieldFileError, match="chunks given for unknown arrays"):
        _save(p, chunks={"nope": (1,)})
    assert not p.exists() and _no_strays(tmp_path, "f.zarr")


# --- every way a file can be bad -------------------------------------------------

@pytest.fixture
def saved(tmp_path):
    path = tmp_path / "f.zarr"
    _save(path, chunks={"cells": (1, 3, 5, 6, 2)})
    return path


def _edit_attrs(path: Path, **changes):
    meta_file = path / "zarr.json"
    meta = json.loads(meta_file.read_text())
    meta["attributes"].update(changes)
    meta_file.write_text(json.dumps(meta))


def test_missing_path(tmp_path):
    with pytest.raises(FieldFileError, match=r"nope\.zarr: field file does not exist"):
        load_field(tmp_path / "nope.zarr", kind="visibility")
    (tmp_path / "file.zarr").write_text("x")
    with pytest.raises(FieldFileError, match="field file is not a directory"):
        load_field(tmp_path / "file.zarr", kind="visibility")


def test_deleted_root_metadata(saved):
    (saved / "zarr.json").unlink()
    with pytest.raises(FieldFileError, match=r"f\.zarr: not a vizlf field \(no zarr\.json"):
        load_field(saved, kind="visibility")


def test_garbage_root_metadata(saved):
    (saved / "zarr.json").write_bytes(b"\x00\xffnot json")
    with pytest.raises(FieldFileError, match="not a vizlf field \\(unreadable metadata"):
        load_field(saved, kind="visibility")


def test_deleted_array_metadata(saved):
    (saved / "counts" / "zarr.json").unlink()
    with pytest.raises(FieldFileError, match="array 'counts' is missing or has no readable"):
        load_field(saved, kind="visibility")


def test_other_zarr_group_is_not_a_field(tmp_path):
    import zarr

    zarr.open_group(str(tmp_path / "g.zarr"), mode="w").attrs["format"] = "something"
    with pytest.raises(FieldFileError, match="not a vizlf field \\(format 'something'\\)"):
        load_field(tmp_path / "g.zarr", kind="visibility")
    meta = json.loads((tmp_path / "g.zarr" / "zarr.json").read_text())
    del meta["attributes"]["format"]
    (tmp_path / "g.zarr" / "zarr.json").write_text(json.dumps(meta))
    with pytest.raises(FieldFileError, match="not a vizlf field \\(format missing\\)"):
        load_field(tmp_path / "g.zarr", kind="visibility")


def test_wrong_format_version(saved):
    _edit_attrs(saved, format_version=FORMAT_VERSION + 1)
    with pytest.raises(FieldFileError, match=f"written by format version {FORMAT_VERSION + 1}, "
                                             f"this vizlf reads {FORMAT_VERSION}"):
        load_field(saved, kind="visibility")


def test_wrong_kind(saved):
    with pytest.raises(FieldFileError, match="holds a 'visibility' field, expected 'lightfield'"):
        load_field(saved, kind="lightfield")


def test_stale_hash(saved):
    with pytest.raises(FieldFileError, match=r"built for another scene or older inputs "
                                             r"\(hash '0123456789ab\.\.\.', expected 'ffff'\), "
                                             r"rebuild it"):
        load_field(saved, kind="visibility", scene_hash="ffff")
    # Without a hash to compare, the same file loads.
    load_field(saved, kind="visibility")


def test_missing_array_list(saved):
    _edit_attrs(saved, arrays={})
    with pytest.raises(FieldFileError, match="corrupt metadata \\(no array list"):
        load_field(saved, kind="visibility")
    _edit_attrs(saved, arrays={"cells": {"shape": [1]}})
    with pytest.raises(FieldFileError, match="corrupt metadata for array 'cells'"):
        load_field(saved, kind="visibility")


def test_deleted_chunk_file(saved):
    _chunk_files(saved, "cells")[2].unlink()
    with pytest.raises(FieldFileError, match="array 'cells' has 1 of 4 chunk files missing"):
        load_field(saved, kind="visibility")


def test_truncated_chunk_file(saved):
    chunk = _chunk_files(saved, "cells")[1]
    data = chunk.read_bytes()
    chunk.write_bytes(data[: len(data) // 2])
    with pytest.raises(FieldFileError, match="array 'cells' is corrupted \\(cannot decode"):
        load_field(saved, kind="visibility")


def test_bit_flip_inside_compressed_chunk(saved):
    chunk = _chunk_files(saved, "depth")[0]
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0x10
    chunk.write_bytes(bytes(data))
    with pytest.raises(FieldFileError, match="array 'depth' is corrupted"):
        load_field(saved, kind="visibility")


def test_valid_chunk_in_the_wrong_place_fails_the_checksum(saved):
    # A chunk from another position decodes fine (its own CRC is valid);
    # only the whole-array checksum can tell.
    first, second = _chunk_files(saved, "cells")[:2]
    assert first.read_bytes() != second.read_bytes()
    shutil.copyfile(first, second)
    with pytest.raises(FieldFileError, match="array 'cells' is corrupted \\(checksum mismatch"):
        load_field(saved, kind="visibility")


def test_shape_and_dtype_disagree_with_metadata(saved):
    _edit_attrs(saved, arrays={**json.loads((saved / "zarr.json").read_text())
                               ["attributes"]["arrays"],
                               "counts": {"shape": [4, 3, 5, 7], "dtype": "<u2",
                                          "chunks": [4, 3, 5, 7], "sha256": "0"}})
    with pytest.raises(FieldFileError, match=r"array 'counts' is \(4, 3, 5, 6\) <u2, "
                                             r"metadata says \(4, 3, 5, 7\) <u2"):
        load_field(saved, kind="visibility")
    attrs = json.loads((saved / "zarr.json").read_text())["attributes"]["arrays"]
    attrs["counts"].update(shape=[4, 3, 5, 6], dtype="<i2")
    _edit_attrs(saved, arrays=attrs)
    with pytest.raises(FieldFileError, match="metadata says \\(4, 3, 5, 6\\) <i2"):
        load_field(saved, kind="visibility")


def test_edited_params_fail_the_root_metadata_checksum(saved):
    # store-1: a bit flipped in zarr.json that keeps it valid JSON.
    assert load_field(saved, kind="visibility")[1] == {"nmax": 5, "sub": [3, 3]}
    text = (saved / "zarr.json").read_text()
    i = text.index('"nmax": 5')
    (saved / "zarr.json").write_text(text[:i] + '"nmax": 1' + text[i + 9:])
    with pytest.raises(FieldFileError, match="root metadata is corrupted \\(checksum") as info:
        load_field(saved, kind="visibility")
    assert info.value.reason == "corrupt"
    meta = json.loads((saved / "zarr.json").read_text())
    del meta["attributes"][store.ATTRS_DIGEST]
    (saved / "zarr.json").write_text(json.dumps(meta))
    with pytest.raises(FieldFileError, match="corrupt metadata \\(no attributes_sha256"):
        load_field(saved, kind="visibility")


def test_errors_are_one_line_and_carry_a_reason(saved):
    _chunk_files(saved, "cells")[1].write_bytes(b"\x01" * 7)
    with pytest.raises(FieldFileError) as info:
        load_field(saved, kind="visibility")
    assert "\n" not in str(info.value)
    assert str(saved) in str(info.value)
    assert info.value.reason == "corrupt"


# --- atomicity -----------------------------------------------------------------

@pytest.mark.parametrize("error", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_interrupted_save_leaves_nothing(tmp_path, monkeypatch, error):
    real = store._write_array
    calls = []

    def write_then_fail(group, name, *args):
        calls.append(name)
        if len(calls) == 3:
            raise error
        real(group, name, *args)

    monkeypatch.setattr(store, "_write_array", write_then_fail)
    with pytest.raises(type(error)):
        _save(tmp_path / "f.zarr")
    assert len(calls) == 3
    assert list(tmp_path.iterdir()) == []


def test_interrupted_overwrite_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "f.zarr"
    _save(path, {"x": np.arange(10)})

    def fail(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(store, "_write_array", fail)
    with pytest.raises(KeyboardInterrupt):
        _save(path, {"x": np.arange(20)})
    back, _, _ = load_field(path, kind="visibility")
    assert np.array_equal(back["x"], np.arange(10))
    assert _no_strays(tmp_path, "f.zarr")


def test_save_replaces_an_existing_field(tmp_path):
    path = tmp_path / "f.zarr"
    _save(path, {"x": np.arange(10)})
    _save(path, {"y": np.arange(3.0)}, kind="lightfield")
    back, _, _ = load_field(path, kind="lightfield")
    assert set(back) == {"y"}
    assert _no_strays(tmp_path, "f.zarr")


# --- load_or_build ---------------------------------------------------------------

class Builder:
    def __init__(self):
        self.calls = 0

    def __call__(self):
        self.calls += 1
        return {"cells": np.full((2, 2, 3, 3), self.calls, np.int32)}, {"n": (1, 2)}


def test_load_or_build_builds_once_then_reuses(tmp_path):
    build = Builder()
    path = tmp_path / "f.zarr"
    a1, p1, r1, built1 = load_or_build(path, kind="visibility", scene_hash=HASH, build=build)
    a2, p2, r2, built2 = load_or_build(path, kind="visibility", scene_hash=HASH, build=build)
    assert build.calls == 1
    assert (built1, built2) == (True, False)
    assert r1.reason.startswith("built: ") and "does not exist" in r1.reason
    assert r2.reason == "reused"
    assert np.array_equal(a1["cells"], a2["cells"]) and p1 == p2 == {"n": [1, 2]}


def test_load_or_build_rebuilds_stale(tmp_path):
    build = Builder()
    path = tmp_path / "f.zarr"
    load_or_build(path, kind="visibility", scene_hash="old", build=build)
    arrays, _, report, built = load_or_build(path, kind="visibility", scene_hash="new",
                                             build=build)
    assert built and build.calls == 2 and "another scene" in report.reason
    assert np.all(arrays["cells"] == 2)
    assert load_field(path, kind="visibility", scene_hash="new")[0]["cells"][0, 0, 0, 0] == 2


def test_load_or_build_stale_error_mode(tmp_path):
    build = Builder()
    path = tmp_path / "f.zarr"
    load_or_build(path, kind="visibility", scene_hash="old", build=build)
    with pytest.raises(FieldFileError, match="built for another scene"):
        load_or_build(path, kind="visibility", scene_hash="new", build=build,
                      on_stale="error")
    _edit_attrs(path, format_version=0)
    with pytest.raises(FieldFileError, match="written by format version 0"):
        load_or_build(path, kind="visibility", scene_hash="old", build=build,
                      on_stale="error")
    assert build.calls == 1


def test_load_or_build_rebuilds_corrupt_and_requested(tmp_path):
    build = Builder()
    path = tmp_path / "f.zarr"
    load_or_build(path, kind="visibility", scene_hash=HASH, build=build)
    chunk = _chunk_files(path, "cells")[0]
    chunk.write_bytes(chunk.read_bytes()[:-3])
    _, _, report, built = load_or_build(path, kind="visibility", scene_hash=HASH, build=build)
    assert built and build.calls == 2 and "corrupted" in report.reason
    _, _, report, built = load_or_build(path, kind="visibility", scene_hash=HASH, build=build,
                                        rebuild=True)
    assert built and build.calls == 3 and report.reason == "built: rebuild requested"
    assert load_field(path, kind="visibility")[0]["cells"][0, 0, 0, 0] == 3


def test_load_or_build_rebuilds_what_the_caller_rejects(tmp_path):
    build = Builder()
    path = tmp_path / "f.zarr"
    load_or_build(path, kind="visibility", scene_hash=HASH, build=build)

    def validate(arrays, params):
        if arrays["cells"][0, 0, 0, 0] == 1:
            raise FieldFileError("cells do not fit the params")

    arrays, _, report, built = load_or_build(path, kind="visibility", scene_hash=HASH,
                                             build=build, validate=validate)
    assert built and build.calls == 2 and "do not fit the params" in report.reason
    assert np.all(arrays["cells"] == 2)
    *_, built = load_or_build(path, kind="visibility", scene_hash=HASH, build=build,
                              validate=validate)
    assert not built and build.calls == 2


def test_load_or_build_never_overwrites_foreign_data(tmp_path):
    build = Builder()
    other = tmp_path / "photos"
    other.mkdir()
    (other / "keep.jpg").write_bytes(b"precious")
    with pytest.raises(FieldFileError, match="not a vizlf field"):
        load_or_build(other, kind="visibility", scene_hash=HASH, build=build)
    _save(tmp_path / "lf.zarr", kind="lightfield")
    with pytest.raises(FieldFileError, match="holds a 'lightfield' field"):
        load_or_build(tmp_path / "lf.zarr", kind="visibility", scene_hash=HASH, build=build)
    assert build.calls == 0 and (other / "keep.jpg").read_bytes() == b"precious"


def test_load_or_build_rejects_bad_mode(tmp_path):
    with pytest.raises(VizlfError, match="on_stale: expected 'rebuild' or 'error'"):
        load_or_build(tmp_path / "f.zarr", kind="visibility", scene_hash=HASH,
                      build=Builder(), on_stale="ignore")



def test_shuffle_is_the_best_of_three_on_the_first_chunk(tmp_path):
    from numcodecs import Blosc

    rng = np.random.default_rng(3)
    arrays = {
        "mask": rng.random((64, 64, 16)) > 0.97,                      # sparse bits
        "ids": np.repeat(rng.integers(0, 1 << 20, 4096, dtype=np.int32), 64
                         ).reshape(64, 64, 64),                      # runs of ids
        "smooth": np.cumsum(rng.normal(size=(64, 64, 64)), axis=2).astype(np.float32),
    }
    report = _save(tmp_path / "f.zarr", arrays)
    for name, a in arrays.items():
        chunks = report.arrays[name].chunks
        first = np.ascontiguousarray(a[tuple(slice(0, c) for c in chunks)])
        sizes = [len(Blosc(cname="zstd", clevel=store.BLOSC_CLEVEL, shuffle=k,
                           blocksize=first.nbytes).encode(first)) for k in range(3)]
        assert report.arrays[name].shuffle == store.SHUFFLES[int(np.argmin(sizes))], name
    assert report.arrays["mask"].shuffle == "bitshuffle"
    assert report.arrays["smooth"].shuffle != "noshuffle"


_SIGINT_SCRIPT = """
import os, signal, sys
# A SIGINT blocked or ignored in the process that started this one is
# inherited (the mask and SIG_IGN survive exec): the interrupt would never
# arrive and the save would complete.  Said on stderr, then undone, so the
# test checks the save, not the state it was started in.
blocked = signal.SIGINT in signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
if blocked or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
    print("inherited: SIGINT", "blocked" if blocked else "", signal.getsignal(signal.SIGINT),
          file=sys.stderr)
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
from zarr.codecs import blosc
from vizlf import store

real = blosc.BloscCodec._encode_single
encoded = []

async def encode_and_interrupt(self, *args, **kwargs):
    # A real SIGINT, sent while zarr's loop thread encodes the first chunk
    # and the main thread waits for it.
    if not encoded:
        os.kill(os.getpid(), signal.SIGINT)
    encoded.append(1)
    return await real(self, *args, **kwargs)

blosc.BloscCodec._encode_single = encode_and_interrupt
arrays = {"a": np.arange(4 * 4 * 8 * 8, dtype=np.int32).reshape(4, 4, 8, 8),
          "b": np.ones((4, 4, 8, 8), np.float32)}
try:
    store.save_field(sys.argv[1], arrays, kind="visibility", params={}, scene_hash="h",
                     chunks={"a": (1, 1, 8, 8), "b": (1, 1, 8, 8)})
except KeyboardInterrupt:
    print(len(encoded))
    sys.exit(130)
"""


def test_real_sigint_during_a_chunk_write_leaves_nothing(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.run([sys.executable, "-c", _SIGINT_SCRIPT, str(out / "f.zarr")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130, proc.stderr
    # The interrupt waited for array "a" (16 chunks) and stopped before "b".
    assert proc.stdout.split() == ["16"]
    assert list(out.iterdir()) == []
