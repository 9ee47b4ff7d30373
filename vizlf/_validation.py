"""Validation at public entry points.

Every check names the argument it rejects, so that a message read out of
context (a CLI error line, a log) still says what to fix.  Domain errors
are in :mod:`vizlf.errors`.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence

import numpy as np

from vizlf.errors import GeometryError, VizlfError


@contextlib.contextmanager
def parsing(name: str, error: type[VizlfError] = VizlfError):
    """Turn what a reader raises on hostile input into one ``error`` naming
    ``name`` (a file, ``--set KEY``): RecursionError (values nested hundreds
    deep), OverflowError (integers beyond a float) and any other ValueError.
    Errors of vizlf itself pass unchanged."""
    try:
        yield
    except VizlfError:
        raise
    except RecursionError:
        raise error(f"{name}: values nested too deeply to read") from None
    except OverflowError as exc:
        raise error(f"{name}: a number is out of range ({exc})") from None
    except ValueError as exc:
        raise error(f"{name}: {one_line(exc)}") from None


def format_bytes(n: float) -> str:
    """``n`` bytes for a message, in the largest binary unit below it
    (``"912 B"``, ``"1.0 KiB"``, ``"2,794.3 GiB"``): a small limit or estimate
    never reads as ``0.0 MiB``."""
    value, unit = float(n), "B"
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(value) < 1024 or unit == "GiB":
            break
        value /= 1024
    return f"{value:,.0f} B" if unit == "B" else f"{value:,.1f} {unit}"


#: Longest message an error line shows (a value of megabytes is cut).
MAX_MESSAGE = 400


def one_line(exc: BaseException | str) -> str:
    """A message on one line, at most :data:`MAX_MESSAGE` characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= MAX_MESSAGE else text[:MAX_MESSAGE - 1] + "\u2026"


def check_vector(name: str, value, size: int = 3, *, nonzero: bool = False,
                 error=GeometryError) -> np.ndarray:
    """Return ``value`` as a finite float64 vector of ``size`` components."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{name}: expected {size} numbers, got {value!r}") from None
    if arr.shape != (size,):
        raise error(f"{name}: expected {size} numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name}: expected finite numbers, got {value!r}")
    if nonzero and not np.linalg.norm(arr) > 0.0:
        raise error(f"{name}: expected a non-zero vector, got {value!r}")
    return arr


def check_positive(name: str, value, *, allow_zero: bool = False,
                   error=GeometryError) -> float:
    """Return ``value`` as a finite float that is > 0 (or >= 0)."""
    if isinstance(value, bool):
        raise error(f"{name}: expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise error(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        bound = "non-negative" if allow_zero else "positive"
        raise error(f"{name}: expected a finite {bound} number, got {value!r}")
    return x


def check_int(name: str, value, *, minimum: int = 1, error=GeometryError) -> int:
    """Return ``value`` as an int >= ``minimum`` (bools are not integers).

    The message says "a positive integer" for ``minimum=1``, "a non-negative
    integer" for 0, else "an integer >= minimum".
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        word = {1: "a positive integer", 0: "a non-negative integer"}.get(
            minimum, f"an integer >= {minimum}")
        raise error(f"{name}: expected {word}, got {value!r}")
    return int(value)


def check_int_tuple(name: str, value, size: int, *, minimum: int = 1,
                    error=GeometryError) -> tuple[int, ...]:
    """Return ``value`` as a tuple of ``size`` integers >= ``minimum``."""
    ok = (isinstance(value, Sequence) and not isinstance(value, str)
          and len(value) == size
          and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                  and v >= minimum for v in value))
    if not ok:
        word = "positive" if minimum == 1 else f">= {minimum}"
        raise error(f"{name}: expected {size} {word} integers, got {_show(value)}")
    return tuple(int(v) for v in value)


def check_points(name: str, value, *, error=GeometryError) -> np.ndarray:
    """Return ``value`` as a finite float64 array of shape ``(n, 3)``."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1 and arr.shape == (3,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise error(f"{name}: expected an (n, 3) array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name}: contains NaN or inf")
    return arr


def _show(value) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, str):
        return repr(value)
    return str(value)
