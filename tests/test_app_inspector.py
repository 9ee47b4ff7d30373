"""The sample inspector's rows (vizlf.viz.inspector), on fields with known
contents."""

import numpy as np

from vizlf.geometry.twoplane import Rectangle, TwoPlane
from vizlf.lightfield import DEPTH_EMPTY, LightField
from vizlf.viz.inspector import sample_rows
from vizlf.visibility import VisibilityField


def _tp():
    st = Rectangle.create((0, 0, 1.0), (0, 0, 1), (0, 1, 0), 2.0, 2.0, (4, 4))
    uv = Rectangle.create((0, 0, 20.0), (0, 0, 1), (0, 1, 0), 40.0, 40.0, (2, 2))
    return TwoPlane(uv, st, "p")


def test_rows_list_the_cells_with_counts_and_every_light_field_channel():
    tp = _tp()
    cells = np.full(tp.shape + (3,), -1, np.int32)
    counts = np.zeros(tp.shape + (3,), np.uint16)
    cells[1, 0, 2, 3] = (17, 4, -1)
    counts[1, 0, 2, 3] = (30, 6, 0)
    vis = VisibilityField(tp, cells, counts, sub_uv=2, sub_st=3)
    depth = np.full(tp.shape, DEPTH_EMPTY, np.float32)
    depth[1, 0, 2, 3] = 18.5
    radiance = np.zeros(tp.shape + (3,), np.uint8)
    radiance[1, 0, 2, 3] = (255, 128, 0)
    normal = np.zeros(tp.shape + (3,), np.int8)
    normal[1, 0, 2, 3] = (0, 0, 127)
    lf = LightField(tp, {"radiance": radiance, "depth": depth, "normal": normal}, {})
    rows = dict(sample_rows(tp, (1, 0, 2, 3), visibility=vis, lightfield=lf))
    assert rows["sample (u, v, s, t)"] == "(1, 0, 2, 3)"
    assert rows["cells (hits of 36 lines)"] == "17 ×30, 4 ×6"
    assert rows["radiance"].startswith("sRGB (255, 128, 0), linear (1.000, 0.216, 0.000)")
    assert rows["depth (from uv)"] == "18.5000"
    assert rows["normal"] == "(0.000, 0.000, 1.000)"
    assert rows["coverage"] == "1.000"
    o, d = tp.coords_to_lines(np.array([[1.5, 0.5, 2.5, 3.5]]))
    assert rows["centre line"].startswith(f"from ({o[0, 0]:.3f}, ")


def test_an_empty_sample_and_an_unbuilt_field_say_so():
    tp = _tp()
    cells = np.full(tp.shape + (1,), -1, np.int32)
    vis = VisibilityField(tp, cells, np.zeros_like(cells, np.uint16))
    lf = LightField(tp, {"depth": np.full(tp.shape, DEPTH_EMPTY, np.float32)}, {})
    rows = dict(sample_rows(tp, (0, 0, 0, 0), visibility=vis, lightfield=lf))
    assert rows["cells (hits of 81 lines)"] == "none (empty)"
    assert rows["light field"] == "empty: every line missed the scene"
    rows = dict(sample_rows(tp, (0, 0, 0, 0), not_built=["lightfield"]))
    assert rows["light field"].startswith("not built yet")
