"""Sweeps and field builds on Dask (issue 14): real process clusters on
127.0.0.1, bit-identical builds, resumed builds, lost workers, Ctrl-C, the
``dask scheduler`` / ``dask worker`` commands."""

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests._support import OCCLUDER, ROOT, run_cli
from vizlf import distributed as D
from vizlf.errors import DistributedError
from vizlf.evaluation import sweep as S

# The test measures below are sent to the workers by value: the workers
# need not import the test package.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

VIS = S.technique("visibility")


@pytest.fixture(scope="module")
def client():
    with D.connect(D.ClusterSpec(workers=2)) as c:
        yield c


@pytest.fixture(scope="module")
def occluder(tmp_path_factory):
    p = tmp_path_factory.mktemp("occ") / "occluder.toml"
    p.write_text(OCCLUDER)
    return p


def _scene(path):
    from vizlf.scene import load_scene
    return load_scene(path)


# --------------------------------------------------------------------------
# Settings and tiles

@pytest.mark.parametrize("kw, match", [
    ({"workers": 0}, r"--workers: expected an integer from 1 to 256, got 0"),
    ({"workers": True}, r"--workers: expected an integer"),
    ({"threads": 1000}, r"--threads-per-worker: expected an integer from 1 to 256, got 1000"),
    ({"scheduler": "localhost"}, r"--scheduler: expected an address such as tcp://host:8786"),
])
def test_cluster_settings_are_checked(kw, match):
    with pytest.raises(DistributedError, match=match):
        D.check_cluster(**kw)


