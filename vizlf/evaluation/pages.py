"""Results pages whose every number comes from the benchmarks' JSON files.

A page is written from a template (``docs/results-relighting.md.in``...): the
template's text with every ``{{ ... }}`` replaced.  Inside the braces:

* ``EXPR`` or ``EXPR | FORMAT``: an arithmetic expression (numbers, ``+ - *
  / **``, comparisons, ``a if c else b``, ``min``, ``max``, ``abs``, string
  constants) whose references ``[FILE: ROW: FIELD]`` read one number of a
  bench JSON: FILE the JSON's name without ``.json``; ROW words that pick
  exactly one row (a method ``A2.2``, a filter ``uvst``, a reconstruction
  ``depth``, ``L4`` for 4 lights, ``opt=plane`` for an option set; rows
  that differ in a key the words do not name make the reference ambiguous,
  an error); FIELD a row key, ``a.b`` for a key of a nested dict.
  FORMAT is a :func:`format` spec (``.2f``), or empty for ``str``.
* ``NAME`` or ``NAME: ARG``: a named snippet (a whole table, the aims list,
  the machine line), a function of the loaded JSON files.

A reference to a missing file, row or field is an error (:class:`PageError`),
never an empty or a default number: a page cannot quote what was not
measured.  :func:`aims` evaluates the issue-15 accuracy and time aims from
the reconstruction bench and, where an aim is missed, splits the mean by
distance from the silhouette (``deltaE_part_by_distance``).
"""

from __future__ import annotations

import ast
import operator
import re
from dataclasses import dataclass
from typing import Callable, Mapping

from vizlf.errors import VizlfError

ROW_KEYS = ("method", "filter", "reconstruction", "lights", "options")
_FILTERS = ("none", "uv", "st", "uvst")
_RECONSTRUCTIONS = ("thesis", "focal", "depth")
_PLACEHOLDER = re.compile(r"\{\{(.*?)\}\}", re.S)
_REFERENCE = re.compile(r"\[([^\[\]:]+):([^\[\]:]*):([^\[\]:]+)\]")


class PageError(VizlfError):
    """A template refers to something the JSON files do not hold."""


def _row_filter(words: str) -> dict:
    want = {}
    for w in words.split():
        if re.fullmatch(r"A\d(\.\d)?", w):
            key, value = "method", w
        elif w in _FILTERS:
            key, value = "filter", w
        elif w in _RECONSTRUCTIONS:
            key, value = "reconstruction", w
        elif re.fullmatch(r"L\d+", w):
            key, value = "lights", int(w[1:])
        elif w.startswith("opt="):
            key, value = "options", w[4:]
        else:
            raise PageError(f"row {words!r}: cannot read {w!r} (a method, filter, "
                            f"reconstruction, L<lights> or opt=<options>)")
        if key in want:
            raise PageError(f"row {words!r}: two values for {key}")
        want[key] = value
    return want


def find_row(data: Mapping[str, dict], name: str, words: str) -> dict:
    """The one row of bench JSON ``name`` that ``words`` pick (see the
    module docstring); an error if the file is missing or the words pick no
    row or several."""
    want = _row_filter(words)
    rows = [r for r in _need_rows(data, name)
            if all(r.get(k, "thesis" if k == "reconstruction" else None) == v
                   for k, v in want.items())]
    if not rows:
        raise PageError(f"{name}.json: no row {words!r}")
    if len(rows) > 1:
        differ = [k for k in ROW_KEYS if len({str(r.get(k)) for r in rows}) > 1]
        raise PageError(f"{name}.json: {len(rows)} rows {words!r} (they differ in "
                        f"{', '.join(differ)})")
    return rows[0]


