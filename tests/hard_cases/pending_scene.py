"""PENDING (not collected): bugs found in vizlf/scene.py (and the mesh
generators it calls).

BUG scene-1 -- a huge integer in a generator's parameters escapes as a raw
ValueError / MemoryError (a traceback on the CLI) instead of a SceneError
naming the key.  Input: SMALL_SCENE with ``objects[0].params.resolution``
= 2**40 (MemoryError: Unable to allocate 4.00 TiB), 2**63 - 1 or 10**30
(ValueError: array is too big / Maximum allowed size exceeded).  Smaller
values such as 20000 silently allocate gigabytes.  Expected: "hard.toml:
objects[0].params.resolution: ..." -- an upper bound, or a memory estimate
checked before allocating (the issue's "refused before allocating, with
the estimate in the message").

BUG scene-2 -- a value that overflows a *derived* quantity is reported
against the derived key, which the user never wrote, with a RuntimeWarning
on the way: ``objects[1].params.size = [1e308, 1e308, 1e308]`` (or
``objects[0].scale = 1e308``, ``objects[0].translate = [1e308, 0, 0]``)
-> "parameterizations[0].uv.width:
expected a finite positive number, got np.float64(inf)".  Expected: the
error names the key that was given (or the derived key *and* its cause,
e.g. "parameterizations[0]: the uv plane would be inf wide (st width x
uv.scale); reduce objects[1].params.size").

Run with ``pytest tests/hard_cases/pending_scene.py``.
"""

import warnings

import pytest

from vizlf._validation import SceneError
from vizlf.scene import load_scene


@pytest.mark.parametrize("value", [2**40, 2**63 - 1, 10**30])
def test_huge_generator_resolution_is_a_scene_error(small_scene_path, value):
    with pytest.raises(SceneError, match=r"objects\[0\]\.params\.resolution"):
        load_scene(small_scene_path, {"objects[0].params.resolution": value})


@pytest.mark.parametrize("key, value", [
    ("objects[1].params.size", [1e308, 1e308, 1e308]),
    ("objects[0].scale", 1e308),
    ("objects[0].translate", [1e308, 0.0, 0.0]),
])
def test_overflow_names_the_given_key(small_scene_path, key, value):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SceneError) as info:
            load_scene(small_scene_path, {key: value})
    assert key.split(".")[0] in str(info.value).split(": ")[1]