def test_unreachable_scheduler_is_one_clear_error(monkeypatch):
    monkeypatch.setattr(D, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    with pytest.raises(DistributedError, match=r"--scheduler tcp://127.0.0.1:\d+: "
                                                 r"cannot connect"):
        with D.connect(D.check_cluster(scheduler=f"tcp://127.0.0.1:{port}")):
            pass


@settings(max_examples=60, deadline=None)
@given(st.tuples(*[st.integers(1, 9)] * 4), st.integers(1, 9), st.integers(1, 9))
def test_tiles_cover_every_sample_once_in_c_order(shape, cu, cv):
    count = np.zeros(shape, int)
    for tile in D.tiles(shape, (cu, cv)):
        idx = D.tile_indices(shape, tile)
        count[tuple(idx.T)] += 1
        head = (tile[1] - tile[0], tile[3] - tile[2]) + shape[2:]
        # C order inside the tile: values reshape to the tile's block.
        flat = np.ravel_multi_index(tuple(idx.T), shape).reshape(head)
        grid = np.arange(np.prod(shape)).reshape(shape)
        np.testing.assert_array_equal(flat, grid[tile[0]:tile[1], tile[2]:tile[3]])
    assert (count == 1).all()


def test_blocks_lie_inside_one_chunk_of_the_largest_array():
    from vizlf.store import default_chunks
    shape = (40, 40, 16, 16, 2)
    layout = {"cells_0": (shape, np.dtype(np.int32)), "counts_0": (shape, np.dtype(np.uint16))}
    chunks = default_chunks(shape, 4)
    blocks = D.block_tiles(layout)
    assert len(blocks) >= D.MIN_BLOCKS
    for u0, u1, v0, v1 in blocks:
        assert u0 // chunks[0] == (u1 - 1) // chunks[0]
        assert v0 // chunks[1] == (v1 - 1) // chunks[1]


def test_block_store_refuses_foreign_directory_and_redoes_bad_blocks(tmp_path):
    foreign = tmp_path / "f.zarr.parts"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("someone's data")
    with pytest.raises(DistributedError, match=r"exists and is not a vizlf build "
                                                 r"directory; move it away"):
        D.BlockStore(foreign, "k", {"a": ((2, 2, 1, 1), np.uint8)})
    assert (foreign / "mine.txt").read_text() == "someone's data"

    want = {"a": ((1, 2, 1, 1), np.uint8)}
    s = D.BlockStore(tmp_path / "p", "k1", {"a": ((2, 2, 1, 1), np.uint8)})
    s.write(0, {"a": np.ones((1, 2, 1, 1), np.uint8)})
    s.write(1, {"a": np.ones((1, 3, 1, 1), np.uint8)})  # wrong shape: redone
    (s.dir / "block-000002.npz").write_bytes(b"truncated")
    assert s.read(0, want)["a"].sum() == 2
    assert s.read(1, want) is None and s.read(2, want) is None and s.read(3, want) is None
    # Another build in the same place: its blocks never count for this one.
    other = D.BlockStore(tmp_path / "p", "k2", {"a": ((2, 2, 1, 1), np.uint8)})
    assert other.read(0, want) is None
    other.remove()
    assert not (tmp_path / "p").exists()


def test_worker_seeing_another_scene_refuses(occluder):
    ref = D.SceneRef(str(occluder), "{}", "0" * 64)
    with pytest.raises(DistributedError, match=r"gives a scene with hash .* the client's "
                                                 r"is 000000000000\.\.\.; every worker must "
                                                 r"see the same scene and mesh files"):
        D.scene_context(ref)


# --------------------------------------------------------------------------
# Fields written chunk by chunk

def _files(path):
    return {p.relative_to(path): p.read_bytes() for p in sorted(Path(path).rglob("*"))
            if p.is_file()}


def _first_chunk(a):
    from vizlf.store import default_chunks
    return a[tuple(slice(0, c) for c in default_chunks(a.shape, a.itemsize))]


@settings(max_examples=12, deadline=None)
@given(st.integers(1, 9), st.integers(1, 9), st.integers(1, 5), st.integers(1, 5),
       st.sampled_from(["<i4", "<u2", "<f4", "|u1"]), st.integers(1, 300_000),
       st.data())
def test_field_writer_publishes_the_bytes_save_field_writes(nu, nv, cu, cv, dtype, n1, data):
    """Tiles written in any order, a 1-D array in pieces: the published
    directory is byte for byte what save_field writes for the whole arrays
    (chunks, shuffle of the first chunk, checksums, root metadata)."""
    import tempfile

    from vizlf import store

    rng = np.random.default_rng(nu * 100 + nv)
    field = (rng.random((nu, nv, 12, 10, 3)) * 50).astype(dtype)
    flat = rng.integers(0, 7, n1).astype(np.int32)  # low entropy: shuffles differ
    arrays = {"field": field, "flat": flat}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        store.save_field(tmp / "whole.zarr", arrays, kind="k", params={"p": [1]},
                         scene_hash="h")
        w = store.FieldWriter(tmp / "parts" / "field", names=["field", "flat"])
        w.create("flat", flat.shape, flat.dtype, _first_chunk(flat))  # out of order
        w.create("field", field.shape, field.dtype, _first_chunk(field))
        order = data.draw(st.permutations(D.tiles(field.shape, (cu, cv))))
        for u0, u1, v0, v1 in order:
            w.write("field", (slice(u0, u1), slice(v0, v1)), field[u0:u1, v0:v1])
        cuts = sorted(data.draw(st.lists(st.integers(0, n1), max_size=4)))
        for a, b in zip([0, *cuts], [*cuts, n1]):
            w.write("flat", (slice(a, b),), flat[a:b])
        report = w.publish(tmp / "streamed.zarr", kind="k", params={"p": [1]},
                           scene_hash="h")
        assert _files(tmp / "whole.zarr") == _files(tmp / "streamed.zarr")
        assert not w.dir.exists() and report.raw_bytes == field.nbytes + flat.nbytes


def test_field_writer_refuses_bad_values_and_incomplete_fields(tmp_path):
    from vizlf import store
    from vizlf.errors import FieldFileError, OutputError

    a = np.arange(2 * 512 * 512, dtype=np.int32).reshape(2, 1, 512, 512)  # 2 chunks
    w = store.FieldWriter(tmp_path / "s")
    with pytest.raises(FieldFileError, match=r"first chunk of 'a' has shape \(2, 1, 512, 512\), "
                                             r"expected \(1, 1, 512, 512\)"):
        w.create("a", a.shape, a.dtype, a)
    w.create("a", a.shape, a.dtype, a[:1])
    with pytest.raises(FieldFileError, match=r"values for 'a' are float64, the array is int32"):
        w.write("a", (slice(0, 1),), a[:1].astype(float))
    with pytest.raises(FieldFileError, match=r"array 'b' was never written"):
        w.publish(tmp_path / "f.zarr", kind="k", params={}, scene_hash="h", names=["b", "a"])
    w.write("a", (slice(0, 1),), a[:1])
    np.testing.assert_array_equal(w.read("a", (slice(0, 1),)), a[:1])
    with pytest.raises(FieldFileError, match=r"array 'a' misses chunk c\.1\.0\.0\.0"):
        w.read("a", (slice(0, 2),))
    with pytest.raises(FieldFileError, match=r"array 'a' has 1 of 2 chunks not written "
                                             r"\(an incomplete build\)"):
        w.publish(tmp_path / "f.zarr", kind="k", params={}, scene_hash="h")
    w.write("a", (slice(1, 2),), a[1:])
    chunk = sorted((w.dir / "a").glob("c.*"))[0]
    chunk.write_bytes(chunk.read_bytes()[:-3] + b"xyz")
    with pytest.raises(FieldFileError, match=r"array 'a' has a damaged chunk \(.*\); "
                                             r"rebuild it"):
        w.publish(tmp_path / "f.zarr", kind="k", params={}, scene_hash="h")
    w.write("a", (slice(0, 2),), a)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("someone's")
    with pytest.raises(OutputError, match=r"is a directory that is not a vizlf field"):
        w.publish(tmp_path / "mine", kind="k", params={}, scene_hash="h")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "someone's"
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match=r"cannot write .*file/s"):
        store.FieldWriter(tmp_path / "file" / "s")
    w.publish(tmp_path / "f.zarr", kind="k", params={}, scene_hash="h")
    np.testing.assert_array_equal(store.load_field(tmp_path / "f.zarr", kind="k")[0]["a"], a)


