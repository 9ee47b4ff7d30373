"""Every test id docs/reliability.md cites names a test that exists: a
renamed or deleted test leaves its row pointing at nothing.

Ids are ``file.py::name`` (``name[param]`` for one parametrized case),
relative to ``tests/hard_cases/``, or to ``tests/`` for a file that is not
there, as the page says; or to the repository root when they start with
``tests/``.
The test files are parsed, not imported: the check costs no imports.
"""

import ast
import re

import pytest

from tests._support import ROOT

PAGE = ROOT / "docs" / "reliability.md"
TESTS = ROOT / "tests"
HARD = TESTS / "hard_cases"
CITED = re.compile(r"`([^`\s]+\.py)::([A-Za-z_][A-Za-z0-9_]*)(\[[^`\]]*\])?`")


def cited_ids(text: str) -> list[str]:
    return [m.group(0).strip("`") for m in CITED.finditer(text)]


def missing_test(node_id: str) -> str | None:
    """Why ``node_id`` names no test (None when it does)."""
    m = CITED.fullmatch(f"`{node_id}`")
    if m is None:
        return "not a test id"
    path, name, param = m.groups()
    if path.startswith("tests/"):
        file = ROOT / path
    else:
        file = HARD / path if (HARD / path).is_file() else TESTS / path
    if not file.is_file():
        return f"no file {file.relative_to(ROOT)}"
    functions = {n.name: n for n in ast.parse(file.read_text(encoding="utf-8")).body
                 if isinstance(n, ast.FunctionDef)}
    if name not in functions:
        return f"no {name} in {file.relative_to(ROOT)}"
    if not name.startswith("test"):
        return f"{name} is not a test function"
    if param and not any("parametrize" in ast.unparse(d)
                         for d in functions[name].decorator_list):
        return f"{name} is not parametrized, cited as {name}{param}"
    return None


def test_every_cited_test_id_exists():
    ids = cited_ids(PAGE.read_text(encoding="utf-8"))
    # The page cites one test per row: a pattern that found none would pass.
    assert len(ids) > 100
    stale = {i: why for i in sorted(set(ids)) if (why := missing_test(i))}
    assert not stale, stale


def test_a_file_name_cited_without_its_folder_is_in_one_folder_only():
    hard = {p.name for p in HARD.glob("test_*.py")}
    assert hard and not hard & {p.name for p in TESTS.glob("test_*.py")}


@pytest.mark.parametrize("node_id, why", [
    ("test_twoplane_hard.py::test_no_such_test", "no test_no_such_test in tests/hard_cases"),
    ("test_no_such_file.py::test_x", "no file tests/test_no_such_file.py"),
    ("test_cli.py::test_no_such_test", "no test_no_such_test in tests/test_cli.py"),
    ("tests/test_cli.py::test_no_such_test", "no test_no_such_test in tests/test_cli.py"),
    ("test_twoplane_hard.py::test_coincident_planes_are_rejected[x]", "is not parametrized"),
    ("test_render_modes_hard.py::scaled_small_scene", "scaled_small_scene is not a test"),
    ("test_bad_scenes.py", "not a test id"),
])
def test_ids_of_missing_tests_are_reported(node_id, why):
    assert why in missing_test(node_id)


@pytest.mark.parametrize("node_id", [
    "test_twoplane_hard.py::test_parallel_lines_are_invalid[0.0]",
    "test_bad_scenes.py::test_huge_generator_resolution_is_a_scene_error[1e9]",
    "tests/test_cli.py::test_help_lists_the_discovered_subcommands",
    "test_cli.py::test_help_lists_the_discovered_subcommands",
])
def test_ids_of_existing_tests_pass(node_id):
    assert missing_test(node_id) is None
