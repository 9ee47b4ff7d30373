"""Field files: chunked, compressed, checksummed, atomic zarr v3 directory stores.

A field file holds named numeric arrays (cell ids, hit counts, colour, depth,
normals...) plus the parameters and the hash of the scene inputs they were
built from.  Layout, codecs and failure modes are described in
``docs/storage.md``.

Three layers of protection, so that bad data is never returned silently:

- the root metadata identifies the file (``format``, ``format_version``,
  ``kind``) and the inputs it was built from (``scene_hash``);
- every chunk carries a CRC32C of its compressed bytes (zarr's ``crc32c``
  codec), so a flipped bit inside a chunk file is caught before decoding;
- every array carries a SHA-256 of its raw little-endian bytes, which catches
  what a per-chunk checksum cannot: a chunk file that is valid but in the
  wrong place (copied, swapped, left over from an older write), or a
  missing chunk that zarr would otherwise fill with the fill value;
- the root metadata itself (the build parameters, which for a light field
  hold its geometry, and the array list with those checksums) carries a
  SHA-256 of its canonical JSON: a flipped bit that leaves the JSON valid
  would otherwise be used silently.

Replacement is crash-safe and readable at every instant: a field is written
into a temporary directory beside its path (named with the writer's host
and PID), then swapped in under an exclusive ``flock`` of the parent
directory, which readers hold shared while they read.  A writer killed
between the two renames of the swap leaves the old field hidden under a
tagged name; the next reader or writer restores it (the writer is dead, so
nothing else will), and removes the temporaries of dead writers.  Only a
directory that looks like a vizlf field is ever replaced.

The cache (:func:`cache_root`, :func:`cache_entry`) names entries by a hash
of their inputs, with a sanitized slug for humans: a scene's name never
becomes a path.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import itertools
import json
import os
import re
import tempfile
import time
import unicodedata
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vizlf import __version__, _io
from vizlf._signals import deferred
from vizlf.errors import FieldFileError, OutputError, VizlfError

FORMAT = "vizlf-field"
FORMAT_VERSION = 1

# Blosc works best on chunks of a few hundred kB to a few MB; 1 MiB of raw
# data keeps the per-chunk overhead of zarr's async I/O small.
TARGET_CHUNK_BYTES = 1 << 20
BLOSC_CNAME = "zstd"
BLOSC_CLEVEL = 5
# One Blosc block per chunk (up to this size): zstd then sees the whole
# chunk, which on real fields compresses 10-60% better than Blosc's default
# blocks at a similar speed (docs/storage.md).
MAX_BLOCK_BYTES = 4 << 20
SHUFFLES = ("noshuffle", "shuffle", "bitshuffle")

#: Root attribute holding the SHA-256 of the other root attributes.
ATTRS_DIGEST = "attributes_sha256"

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_ARRAY_FILE = re.compile(r"^(zarr\.json|c(\.[0-9]+)+)$")
_ALLOWED_KINDS = "biuf"  # bool, signed, unsigned, float: no object dtypes, no pickle


@dataclass(frozen=True)
class ArrayReport:
    """Size of one stored array."""

    shape: tuple[int, ...]
    dtype: str
    chunks: tuple[int, ...]
    shuffle: str
    raw_bytes: int
    stored_bytes: int

    @property
    def ratio(self) -> float:
        """Compression ratio raw / stored (stored includes the array's metadata)."""
        return self.raw_bytes / self.stored_bytes if self.stored_bytes else 0.0


@dataclass
class StoreReport:
    """What a save or load did: sizes per array, total, time and why.

    ``stored_bytes`` is the sum of the sizes of every file in the store
    (chunks and metadata); ``ratio`` is ``raw_bytes / stored_bytes``.
    ``reason`` says, after :func:`load_or_build`, whether the file was reused
    or why it was (re)built.
    """

    path: str
    kind: str
    operation: str  # "write" or "read"
    seconds: float
    arrays: dict[str, ArrayReport] = field(default_factory=dict)
    stored_bytes: int = 0
    reason: str = ""

    @property
    def raw_bytes(self) -> int:
        return sum(a.raw_bytes for a in self.arrays.values())

    @property
    def ratio(self) -> float:
        return self.raw_bytes / self.stored_bytes if self.stored_bytes else 0.0

    def to_dict(self) -> dict:
        """A JSON-able summary (for benchmark JSON files)."""
        return {
            "path": self.path, "kind": self.kind, "operation": self.operation,
            "seconds": self.seconds, "raw_bytes": self.raw_bytes,
            "stored_bytes": self.stored_bytes, "ratio": self.ratio, "reason": self.reason,
            "arrays": {name: {"shape": list(a.shape), "dtype": a.dtype,
                              "chunks": list(a.chunks), "shuffle": a.shuffle,
                              "raw_bytes": a.raw_bytes,
                              "stored_bytes": a.stored_bytes, "ratio": a.ratio}
                       for name, a in self.arrays.items()},
        }

    def summary(self) -> str:
        """One line per array plus a total line, for the CLI."""
        lines = [f"{name:>12}: {a.raw_bytes / 1e6:9.3f} MB raw -> "
                 f"{a.stored_bytes / 1e6:9.3f} MB stored ({a.ratio:6.1f}:1)  "
                 f"{'x'.join(map(str, a.shape))} {a.dtype} {a.shuffle}"
                 for name, a in self.arrays.items()]
        lines.append(f"{'total':>12}: {self.raw_bytes / 1e6:9.3f} MB raw -> "
                     f"{self.stored_bytes / 1e6:9.3f} MB stored ({self.ratio:6.1f}:1)  "
                     f"{self.operation} {self.seconds * 1e3:.0f} ms"
                     + (f"  [{self.reason}]" if self.reason else ""))
        return "\n".join(lines)


def default_chunks(shape: tuple[int, ...], itemsize: int) -> tuple[int, ...]:
    """Chunk shape matching field access: square tiles of (u, v) x whole (s, t, ...).

    Axes from the third on are kept whole; the first two are split into equal
    tiles so that a chunk holds about :data:`TARGET_CHUNK_BYTES` of raw data
    (at least one sample).  A 1-D array is split along its only axis.
    """
    shape = tuple(int(n) for n in shape)
    split = 1 if len(shape) == 1 else 2
    inner = itemsize * int(np.prod(shape[split:], dtype=np.int64))
    side = max(1, int((TARGET_CHUNK_BYTES / max(inner, 1)) ** (1.0 / split)))
    chunks = []
    for n in shape[:split]:
        if n == 0:
            chunks.append(1)
            continue
        tiles = -(-n // min(n, side))
        # Equal tiles (16 -> 8+8 rather than 14+2) keep chunks alike in size.
        chunks.append(-(-n // tiles))
    return tuple(chunks) + tuple(max(1, n) for n in shape[split:])


def save_field(path, arrays: dict[str, np.ndarray], *, kind: str, params: dict,
               scene_hash: str, chunks: dict[str, tuple] | None = None) -> StoreReport:
    """Write a field file atomically.

    Parameters
    ----------
    path : str or Path
        Target directory (conventionally ``*.zarr``); replaced if it exists.
    arrays : dict of str to ndarray
        Named arrays of bool, integer or float dtype, at least one axis each.
        Field arrays are indexed ``[iu, iv, is, it, ...]``.  Float arrays must
        be finite.  Names are identifiers (``[A-Za-z_][A-Za-z0-9_]*``).
    kind : str
        What the file holds, e.g. ``"visibility"`` or ``"lightfield"``.
    params : dict
        Build parameters; must be JSON-able (tuples come back as lists).
    scene_hash : str
        Hash of the scene inputs the field was built from.
    chunks : dict of str to tuple, optional
        Chunk shape per array; :func:`default_chunks` for the others.

    Returns
    -------
    StoreReport
        Raw and stored bytes per array, compression ratio and write time.

    Raises
    ------
    FieldFileError
        Bad name, dtype, shape, non-finite floats, non-JSON params or chunks.
        Nothing is left under ``path`` (nor beside it) when the write fails
        or is interrupted.
    """
    t0 = time.perf_counter()
    path = Path(path)
    kind = _check_label(path, "kind", kind)
    scene_hash = _check_label(path, "scene_hash", scene_hash)
    data = _check_arrays(path, arrays)
    chunks = dict(chunks or {})
    unknown = sorted(set(chunks) - set(data))
    if unknown:
        raise FieldFileError(f"{path}: chunks given for unknown arrays {unknown}")
    chunk_shapes = {name: _check_chunks(path, name, a, chunks.get(name))
                    for name, a in data.items()}
    meta = {name: {"shape": list(a.shape), "dtype": a.dtype.str,
                   "chunks": list(chunk_shapes[name]),
                   "shuffle": choose_shuffle(a, chunk_shapes[name]), "sha256": _sha256(a)}
            for name, a in data.items()}
    attrs = _root_attrs(path, kind, params, scene_hash, meta)

    import zarr
    from zarr.storage import LocalStore

    def write(tmp: Path) -> None:
        # The root metadata in one write (setting the attributes one by one
        # rewrites zarr.json each time: most of a small field's save time).
        # Written first is no risk: readers only ever see a complete
        # directory, swapped in after the arrays.
        group = zarr.open_group(LocalStore(tmp), mode="w", zarr_format=3, attributes=attrs)
        # zarr writes chunks on its own event-loop thread: a KeyboardInterrupt
        # raised while the main thread waits would not stop them, and they
        # could recreate files after the temporary was removed.  So signals
        # are acted on between arrays.
        with deferred() as checkpoint:
            for name, a in data.items():
                _write_array(group, name, a, chunk_shapes[name], meta[name]["shuffle"])
                checkpoint()
        # Measured before the swap: another writer may replace ``path`` at once.
        sizes.append(_report(path, kind, "write", 0.0, meta, root=tmp))

    sizes: list[StoreReport] = []
    replace_directory(path, write)
    report = sizes[0]
    report.seconds = time.perf_counter() - t0
    return report


def load_field(path, *, kind: str, scene_hash: str | None = None
               ) -> tuple[dict[str, np.ndarray], dict, StoreReport]:
    """Read and verify a field file.

    Parameters
    ----------
    path : str or Path
        A directory written by :func:`save_field`.
    kind : str
        The kind expected (``"visibility"``, ``"lightfield"``...).
    scene_hash : str, optional
        When given, the file must have been built for these inputs.

    Returns
    -------
    arrays : dict of str to ndarray
        The arrays, bit-identical to what was saved (native little-endian).
    params : dict
        The build parameters as JSON values.
    report : StoreReport
        Sizes and read time.

    Raises
    ------
    FieldFileError
        One line naming the path and the reason: missing, not a vizlf field,
        another format version, another kind, stale (other scene hash),
        missing or truncated chunks, corrupted data (decode error or checksum
        mismatch), wrong shape or dtype.  The exception's ``reason``
        attribute is one of ``"missing"``, ``"foreign"``, ``"version"``,
        ``"kind"``, ``"stale"``, ``"corrupt"``.
    """
    path = Path(path)
    if not path.exists() and path.parent.is_dir():
        _recover_if_needed(path)
    with directory_lock(path.parent, shared=True):
        return _load_field(path, kind, scene_hash)


def _load_field(path: Path, kind: str, scene_hash: str | None):
    t0 = time.perf_counter()
    if not path.is_dir():
        what = "is not a directory" if path.exists() else "does not exist"
        raise _fail("missing", f"{path}: field file {what}")
    import zarr
    from zarr.storage import LocalStore

    if not (path / "zarr.json").is_file():
        raise _fail("foreign", f"{path}: not a vizlf field (no zarr.json metadata)")
    try:
        group = zarr.open_group(LocalStore(path, read_only=True), mode="r",
                                zarr_format=3, use_consolidated=False)
        attrs = group.attrs.asdict()
    except Exception as exc:  # any reader failure on foreign bytes is a bad file
        raise _fail("foreign", f"{path}: not a vizlf field (unreadable metadata: "
                               f"{_one_line(exc)})") from None
    if attrs.get("format") != FORMAT:
        found = attrs.get("format")
        raise _fail("foreign", f"{path}: not a vizlf field (format "
                               f"{'missing' if found is None else repr(found)})")
    version = attrs.get("format_version")
    if version != FORMAT_VERSION:
        raise _fail("version", f"{path}: written by format version {version}, "
                               f"this vizlf reads {FORMAT_VERSION}; rebuild it")
    if attrs.get("kind") != kind:
        raise _fail("kind", f"{path}: holds a {attrs.get('kind')!r} field, "
                            f"expected {kind!r}")
    stored_hash = attrs.get("scene_hash")
    if scene_hash is not None and stored_hash != scene_hash:
        raise _fail("stale", f"{path}: built for another scene or older inputs "
                             f"(hash {_short(stored_hash)}, expected {_short(scene_hash)}), "
                             f"rebuild it")
    meta = attrs.get("arrays")
    if not isinstance(meta, dict) or not meta or "params" not in attrs:
        raise _fail("corrupt", f"{path}: corrupt metadata (no array list or params)")
    arrays = {name: _read_array(path, group, name, m) for name, m in meta.items()}
    # Checked after the arrays so that their own, more specific, messages
    # come first; the digest is what vouches for the params.
    digest = attrs.pop(ATTRS_DIGEST, None)
    if digest is None:
        raise _fail("corrupt", f"{path}: corrupt metadata (no {ATTRS_DIGEST})")
    if digest != _attrs_sha256(attrs):
        raise _fail("corrupt", f"{path}: root metadata is corrupted (checksum mismatch: "
                               f"params or array list differ from what was written)")
    report = _report(path, kind, "read", time.perf_counter() - t0, meta)
    return arrays, attrs["params"], report


def load_or_build(path, *, kind: str, scene_hash: str,
                  build: Callable[[], tuple[dict, dict]], rebuild: bool = False,
                  on_stale: str = "rebuild",
                  validate: Callable[[dict, dict], None] | None = None
                  ) -> tuple[dict[str, np.ndarray], dict, StoreReport, bool]:
    """Reuse a valid field file or build (and save) a new one.

    Parameters
    ----------
    path : str or Path
        The field file.
    kind, scene_hash : str
        As for :func:`load_field`.
    build : callable
        ``build() -> (arrays, params)``; called only when needed.  ``arrays``
        may be a :class:`FieldWriter` the builder filled chunk by chunk: it is
        published at ``path``, then loaded only if its ``load`` is true
        (else the returned arrays are None).
    rebuild : bool
        Build even if a valid file exists.
    on_stale : {"rebuild", "error"}
        What to do with a file built for other inputs or by another format
        version.  Missing, truncated and corrupted files are always rebuilt.
    validate : callable, optional
        ``validate(arrays, params)`` checks a loaded file against what the
        caller expects (e.g. array shapes against the stored geometry) and
        raises :class:`FieldFileError` if it does not fit; the file is then
        rebuilt as a corrupted one.

    Returns
    -------
    arrays, params, report
        As for :func:`load_field`; ``report.reason`` says "reused" or why the
        field was built.
    built : bool
        Whether ``build`` was called.

    Raises
    ------
    FieldFileError
        Stale file with ``on_stale="error"``; a directory at ``path`` that is
        not a vizlf field or holds another kind (it is never overwritten, it
        may be someone else's data).
    """
    if on_stale not in ("rebuild", "error"):
        raise VizlfError(f"on_stale: expected 'rebuild' or 'error', got {on_stale!r}")
    if rebuild:
        reason = "built: rebuild requested"
    else:
        try:
            arrays, params, report = load_field(path, kind=kind, scene_hash=scene_hash)
            if validate is not None:
                validate(arrays, params)
        except FieldFileError as exc:
            why = getattr(exc, "reason", "corrupt")
            if why in ("foreign", "kind") or (why in ("stale", "version")
                                               and on_stale == "error"):
                raise
            reason = f"built: {exc}"
        else:
            report.reason = "reused"
            return arrays, params, report, False
    arrays, params = build()
    if isinstance(arrays, FieldWriter):
        # Written chunk by chunk by the builder (a field larger than memory):
        # published as it is, and read back only when the caller wants it.
        report = arrays.publish(path, kind=kind, params=params, scene_hash=scene_hash)
        report.reason = reason
        if not arrays.load:
            return None, json.loads(json.dumps(params)), report, True
        arrays, params, _ = load_field(path, kind=kind, scene_hash=scene_hash)
        return arrays, params, report, True
    report = save_field(path, arrays, kind=kind, params=params, scene_hash=scene_hash)
    report.reason = reason
    # Return what a later load would return: contiguous little-endian arrays
    # and JSON-normalized params (tuples become lists).
    return (_check_arrays(Path(path), arrays), json.loads(json.dumps(params)),
            report, True)


# --------------------------------------------------------------------------
# Crash-safe replacement

@contextlib.contextmanager
def directory_lock(directory: Path, *, shared: bool):
    """``flock`` of ``directory`` itself (no lock file to leave behind):
    shared for readers of its fields, exclusive for a swap.  Nothing is
    locked when the directory does not exist (there is nothing to read) or
    cannot be opened."""
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def is_field_directory(path: Path) -> bool:
    """Whether ``path`` looks like a directory :func:`save_field` wrote: a root
    ``zarr.json`` and otherwise only array directories holding nothing but
    their ``zarr.json`` and chunk files ``c.*``.  Proof enough to replace it
    (its content may be damaged; someone's other data is not)."""
    def array_dir(entry) -> bool:
        try:
            return entry.is_dir(follow_symlinks=False) and all(
                e.is_file(follow_symlinks=False) and _ARRAY_FILE.match(e.name)
                for e in os.scandir(entry.path))
        except OSError:
            return False

    try:
        entries = list(os.scandir(path))
    except OSError:
        return False
    return any(e.name == "zarr.json" and e.is_file(follow_symlinks=False) for e in entries) \
        and all(e.name == "zarr.json" or array_dir(e) for e in entries)


def _refuse_foreign(path: Path) -> None:
    if not os.path.lexists(path):
        return
    if path.is_symlink():
        raise OutputError(f"{path}: is a symlink; give the field directory itself "
                          f"(vizlf never replaces a link)")
    if not path.is_dir():
        raise OutputError(f"{path}: is {_io.kind_of(path)}, not a vizlf field; refusing to "
                          f"replace it")
    if not is_field_directory(path):
        raise OutputError(f"{path}: is a directory that is not a vizlf field; "
                          f"refusing to replace it (give a new name or remove it yourself)")


def _hidden_old(path: Path, tag: str) -> Path:
    return path.with_name(f"{_io.temporary_prefix(path)}{tag}.old")


def _stale_entries(path: Path) -> list[str]:
    """The entries beside ``path`` left by dead writers of it."""
    prefix = _io.temporary_prefix(path)
    try:
        entries = os.listdir(path.parent)
    except OSError:
        return []
    return sorted(e for e in entries if _io.is_stale_entry(path.parent, e, prefix))


def _recover(path: Path) -> None:
    """Under the exclusive lock: restore a field hidden by a writer killed
    mid-swap (when nothing is under its name) and remove the temporaries of
    dead writers."""
    for entry in _stale_entries(path):
        if _io.is_hidden_old(entry) and not os.path.lexists(path):
            os.rename(path.parent / entry, path)
        else:
            _io.remove_tree(path.parent / entry)


def _recover_if_needed(path: Path) -> None:
    """:func:`_recover`, taking the exclusive lock only when a dead writer
    left something (the common case takes no lock: concurrent savers and
    readers of one path would otherwise queue on it)."""
    if _stale_entries(path):
        with directory_lock(path.parent, shared=False):
            _recover(path)


def replace_directory(path, write: Callable[[Path], None]) -> None:
    """Fill a fresh temporary directory with ``write(tmp)``, then swap it in
    as ``path`` (module docs).  ``path`` may be absent or a vizlf field; an
    OutputError refuses anything else before ``write`` runs.  On any
    exception, or a signal, the temporary is removed and ``path`` keeps what
    it held."""
    path = Path(path)
    with directory_lock(path.parent, shared=True):  # not while another swaps
        _refuse_foreign(path)
    tag = _io.owner_tag()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _recover_if_needed(path)
        tmp = Path(tempfile.mkdtemp(prefix=f"{_io.temporary_prefix(path)}{tag}.",
                                    suffix=".tmp", dir=path.parent))
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    _io.LIVE_TEMPORARIES.add(str(tmp))
    try:
        os.chmod(tmp, 0o777 & ~_io._umask())
        write(tmp)
        _swap_in(path, tmp, tag)
    except OSError as exc:
        if exc.filename is not None and not str(exc.filename).startswith(str(path.parent)):
            raise
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        _io.remove_tree(tmp)
        _io.LIVE_TEMPORARIES.discard(str(tmp))


def _swap_in(path: Path, new: Path, tag: str) -> None:
    """Make the complete field directory ``new`` (on ``path``'s file system)
    visible as ``path`` under the exclusive lock: the old field is hidden
    under a tagged name, ``new`` renamed in, the old removed (module docs)."""
    old = None
    with deferred(), directory_lock(path.parent, shared=False):
        _recover(path)
        _refuse_foreign(path)  # something may have appeared meanwhile
        if os.path.lexists(path):
            old = _hidden_old(path, tag)
            os.rename(path, old)
        os.rename(new, path)
    if old is not None:
        # Outside the lock: a live writer's tagged entry is never touched
        # by the others, and a killed one's is removed by the next run.
        _io.remove_tree(old)


# --------------------------------------------------------------------------
# Fields written chunk by chunk

#: Bytes a :class:`FieldWriter` reads at once while it hashes an array (a
#: chunk is read whole when it is larger).
STREAM_BYTES = 16 << 20
_PARTIAL = ".partial"  # zarr's temporary chunk files (LocalStore writes atomically)


class FieldWriter:
    """A field file built piece by piece: arrays created one by one, values
    written into their chunks as they are computed, then published at its
    path in one step.  The memory it needs is a chunk or
    :data:`STREAM_BYTES`, whatever the field's size.

    ``staging`` is a directory of the caller's (created if missing, kept
    across runs so that an interrupted build resumes from the chunks it
    holds; it must be on the same file system as the field).  The file it
    publishes is the one :func:`save_field` writes for the same arrays:
    same chunks, codecs (the shuffle is chosen from each array's first
    chunk), checksums and metadata; :meth:`publish` computes the SHA-256 of
    each array by streaming it from its chunks, and swaps the staging
    directory in with :func:`replace_directory`'s lock and recovery.
    ``load`` tells :func:`load_or_build` whether to read the published
    field back into memory; ``names`` is the order of the arrays in its
    metadata (that of the arrays :func:`save_field` would be given).
    """

    def __init__(self, staging, *, load: bool = True, names=None):
        import zarr
        from zarr.storage import LocalStore

        self.dir = Path(staging)
        self.load = load
        self.names = None if names is None else list(names)
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot write {self.dir}: {exc.strerror or exc}") from None
        self._group = zarr.open_group(LocalStore(self.dir), mode="a", zarr_format=3)

    def has(self, name: str) -> bool:
        """Whether array ``name`` was created (here or by an interrupted run)."""
        return (self.dir / name / "zarr.json").is_file()

    def create(self, name: str, shape, dtype, first_chunk: np.ndarray) -> tuple[int, ...]:
        """Create array ``name`` with :func:`default_chunks`; ``first_chunk``
        is its values at ``[0:c0, 0:c1, ...]`` (they choose the shuffle, as
        :func:`save_field` does).  Returns the chunk shape."""
        path = self.dir
        shape = tuple(int(n) for n in shape)
        dtype = np.dtype(dtype).newbyteorder("<")
        first = self._checked(name, first_chunk, dtype)
        chunks = default_chunks(shape, dtype.itemsize)
        head = tuple(min(c, n) for c, n in zip(chunks, shape))
        if first.shape != head:
            raise FieldFileError(f"{path}: first chunk of {name!r} has shape {first.shape}, "
                                 f"expected {head}")
        _write_array(self._group, name, None, chunks, choose_shuffle(first, head),
                     shape=shape, dtype=dtype)
        return chunks

    def write(self, name: str, region: tuple, values: np.ndarray) -> None:
        """Write ``values`` at ``region`` (a tuple of slices) of array ``name``
        (zarr replaces each chunk file it touches atomically)."""
        # Every chunk gets a file, as save_field writes them (the setting is
        # not stored with the array).
        z = self._group[name].with_config({"write_empty_chunks": True})
        z[region] = self._checked(name, values, z.dtype)

    def _checked(self, name: str, values, dtype) -> np.ndarray:
        a = _check_arrays(self.dir, {name: values})[name]
        if a.dtype != np.dtype(dtype).newbyteorder("<"):
            raise FieldFileError(f"{self.dir}: values for {name!r} are {a.dtype}, the "
                                 f"array is {np.dtype(dtype)}")
        return a

    def read(self, name: str, region: tuple) -> np.ndarray:
        """The values at ``region`` (slices of the first axes) of array
        ``name``, decoded and CRC-checked; a FieldFileError when a chunk
        file of the region is missing (zarr would give the fill value)."""
        z = self._group[name]
        spans = [range(r.start // c, -(-r.stop // c)) for r, c in zip(region, z.chunks)]
        for index in itertools.product(*spans):
            key = ".".join(map(str, (*index, *[0] * (z.ndim - len(index)))))
            if not (self.dir / name / f"c.{key}").is_file():
                raise FieldFileError(f"{self.dir}: array {name!r} misses chunk c.{key}")
        return z[region]

    def publish(self, path, *, kind: str, params: dict, scene_hash: str,
                names=None) -> StoreReport:
        """Check that every chunk of every array (``names``: in this order,
        default :attr:`names`, else creation order) is written, hash each array chunk by chunk,
        write the root metadata and make the staging directory the field at
        ``path`` (an OutputError refuses a path that is not a vizlf field,
        before any work).  The staging directory is gone afterwards."""
        t0 = time.perf_counter()
        path = Path(path)
        kind = _check_label(path, "kind", kind)
        scene_hash = _check_label(path, "scene_hash", scene_hash)
        with directory_lock(path.parent, shared=True):
            _refuse_foreign(path)
        names = list(names or self.names or self._group.array_keys())
        for p in self.dir.rglob(f"*{_PARTIAL}"):  # left by a write killed mid-way
            p.unlink()
        meta = {}
        with deferred() as checkpoint:
            for name in names:
                meta[name] = self._meta(path, name)
                checkpoint()
        self._group.attrs.update(_root_attrs(path, kind, params, scene_hash, meta))
        report = _report(path, kind, "write", 0.0, meta, root=self.dir)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            _swap_in(path, self.dir, _io.owner_tag())
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        report.seconds = time.perf_counter() - t0
        return report

    def _meta(self, path: Path, name: str) -> dict:
        if not self.has(name):
            raise FieldFileError(f"{path}: array {name!r} was never written")
        z = self._group[name]
        missing = z.nchunks - z.nchunks_initialized
        if missing:
            raise FieldFileError(f"{path}: array {name!r} has {missing} of {z.nchunks} "
                                 f"chunks not written (an incomplete build)")
        h = hashlib.sha256()
        try:
            for piece in _c_order_pieces(z):
                h.update(np.ascontiguousarray(piece, z.dtype.newbyteorder("<"))
                         .view(np.uint8).reshape(-1))
        except Exception as exc:  # decode failures come from blosc, crc32c or zarr
            raise FieldFileError(f"{path}: array {name!r} has a damaged chunk "
                                 f"({_one_line(exc)}); rebuild it") from None
        shuffle = z.compressors[0].shuffle
        return {"shape": list(z.shape), "dtype": np.dtype(z.dtype).newbyteorder("<").str,
                "chunks": list(z.chunks), "shuffle": getattr(shuffle, "value", str(shuffle)),
                "sha256": h.hexdigest()}


def _c_order_pieces(z):
    """The values of zarr array ``z`` as consecutive pieces in C order, each
    at most :data:`STREAM_BYTES` or one chunk row of one (u) index."""
    shape, chunks = tuple(z.shape), tuple(z.chunks)
    row = z.dtype.itemsize * int(np.prod(shape[1:], dtype=np.int64))
    if len(shape) == 1 or row * chunks[0] <= STREAM_BYTES:
        step = chunks[0]
    elif row <= STREAM_BYTES:
        step = STREAM_BYTES // row
    else:  # one u row is too large: its (v) chunks one by one
        for i in range(shape[0]):
            for j in range(0, shape[1], chunks[1]):
                yield z[i, j:j + chunks[1]]
        return
    for a in range(0, shape[0], step):
        yield z[a:a + step]


# --------------------------------------------------------------------------
# The cache

#: Cache entry kinds -> the suffix of their entries.
CACHE_KINDS = {"visibility": ".zarr", "lightfield": ".zarr", "mesh": ".npz"}
_SLUG_CHARS = re.compile(r"[^A-Za-z0-9_-]+")
SLUG_MAX = 40
_ENTRY = re.compile(r"^(?:[A-Za-z0-9_-]{1,%d}-)?[0-9a-f]{24}$" % SLUG_MAX)


def cache_root() -> Path:
    """``$VIZLF_CACHE``, else the user's cache folder (platformdirs:
    ``~/.cache/vizlf`` on Linux)."""
    env = os.environ.get("VIZLF_CACHE")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("vizlf", appauthor=False))


def slug(text) -> str:
    """A short, safe, human-readable name part: ASCII letters, digits, ``_``
    and ``-`` only (no dots, separators, control characters), at most
    :data:`SLUG_MAX` characters; may be empty."""
    ascii_text = unicodedata.normalize("NFKD", str(text)).encode("ascii", "ignore").decode()
    return _SLUG_CHARS.sub("-", ascii_text).strip("-_")[:SLUG_MAX].strip("-_")


def cache_entry(kind: str, key: str, slug_text: str = "") -> Path:
    """The cache path of an entry: ``<cache_root>/<kind>/<slug>-<hash><suffix>``.

    ``key`` is any string naming the entry's inputs (e.g. the scene hash
    plus the field parameters): entries differ exactly when keys do.
    ``slug_text`` (e.g. the scene name) only helps humans; it is sanitized by
    :func:`slug`, so the entry never leaves the cache folder.
    """
    if kind not in CACHE_KINDS:
        raise VizlfError(f"kind: expected one of {', '.join(CACHE_KINDS)}, got {kind!r}")
    if not isinstance(key, str) or not key:
        raise VizlfError(f"key: expected a non-empty string, got {key!r}")
    digest = hashlib.sha256(key.encode("utf-8", "surrogatepass")).hexdigest()[:24]
    s = slug(slug_text)
    name = f"{s}-{digest}" if s else digest
    return cache_root() / kind / f"{name}{CACHE_KINDS[kind]}"


def is_cache_entry(path: Path) -> bool:
    """Whether ``path`` (inside a kind folder) has the name :func:`cache_entry`
    gives: what ``vizlf cache prune`` may remove."""
    path = Path(path)
    kind = path.parent.name
    suffix = CACHE_KINDS.get(kind)
    return suffix is not None and path.name.endswith(suffix) and \
        bool(_ENTRY.match(path.name[:-len(suffix)]))


@dataclass(frozen=True)
class CacheEntry:
    """One entry of the cache: its kind, path, size on disk and last
    modification time (seconds since the epoch)."""

    kind: str
    path: Path
    bytes: int
    mtime: float


# A temporary beside an entry: tagged with its writer, or of the previous
# naming scheme (an old copy with the PID, or tempfile's random characters).
_TEMPORARY = re.compile(r"^\.(?P<name>[^./]+\.[a-z]+)\."
                        r"(?:[A-Za-z0-9-]+@[0-9]+\.|old-[0-9]+$|[a-z0-9_]{8}\.tmp)")
#: Folders of the cache layout before entries were named by content hash:
#: ``fields/<scene name>-*.zarr`` and ``meshes/<sha256>.npz``.  This vizlf
#: never reads them; ``vizlf cache prune`` removes from them what vizlf
#: wrote (checked by content: a vizlf field's metadata, a mesh's two
#: arrays), then each folder if nothing else is left in it.
LEGACY_FOLDERS = {"fields": ".zarr", "meshes": ".npz"}


def _is_legacy_entry(path: Path) -> bool:
    if path.parent.name == "fields":
        if path.name.startswith(".") or not is_field_directory(path):
            return False
        try:
            meta = json.loads((path / "zarr.json").read_text())
            return meta.get("attributes", {}).get("format") == FORMAT
        except (OSError, ValueError, AttributeError):
            return False
    if not re.fullmatch(r"[0-9a-f]{64}\.npz", path.name) or not path.is_file():
        return False
    try:
        with np.load(path, allow_pickle=False) as data:
            return set(data.files) == {"vertices", "faces"}
    except Exception:  # noqa: BLE001 - unreadable: not provably ours
        return False


def cache_entries() -> list[CacheEntry]:
    """Every entry under :func:`cache_root` (only names :func:`cache_entry`
    gives, in the kind folders, and what vizlf wrote in the
    :data:`LEGACY_FOLDERS`, of kind ``"legacy fields"`` / ``"legacy
    meshes"``), oldest first."""
    out = []
    for kind in [*CACHE_KINDS, *LEGACY_FOLDERS]:
        folder = cache_root() / kind
        if not folder.is_dir():
            continue
        legacy = kind in LEGACY_FOLDERS
        for path in folder.iterdir():
            if not (_is_legacy_entry(path) if legacy else is_cache_entry(path)):
                continue
            kind_name = f"legacy {kind}" if legacy else kind
            try:
                size = tree_size(path) if path.is_dir() else path.stat().st_size
                out.append(CacheEntry(kind_name, path, size, path.stat().st_mtime))
            except OSError:  # removed meanwhile
                continue
    return sorted(out, key=lambda e: (e.mtime, str(e.path)))


def prune_cache(*, max_bytes: int | None = None, older_than: float | None = None,
                dry_run: bool = False, now: float | None = None) -> list[CacheEntry]:
    """Remove cache entries: those of the legacy layout
    (:data:`LEGACY_FOLDERS`), those not modified for ``older_than`` seconds,
    then the oldest until the rest take at most ``max_bytes``; and the
    temporaries of dead writers.  Returns the entries removed (or, with
    ``dry_run``, that would be).  Each removal holds the exclusive lock of
    its folder, so a reader never loses a field it is reading; nothing but
    vizlf's own entry names is ever removed (a field hidden by a writer
    killed mid-swap is restored first, as on any open)."""
    if max_bytes is not None and (isinstance(max_bytes, bool) or max_bytes < 0):
        raise VizlfError(f"max_bytes: expected a non-negative size, got {max_bytes!r}")
    if older_than is not None and not older_than >= 0:
        raise VizlfError(f"older_than: expected a non-negative age, got {older_than!r}")
    now = time.time() if now is None else now
    entries = cache_entries()
    doomed = [e for e in entries if e.kind.startswith("legacy ")
              or (older_than is not None and now - e.mtime > older_than)]
    if max_bytes is not None:
        kept = [e for e in entries if e not in doomed]
        total = sum(e.bytes for e in kept)
        for e in kept:  # oldest first
            if total <= max_bytes:
                break
            doomed.append(e)
            total -= e.bytes
    if dry_run:
        return doomed
    for e in doomed:
        with directory_lock(e.path.parent, shared=False):
            _io.remove_tree(e.path)
    for kind in [*CACHE_KINDS, *LEGACY_FOLDERS]:
        folder = cache_root() / kind
        if folder.is_dir():
            with directory_lock(folder, shared=False):
                names = {m.group("name") for m in map(_TEMPORARY.match, os.listdir(folder))
                         if m}
                for name in names:
                    _recover(folder / name)
                    if kind in LEGACY_FOLDERS and (folder / name).exists() \
                            and _is_legacy_entry(folder / name):
                        _io.remove_tree(folder / name)  # a restored old copy
            if kind in LEGACY_FOLDERS:
                with contextlib.suppress(OSError):
                    folder.rmdir()  # only if nothing else is in it
    return doomed


def choose_shuffle(a: np.ndarray, chunks: tuple[int, ...]) -> str:
    """The Blosc shuffle that compresses the first chunk of ``a`` best.

    No rule by dtype fits real fields: cell ids (int32) compress best
    unshuffled, hit counts (uint16) and depths (float32) byte-shuffled, bool
    masks bit-shuffled.  Trying the three on one chunk costs a few ms.
    """
    from numcodecs import Blosc

    sample = np.ascontiguousarray(a[tuple(slice(0, c) for c in chunks)])
    if sample.size == 0:
        return "shuffle"
    sizes = {name: len(Blosc(cname=BLOSC_CNAME, clevel=BLOSC_CLEVEL, shuffle=code,
                             blocksize=_blocksize(sample.nbytes)).encode(sample))
             for code, name in enumerate(SHUFFLES)}
    return min(SHUFFLES, key=lambda name: sizes[name])  # ties: the earlier one


def _blocksize(chunk_bytes: int) -> int:
    return int(min(max(chunk_bytes, 1), MAX_BLOCK_BYTES))


def _write_array(group, name: str, a: np.ndarray | None, chunks: tuple[int, ...],
                 shuffle: str, shape=None, dtype=None) -> None:
    """Create array ``name`` and write ``a`` into it (None: only create it,
    of ``shape`` and ``dtype``, for :class:`FieldWriter`)."""
    from zarr.codecs import BloscCodec, Crc32cCodec

    shape, dtype = (a.shape, a.dtype) if a is not None else (shape, np.dtype(dtype))
    chunk_bytes = dtype.itemsize * int(np.prod(chunks, dtype=np.int64))
    # The data given at creation: one round trip to zarr's event loop
    # thread instead of two (what a small field's save time is made of).
    what = {"data": a} if a is not None else {"shape": shape, "dtype": dtype}
    group.create_array(
        name, **what, chunks=chunks,
        compressors=[BloscCodec(cname=BLOSC_CNAME, clevel=BLOSC_CLEVEL, shuffle=shuffle,
                                typesize=dtype.itemsize,
                                blocksize=_blocksize(chunk_bytes)),
                     Crc32cCodec()],
        fill_value=np.zeros((), dtype)[()],
        # Flat chunk files (<name>/c.0.0.0.0) rather than one directory level
        # per axis: a 4D field would otherwise make a directory per (u, v) tile.
        chunk_key_encoding={"name": "default", "separator": "."},
        # Every chunk gets a file, so a missing file always means damage.
        config={"write_empty_chunks": True})


def _read_array(path: Path, group, name: str, m) -> np.ndarray:
    try:
        shape = tuple(int(n) for n in m["shape"])
        dtype = np.dtype(m["dtype"])
        digest = str(m["sha256"])
    except (KeyError, TypeError, ValueError):
        raise _fail("corrupt", f"{path}: corrupt metadata for array {name!r}") from None
    try:
        z = group[name]
    except Exception as exc:  # zarr raises several types for a missing node
        raise _fail("corrupt", f"{path}: array {name!r} is missing or has no "
                               f"readable metadata ({_one_line(exc)})") from None
    if tuple(z.shape) != shape or np.dtype(z.dtype).str != dtype.str:
        raise _fail("corrupt", f"{path}: array {name!r} is {tuple(z.shape)} "
                               f"{np.dtype(z.dtype).str}, metadata says {shape} {dtype.str}")
    present, expected = z.nchunks_initialized, z.nchunks
    if present != expected:
        raise _fail("corrupt", f"{path}: array {name!r} has {expected - present} of "
                               f"{expected} chunk files missing (truncated copy?)")
    try:
        a = np.ascontiguousarray(z[...])
    except Exception as exc:  # decode failures come from blosc, crc32c or zarr
        raise _fail("corrupt", f"{path}: array {name!r} is corrupted (cannot decode: "
                               f"{_one_line(exc)})") from None
    if _sha256(a) != digest:
        raise _fail("corrupt", f"{path}: array {name!r} is corrupted (checksum "
                               f"mismatch: data differs from what was written)")
    return a


def _check_label(path: Path, name: str, value) -> str:
    if not isinstance(value, str) or not value:
        raise FieldFileError(f"{path}: {name} must be a non-empty string, got {value!r}")
    return value


def _check_arrays(path: Path, arrays) -> dict[str, np.ndarray]:
    if not isinstance(arrays, dict) or not arrays:
        raise FieldFileError(f"{path}: expected a non-empty dict of arrays")
    out = {}
    for name, value in arrays.items():
        if not isinstance(name, str) or not _NAME.match(name):
            raise FieldFileError(f"{path}: array name {name!r} is not an identifier")
        a = np.asarray(value)
        if a.dtype.kind not in _ALLOWED_KINDS:
            raise FieldFileError(f"{path}: array {name!r} has dtype {a.dtype}; "
                                 f"only bool, integer and float arrays are stored")
        if a.ndim == 0:
            raise FieldFileError(f"{path}: array {name!r} is a scalar; "
                                 f"store scalars in params")
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise FieldFileError(f"{path}: array {name!r} contains NaN or inf")
        # Checksums and zarr's bytes codec both use little-endian order.
        out[name] = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    return out


def _check_chunks(path: Path, name: str, a: np.ndarray, given) -> tuple[int, ...]:
    if given is None:
        return default_chunks(a.shape, a.dtype.itemsize)
    ok = (isinstance(given, (tuple, list)) and len(given) == a.ndim
          and all(isinstance(c, (int, np.integer)) and not isinstance(c, bool) and c >= 1
                  for c in given))
    if not ok:
        raise FieldFileError(f"{path}: chunks for {name!r} must be {a.ndim} "
                             f"positive integers, got {given!r}")
    return tuple(int(c) for c in given)


def _root_attrs(path: Path, kind: str, params: dict, scene_hash: str, meta: dict) -> dict:
    """The root metadata of a field: identity, inputs, array list and the
    digest over them."""
    attrs = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind,
             "params": params, "scene_hash": scene_hash, "vizlf_version": __version__,
             "arrays": meta}
    try:
        attrs[ATTRS_DIGEST] = _attrs_sha256(attrs)
    except (TypeError, ValueError) as exc:
        raise FieldFileError(f"{path}: params are not JSON-able ({exc})") from None
    return attrs


def _attrs_sha256(attrs: dict) -> str:
    """SHA-256 of the canonical JSON of ``attrs`` (what a reload gives back:
    tuples are lists, keys sorted, no NaN)."""
    text = json.dumps(json.loads(json.dumps(attrs, allow_nan=False)), sort_keys=True,
                      separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _sha256(a: np.ndarray) -> str:
    return hashlib.sha256(a.view(np.uint8).reshape(-1)).hexdigest()


def _report(path: Path, kind: str, operation: str, seconds: float, meta: dict,
            root: Path | None = None) -> StoreReport:
    """Sizes of the store at ``root`` (default ``path``), reported as ``path``."""
    root = path if root is None else root
    arrays = {}
    for name, m in meta.items():
        shape = tuple(m["shape"])
        arrays[name] = ArrayReport(
            shape=shape, dtype=m["dtype"], chunks=tuple(m["chunks"]),
            shuffle=str(m.get("shuffle", "")),
            raw_bytes=int(np.prod(shape, dtype=np.int64)) * np.dtype(m["dtype"]).itemsize,
            stored_bytes=tree_size(root / name))
    return StoreReport(path=str(path), kind=kind, operation=operation, seconds=seconds,
                       arrays=arrays, stored_bytes=tree_size(root))


def tree_size(root: Path) -> int:
    """Bytes of the files under ``root``."""
    return sum(os.path.getsize(os.path.join(d, f))
               for d, _, files in os.walk(root) for f in files)


def _fail(reason: str, message: str) -> FieldFileError:
    return FieldFileError(message, reason)


def _short(digest) -> str:
    return repr(digest[:12] + "...") if isinstance(digest, str) and len(digest) > 15 \
        else repr(digest)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:200]}" if text else type(exc).__name__
