"""PENDING (not collected): bugs found in vizlf/cellgrid.py.

BUG cellgrid-1 -- ``triangle_box_overlap`` rejects a nearly degenerate
(collinear up to rounding) triangle that lies mostly inside the box: the
triangle-normal axis test ``|n . v0| <= h . |n|`` compares two rounding
residues (~1e-17) when the cross product should be zero, and can separate.
Input: seed 1180 below -- triangle p0, p1, p0 + 0.37 (p1 - p0) (area ~1e-17),
375 of 400 sampled points of it inside the box -> overlap False.  So a
sliver triangle is missing from the cells it crosses, and a hit on it lands
in a cell that does not list it.  Expected: True (the docstring promises
segment tests for degenerate triangles); fix: skip the normal axis when
``|n|`` is below ~1e-12 of the product of the edge lengths.

Run with ``pytest tests/hard_cases/pending_cellgrid.py``.
"""

import numpy as np

from vizlf.cellgrid import triangle_box_overlap


def test_sliver_triangle_inside_the_box_overlaps():
    rng = np.random.default_rng(1180)
    p0 = rng.uniform(-1, 1, 3)
    tri = np.stack([p0, p0 + rng.uniform(-1, 1, 3), p0])
    tri[2] = tri[0] + 0.37 * (tri[1] - tri[0])
    centre, half = rng.uniform(-0.5, 0.5, 3), rng.uniform(0.05, 0.8, 3)
    samples = rng.dirichlet(np.ones(3), 400) @ tri
    assert np.all(np.abs(samples - centre) <= half, axis=1).sum() > 300
    assert triangle_box_overlap(tri[None], centre[None], half[None])[0]
