"""Every tolerance of the core, named once, with the reason for its value.

Relative tolerances are fractions of the size they compare against (a
direction's length, a plane's extent, the scene's diagonal), so that a
scene scaled by any power of ten behaves the same.
"""

#: ``|d . n|`` below this fraction of ``|d|`` counts as parallel to a plane:
#: it bounds the line parameter to 1e12 times the distance to the plane, so
#: nothing overflows and no coordinate becomes inf.
PARALLEL_EPS = 1e-12

#: Two vectors whose cross product is below this fraction of the product of
#: their lengths are collinear (degenerate frames: ``up`` along ``normal``,
#: a view-up along the view direction, diagonals of a flat quad).
COLLINEAR_EPS = 1e-9

#: A triangle whose doubled area is below this fraction of its longest edge
#: squared is a sliver: its plane is undefined, so the exact triangle-box
#: test treats it as the segment it is.
SLIVER_EPS = 1e-12

#: Cell boxes are inflated by this fraction of their size in the triangle-box
#: test, so a triangle lying exactly on a shared face is listed in both cells
#: and a hit on the face always finds a cell that lists its triangle.
CELL_INFLATE = 1e-9

#: Coincident points (a light on the shaded point, a zero-length vector to
#: normalize) below this fraction of the scene scale.
COINCIDENT_EPS = 1e-12
