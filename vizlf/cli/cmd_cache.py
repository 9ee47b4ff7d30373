"""``vizlf cache``: list the cache's entries, prune them by age or total size.

Entries are named by a hash of their inputs (:func:`vizlf.store.cache_entry`);
only such names are listed or removed, so a file someone put in the cache
folder is never touched.
"""

from __future__ import annotations

import re
import time

from vizlf.errors import VizlfError

_SIZE_UNITS = {"": 1, "b": 1, "k": 2**10, "kib": 2**10, "m": 2**20, "mib": 2**20,
               "g": 2**30, "gib": 2**30, "t": 2**40, "tib": 2**40}
_AGE_UNITS = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "cache", help="list or prune the cache (fields, processed meshes)",
        description="List the entries of the vizlf cache ($VIZLF_CACHE, else the "
                    "platform's user cache folder) or remove some: those not modified "
                    "for a given age, then the oldest until the rest fit a given size.")
    sub = p.add_subparsers(dest="cache_command", metavar="ACTION", required=True)
    ls = sub.add_parser("list", help="each entry: kind, size, age, path",
                        description="List every cache entry, oldest first, and the total.")
    ls.add_argument("--json", default=None, metavar="FILE",
                    help="also write the list as JSON ('-' for stdout)")
    ls.set_defaults(func=run_list)
    pr = sub.add_parser("prune", help="remove old entries, or the oldest beyond a size",
                        description="Remove entries not modified for --older-than, then "
                                    "the oldest until the rest take at most --max-size; "
                                    "and the temporaries of killed vizlf processes, and "
                                    "what vizlf wrote in the cache folders of older "
                                    "versions (fields/, meshes/), which it never reads, "
                                    "and numba's kernels compiled from other vizlf "
                                    "sources (stale kernels-<key> folders).")
    pr.add_argument("--older-than", default=None, metavar="AGE",
                    help="e.g. 30d, 12h, 90m, 3600 (seconds)")
    pr.add_argument("--max-size", default=None, metavar="SIZE",
                    help="e.g. 2G, 500M, 0 (bytes; K/M/G/T are powers of 1024)")
    pr.add_argument("--dry-run", action="store_true", help="only say what would go")
    pr.add_argument("--json", default=None, metavar="FILE",
                    help="also write what was removed as JSON ('-' for stdout)")
    pr.set_defaults(func=run_prune)


def parse_amount(name: str, text, units: dict) -> float | None:
    """``"2G"`` -> 2 * 2**30 with ``units`` mapping suffixes to factors; one
    line naming ``name`` for anything else (negative, NaN, unknown unit)."""
    if text is None:
        return None
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?)\s*([A-Za-z]*)\s*", str(text))
    if m is None or m.group(2).lower() not in units:
        raise VizlfError(f"{name}: expected a number with an optional unit "
                         f"({', '.join(u for u in units if u)}), got {text!r}")
    return float(m.group(1)) * units[m.group(2).lower()]


def _rows(entries, now):
    return [{"kind": e.kind, "path": str(e.path), "bytes": e.bytes,
             "age_s": round(now - e.mtime, 1)} for e in entries]


def _print(entries, now, header: str) -> None:
    from vizlf import store
    from vizlf._validation import format_bytes
    from vizlf.cli._common import format_table

    root = store.cache_root()

    def shown(path):
        # The stale kernel folders live beside numba's cache, not under the
        # cache root: their whole path.
        return path.name if root in path.parents else str(path)

    print(header)
    if entries:
        print(format_table([("kind", lambda e: e.kind, ""),
                            ("size", lambda e: format_bytes(e.bytes), ""),
                            ("age", lambda e: _age(now - e.mtime), ""),
                            ("entry", lambda e: shown(e.path), "")], entries))
    print(f"{len(entries)} entries, {format_bytes(sum(e.bytes for e in entries))}")


def _age(seconds: float) -> str:
    for unit, factor in (("d", 86400), ("h", 3600), ("m", 60)):
        if seconds >= factor:
            return f"{seconds / factor:.1f} {unit}"
    return f"{max(seconds, 0):.0f} s"


def _stale_kernels() -> list:
    """The stale compiled-kernel folders (vizlf._kernel_cache.stale_folders)
    as cache entries of kind ``"stale kernels"``."""
    import os
    from pathlib import Path

    import vizlf
    from vizlf import store
    from vizlf._kernel_cache import stale_folders

    out = []
    for path in stale_folders(os.path.dirname(os.path.abspath(vizlf.__file__))):
        p = Path(path)
        try:
            out.append(store.CacheEntry("stale kernels", p, store.tree_size(p),
                                        p.stat().st_mtime))
        except OSError:  # removed meanwhile
            continue
    return out


def run_list(args) -> int:
    from vizlf import store
    from vizlf._io import atomic_write_json

    now = time.time()
    entries = store.cache_entries() + _stale_kernels()
    _print(entries, now, f"cache {store.cache_root()}")
    if args.json:
        atomic_write_json(args.json, {"root": str(store.cache_root()),
                                      "entries": _rows(entries, now)})
    return 0


def run_prune(args) -> int:
    from vizlf import _io, store
    from vizlf._io import atomic_write_json

    older = parse_amount("--older-than", args.older_than, _AGE_UNITS | {"": 1})
    size = parse_amount("--max-size", args.max_size, _SIZE_UNITS)
    if older is None and size is None:
        raise VizlfError("cache prune: give --older-than AGE and/or --max-size SIZE")
    now = time.time()
    removed = store.prune_cache(max_bytes=None if size is None else int(size),
                                older_than=older, dry_run=args.dry_run, now=now)
    stale = _stale_kernels()
    if not args.dry_run:
        for e in stale:
            _io.remove_tree(e.path)
    removed += stale
    _print(removed, now, f"cache {store.cache_root()}: "
                         f"{'would remove' if args.dry_run else 'removed'}")
    if args.json:
        atomic_write_json(args.json, {"root": str(store.cache_root()),
                                      "dry_run": bool(args.dry_run),
                                      "removed": _rows(removed, now)})
    return 0