def value(data: Mapping[str, dict], name: str, words: str, field: str) -> float:
    """One number of one row: ``field`` of :func:`find_row`, ``a.b`` into a
    nested dict; missing or None is an error."""
    v = find_row(data, name, words)
    for part in field.split("."):
        if not isinstance(v, Mapping) or part not in v:
            raise PageError(f"{name}.json row {words!r}: no field {field!r}")
        v = v[part]
    if v is None:
        raise PageError(f"{name}.json row {words!r}: {field} was not measured (None)")
    return v


_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_COMPARE = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt,
            ast.GtE: operator.ge}
_CALLS = {"min": min, "max": max, "abs": abs}


def _evaluate(node, names):
    """Arithmetic only: the template is ours, but a typo must fail, not run."""
    if isinstance(node, ast.Expression):
        return _evaluate(node.body, names)
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str)):
        return node.value
    if isinstance(node, ast.Name) and node.id in names:
        return names[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        return _BINARY[type(node.op)](_evaluate(node.left, names),
                                      _evaluate(node.right, names))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_evaluate(node.operand, names)
    if isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _COMPARE:
        return _COMPARE[type(node.ops[0])](_evaluate(node.left, names),
                                           _evaluate(node.comparators[0], names))
    if isinstance(node, ast.IfExp):
        return _evaluate(node.body if _evaluate(node.test, names) else node.orelse, names)
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id in _CALLS and not node.keywords):
        return _CALLS[node.func.id](*(_evaluate(a, names) for a in node.args))
    raise PageError(f"cannot evaluate {ast.unparse(node)!r} (arithmetic, comparisons, "
                    f"'a if c else b', min, max, abs only)")


def expression(data: Mapping[str, dict], text: str):
    """The value of one placeholder expression (module docstring)."""
    names = {}

    def ref(m):
        key = f"_r{len(names)}"
        names[key] = value(data, m.group(1).strip(), m.group(2).strip(), m.group(3).strip())
        return key

    source = _REFERENCE.sub(ref, text)
    try:
        tree = ast.parse(source.strip(), mode="eval")
    except SyntaxError:
        raise PageError(f"cannot read the expression {text.strip()!r}") from None
    return _evaluate(tree, names)


def render(template: str, data: Mapping[str, dict],
           snippets: Mapping[str, Callable[..., str]]) -> str:
    """``template`` with every ``{{ ... }}`` replaced (module docstring);
    every error names the placeholder."""
    def one(m):
        inner = m.group(1).strip()
        head, _, arg = inner.partition(":")
        try:
            if head.strip() in snippets and "[" not in inner:
                return snippets[head.strip()](data, *([arg.strip()] if arg else []))
            expr, _, spec = inner.rpartition("|") if "|" in inner else (inner, "", "")
            v = expression(data, expr)
            return format(v, spec.strip()) if spec.strip() else str(v)
        except PageError as e:
            raise PageError(f"{{{{ {inner} }}}}: {e}") from None
        except (TypeError, ValueError, ZeroDivisionError) as e:
            raise PageError(f"{{{{ {inner} }}}}: {e}") from None

    return _PLACEHOLDER.sub(one, template)


# --- the machine -------------------------------------------------------------

def machine(data: Mapping[str, dict], *names: str) -> str:
    """One line: the cores and CPU the benches ran on and the 1-min load
    average from the first start to the last end over ``names`` (every
    loaded bench JSON when none is named)."""
    names = names or tuple(n for n, d in data.items() if d is not None and "machine" in d)
    ms = []
    for n in names:
        if data.get(n) is None or "machine" not in data[n]:
            raise PageError(f"{n}.json: missing, or written before the bench recorded "
                            f"the machine (run its bench again)")
        ms.append(data[n]["machine"])
    if not ms:
        raise PageError("no bench JSON with the machine recorded")
    loads = [m["load_before"][0] for m in ms] + [m["load_after"][0] for m in ms]
    cpus = sorted({f"{m['cores']} cores ({m['cpu']})" for m in ms})
    return (f"{', '.join(cpus)}, 1-minute load average {min(loads):.1f}–{max(loads):.1f} "
            f"during the runs ({sum(m['seconds'] for m in ms) / 60:.1f} min of benchmarks)")


