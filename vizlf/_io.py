"""Output policy and atomic file writes.

What vizlf may do to a path it is asked to write (docs/reliability.md,
"Outputs"):

- a regular file (or nothing) is replaced atomically: the data goes to a
  temporary name beside it, then one rename; an interrupted write never
  leaves a half-written file under the final name;
- a symlink is followed: the regular file it points to is replaced, the
  link stays;
- ``-``, ``/dev/stdout`` and ``/dev/stderr`` write to the process's own
  stream; a character device or a FIFO is written directly (unbuffered,
  not atomically); a block device, a socket or a directory is refused;
- a file this command reads (scene, mesh, camera: :func:`note_input`) is
  never an output.

Temporaries carry their writer's host and PID (``owner_tag``), so that the
ones left by a killed writer are removed by the next write beside them
(:func:`clean_stale`), and a live writer's are never touched; those of the
previous naming scheme, which recorded no host, once provably stale (a dead
PID, or a day untouched when no PID was recorded).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import socket
import stat
import sys
import tempfile
import time
from pathlib import Path

from vizlf.errors import OutputError

#: Output names that mean the process's own streams.
STREAMS = {"-": "stdout", "/dev/stdout": "stdout", "/dev/stderr": "stderr"}

# (st_dev, st_ino) -> what the input is, for the files this process has read.
_INPUTS: dict[tuple[int, int], str] = {}
# Temporaries being written now: removed by the signal watchdog before a
# forced exit (vizlf._signals), since no ``finally`` runs then.
LIVE_TEMPORARIES: set[str] = set()

_TAG = re.compile(r"^([A-Za-z0-9-]+)@([0-9]+)$")


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:32] or "host"


def owner_tag() -> str:
    """``host@pid`` of this process, as recorded in temporary names."""
    return f"{_host()}@{os.getpid()}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def is_stale(tag: str) -> bool:
    """Whether ``tag`` (``host@pid``) names a dead writer of this host.

    A writer on another host (a shared folder) cannot be checked, so it is
    never stale; a reused PID only delays the cleanup.
    """
    m = _TAG.match(tag)
    return bool(m) and m.group(1) == _host() and not _alive(int(m.group(2)))


def temporary_prefix(path: Path) -> str:
    """Prefix of the temporaries beside ``path``: ``.NAME.`` (hidden)."""
    return f".{path.name}."


def owner_of(entry: str, prefix: str) -> str | None:
    """The owner tag of a temporary ``PREFIX<host@pid>.<rest>``, else None."""
    if not entry.startswith(prefix):
        return None
    tag, dot, rest = entry[len(prefix):].partition(".")
    return tag if dot and rest and _TAG.match(tag) else None


#: Temporaries of the previous naming scheme recorded no owner: the prefix
#: then tempfile's 8 random characters (``.NAME.k3j_x9q2.tmp[.SUFFIX]``
#: beside an output, ``vizlf-mesh-k3j_x9q2`` for the mesh child).  With no
#: PID to check, one is stale once nothing in it changed for this long (no
#: write of vizlf lasts a day).
LEGACY_TEMPORARY_AGE_S = 24 * 3600
#: The part after the prefix of such a temporary beside an output.
LEGACY_BESIDE = r"\.tmp(\.[A-Za-z0-9]+)?"
# The old copy hidden by the previous scheme's swap: ``.NAME.old-PID``.
_LEGACY_OLD = re.compile(r"^old-([0-9]+)$")


def is_stale_entry(directory: Path, entry: str, prefix: str,
                   legacy: str = LEGACY_BESIDE) -> bool:
    """Whether ``entry`` of ``directory``, a temporary ``PREFIX...``, was left
    by a dead writer: ``PREFIX<host@pid>.*`` of a dead PID of this host
    (:func:`is_stale`); of the previous scheme, ``PREFIXold-PID`` of a dead
    PID, or ``PREFIX<8 random characters><legacy>`` untouched for
    :data:`LEGACY_TEMPORARY_AGE_S`."""
    if not entry.startswith(prefix):
        return False
    tag = owner_of(entry, prefix)
    if tag is not None:
        return is_stale(tag)
    rest = entry[len(prefix):]
    m = _LEGACY_OLD.match(rest)
    if m:
        return not _alive(int(m.group(1)))
    return re.fullmatch(r"[a-z0-9_]{8}" + legacy, rest) is not None \
        and _untouched_for(Path(directory) / entry, LEGACY_TEMPORARY_AGE_S)


def is_hidden_old(entry: str) -> bool:
    """Whether a temporary's name is the old copy hidden during a swap
    (``.NAME.<host@pid>.old``, or the previous scheme's ``.NAME.old-PID``)."""
    return entry.endswith(".old") or re.search(r"\.old-[0-9]+$", entry) is not None


def _untouched_for(path: Path, seconds: float) -> bool:
    try:
        newest = os.lstat(path).st_mtime
        if path.is_dir() and not path.is_symlink():
            for folder, dirs, files in os.walk(path):
                for name in dirs + files:
                    newest = max(newest, os.lstat(os.path.join(folder, name)).st_mtime)
    except OSError:  # changing or gone: not provably stale
        return False
    return time.time() - newest > seconds


def clean_stale(directory: Path, prefix: str, legacy: str = LEGACY_BESIDE) -> list[str]:
    """Remove the temporaries ``PREFIX*`` of ``directory`` left by dead
    writers (:func:`is_stale_entry`); returns their names."""
    try:
        entries = os.listdir(directory)
    except OSError:
        return []
    removed = []
    for entry in entries:
        if is_stale_entry(directory, entry, prefix, legacy):
            remove_tree(Path(directory) / entry)
            removed.append(entry)
    return removed


def remove_tree(path: Path) -> None:
    """Remove a file or directory (no error if it is gone)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def note_input(path, what: str) -> None:
    """Record that this process reads ``path`` (``what``: "scene file",
    "mesh file"...): :func:`check_output` then refuses it as an output."""
    with contextlib.suppress(OSError):
        st = os.stat(path)
        _INPUTS[(st.st_dev, st.st_ino)] = what


def forget_inputs() -> None:
    """Forget the recorded inputs (at the end of a command)."""
    _INPUTS.clear()


def check_output(path) -> tuple[str, Path]:
    """How ``path`` is written: ``("stdout" | "stderr" | "stream" | "file", target)``.

    ``target`` is where the data goes: for a symlink, the file it points to.
    Raises OutputError (one line naming ``path``) for a directory, a block
    device, a socket, or a file this process reads.
    """
    name = os.fspath(path)
    if name in STREAMS:
        return STREAMS[name], Path(name)
    target = Path(os.path.realpath(name))
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return "file", target
    except OSError as exc:
        raise OutputError(f"cannot write {name}: {exc.strerror or exc}") from None
    what = _INPUTS.get((st.st_dev, st.st_ino))
    if what is not None:
        raise OutputError(f"{name}: is the {what} this command reads; "
                          f"refusing to overwrite an input")
    mode = st.st_mode
    if stat.S_ISREG(mode):
        return "file", target
    if stat.S_ISCHR(mode) or stat.S_ISFIFO(mode):
        return "stream", target
    raise OutputError(f"{name}: is {_kind(mode)}; expected a file name to write "
                      f"(vizlf replaces only regular files)")


def _kind(mode: int) -> str:
    for test, what in ((stat.S_ISREG, "a regular file"), (stat.S_ISDIR, "a directory"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return what
    return "not a regular file"


def kind_of(path) -> str:
    """What ``path`` is, for messages: "a regular file", "a directory", "a
    FIFO", "a character device"... (the link's target for a symlink)."""
    try:
        return _kind(os.stat(path).st_mode)
    except OSError:
        return "unreadable"


def not_a_file(path) -> str:
    """Why ``path`` cannot be read as a file: "file not found", "is a
    directory", "is a FIFO, not a regular file"... (for input errors)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "file not found"
    except OSError as exc:
        return f"cannot read ({exc.strerror or exc})"
    return f"is {_kind(mode)}, not a regular file"


def _make_temporary(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    prefix = temporary_prefix(path)
    clean_stale(path.parent, prefix)
    fd, name = tempfile.mkstemp(prefix=f"{prefix}{owner_tag()}.", suffix=".tmp" + path.suffix,
                                dir=path.parent)
    os.close(fd)
    # mkstemp makes the file private (0600); a result file should get the
    # usual permissions, as open() would give it.
    os.chmod(name, 0o666 & ~_umask())
    return Path(name)


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary file path; on success its content goes to ``path``.

    For a regular file (or a new name) the temporary file is beside the
    target and renamed over it; for a stream (``-``, a device, a FIFO, see
    :func:`check_output`) it is in the system's temporary folder and copied
    to the stream.  On any exception the temporary file is removed.
    """
    how, target = check_output(path)
    try:
        if how == "file":
            tmp = _make_temporary(target)
        else:
            prefix = "vizlf-out-"
            clean_stale(Path(tempfile.gettempdir()), prefix)
            fd, name = tempfile.mkstemp(prefix=f"{prefix}{owner_tag()}.")
            os.close(fd)
            tmp = Path(name)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    LIVE_TEMPORARIES.add(str(tmp))
    try:
        yield tmp
        if how == "file":
            os.replace(tmp, target)
        else:
            _write_stream(how, target, tmp.read_bytes())
    except OSError as exc:
        # Name the output the user gave, not the temporary (disk full...).
        if exc.filename not in (None, str(tmp), os.fspath(target)):
            raise
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)
        LIVE_TEMPORARIES.discard(str(tmp))


