"""Pinhole camera matching VTK's perspective projection.

Image convention: ``(rows, cols) = (height, width)``, row 0 at the *top*, as in
a screenshot array.  Pixel ``(i, j)`` has its centre at ``(j + 0.5, i + 0.5)``.
The vertical view angle is VTK's ``ViewAngle`` (degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vizlf.errors import GeometryError
from vizlf._validation import check_int, check_int_tuple, check_positive, check_vector


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera; build with :meth:`create` to validate user values."""

    position: np.ndarray
    focal_point: np.ndarray
    view_up: np.ndarray
    view_angle: float
    size: tuple[int, int]  # (width, height) in pixels, as VTK's window size
    forward: np.ndarray = field(repr=False)
    right: np.ndarray = field(repr=False)
    up: np.ndarray = field(repr=False)

    @classmethod
    def create(cls, position, focal_point, view_up=(0.0, 1.0, 0.0),
               view_angle: float = 30.0, size=(512, 512), name="camera") -> "Camera":
        position = check_vector(f"{name}.position", position)
        focal_point = check_vector(f"{name}.focal_point", focal_point)
        view_up = check_vector(f"{name}.view_up", view_up, nonzero=True)
        view_angle = check_positive(f"{name}.view_angle", view_angle)
        if view_angle >= 180.0:
            raise GeometryError(f"{name}.view_angle: expected less than 180 degrees, "
                                f"got {view_angle}")
        size = check_int_tuple(f"{name}.size", list(size), 2)
        f = focal_point - position
        if not np.linalg.norm(f) > 0:
            raise GeometryError(f"{name}.focal_point: must differ from the position")
        f = f / np.linalg.norm(f)
        r = np.cross(f, view_up)
        if np.linalg.norm(r) <= 1e-9 * np.linalg.norm(view_up):
            raise GeometryError(f"{name}.view_up: must not be parallel to the "
                                f"viewing direction")
        r = r / np.linalg.norm(r)
        u = np.cross(r, f)
        return cls(position, focal_point, view_up, view_angle, size, f, r, u)

    def with_size(self, size) -> "Camera":
        return Camera.create(self.position, self.focal_point, self.view_up,
                             self.view_angle, size)

    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]

    def half_extent(self) -> tuple[float, float]:
        """``(tan(h/2), tan(v/2))`` of the horizontal and vertical view angles:
        the image plane at unit depth spans ``[-hx, hx] x [-hy, hy]``."""
        ty = math.tan(math.radians(self.view_angle) / 2.0)
        return ty * self.width / self.height, ty

    def block_shape(self, ratio: int = 1) -> tuple[int, int]:
        """``(rows, cols)`` of the resampling grid at ``1:ratio``."""
        return -(-self.height // ratio), -(-self.width // ratio)

    def pixel_rays(self, rows: np.ndarray, cols: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Rays through continuous pixel positions.

        Parameters
        ----------
        rows, cols : (n,) float arrays in pixel units (``i + 0.5`` is a centre).

        Returns
        -------
        origins : (n, 3) float64, all the camera position.
        directions : (n, 3) float64 unit vectors.
        """
        rows = np.asarray(rows, dtype=np.float64)
        cols = np.asarray(cols, dtype=np.float64)
        if not (np.all(np.isfinite(rows)) and np.all(np.isfinite(cols))):
            raise GeometryError("rows, cols: pixel positions must be finite")
        # Beyond 1e150 pixels a ray is parallel to the image plane to within
        # float64 precision; clipping there keeps every product finite.
        rows, cols = np.clip(rows, -1e150, 1e150), np.clip(cols, -1e150, 1e150)
        hx, hy = self.half_extent()
        x = (2.0 * cols / self.width - 1.0) * hx
        y = (1.0 - 2.0 * rows / self.height) * hy
        d = (self.forward[None, :] + x[:, None] * self.right[None, :]
             + y[:, None] * self.up[None, :])
        # Rescale before the norm, whose squares would overflow.
        d /= np.abs(d).max(axis=1, keepdims=True)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.broadcast_to(self.position, d.shape).copy(), d

    def rays(self, ratio: int = 1) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        """One ray per ``ratio x ratio`` block of pixels, through its centre.

        Blocks cut by the image border are centred on their visible part.

        Returns
        -------
        origins, directions : (rows * cols, 3) float64, row-major blocks.
        shape : ``(rows, cols)`` of the block grid.
        """
        ratio = check_int("ratio", ratio)
        rows, cols = self.block_shape(ratio)
        rc = self.block_centres(rows, self.height, ratio)
        cc = self.block_centres(cols, self.width, ratio)
        rr, cc = np.meshgrid(rc, cc, indexing="ij")
        o, d = self.pixel_rays(rr.ravel(), cc.ravel())
        return o, d, (rows, cols)

    @staticmethod
    def block_centres(n_blocks: int, n_pixels: int, ratio: int) -> np.ndarray:
        """Pixel coordinate of each 1:ratio block's centre along one axis,
        a block cut by the border centred on its visible part."""
        start = np.arange(n_blocks) * ratio
        stop = np.minimum(start + ratio, n_pixels)
        return 0.5 * (start + stop)

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Pixel positions of world points.

        Returns
        -------
        pixels : (n, 2) float64 ``(row, col)``, continuous; 0 where invalid.
        valid : (n,) bool, the point is in front of the camera.
        """
        rel = np.asarray(points, dtype=np.float64) - self.position
        z = rel @ self.forward
        # Per point: one far point must not invalidate the near ones.
        valid = z > 1e-12 * (1.0 + np.abs(rel).max(axis=1, initial=0.0))
        zs = np.where(valid, z, 1.0)
        hx, hy = self.half_extent()
        x = (rel @ self.right) / zs / hx
        y = (rel @ self.up) / zs / hy
        pix = np.stack([(1.0 - y) * 0.5 * self.height, (x + 1.0) * 0.5 * self.width],
                       axis=1)
        pix[~valid] = 0.0
        return pix, valid

    def frustum_corners(self, depth: float) -> np.ndarray:
        """The four image-corner points at ``depth`` along the view, (4, 3):
        top-left, top-right, bottom-right, bottom-left."""
        hx, hy = self.half_extent()
        c = self.position + depth * self.forward
        return np.array([c + depth * (-hx * self.right + hy * self.up),
                         c + depth * (hx * self.right + hy * self.up),
                         c + depth * (hx * self.right - hy * self.up),
                         c + depth * (-hx * self.right - hy * self.up)])

    def to_dict(self) -> dict:
        return {"position": self.position.tolist(),
                "focal_point": self.focal_point.tolist(),
                "view_up": self.view_up.tolist(),
                "view_angle": self.view_angle,
                "size": list(self.size)}

    @classmethod
    def from_dict(cls, data: dict, size=None, name="camera") -> "Camera":
        """From a camera file's mapping (``position``, ``focal_point``,
        ``view_up``, ``view_angle``, optional ``size``)."""
        known = {"position", "focal_point", "view_up", "view_angle", "size"}
        extra = set(data) - known
        if extra:
            raise GeometryError(f"{name}: unknown key {sorted(extra)[0]!r}")
        for key in ("position", "focal_point"):
            if key not in data:
                raise GeometryError(f"{name}: missing key {key!r}")
        # JSON is typed: "30" or true where a number belongs is a mistake,
        # not a value to coerce.
        def number(v) -> bool:
            return isinstance(v, (int, float)) and not isinstance(v, bool)

        for key, value in data.items():
            bad = [v for v in value if not number(v)] if isinstance(value, list) else \
                [value] if key == "view_angle" and not number(value) else []
            if bad:
                raise GeometryError(f"{name}: {key}: expected "
                                    f"{'numbers' if isinstance(value, list) else 'a number'}"
                                    f", got {bad[0]!r}")
        return cls.create(data["position"], data["focal_point"],
                          data.get("view_up", (0, 1, 0)), data.get("view_angle", 30.0),
                          size if size is not None else data.get("size", (512, 512)),
                          name=name)
