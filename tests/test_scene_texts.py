"""The suite's scenes are one text plus overrides (tests/_support.py): they
hold exactly the values of the two hand-written texts they replaced, and
writing the overrides into the text means what ``load_scene(path,
overrides)`` (``--set``) means."""

import hashlib
import json
import tomllib

import pytest

from tests._support import HARD, SCENE, SMALL_SCENE, TINY, TINY_SCENE, scene_text
from vizlf.scene import load_scene

# sha256 of the parsed TOML (sorted JSON: the part of Scene.hash that reads
# the file) of the texts tests/conftest.py and tests/hard_cases/conftest.py
# held before the overrides; Scene.hash itself adds the generated meshes,
# which these tests do not pin.
OLD_DIGESTS = {"tiny": "4aeb362ead8e95dd841e8f2e4b1cefd83384ce34f0187de1f0cf1fa8306835c0",
               "hard": "e3556166add2a3cc581099e05fd4a074b47b089a6b228e34719540faa20912a7"}


def data_digest(text: str) -> str:
    data = tomllib.loads(text)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


@pytest.mark.parametrize("name, text", [("tiny", TINY_SCENE), ("hard", SMALL_SCENE)])
def test_derived_scenes_hold_the_values_of_the_old_texts(name, text):
    assert data_digest(text) == OLD_DIGESTS[name]
    assert tomllib.loads(text)["name"] == name


@pytest.mark.parametrize("overrides, text", [(TINY, TINY_SCENE), (HARD, SMALL_SCENE)])
def test_written_overrides_mean_what_load_scene_overrides_mean(tmp_path, overrides, text):
    base, derived = tmp_path / "base.toml", tmp_path / "derived.toml"
    base.write_text(SCENE)
    derived.write_text(text)
    assert load_scene(base, overrides).hash == load_scene(derived).hash
    # Not vacuous: the overrides change the scene.
    assert load_scene(base).hash != load_scene(derived).hash


def test_scene_text_keeps_the_layout_and_appends_new_keys():
    text = scene_text({"objects[1].grid": [5, 5, 5], "lights[1].intensity": 0.5})
    assert text.count("\n") == SCENE.count("\n") + 1
    assert "grid = [5, 5, 5]\nmaterial = { color = [0.8, 0.3, 0.2] }" in text
    assert 'params = { radius = 0.5, resolution = 12 }' in text
    assert tomllib.loads(text)["lights"][1]["intensity"] == 0.5
    assert scene_text() == SCENE