def _write_stream(how: str, target: Path, data: bytes) -> None:
    if how in ("stdout", "stderr"):
        stream = getattr(sys, how)
        stream.flush()
        stream.buffer.write(data)
        stream.buffer.flush()
        return
    with open(target, "wb", buffering=0) as fh:
        fh.write(data)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` following the output policy (module docs)."""
    how, target = check_output(path)
    if how != "file":
        try:
            _write_stream(how, target, data)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        return
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, data) -> None:
    """Write JSON atomically; refuses NaN/inf (they are not JSON)."""
    atomic_write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


#: Image formats by file suffix (Pillow's format names).
IMAGE_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG"}


def image_format(path) -> str:
    """The image format of an output name: by its suffix, PNG for a stream
    (``-``, a device, a FIFO) without one; OutputError for a file whose
    suffix is neither PNG nor JPEG (it would be mislabelled)."""
    name = os.fspath(path)
    suffix = Path(name).suffix.lower()
    if suffix not in IMAGE_FORMATS and check_output(path)[0] != "file":
        return "PNG"
    if suffix not in IMAGE_FORMATS:
        raise OutputError(f"{name}: unknown image type {suffix or '(no suffix)'!r}; "
                          f"expected one of {', '.join(IMAGE_FORMATS)}")
    return IMAGE_FORMATS[suffix]


def write_image(path, image) -> None:
    """Write an (h, w, 3) uint8 image as PNG or JPEG by ``path``'s suffix
    (:func:`image_format`), following the output policy."""
    import numpy as np
    from PIL import Image

    fmt = image_format(path)
    pixels = Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8))
    with atomic_path(path) as tmp:
        pixels.save(tmp, format=fmt, **({"quality": 95} if fmt == "JPEG" else {}))
