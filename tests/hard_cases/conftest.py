"""Fixtures of the hard-case suite: the small TOML scene on disk (the
helpers the cases share are in ``tests/_support.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests._support import SMALL_SCENE


@pytest.fixture(scope="session")
def small_scene_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("hard-scenes") / "hard.toml"
    path.write_text(SMALL_SCENE)
    return path
