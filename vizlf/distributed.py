"""Sweeps and field builds on Dask (``dask.distributed``), locally by default.

Two kinds of work leave the command's process:

- **sweep points** (:func:`vizlf.evaluation.sweep.run_sweep` with a
  client): each point is one task; the client writes each finished point's
  JSON atomically, so the directory stays resumable exactly as in one
  process;
- **field blocks** (:func:`visibility_builder`, :func:`lightfield_builder`):
  a build is split into tiles of ``(u, v)`` samples (all of ``s, t``) shaped
  like the zarr chunks of the field's largest array (:func:`vizlf.store.default_chunks`);
  a worker casts the lines of one tile and returns its values; the client
  writes each tile atomically into ``<field>.parts/`` and, once all are
  there, assembles the arrays and saves the field with :mod:`vizlf.store`
  as a one-process build would.  Each sample depends only on its own lines
  (:func:`vizlf.visibility.visibility_samples`,
  :func:`vizlf.lightfield.lightfield_samples`), so the field is bit-identical
  to the one-process build; an interrupted build keeps its finished tiles.

Inputs reach workers by content: a :class:`SceneRef` (scene path, overrides
and the scene's hash over every input value and mesh byte); each worker
loads the scene itself, checks the hash, and builds its own Embree caster
and cell grids once per process.  No live Embree or VTK object is ever sent.

Workers run one thread each by default, and the casters use the worker's
thread count, so parallel points do not distort each other's timings.
A lost worker's task is rescheduled by the Dask scheduler on another worker
(up to Dask's ``distributed.scheduler.allowed-failures``); Ctrl-C cancels
every pending future.  See ``docs/scaling.md``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import os
import re
import signal
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from vizlf._io import atomic_write_bytes, atomic_write_json, remove_tree
from vizlf._signals import sigint_blocked_for_children
from vizlf.errors import DistributedError

#: Bounds of what a command line may ask for (each worker is a process).
MAX_WORKERS = 256
MAX_THREADS = 256
_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx)://[^\s/]+(:\d+)?$")
#: Seconds to wait for a scheduler and for a local cluster's workers.
CONNECT_TIMEOUT_S = 30.0
PARTS_FORMAT = "vizlf-build-parts"


@dataclass(frozen=True)
class ClusterSpec:
    """Where work runs.

    ``workers == 1`` and no ``scheduler``: in the calling process (no Dask)
    unless ``cluster``; ``workers > 1``: a local cluster of that many worker
    processes with ``threads`` threads each; ``scheduler``: an existing
    cluster at that address (``workers`` is then ignored).
    """

    workers: int = 1
    scheduler: str | None = None
    threads: int = 1
    cluster: bool = False  # a local cluster even for one worker (benchmarks)

    @property
    def in_process(self) -> bool:
        return self.scheduler is None and self.workers == 1 and not self.cluster


def check_cluster(workers=1, scheduler=None, threads=1) -> ClusterSpec:
    """Validate ``--workers``, ``--scheduler`` and ``--threads-per-worker``."""
    for name, v, top in (("--workers", workers, MAX_WORKERS),
                         ("--threads-per-worker", threads, MAX_THREADS)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= top:
            raise DistributedError(f"{name}: expected an integer from 1 to {top}, got {v!r}")
    if scheduler is not None and not _ADDRESS.match(str(scheduler)):
        raise DistributedError(f"--scheduler: expected an address such as "
                               f"tcp://host:8786, got {scheduler!r}")
    return ClusterSpec(int(workers), None if scheduler is None else str(scheduler),
                       int(threads))


@contextlib.contextmanager
def connect(spec: ClusterSpec) -> Iterator:
    """A ``distributed.Client`` for ``spec`` (None when it runs in process);
    a local cluster is started on 127.0.0.1 and always shut down."""
    if spec.in_process:
        yield None
        return
    import dask
    from distributed import Client, LocalCluster

    cluster = None
    try:
        # Workers killed by the nanny must not hang the client for minutes.
        with dask.config.set({"distributed.comm.timeouts.connect": "10s"}):
            if spec.scheduler is not None:
                try:
                    client = Client(spec.scheduler, timeout=CONNECT_TIMEOUT_S)
                except (OSError, TimeoutError) as exc:
                    raise DistributedError(f"--scheduler {spec.scheduler}: cannot connect "
                                           f"({' '.join(str(exc).split())[:200]})") from None
            else:
                # A Ctrl-C reaches the whole process group: only the client
                # acts on it (it cancels the tasks and stops the workers)
                # instead of every worker printing a traceback.  Blocked,
                # not ignored, so that the client still ends at once on a
                # SIGINT sent to it alone while the cluster starts.
                with sigint_blocked_for_children():
                    cluster = LocalCluster(
                        n_workers=spec.workers, threads_per_worker=spec.threads,
                        processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                        # Compiled kernels, BLAS and Mesa's software renderer
                        # would otherwise start one thread per core in every
                        # worker.
                        env={"NUMBA_NUM_THREADS": str(spec.threads),
                             "OMP_NUM_THREADS": str(spec.threads),
                             "LP_NUM_THREADS": str(spec.threads)},
                        silence_logs=40)
                client = Client(cluster, timeout=CONNECT_TIMEOUT_S)
                # Also those a nanny restarts: none outlives this process, even
                # one killed by SIGKILL or ended by vizlf's signal watchdog.
                client.register_plugin(_die_with_client(os.getpid()))
    except BaseException:
        _silence_dask_logs()  # (a cluster interrupted while it starts, too)
        if cluster is not None:
            _kill_workers(cluster)
            cluster.close()
        raise
    try:
        yield client
    except BaseException:
        # Interrupted or failed: the tasks still running are of no use, and a
        # graceful shutdown would wait for them (seconds); stop at once.
        if cluster is not None:
            _kill_workers(cluster)
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _die_with_client(pid: int):
    """A worker plugin: each local worker is killed when the client process
    dies (:func:`vizlf._signals.die_with_parent`).  Made on use, so that
    importing this module does not import Dask."""
    from distributed import WorkerPlugin

    class DieWithClient(WorkerPlugin):
        name = "vizlf-die-with-client"

        def setup(self, worker) -> None:
            from vizlf._signals import die_with_parent
            die_with_parent(pid)

    return DieWithClient()


def _silence_dask_logs() -> None:
    """After an interruption the scheduler and nannies of this process
    would log each closed connection with a traceback (through asyncio's
    handler, too: "Future exception was never retrieved"); the user asked
    for the stop, so they are silenced."""
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _kill_workers(cluster) -> None:
    """SIGKILL the worker processes of a local cluster (ours, and they write
    no file: results only reach files through the client), silencing the
    connections' tracebacks (:func:`_silence_dask_logs`)."""
    _silence_dask_logs()
    for nanny in list(getattr(cluster, "workers", {}).values()):
        nanny.auto_restart = False  # else the nanny starts them again
        proc = getattr(getattr(nanny, "process", None), "process", None)
        pid = getattr(proc, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def describe(client) -> str:
    """``3 workers, 3 threads at tcp://...`` plus the dashboard when there is one."""
    info = client.scheduler_info()
    workers = info.get("workers", {})
    threads = sum(int(w.get("nthreads", 0)) for w in workers.values())
    text = f"Dask: {len(workers)} workers, {threads} threads at {client.scheduler.address}"
    if "dashboard" in info.get("services", {}):
        text += f"; dashboard {client.dashboard_link}"
    return text


def worker_info() -> dict:
    """Who runs the current task: Dask worker address (``local`` outside
    Dask), host name, process id and threads."""
    try:
        from distributed import get_worker
        w = get_worker()
        address, threads = w.address, int(w.state.nthreads)
    except (ImportError, ValueError):
        address, threads = "local", None
    return {"worker": address, "host": socket.gethostname(), "pid": os.getpid(),
            "threads": threads}


def worker_threads() -> int | None:
    """The thread count of the current Dask worker (None outside Dask)."""
    return worker_info()["threads"]


def run_tasks(client, fn: Callable, items: Sequence, on_result: Callable,
              groups: Sequence | None = None, window: int | None = None) -> None:
    """Run ``fn(item)`` for every item on the cluster; ``on_result(i, result)``
    in the client, in completion order.

    ``window``: at most that many tasks submitted and not yet handled, each
    result fetched only when ``on_result`` is ready for it (a field's
    blocks: the client then holds one block, the workers a window of them,
    however fast they cast).  Otherwise all are submitted at once and their
    results fetched as they finish.

    ``groups`` (one hashable per item): items of one group prefer one
    worker, in their order, so that what a worker keeps between tasks (a
    sweep's field built for one build key) serves the whole group; groups
    are spread over the workers, largest first, and any worker may take a
    task whose preferred worker is gone or busy elsewhere.

    Any exception (a task's own, Ctrl-C, one raised by ``on_result``) cancels
    the futures not yet finished before it propagates; results handled so far
    stay handled.  A task whose worker died is rerun by the scheduler; one
    that killed too many workers raises :class:`DistributedError`.
    """
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    items = list(items)
    if window is not None:
        _run_window(client, fn, items, on_result, window)
        return
    workers = sorted(client.scheduler_info().get("workers", {}))
    if groups is None or len(workers) < 2:
        futures = client.map(fn, items, pure=False)
    else:
        members: dict = {}
        for i, g in enumerate(groups):
            members.setdefault(g, []).append(i)
        load = dict.fromkeys(workers, 0)
        futures = [None] * len(items)
        for g in sorted(members, key=lambda g: -len(members[g])):
            w = min(workers, key=lambda w: (load[w], w))
            load[w] += len(members[g])
            mine = members[g]
            for i, f in zip(mine, client.map(fn, [items[i] for i in mine], pure=False,
                                             workers=[w], allow_other_workers=True)):
                futures[i] = f
    index = {f.key: i for i, f in enumerate(futures)}
    try:
        for fut, result in as_completed(futures, with_results=True):
            on_result(index[fut.key], result)
    except KilledWorker as exc:
        raise DistributedError(f"a task failed on every worker it was sent to "
                               f"(workers died while running it): {exc}") from None
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending, force=True)