# --- the aims ----------------------------------------------------------------

@dataclass(frozen=True)
class Aim:
    """An aim on the depth-corrected ``uvst`` reconstruction of one method:
    ΔE mean at most ``deltaE``, with ``lights`` new lights."""
    method: str
    lights: int
    deltaE: float

    @property
    def words(self) -> str:
        return self.method if self.method == "A0" else f"{self.method} L{self.lights}"

    @property
    def label(self) -> str:
        return self.method if self.method == "A0" else \
            f"{self.method} with {self.lights} lights"


#: Issue 15's aims (knot 512², whole image): A0 ≤ 2.0, A1.2 4 lights ≤ 2.5,
#: A2.2 4 lights ≤ 4.0; p95 at least halved; ≤ 1.5× the thesis
#: reconstruction's time; faster than the Embree reference, aim ≤ 0.5× of it.
ISSUE_15_AIMS = (Aim("A0", 0, 2.0), Aim("A1.2", 4, 2.5), Aim("A2.2", 4, 4.0))
P95_RATIO = 0.5
TIME_RATIO = 1.5
REFERENCE_RATIO = 0.5


def _verdict(ok: bool) -> str:
    return "**met**" if ok else "**missed**"


def band_split(row: dict, target: float | None = None) -> str:
    """Which pixels hold a mean back: each silhouette-distance band's part
    of ΔE mean (the parts add up to it), and the mean of the pixels beyond
    the 0-2 px band alone (against ``target``)."""
    parts = row.get("deltaE_part_by_distance")
    means = row.get("deltaE_by_distance")
    if not parts or any(v is None for v in parts.values()):
        raise PageError(f"row {row.get('method')} {row.get('reconstruction')}: no "
                        f"deltaE_part_by_distance (run the bench again)")
    first = next(iter(parts))
    total = row["deltaE_mean"]
    inner = means[first]
    share = parts[first] / inner if inner else 0.0  # pixels of the band among the counted
    rest = (total - parts[first]) / (1.0 - share) if share < 1.0 else None
    text = (f"of its {total:.2f}, the pixels within {first} px of the silhouette "
            f"({100 * share:.1f} % of the counted pixels, ΔE {inner:.1f} there) carry "
            f"{parts[first]:.2f}; by band " + ", ".join(f"{b} px {p:.2f}"
                                                          for b, p in parts.items()))
    if rest is not None:
        text += f"; beyond {first.split('-')[1]} px alone the mean is {rest:.2f}"
        if target is not None:
            text += (" (within the aim: the silhouette band holds it back)" if rest <= target
                     else " (above the aim too: the interior holds it back as well)")
    return text


def _aim_line(aim: Aim, depth: dict, thesis: dict, label: str) -> str:
    de, p95, p95_t = depth["deltaE_mean"], depth["deltaE_p95"], thesis["deltaE_p95"]
    line = (f"- {label}, ΔE mean ≤ {aim.deltaE:g}: {_verdict(de <= aim.deltaE)}, "
            f"{de:.2f} (thesis {thesis['deltaE_mean']:.2f})")
    if de > aim.deltaE:
        line += f"; {band_split(depth, aim.deltaE)}"
    ratio = p95 / p95_t
    line += (f".  p95 at least halved: {_verdict(ratio <= P95_RATIO)}, {p95_t:.1f} → "
             f"{p95:.1f} ({ratio:.2f}×).")
    t = depth["cpu_ms_total"] / thesis["cpu_ms_total"]
    ref = depth["cpu_ms_total"] / depth["cpu_ms_reference"]
    line += (f"  Time ≤ {TIME_RATIO:g}× the thesis reconstruction's: "
             f"{_verdict(t <= TIME_RATIO)}, {t:.2f}× (CPU {depth['cpu_ms_total']:.0f} "
             f"against {thesis['cpu_ms_total']:.0f} ms; wall "
             f"{depth['ms_total'] / thesis['ms_total']:.2f}×).  Faster than the Embree "
             f"reference of the same run: {_verdict(ref < 1.0)}, {ref:.2f}× of its "
             f"{depth['cpu_ms_reference']:.0f} ms CPU; ≤ {REFERENCE_RATIO:g}× of it: "
             f"{_verdict(ref <= REFERENCE_RATIO)}.")
    if depth.get("normal_err_mean") is not None:
        far = list(depth["deltaE_by_distance"])[-1]
        line += (f"  Normal error {depth['normal_err_mean']:.1f}°; ΔE {far} px from the "
                 f"silhouette {_need_value(depth, 'deltaE_by_distance', far):.2f}.")
    if depth.get("precompute_s"):
        line += (f"  Plus {depth['precompute_s']:.1f} s of per-field precomputation, "
                 f"not in the frame times.")
    return line


