"""PENDING (not collected): bugs found in vizlf/store.py (and its use in
vizlf/lightfield.py).

BUG store-1 -- the root metadata of a field file (``params``, which for a
light field holds the parameterization's geometry) is not covered by any
checksum, and ``load_or_build_lightfield`` rebuilds the LightField from the
file's ``params["twoplane"]`` without comparing it with the plan.  One
flipped bit in ``zarr.json`` that keeps it valid JSON is used silently.
Input: the small scene's light field; in ``lf.zarr/zarr.json`` flip bit 2
of the first digit of ``params.twoplane.st.width`` ("1.6298..." ->
"5.6298...") -> ``load_or_build_lightfield`` returns ``built=False``,
reason "reused", and a light field whose st plane is 5.63 wide instead of
1.63 (every view is then rendered with the wrong geometry).  Expected: the
damage is detected (e.g. a SHA-256 of the canonical JSON of the attributes
stored beside them, or the stored params compared with the plan's) and the
field rebuilt, as for damaged chunks.

Worse, nothing checks the stored twoplane against the arrays: editing
``params.twoplane.st.resolution`` from [6, 6] to [60, 60] gives a
LightField of shape (3, 3, 60, 60) over (3, 3, 6, 6, 3) arrays, reused
silently; A0 then reads outside the arrays in the compiled blend kernel and
returns an image with NaN (A2.2 a ValueError traceback).  Expected: the
array shapes are checked against the parameterization at load (a
FieldFileError, then a rebuild).

Run with ``pytest tests/hard_cases/pending_store.py``.
"""

import json

from vizlf.lightfield import load_or_build_lightfield, plan_from_scene
from vizlf.scene import load_scene


def test_flipped_bit_in_root_metadata_is_not_used(small_scene_path, tmp_path):
    scene = load_scene(small_scene_path)
    plan = plan_from_scene(scene)
    path = tmp_path / "lf.zarr"
    lf, _, built = load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    assert built
    root = path / "zarr.json"
    text = root.read_text()
    width = json.loads(text)["attributes"]["params"]["twoplane"]["st"]["width"]
    i = text.index(json.dumps(width))
    root.write_text(text[:i] + chr(ord(text[i]) ^ 0x04) + text[i + 1:])
    lf2, report, built2 = load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    assert built2 or lf2.twoplane.st.width == lf.twoplane.st.width


def test_parameterization_shape_is_checked_against_the_arrays(small_scene_path, tmp_path):
    import numpy as np

    from vizlf.relighting import Illumination, relight

    scene = load_scene(small_scene_path)
    plan = plan_from_scene(scene)
    path = tmp_path / "lf.zarr"
    load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    root = path / "zarr.json"
    meta = json.loads(root.read_text())
    meta["attributes"]["params"]["twoplane"]["st"]["resolution"] = [60, 60]
    root.write_text(json.dumps(meta))
    lf, _, built = load_or_build_lightfield(plan, scene.meshes, path, scene.hash)
    assert built or lf.channels["radiance"].shape[:4] == lf.shape
    res = relight("A0", lf, scene.cameras()[0], (), Illumination.from_scene(scene))
    assert np.isfinite(res.image).all()