# --------------------------------------------------------------------------
# Builds

def _local_visibility(scene, path):
    from vizlf import visibility as V
    from vizlf.geometry.raycast import RayCaster
    return V.scene_visibility(scene, RayCaster(scene.meshes), scene.build_cells(), path=path)


def _tree(path):
    """Every file's bytes; the root metadata without the build time (the
    one value two builds of the same inputs do not share)."""
    out = {p.relative_to(path): p.read_bytes() for p in sorted(Path(path).rglob("*"))
           if p.is_file()}
    root = json.loads(out.pop(Path("zarr.json")))
    attrs = root["attributes"]
    attrs.pop("attributes_sha256")
    attrs["params"].pop("build_seconds", None)
    return out, root


def test_distributed_visibility_build_is_bit_identical(client, occluder, tmp_path):
    from vizlf import visibility as V

    scene = _scene(occluder)
    local = _local_visibility(scene, tmp_path / "local.zarr")
    builder = D.visibility_builder(client, D.SceneRef.of(scene), tmp_path / "dist.zarr")
    dist = V.scene_visibility(scene, None, None, path=tmp_path / "dist.zarr", builder=builder)
    builder.finish()
    assert builder.stats.blocks == builder.stats.computed == 4  # one per u row
    assert dist.built and not (tmp_path / "dist.zarr.parts").exists()
    for a, b in zip(local.fields, dist.fields):
        np.testing.assert_array_equal(a.cells, b.cells)
        np.testing.assert_array_equal(a.counts, b.counts)
        assert (a.cells >= 0).any()  # a real field, not two empty ones
    # The files too, byte for byte (same arrays, chunks, codecs, metadata).
    assert _tree(tmp_path / "local.zarr") == _tree(tmp_path / "dist.zarr")