def _run_window(client, fn: Callable, items: list, on_result: Callable, window: int) -> None:
    """:func:`run_tasks` with at most ``window`` tasks not yet handled."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    running: dict = {}
    queue = as_completed()
    following = iter(range(len(items)))

    def submit() -> None:
        i = next(following, None)
        if i is not None:
            f = client.submit(fn, items[i], pure=False)
            running[f.key] = (i, f)
            queue.add(f)

    for _ in range(max(1, int(window))):
        submit()
    try:
        for fut in queue:
            i, _ = running.pop(fut.key)
            result = fut.result()
            fut.release()  # the worker may forget it
            submit()
            on_result(i, result)
            del result
    except KilledWorker as exc:
        raise DistributedError(f"a task failed on every worker it was sent to "
                               f"(workers died while running it): {exc}") from None
    finally:
        pending = [f for _, f in running.values() if not f.done()]
        if pending:
            client.cancel(pending, force=True)


# --------------------------------------------------------------------------
# Scene content on workers.

@dataclass(frozen=True)
class SceneRef:
    """A scene by content: the path and overrides to load, and the hash the
    loaded scene must have (every input value and mesh byte)."""

    path: str
    overrides: str  # JSON, sorted keys
    hash: str

    @classmethod
    def of(cls, scene, overrides=None) -> "SceneRef":
        return cls(str(Path(scene.path).resolve()),
                   json.dumps(dict(overrides or {}), sort_keys=True), scene.hash)


_CONTEXTS: dict = {}


def scene_context(ref: SceneRef) -> dict:
    """This process's ``{"scene", "caster", "cells"}`` of ``ref``, built once.

    Raises DistributedError when the files this worker sees give another
    scene than the client's (another checkout, edited meshes).
    """
    ctx = _CONTEXTS.get(ref)
    if ctx is None:
        from vizlf.geometry.raycast import RayCaster
        from vizlf.scene import load_scene

        scene = load_scene(ref.path, json.loads(ref.overrides))
        if scene.hash != ref.hash:
            raise DistributedError(
                f"worker on {socket.gethostname()}: {ref.path} gives a scene with hash "
                f"{scene.hash[:12]}..., the client's is {ref.hash[:12]}...; every worker "
                f"must see the same scene and mesh files")
        ctx = {"scene": scene, "caster": RayCaster(scene.meshes, threads=worker_threads()),
               "cells": None}
        # One scene at a time per worker: a sweep moves from scene to scene.
        for old in _CONTEXTS.values():
            old["caster"].close()
        _CONTEXTS.clear()
        _CONTEXTS[ref] = ctx
    if ctx["cells"] is None:
        ctx["cells"] = ctx["scene"].build_cells()
    return ctx


# --------------------------------------------------------------------------
# Block builds.

def tiles(shape: Sequence[int], chunks: Sequence[int]) -> list[tuple[int, int, int, int]]:
    """The ``(u0, u1, v0, v1)`` tiles of a ``(nu, nv, ...)`` field cut into
    ``chunks[:2]`` tiles, in C order."""
    nu, nv = int(shape[0]), int(shape[1])
    cu, cv = int(chunks[0]), int(chunks[1])
    return [(u, min(u + cu, nu), v, min(v + cv, nv))
            for u in range(0, nu, cu) for v in range(0, nv, cv)]


def tile_indices(shape: Sequence[int], tile) -> np.ndarray:
    """(m, 4) sample indices of a tile, C order within it (so that values
    reshape to ``(u1-u0, v1-v0, ns, nt, ...)``)."""
    u0, u1, v0, v1 = tile
    grids = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1), np.arange(shape[2]),
                        np.arange(shape[3]), indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


#: Blocks submitted and not yet written, per worker thread: each thread has
#: its next block queued while the client writes one.
BLOCKS_IN_FLIGHT = 2
#: Fewer chunk tiles than this and each is cut into rows of one u, so that a
#: small field still spreads over a few workers (and resumes in steps).
MIN_BLOCKS = 16


def block_tiles(layout: dict[str, tuple[tuple, np.dtype]], rows: bool = False) -> list:
    """Tiles aligned with the zarr chunks of the array with the most bytes
    per sample (the smallest chunks): a block is one chunk, or one u row of
    a chunk when the field has fewer than :data:`MIN_BLOCKS` chunks or
    ``rows`` (then each block is a contiguous range of samples in C order);
    a block never straddles two chunks of that array."""
    from vizlf.store import default_chunks

    if not layout:
        return []
    name = max(layout, key=lambda n: (np.dtype(layout[n][1]).itemsize
                                      * int(np.prod(layout[n][0][4:], dtype=np.int64)), n))
    shape, dtype = layout[name]
    out = tiles(shape, default_chunks(shape, np.dtype(dtype).itemsize))
    if rows or len(out) < MIN_BLOCKS:
        out = [(u, u + 1, v0, v1) for u0, u1, v0, v1 in out for u in range(u0, u1)]
    return out


class BlockStore:
    """The working directory of one build (``<field>.parts``), named by a
    manifest of the build's inputs: finished blocks held as atomically
    written ``.npz`` files (no pickle), markers of the blocks already
    written into the field being built, and that field's staging directory
    (:class:`vizlf.store.FieldWriter`).

    A directory without vizlf's manifest is refused, never emptied; one of
    another build (other inputs) is emptied of its own files.
    """

    def __init__(self, directory, key: str, arrays: dict[str, tuple[tuple, np.dtype]]):
        self.dir = Path(directory)
        self.key = key
        self.arrays = {n: (tuple(int(x) for x in s), np.dtype(d)) for n, (s, d) in
                       arrays.items()}
        manifest = {"format": PARTS_FORMAT, "key": key,
                    "arrays": {n: [list(s), d.str] for n, (s, d) in self.arrays.items()}}
        path = self.dir / "build.json"
        if self.dir.exists():
            try:
                old = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = None
            if not isinstance(old, dict) or old.get("format") != PARTS_FORMAT:
                raise DistributedError(f"{self.dir}: exists and is not a vizlf build "
                                       f"directory; move it away")
            if old != manifest:
                self._clear()
        if not path.is_file() or json.loads(path.read_text(encoding="utf-8")) != manifest:
            atomic_write_json(path, manifest)

    @property
    def staging(self) -> Path:
        """Where the field is written chunk by chunk before it is published."""
        return self.dir / "field"

    def _path(self, block: int) -> Path:
        return self.dir / f"block-{block:06d}.npz"

    def _marker(self, block: int) -> Path:
        return self.dir / f"done-{block:06d}"

    def write(self, block: int, values: dict[str, np.ndarray]) -> None:
        buf = io.BytesIO()
        np.savez(buf, **values)
        atomic_write_bytes(self._path(block), buf.getvalue())

    def read(self, block: int, expected: dict[str, tuple]) -> dict | None:
        """The values of a finished block, or None if it is missing or does
        not hold ``expected`` ``{name: (shape, dtype)}`` (then it is redone);
        a None in a shape is a length known only once the block is cast."""
        path = self._path(block)
        try:
            with np.load(path, allow_pickle=False) as z:
                out = {n: z[n] for n in expected}
        except (OSError, ValueError, KeyError, EOFError):
            return None
        for n, (shape, dtype) in expected.items():
            if out[n].dtype != np.dtype(dtype) or out[n].ndim != len(shape) or any(
                    want is not None and got != want for got, want in zip(out[n].shape, shape)):
                return None
        return out

    def drop(self, block: int) -> None:
        """Forget a block's ``.npz`` (its values are in the field now)."""
        self._path(block).unlink(missing_ok=True)

    def mark(self, block: int) -> None:
        """Record that a block's values are in the staged field."""
        atomic_write_bytes(self._marker(block), b"")

    def unmark(self, block: int) -> None:
        self._marker(block).unlink(missing_ok=True)

    def marked(self) -> set[int]:
        return {int(p.name[5:]) for p in self.dir.glob("done-[0-9]*")}

    def held(self) -> int:
        """Blocks finished so far (held as ``.npz`` or written to the field)."""
        return len(list(self.dir.glob("block-*.npz"))) + len(self.marked())

    def _clear(self) -> None:
        for p in [*self.dir.glob("block-*.npz"), *self.dir.glob("done-[0-9]*")]:
            p.unlink()
        remove_tree(self.staging)

    def remove(self) -> None:
        """Delete this build's files (after the field is published)."""
        self._clear()
        (self.dir / "build.json").unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            self.dir.rmdir()


