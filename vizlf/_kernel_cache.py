"""Where numba caches vizlf's compiled kernels: a folder keyed by the sources
of every vizlf module that defines compiled functions.

numba's ``cache=True`` re-validates a cached kernel against its *own* source
file only (its index stores that file's modification time and size).  A
kernel that inlines functions from other modules (the fused relight kernel
inlines resampling.py, surface.py and silhouette.py) would keep running the
stale machine code after only those modules change.  Keying the cache
folder by a hash of all of them makes any such change start from a fresh
folder.  It is set through numba's ``NUMBA_CACHE_DIR`` (read when numba is
imported; :mod:`vizlf`'s ``__init__`` runs this before any kernel module) and
``numba.config.CACHE_DIR`` when numba was imported first.

The folder is ``<vizlf>/__pycache__/kernels-<key>`` (where numba would put
the caches anyway), or ``$NUMBA_CACHE_DIR/kernels-<key>`` when the user set
numba's own variable.  If it is not writable, numba falls back to its usual
locations.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys

#: Name prefix of the keyed folders (a set ``NUMBA_CACHE_DIR`` that already
#: ends in one, inherited by a child process, is replaced, not nested).
PREFIX = "kernels-"

#: A module whose source contains this defines compiled functions, which
#: any kernel may inline.
_MARKER = b"njit"

#: A keyed folder's name, and what numba writes in it: index and data files
#: (``.nbi``, ``.nbc``), or their temporaries, one folder per source folder.
_FOLDER = re.compile(re.escape(PREFIX) + r"[0-9a-f]{16}")
_NUMBA_FILE = re.compile(r".+\.(nbi|nbc)(\.tmp\.[0-9a-f]+)?")


def kernel_sources_key(package_dir: str) -> str:
    """Hash of the relative paths and contents of every module under
    ``package_dir`` that defines compiled functions (16 hex digits)."""
    h = hashlib.sha256()
    for root, dirs, files in os.walk(package_dir):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if not name.endswith(".py"):
                continue
            path = os.path.join(root, name)
            with open(path, "rb") as f:
                data = f.read()
            if _MARKER in data:
                h.update(os.path.relpath(path, package_dir).encode() + b"\0")
                h.update(hashlib.sha256(data).digest())
    return h.hexdigest()[:16]


def cache_dir(package_dir: str, environ=os.environ) -> str:
    """The keyed cache folder for the package at ``package_dir``."""
    base = environ.get("NUMBA_CACHE_DIR")
    if base and os.path.basename(os.path.normpath(base)).startswith(PREFIX):
        base = os.path.dirname(os.path.normpath(base))
    if not base:
        base = os.path.join(package_dir, "__pycache__")
    return os.path.join(base, PREFIX + kernel_sources_key(package_dir))


def configure(package_dir: str) -> str:
    """Point numba's cache at :func:`cache_dir` (before the first kernel is
    decorated); returns the folder."""
    path = cache_dir(package_dir)
    os.environ["NUMBA_CACHE_DIR"] = path
    if "numba" in sys.modules:  # imported before vizlf: its config is already read
        sys.modules["numba"].config.CACHE_DIR = path
    return path


def stale_folders(package_dir: str, environ=os.environ) -> list[str]:
    """The keyed folders beside :func:`cache_dir` compiled from other
    sources (an older version, another checkout of the tree): this one never
    reads them.  Only folders holding nothing but numba's cache files (in
    its per-source subfolders) are listed, so anything else someone put
    beside them is never touched."""
    current = cache_dir(package_dir, environ)
    base = os.path.dirname(current)
    try:
        names = sorted(os.listdir(base))
    except OSError:
        return []
    out = []
    for name in names:
        path = os.path.join(base, name)
        if name == os.path.basename(current) or not _FOLDER.fullmatch(name) \
                or os.path.islink(path) or not os.path.isdir(path):
            continue
        if all(_only_numba_files(os.path.join(path, sub)) for sub in os.listdir(path)):
            out.append(path)
    return out


def _only_numba_files(sub: str) -> bool:
    if os.path.islink(sub) or not os.path.isdir(sub):
        return False
    for name in os.listdir(sub):
        f = os.path.join(sub, name)
        if os.path.islink(f) or not os.path.isfile(f) or not _NUMBA_FILE.fullmatch(name):
            return False
    return True