def test_distributed_complete_adaptive_build_is_bit_identical(client, occluder, tmp_path):
    from vizlf import visibility as V
    from vizlf.scene import load_scene

    scene = load_scene(occluder, {"fields.visibility.variant": "complete",
                                  "fields.visibility.adaptive.max_rounds": 3,
                                  "fields.visibility.adaptive.seed": 3})
    local = _local_visibility(scene, tmp_path / "local.zarr")
    builder = D.visibility_builder(client, D.SceneRef.of(scene, {
        "fields.visibility.variant": "complete", "fields.visibility.adaptive.max_rounds": 3,
        "fields.visibility.adaptive.seed": 3}), tmp_path / "dist.zarr")
    dist = V.scene_visibility(scene, None, None, path=tmp_path / "dist.zarr", builder=builder)
    assert builder.stats.computed == builder.stats.blocks == 4
    a, b = local.fields[0], dist.fields[0]
    assert a.variant == b.variant == "complete"
    for name in ("offsets", "ids", "counts", "lines"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # Adaptive lines were cast (more than the 16 regular ones somewhere).
    assert int(a.lines.max()) > 16
    assert local.stats == dist.stats
    assert _tree(tmp_path / "local.zarr") == _tree(tmp_path / "dist.zarr")


def test_distributed_light_field_build_is_bit_identical(client, occluder, tmp_path):
    from vizlf.lightfield import plan_from_scene, scene_lightfield

    scene = _scene(occluder)
    plan = plan_from_scene(scene, ["A1.1"])
    local, _, _ = scene_lightfield(scene, plan, path=tmp_path / "local.zarr")
    builder = D.lightfield_builder(client, D.SceneRef.of(scene), tmp_path / "dist.zarr")
    dist, _, built = scene_lightfield(scene, plan, path=tmp_path / "dist.zarr",
                                      builder=builder)
    assert built and builder.stats.computed == builder.stats.blocks > 1
    # The silhouette channel too: it reads whole st images, which a block holds.
    assert set(local.channels) == set(dist.channels) >= {"radiance", "depth", "normal",
                                                          "silhouette"}
    assert (np.abs(local.channels["silhouette"]) < 1).any()  # edges were located
    for c in local.channels:
        np.testing.assert_array_equal(local.channels[c], dist.channels[c])
    assert (local.channels["depth"] != 0).any()  # the lines hit something
    assert _tree(tmp_path / "local.zarr") == _tree(tmp_path / "dist.zarr")


#: A thesis field of 16 blocks, one zarr chunk of cells each (counts' chunks
#: hold four): blocks go straight into the chunks once the first is made.
BLOCKY = {"parameterizations[0].uv.resolution": [16, 16],
          "parameterizations[0].st.resolution": [32, 32], "fields.visibility.nmax": 8,
          "fields.visibility.supersampling": [1, 1]}


def test_interrupted_distributed_build_resumes_from_finished_blocks(client, occluder,
                                                                   tmp_path):
    """Interrupted after half its blocks: the blocks written into the staged
    field (and those waiting for the first chunk) are kept; a damaged chunk
    is found on resume and only its blocks are cast again; the field equals
    the one-process build."""
    from vizlf import visibility as V
    from vizlf.scene import load_scene

    scene = load_scene(occluder, BLOCKY)
    ref = D.SceneRef.of(scene, BLOCKY)
    path = tmp_path / "f.zarr"

    def stop(done, total):
        if done >= total // 2:
            raise KeyboardInterrupt

    first = D.visibility_builder(client, ref, path)
    with pytest.raises(KeyboardInterrupt):
        V.scene_visibility(scene, None, None, path=path, builder=first, progress=stop)
    assert not path.exists()
    parts = tmp_path / "f.zarr.parts"
    written = sorted(parts.glob("done-*"))
    kept = D.finished_blocks(path)
    assert 8 <= kept < 16 and len(written) >= 4  # most went straight into the chunks
    # A chunk file of the staged cells damaged while the build was stopped.
    chunk = parts / "field" / "cells_0" / "c.0.1.0.0.0"
    chunk.write_bytes(b"\0" * 64)
    again = D.visibility_builder(client, ref, path)
    resumed = V.scene_visibility(scene, None, None, path=path, builder=again)
    again.finish()
    assert again.stats.reused == kept - 1  # the damaged chunk's one block is cast again
    assert again.stats.computed == again.stats.blocks - kept + 1
    local = _local_visibility(scene, tmp_path / "local.zarr")
    np.testing.assert_array_equal(resumed.fields[0].cells, local.fields[0].cells)
    np.testing.assert_array_equal(resumed.fields[0].counts, local.fields[0].counts)
    assert _tree(path) == _tree(tmp_path / "local.zarr")


@pytest.mark.parametrize("variant, on_cluster, nu, st_res, nmax", [
    ("thesis", True, 4, 16, 32), ("complete", False, 8, 32, 1)])
def test_client_memory_of_a_build_is_a_block_not_the_field(client, occluder, tmp_path,
                                                           monkeypatch, variant, on_cluster,
                                                           nu, st_res, nmax):
    """The peak Python/NumPy memory (tracemalloc) of the process that writes
    a block build and publishes it: a field 4 times longer (same blocks)
    raises the field by MiBs and the peak by far less than a quarter of
    that (the first build, which compiles the kernels, is not measured).  The complete variant is built by the in-process builder (same
    writing path; the casting of a block is then in the process too): a
    LocalCluster's scheduler lives in the client process and keeps records
    of recent tasks, which would blur the measure."""
    import tracemalloc

    from vizlf import store
    from vizlf import visibility as V
    from vizlf.scene import load_scene

    # Chunks (the client's unit of work with blocks) of 128 KiB: both fields
    # are many chunks long, so that only the field's length differs.
    monkeypatch.setattr(store, "TARGET_CHUNK_BYTES", 128 << 10)
    peaks, sizes = [], []
    for rows in (nu, nu, 4 * nu):
        over = {**BLOCKY, "parameterizations[0].uv.resolution": [rows, 16],
                "parameterizations[0].st.resolution": [st_res, st_res],
                "fields.visibility.nmax": nmax, "fields.visibility.variant": variant,
                "fields.visibility.adaptive.enabled": False}
        scene = load_scene(occluder, over)
        ref = D.SceneRef.of(scene, over)
        D.scene_context(ref)  # this process's caster and cells, made before
        path = tmp_path / f"{len(peaks)}.zarr"
        builder = D.visibility_builder(client if on_cluster else None, ref, path, load=False)
        tracemalloc.start()
        try:
            sf = V.scene_visibility(scene, None, None, path=path, builder=builder)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
        builder.finish()
        assert sf.built and sf.fields[0].variant == variant
        sizes.append(sf.report.raw_bytes)
        # The published file is whole: reused, every checksum verified.
        assert not V.scene_visibility(scene, None, None, path=path).built
    peaks, sizes = peaks[1:], sizes[1:]
    grew = sizes[1] - sizes[0]
    assert grew > 4 << 20, sizes
    assert peaks[1] - peaks[0] < grew / 4, (peaks, sizes)
    assert peaks[1] < sizes[1] / 2, (peaks, sizes)


def test_build_command_interrupted_then_resumed(occluder, tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it)
    during ``vizlf build --workers 2``: exit 130 with one line, every process
    gone, finished blocks kept; the next run casts only the others and gives
    the one-process field."""
    import signal

    from vizlf import visibility as V
    from vizlf.scene import load_scene

    env = {**os.environ, "PYTHONPATH": str(ROOT), "VIZLF_CACHE": str(tmp_path / "cache")}
    out = tmp_path / "cli.zarr"
    args = ["build", str(occluder), "--set", "parameterizations[0].uv.resolution=[16, 16]",
            "--set", "parameterizations[0].st.resolution=[32, 32]", "--out", str(out),
            "--workers", "2"]
    cmd = [sys.executable, "-m", "vizlf", *args]
    p = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    parts = tmp_path / "cli.zarr.parts"
    deadline = time.monotonic() + 240
    while D.finished_blocks(out) < 2:
        assert p.poll() is None and time.monotonic() < deadline, p.stderr.read()
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    t0 = time.monotonic()
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130
    assert time.monotonic() - t0 < 10
    assert err.strip().splitlines()[-1] == "vizlf: interrupted" and "Traceback" not in err
    for _ in range(100):  # the workers go with the client
        if subprocess.run(["pgrep", "-g", str(p.pid)], capture_output=True).returncode:
            break
        time.sleep(0.1)
    else:
        pytest.fail("worker processes outlived the interrupted build")
    kept = D.finished_blocks(out)
    assert not out.exists() and 2 <= kept < 16

    r = run_cli(args, env=env)
    assert r.returncode == 0, r.stderr
    assert "Dask: 2 workers, 2 threads at tcp://127.0.0.1:" in r.stderr
    assert f"blocks: 16 ({16 - kept} cast on the cluster, {kept} reused" in r.stdout
    assert "M rays/s" in r.stdout and not parts.exists()
    scene = load_scene(occluder, {"parameterizations[0].uv.resolution": [16, 16],
                                  "parameterizations[0].st.resolution": [32, 32]})
    local = _local_visibility(scene, tmp_path / "local.zarr")
    got = V.scene_visibility(scene, None, None, path=out)  # reused, not rebuilt
    assert not got.built
    np.testing.assert_array_equal(got.fields[0].cells, local.fields[0].cells)
    np.testing.assert_array_equal(got.fields[0].counts, local.fields[0].counts)
    bad = run_cli(["build", "default", "--workers", "0"], env=env, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip() == ("vizlf: error: --workers: expected an integer from 1 to "
                                  "256, got 0")


# --------------------------------------------------------------------------
# Sweeps

class FakeMeasure:
    """Deterministic measurements; a point in ``die_on`` kills its worker
    process the first time it runs (a marker file remembers it)."""

    def __init__(self, marker_dir=None, die_on=None):
        self.marker_dir = marker_dir
        self.die_on = die_on

    def __call__(self, p):
        if self.die_on is not None and p["uv"] == self.die_on:
            marker = Path(self.marker_dir) / "died"
            if not marker.exists():
                marker.write_text(str(os.getpid()))
                os._exit(1)
        n = p["uv"][0] * (2 if p["filter"] == "uvst" else 1)
        return {"ms_total": 1.0 + n, "holes_pct": 100.0 / n, "ms_brute": 20.0}


GRID = {"uv": [2, 4, 8], "filter": ["none", "uvst"]}
META = {"scene": "fake"}


def _acc(res):
    return [(r["id"], r["values"]["holes_pct"], r["values"]["ms_total"])
            for r in res["points"]]


def test_sweep_on_a_cluster_equals_the_sweep_in_process(client, tmp_path):
    here = S.run_sweep(VIS, GRID, FakeMeasure(), tmp_path / "here", meta=META)
    there = S.run_sweep(VIS, GRID, FakeMeasure(), tmp_path / "there", meta=META,
                        client=client)
    assert _acc(here) == _acc(there)
    assert (tmp_path / "here" / "results.csv").read_text() == \
        (tmp_path / "there" / "results.csv").read_text()
    workers = {r["worker"]["worker"] for r in there["points"]}
    assert workers <= set(client.scheduler_info()["workers"]) and workers
    assert all(r["worker"]["threads"] == 1 and r["worker"]["pid"] != os.getpid()
               for r in there["points"])
    assert {r["worker"]["worker"] for r in here["points"]} == {"local"}
    # The points of one build key (uv) went to one worker, so that it builds
    # their field once; the three keys over both workers.
    by_key: dict = {}
    for r in there["points"]:
        by_key.setdefault(r["params"]["uv"][0], set()).add(r["worker"]["pid"])
    assert all(len(pids) == 1 for pids in by_key.values()), by_key
    assert len(set().union(*by_key.values())) == 2


def test_sweep_points_of_one_geometry_share_cells_and_caster(occluder, tmp_path):
    """Two build keys (uv 2, 4) of one scene in one process: the second
    point's session takes the first's cells and caster (built once, its
    ``cells_s`` the time they took); a scene with other cell grids builds
    its own."""
    from vizlf.cli.cmd_sweep import make_measure
    from vizlf.scene import load_scene
    from vizlf.session import Session

    m = make_measure(VIS, str(occluder), {}, frames=1, size=(16, 16), workdir=tmp_path,
                     threads=1)
    first = m.prepare({"uv": [2, 2]})
    second = m.prepare({"uv": [4, 4]})
    a, b = first["session"], second["session"]
    assert a.scene.hash != b.scene.hash
    assert b.cells is a.cells and b.caster is a.caster and second["cells_s"] == first["cells_s"]
    assert second["sf"].fields[0].cells.shape[:2] == (4, 4)
    other = Session(load_scene(occluder, {"objects[0].grid": [2, 2, 1]}), threads=1)
    assert not other.share_geometry(a) and other.cells is not a.cells
    fewer_threads = Session(load_scene(occluder, {"parameterizations[0].uv.resolution": [3, 3]}))
    assert fewer_threads.share_geometry(a)
    assert fewer_threads.cells is a.cells and fewer_threads.caster is not a.caster


def test_worker_killed_mid_sweep_its_point_is_retried(tmp_path):
    with D.connect(D.ClusterSpec(workers=2)) as c:
        res = S.run_sweep(VIS, GRID, FakeMeasure(tmp_path, die_on=[4, 4]),
                          tmp_path / "out", meta=META, client=c)
    died = int((tmp_path / "died").read_text())
    assert len(res["points"]) == 6 == len(list((tmp_path / "out" / "points").glob("*.json")))
    retried = [r for r in res["points"] if r["params"]["uv"] == [4, 4]]
    assert len(retried) == 2 and all(r["worker"]["pid"] != died for r in retried)
    assert _acc(res) == _acc(S.run_sweep(VIS, GRID, FakeMeasure(), tmp_path / "ref",
                                         meta=META))


def test_point_that_kills_every_worker_is_one_clear_error(tmp_path):
    import dask

    class Deadly(FakeMeasure):
        def __call__(self, p):
            os._exit(1)

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with D.connect(D.ClusterSpec(workers=2)) as c:
            with pytest.raises(DistributedError, match=r"a task failed on every worker "
                                                         r"it was sent to"):
                S.run_sweep(VIS, {"uv": [2], "filter": ["none"]}, Deadly(), tmp_path,
                            meta=META, client=c)


class SlowMeasure(FakeMeasure):
    def __call__(self, p):
        time.sleep(0.3)
        return super().__call__(p)


def test_ctrl_c_cancels_the_points_and_leaves_only_whole_results(client, tmp_path):
    def interrupt(done, total):
        if done >= 1:
            raise KeyboardInterrupt

    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        S.run_sweep(VIS, GRID, SlowMeasure(), tmp_path, meta=META, progress=interrupt,
                    client=client)
    assert time.perf_counter() - t0 < 10
    files = list((tmp_path / "points").iterdir())
    assert 1 <= len(files) < 6
    assert all(f.suffix == ".json" and json.loads(f.read_text())["values"] for f in files)
    time.sleep(0.5)
    assert not client.processing() or not any(client.processing().values())
    res = S.run_sweep(VIS, GRID, FakeMeasure(), tmp_path, meta=META, client=client)
    assert len(res["points"]) == 6


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sweep_through_dask_scheduler_and_worker_commands(occluder, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "VIZLF_CACHE": str(tmp_path / "cache")}
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    bindir = Path(sys.executable).parent
    procs = [subprocess.Popen([str(bindir / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([str(bindir / "dask"), "worker", address,
                                       "--nworkers", "1", "--nthreads", "1",
                                       "--no-dashboard", "--host", "127.0.0.1"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "sweep"
        r = run_cli(["sweep", occluder, "--technique", "visibility", "--param", "uv=2",
                     "--out", out, "--frames", "1", "--size", "32x32", "--no-plots",
                     "--scheduler", address], env=env)
        assert r.returncode == 0, r.stderr
        assert f"at {address}" in r.stderr
        res = json.loads((out / "results.json").read_text())
        assert len(res["points"]) == 1
        for p in res["points"]:
            assert p["worker"]["worker"].startswith("tcp://127.0.0.1:")
            assert p["worker"]["threads"] == 1
            assert 0 <= p["values"]["holes_pct"] <= 100 and p["values"]["ms_total"] > 0
        assert not (out / ".work").exists()
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


# --------------------------------------------------------------------------
# The benchmark

def test_bench_distributed_table_and_json(occluder, tmp_path):
    """``--json -``: stdout is the JSON alone, the tables go to stderr."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "VIZLF_CACHE": str(tmp_path / "cache")}
    # One worker: the cluster code path of any size, in one process less
    # (each worker imports the renderer and compiles the kernels).
    r = run_cli(["bench", "distributed", occluder, "--workers", "1", "--repeats", "1",
                 "--sweep-param", "uv=2,4", "--frames", "1", "--size", "32x32", "--json", "-"],
                env=env, timeout=400)
    assert r.returncode == 0, r.stderr
    assert "| in process" in r.stderr and "| 1 worker " in r.stderr
    data = json.loads(r.stdout)
    builds = {b["setting"]: b for b in data["builds"]}
    assert set(builds) == {"in process", "1 worker"}
    assert all(b["identical"] and b["median_s"] > 0 and b["rays"] == 4 * 4 * 8 * 8 * 16
               for b in builds.values())
    assert builds["1 worker"]["speedup"] == 1.0 and 0 < builds["1 worker"]["efficiency"] <= 1
    # Rays per CPU second of the worker: at least its rays per wall second.
    assert builds["1 worker"]["rays_per_cpu_s"] >= 0.9 * builds["1 worker"]["rays_per_s"]
    assert builds["in process"]["rays_per_cpu_s"] is None
    sweeps = {s["setting"]: s for s in data["sweep"]}
    assert sweeps["1 worker"]["points"] == 2 and sweeps["1 worker"]["identical"]
    assert sweeps["in process"]["workers_used"] == 1
    bad = run_cli(["bench", "distributed", occluder, "--workers", "2,x"], env=env, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip() == ("vizlf: error: --workers: expected N,M,... positive "
                                  "integers, got '2,x'")