def aims(data: Mapping[str, dict], name: str = "knot-reconstructions") -> str:
    """The issue-15 aims as a Markdown list, each evaluated from the rows of
    bench JSON ``name`` (depth against thesis, uvst): met or missed, the
    measured value and ratio, and for a missed ΔE aim its split by distance
    from the silhouette (:func:`band_split`).  Times are process CPU ms (all
    threads), the measure that a loaded machine disturbs least."""
    return "\n".join(
        _aim_line(aim, find_row(data, name, f"{aim.words} uvst depth"),
                  find_row(data, name, f"{aim.words} uvst thesis"), aim.label)
        for aim in ISSUE_15_AIMS)


def aims_with_options(data: Mapping[str, dict], names: str) -> str:
    """The same aims for every option set of a second bench (``names``:
    that bench's JSON name, then the one :func:`aims` reads): each of its
    depth rows (A2.x normal fits...) against the thesis reconstruction of
    the first bench, the baseline the aims are stated against."""
    name, base = names.split()
    lines = []
    for aim in ISSUE_15_AIMS:
        rows = [r for r in _need_rows(data, name) if r["method"] == aim.method
                and r["lights"] == aim.lights and r.get("reconstruction") == "depth"]
        if rows:
            thesis = find_row(data, base, f"{aim.words} uvst thesis")
            lines += [_aim_line(aim, r, thesis, f"{aim.label}, `{r['options']}`")
                      for r in rows]
    if not lines:
        raise PageError(f"{name}.json: no depth row for any aim's method")
    return "\n".join(lines)


def _need_value(row, key, band):
    v = row[key][band]
    if v is None:
        raise PageError(f"row {row['method']} {row.get('reconstruction')}: no {key} {band}")
    return v


def _need_rows(data, name):
    if data.get(name) is None:
        raise PageError(f"{name}.json: missing (run its bench first)")
    return data[name]["rows"]


# --- the uv sweep against the plenoptic-sampling prediction -------------------

#: The measured knee is the coarsest resolution whose error is within this
#: fraction of the finest resolution's.
KNEE_TOLERANCE = 0.10


def knee(errors: Mapping[int, float], tolerance: float = KNEE_TOLERANCE) -> int:
    """The coarsest measured resolution from which the error stays within
    ``tolerance`` of the finest one's: where refining stops paying.
    ``errors`` maps resolution -> error, at least two of them."""
    if len(errors) < 2:
        raise PageError(f"a knee needs at least two resolutions, got {len(errors)}")
    res = sorted(errors)
    floor = errors[res[-1]]
    for i, r in enumerate(res):
        if all(errors[q] <= (1.0 + tolerance) * floor for q in res[i:]):
            return r
    return res[-1]


def knee_matches(measured: int, predicted: int, resolutions) -> bool:
    """Whether a measured knee is where a prediction puts it: the first
    measured resolution at or above the predicted one (the sweep cannot
    place a knee between its points)."""
    above = [r for r in sorted(resolutions) if r >= predicted]
    return bool(above) and measured == above[0]