def finished_blocks(field_path) -> int:
    """Blocks an interrupted build of ``field_path`` has kept."""
    d = parts_dir(field_path)
    return len(list(d.glob("block-*.npz"))) + len(list(d.glob("done-[0-9]*")))


@dataclass
class BlockBuild:
    """What a block build did: blocks in all, reused from an interrupted
    build, computed now; ``seconds`` the client's wall time,
    ``busy_seconds`` the sum of the blocks' times inside their workers,
    ``cpu_seconds`` the CPU time their processes spent on them (what the
    machine's other load does not inflate, when a worker has one thread)."""

    blocks: int = 0
    reused: int = 0
    computed: int = 0
    seconds: float = 0.0
    busy_seconds: float = 0.0
    cpu_seconds: float = 0.0


def _timed(fn: Callable, item) -> tuple[dict, float, float]:
    """``fn(item)``, its wall time and the CPU time of the process that ran it."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(item)
    return out, time.perf_counter() - t0, time.process_time() - c0


def run_blocks(client, fn: Callable, items: Sequence, todo: Sequence[int],
               place: Callable[[int, dict], None], stats: BlockBuild) -> None:
    """``fn(items[i])`` for every block ``i`` of ``todo`` on the cluster (or
    here when ``client`` is None); ``place(i, values)`` in the client as each
    arrives (it writes the block, so the client holds one block at a time)."""

    def done(j: int, result: tuple[dict, float]) -> None:
        values, seconds, cpu = result
        stats.busy_seconds += seconds
        stats.cpu_seconds += cpu
        place(todo[j], values)
        stats.computed += 1

    task = partial(_timed, fn)
    if client is None:
        for j, i in enumerate(todo):
            done(j, task(items[i]))
    else:
        threads = sum(int(w.get("nthreads", 1))
                      for w in client.scheduler_info().get("workers", {}).values())
        run_tasks(client, task, [items[i] for i in todo], done,
                  window=BLOCKS_IN_FLIGHT * max(threads, 1))


def parts_dir(field_path) -> Path:
    """Where the finished blocks of a build of ``field_path`` are kept."""
    p = Path(field_path)
    return p.with_name(p.name + ".parts")


def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def _region(tile) -> tuple[slice, slice]:
    u0, u1, v0, v1 = tile
    return slice(u0, u1), slice(v0, v1)


def _overlaps(tile, chunks) -> bool:
    """Whether a tile meets the first chunk (``[0:c0, 0:c1]``) of an array."""
    return tile[0] < chunks[0] and tile[2] < chunks[1]


class _Builder:
    """Shared part of the block builders: the cluster, the parts directory,
    the stats, the field written chunk by chunk (:attr:`writer`, published
    by :func:`vizlf.store.load_or_build`) and the parts' removal once it is.

    ``load``: whether the caller gets the published field back in memory
    (False for ``vizlf build``, whose client then never holds more than a
    block, whatever the field's size)."""

    def __init__(self, client, ref: SceneRef, field_path, *, load: bool = True):
        self.client = client
        self.ref = ref
        self.dir = parts_dir(field_path)
        self.load = load
        self.stats = BlockBuild()
        self.store: BlockStore | None = None
        self.writer = None

    def finish(self) -> None:
        """Remove the build's working files (call after the field is saved)."""
        if self.store is not None:
            self.store.remove()

    def _start(self, key, layout, n_blocks: int) -> BlockStore:
        self.stats = BlockBuild(blocks=n_blocks)
        self.store = BlockStore(self.dir, key, layout)
        return self.store

    def _counter(self, samples_of, n_samples, progress):
        done = {"samples": 0}

        def advance(i: int) -> None:
            done["samples"] += samples_of[i]
            if progress is not None:
                progress(done["samples"], n_samples)
        return advance

    def _write_tiles(self, key, layout, fn, tasks, tiles_of, expected, samples_of,
                     n_samples, progress) -> None:
        """Cast the tiles (block ``i`` holds the arrays named in
        ``expected[i]`` at ``tiles_of[i]``) and write each into its chunks of
        the staged field as it arrives.  The shuffle of each array is chosen
        from its first chunk (as :func:`vizlf.store.save_field` does), so
        the blocks that arrive before the first chunk of every array is
        complete wait as ``.npz`` files; an interrupted build keeps what it
        wrote (markers) and checks that it is there and decodes before it resumes."""
        from vizlf._signals import deferred
        from vizlf.store import FieldWriter, default_chunks

        t0 = time.perf_counter()
        store = self._start(key, layout, len(tasks))
        writer = FieldWriter(store.staging, load=self.load)
        writer.names = list(layout)
        chunks = {n: default_chunks(s, d.itemsize) for n, (s, d) in layout.items()}
        first = {n: [i for i, t in enumerate(tiles_of) if n in expected[i]
                     and _overlaps(t, chunks[n])] for n in layout}
        ready = all(writer.has(n) for n in layout)
        done = store.marked() if ready else set()
        for i in sorted(done):
            try:
                for n in expected[i]:
                    writer.read(n, _region(tiles_of[i]))
            except Exception:  # a damaged chunk: its blocks are cast again
                store.unmark(i)
                done.discard(i)
        waiting = {i for i in range(len(tasks)) if i not in done
                   and store.read(i, expected[i]) is not None}
        advance = self._counter(samples_of, n_samples, progress)

        def put(i: int, values: dict) -> None:
            with deferred():  # a block is in the field and marked, or not at all
                for n, v in values.items():
                    writer.write(n, _region(tiles_of[i]), v)
                store.mark(i)
            store.drop(i)

        def settle() -> None:
            """Once the first chunk of every array can be made: create the
            arrays, then write the waiting blocks."""
            nonlocal ready
            if not ready:
                missing = [n for n in layout if not writer.has(n)]
                if any(i not in waiting for n in missing for i in first[n]):
                    return
                for n in missing:
                    shape, dtype = layout[n]
                    head = tuple(min(c, s) for c, s in zip(chunks[n], shape))
                    a = np.zeros(head, dtype)
                    for i in first[n]:
                        u0, u1, v0, v1 = tiles_of[i]
                        part = store.read(i, {n: expected[i][n]})[n]
                        a[u0:min(u1, head[0]), v0:min(v1, head[1])] = \
                            part[:head[0] - u0, :head[1] - v0]
                    writer.create(n, shape, dtype, a)
                ready = True
            for i in sorted(waiting):
                put(i, store.read(i, expected[i]))
            waiting.clear()

        def place(i: int, values: dict) -> None:
            if ready:
                put(i, values)
            else:
                store.write(i, values)
                waiting.add(i)
                settle()
            advance(i)

        for i in sorted(done | waiting):
            advance(i)
        self.stats.reused = len(done | waiting)
        todo = [i for i in range(len(tasks)) if i not in done and i not in waiting]
        settle()
        run_blocks(self.client, fn, tasks, todo, place, self.stats)
        self.writer = writer
        self.stats.seconds = time.perf_counter() - t0


class _Appender:
    """Values of a 1-D array of known length appended in order and written
    to the staged field one whole chunk at a time (the first chosing the
    shuffle): memory of one chunk plus what one append brings."""

    def __init__(self, writer, name: str, n: int, dtype):
        from vizlf.store import default_chunks

        self.writer, self.name, self.n, self.dtype = writer, name, int(n), np.dtype(dtype)
        self.chunk = default_chunks((self.n,), self.dtype.itemsize)[0]
        self.parts: list = []
        self.buffered = 0
        self.at = 0

    def add(self, values: np.ndarray) -> None:
        self.parts.append(np.asarray(values, self.dtype))
        self.buffered += len(values)
        while self.buffered >= self.chunk:
            a = np.concatenate(self.parts)
            self._put(a[:self.chunk])
            self.parts, self.buffered = [a[self.chunk:]], len(a) - self.chunk

    def _put(self, a: np.ndarray) -> None:
        if self.at == 0:
            self.writer.create(self.name, (self.n,), self.dtype, a[:self.chunk])
        if len(a):
            self.writer.write(self.name, (slice(self.at, self.at + len(a)),), a)
        self.at += len(a)

    def close(self) -> None:
        if self.at == 0 or self.buffered:
            self._put(np.concatenate(self.parts or [np.zeros(0, self.dtype)]))
        if self.at != self.n:
            raise DistributedError(f"{self.name}: {self.at} values for {self.n}")


def _visibility_block(task) -> dict:
    """Worker side: the cells and counts of one tile of one parameterization."""
    from vizlf.visibility.build import visibility_samples

    ref, i, tile, nmax, sub_uv, sub_st = task
    ctx = scene_context(ref)
    p = ctx["scene"].parameterizations[i]
    idx = tile_indices(p.shape, tile)
    cells, counts = visibility_samples(ctx["caster"], ctx["cells"], p, idx, nmax=nmax,
                                       sub_uv=sub_uv, sub_st=sub_st)
    shape = (tile[1] - tile[0], tile[3] - tile[2]) + p.shape[2:] + (nmax,)
    return {f"cells_{i}": cells.reshape(shape), f"counts_{i}": counts.reshape(shape)}


def _complete_block(task) -> dict:
    """Worker side: the complete cell sets of one contiguous sample range."""
    from vizlf.visibility.build import complete_samples

    ref, i, start, stop, sub_uv, sub_st, adaptive = task
    ctx = scene_context(ref)
    curve: list = []
    offsets, ids, counts, lines = complete_samples(
        ctx["caster"], ctx["cells"], ctx["scene"].parameterizations[i], i, start, stop,
        sub_uv=sub_uv, sub_st=sub_st, adaptive=adaptive, curve=curve)
    return {"offsets": offsets, "ids": ids, "counts": counts, "lines": lines,
            "curve": np.asarray(curve, dtype=np.int64)}


@dataclass(frozen=True)
class StagedField:
    """What the caller of a block build learns of each field without
    reading it (:func:`vizlf.visibility.field_params` reads these)."""

    parameterization: object
    nmax: int
    sub_uv: int
    sub_st: int
    variant: str


class visibility_builder(_Builder):
    """The builder of :func:`vizlf.visibility.scene_visibility` that casts
    blocks on the cluster of ``client`` (None: in this process, still
    resumable) for the scene ``ref`` and writes them into the field's
    chunks as they arrive: drop-ins for
    :func:`vizlf.visibility.build.build_visibility` and
    :func:`~vizlf.visibility.build.build_complete` that return
    :class:`StagedField` descriptions (the field itself is :attr:`writer`).
    The caster and cells they are given are not used (workers build their
    own)."""

    def build_complete(self, caster, scene_cells, parameterizations, *, sub_uv=3, sub_st=3,
                       adaptive=None, memory_limit=None, progress=None, batch_rays=1 << 20):
        """Complete sets in blocks of consecutive samples: the tiles of
        :func:`block_tiles` cut to one u each, contiguous in C order.  Each
        block's CSR piece waits as a ``.npz``; once all are cast (the
        entries' total is then known, and with it the chunks), one pass in
        order writes the offsets (shifted by the entries before), ids,
        counts and lines chunk by chunk, holding one block and one chunk of
        each array at a time."""
        from vizlf.store import FieldWriter
        from vizlf.visibility.build import BuildStats, check_complete

        est, ad = check_complete(parameterizations, sub_uv, sub_st, adaptive, memory_limit,
                                 batch_rays)
        sub_uv, sub_st = int(sub_uv), int(sub_st)
        layout, tasks, expected, samples = {}, [], [], []
        for i, p in enumerate(parameterizations):
            shape = p.shape + (1,)
            layout[f"sets_{i}"] = (shape, np.dtype(np.int32))
            per_u = int(np.prod(p.shape[1:]))
            for u0, u1, v0, v1 in block_tiles({"sets": layout[f"sets_{i}"]}, rows=True):
                inner = int(np.prod(p.shape[2:]))
                start, stop = u0 * per_u + v0 * inner, u0 * per_u + v1 * inner
                tasks.append((self.ref, i, start, stop, sub_uv, sub_st, ad))
                m = stop - start
                expected.append({"offsets": ((m + 1,), np.int64), "ids": ((None,), np.int32),
                                 "counts": ((None,), np.uint16), "lines": ((m,), np.uint16),
                                 "curve": ((None,), np.int64)})
                samples.append(m)
        key = _key("complete", self.ref.hash, sub_uv, sub_st, sorted(dataclasses.asdict(ad).items()),
                   [list(p.shape) for p in parameterizations])
        t0 = time.perf_counter()
        store = self._start(key, layout, len(tasks))
        advance = self._counter(samples, est.samples, progress)
        todo = []
        for i in range(len(tasks)):
            if store.read(i, {"offsets": expected[i]["offsets"]}) is None:
                todo.append(i)
            else:
                self.stats.reused += 1
                advance(i)

        def place(i: int, values: dict) -> None:
            store.write(i, values)
            advance(i)

        run_blocks(self.client, _complete_block, tasks, todo, place, self.stats)
        remove_tree(store.staging)  # an interrupted final pass starts again
        writer = FieldWriter(store.staging, load=self.load)
        fields, names, curve, rays, top = [], [], [], 0, 0
        for i, p in enumerate(parameterizations):
            mine = [j for j, t in enumerate(tasks) if t[1] == i]
            entries = 0
            for j in mine:
                v = store.read(j, expected[j])
                if v is None:
                    raise DistributedError(f"{store.dir}: block {j} went missing during "
                                           f"the build; run it again")
                entries += int(v["offsets"][-1])
            out = {"offsets": _Appender(writer, f"offsets_{i}", p.n_samples + 1, np.int64),
                   "ids": _Appender(writer, f"ids_{i}", entries, np.int32),
                   "counts": _Appender(writer, f"counts_{i}", entries, np.uint16),
                   "lines": _Appender(writer, f"lines_{i}", p.n_samples, np.uint16)}
            out["offsets"].add(np.zeros(1, np.int64))
            base, widest = 0, 0
            for j in mine:
                v = store.read(j, expected[j])
                out["offsets"].add(v["offsets"][1:] + base)
                base += int(v["offsets"][-1])
                widest = max(widest, int(np.diff(v["offsets"]).max(initial=0)))
                for n in ("ids", "counts", "lines"):
                    out[n].add(v[n])
                rays += int(v["lines"].sum(dtype=np.int64))
                top = max(top, int(v["lines"].max(initial=0)))
                curve += [0] * (len(v["curve"]) - len(curve))
                for r, n in enumerate(v["curve"]):
                    curve[r] += int(n)
            for a in out.values():
                a.close()
            names += [f"{n}_{i}" for n in ("offsets", "ids", "counts", "lines")]
            fields.append(StagedField(p, widest, sub_uv, sub_st, "complete"))
        writer.names = names
        self.writer = writer
        self.stats.seconds = time.perf_counter() - t0
        return fields, BuildStats(rays, est.samples, tuple(curve), top)

    def build_visibility(self, caster, scene_cells, parameterizations, *, nmax=1, sub_uv=3,
                         sub_st=3, memory_limit=None, progress=None, batch_rays=1 << 20):
        """The thesis's fixed field in blocks of :func:`block_tiles`."""
        from vizlf.visibility.build import check_build

        est = check_build(parameterizations, nmax, sub_uv, sub_st, memory_limit, batch_rays)
        nmax, sub_uv, sub_st = int(nmax), int(sub_uv), int(sub_st)
        layout, tasks, tiles_of, expected, samples = {}, [], [], [], []
        for i, p in enumerate(parameterizations):
            shape = p.shape + (nmax,)
            layout[f"cells_{i}"] = (shape, np.dtype(np.int32))
            layout[f"counts_{i}"] = (shape, np.dtype(np.uint16))
            for tile in block_tiles({f"cells_{i}": layout[f"cells_{i}"]}):
                tshape = (tile[1] - tile[0], tile[3] - tile[2]) + shape[2:]
                tasks.append((self.ref, i, tile, nmax, sub_uv, sub_st))
                tiles_of.append(tile)
                expected.append({f"cells_{i}": (tshape, np.int32),
                                 f"counts_{i}": (tshape, np.uint16)})
                samples.append(int(np.prod(tshape[:4])))
        key = _key("visibility", self.ref.hash, nmax, sub_uv, sub_st,
                   [list(p.shape) for p in parameterizations])
        self._write_tiles(key, layout, _visibility_block, tasks, tiles_of, expected, samples,
                          est.samples, progress)
        return [StagedField(p, nmax, sub_uv, sub_st, "thesis") for p in parameterizations]


def _lightfield_block(task) -> dict:
    """Worker side: the channels of one tile of a light-field plan."""
    from vizlf.lightfield import lightfield_samples, silhouette_samples

    ref, plan, tile = task
    ctx = scene_context(ref)
    idx = tile_indices(plan.shape, tile)
    values = lightfield_samples(plan, ctx["caster"], idx)
    if "silhouette" in plan.channels:  # a tile holds whole st images
        values["silhouette"] = silhouette_samples(plan, ctx["caster"], idx, values["depth"])
    head = (tile[1] - tile[0], tile[3] - tile[2]) + plan.shape[2:]
    return {c: v.reshape(head + v.shape[1:]) for c, v in values.items()}


class lightfield_builder(_Builder):
    """A drop-in for :func:`vizlf.lightfield.build_lightfield` (the
    ``builder`` of :func:`vizlf.lightfield.scene_lightfield`) that casts
    blocks on the cluster of ``client`` for the scene ``ref`` and writes
    them into the field's chunks as they arrive; it returns the field
    without channels (they are in :attr:`writer`)."""

    def __call__(self, plan, meshes, *, caster=None, progress=None, memory_limit=None):
        from vizlf.lightfield import (
            DEFAULT_MEMORY_LIMIT_MIB, LightField, channel_layout, check_build_memory)

        if len(meshes) != len(plan.materials):
            raise DistributedError(f"meshes: expected {len(plan.materials)} (one per "
                                   f"material), got {len(meshes)}")
        check_build_memory(plan, DEFAULT_MEMORY_LIMIT_MIB * 2**20 if memory_limit is None
                           else memory_limit)
        t0 = time.perf_counter()
        layout = {c: (plan.shape + extra, dtype)
                  for c, (extra, dtype) in channel_layout(plan).items()}
        tiles_of = block_tiles(layout)
        tasks, expected, samples = [], [], []
        for tile in tiles_of:
            head = (tile[1] - tile[0], tile[3] - tile[2]) + plan.shape[2:]
            tasks.append((self.ref, plan, tile))
            expected.append({c: (head + s[4:], d) for c, (s, d) in layout.items()})
            samples.append(int(np.prod(head)))
        self._write_tiles(_key("lightfield", self.ref.hash, plan.params()), layout,
                          _lightfield_block, tasks, tiles_of, expected, samples,
                          plan.n_samples, progress)
        lf = LightField(plan.twoplane, {}, plan.params())
        lf.build_seconds = time.perf_counter() - t0
        return lf
