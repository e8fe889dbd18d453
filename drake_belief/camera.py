"""Pinhole depth cameras: intrinsics and the one back-projection of depth pixels to world points.

Drake's convention: the camera frame C has x right, y down, z forward; a depth
pixel holds metres along the optical axis, 0 when closer than the camera's
minimum depth, +inf when farther than its maximum (no return), NaN when invalid.
Both the sensor integration (:meth:`drake_belief.grid.OccupancyGrid.integrate_depth_image`)
and the occupancy filter's mask of pixels on the robot back-project through
:func:`back_project`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_belief._jit import njit
from drake_belief._validation import is_real, validate_depth, validate_rigid_transform
from drake_belief.errors import InvalidSensorDataError

ArrayLike = np.typing.ArrayLike


@dataclass(frozen=True)
class PinholeIntrinsics:
    """Pinhole camera intrinsics, Drake's ``CameraInfo`` convention.

    Pixel ``(u, v)`` (column, row) with depth ``d`` back-projects to
    ``((u - cx) / fx * d, (v - cy) / fy * d, d)`` in the camera frame C (x right,
    y down, z forward). Any object with these six attributes, as values or as
    methods, is accepted wherever a ``PinholeIntrinsics`` is, and so is Drake's
    ``CameraInfo``; see :meth:`from_any`.

    Args:
        width: image width in pixels (positive integer).
        height: image height in pixels (positive integer).
        fx: focal length along x in pixels (positive, finite).
        fy: focal length along y in pixels (positive, finite).
        cx: principal point x in pixels (finite).
        cy: principal point y in pixels (finite).

    Raises:
        InvalidSensorDataError: a non-positive or non-integer size, a
            non-positive or non-finite focal length, a non-finite principal point.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise InvalidSensorDataError(f"PinholeIntrinsics.{name} must be a positive integer, got {value!r}")
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not is_real(value) or not math.isfinite(float(value)) or float(value) <= 0.0:
                raise InvalidSensorDataError(f"PinholeIntrinsics.{name} must be positive and finite, got {value!r}")
        for name in ("cx", "cy"):
            value = getattr(self, name)
            if not is_real(value) or not math.isfinite(float(value)):
                raise InvalidSensorDataError(f"PinholeIntrinsics.{name} must be finite, got {value!r}")

    @classmethod
    def from_any(cls, intrinsics: object) -> PinholeIntrinsics:
        """A :class:`PinholeIntrinsics` from any object with the six attributes.

        Attributes may be values or zero-argument methods; Drake's names
        ``focal_x``, ``focal_y``, ``center_x``, ``center_y`` are accepted for
        ``fx``, ``fy``, ``cx``, ``cy``, so a ``pydrake.systems.sensors.CameraInfo``
        works as it is.

        Raises:
            InvalidSensorDataError: an attribute is missing or has a bad value.
        """
        if isinstance(intrinsics, cls):
            return intrinsics
        values = {}
        for name, alternative in (
            ("width", None),
            ("height", None),
            ("fx", "focal_x"),
            ("fy", "focal_y"),
            ("cx", "center_x"),
            ("cy", "center_y"),
        ):
            if hasattr(intrinsics, name):
                value = getattr(intrinsics, name)
            elif alternative is not None and hasattr(intrinsics, alternative):
                value = getattr(intrinsics, alternative)
            else:
                raise InvalidSensorDataError(
                    f"intrinsics must have attributes width, height, fx, fy, cx, cy; "
                    f"{type(intrinsics).__name__} has no {name!r}"
                )
            if callable(value):
                value = value()
            values[name] = value
        for name in ("width", "height"):
            value = values[name]
            if is_real(value) and math.isfinite(value) and float(value) == int(value):  # 640.0 is 640; inf is not
                values[name] = int(value)
        return cls(**values)

    def pixel_scales(self) -> tuple[np.ndarray, np.ndarray]:
        """``((u - cx) / fx for every column u, (v - cy) / fy for every row v)``, float64."""
        x_scale = (np.arange(self.width, dtype=np.float64) - float(self.cx)) / float(self.fx)
        y_scale = (np.arange(self.height, dtype=np.float64) - float(self.cy)) / float(self.fy)
        return x_scale, y_scale


# What a pixel is (:func:`pixel_point`); :func:`back_project_pixels` counts the first three.
TOO_CLOSE, INVALID, NO_RETURN, RETURN, NO_RETURN_CARVED = 0, 1, 2, 3, 4


@njit(inline="always")
def pixel_point(d, x_scale, y_scale, R_WC, ox, oy, oz, no_return_range):
    """The one back-projection of a pixel: (kind, x, y, z) in the world.

    A finite positive depth ``d`` gives ``R_WC @ (x_scale d, y_scale d, d) + p_WC``
    (kind ``RETURN``); a no-return pixel (+inf), when ``no_return_range > 0``,
    the point at that distance along its ray (``NO_RETURN_CARVED``); else the
    kind (``TOO_CLOSE`` for 0, ``INVALID`` for NaN, ``NO_RETURN``) and NaN.
    """
    if d > 0.0 and d < np.inf:
        xc, yc, zc = x_scale * d, y_scale * d, d
        dx = R_WC[0, 0] * xc + R_WC[0, 1] * yc + R_WC[0, 2] * zc
        dy = R_WC[1, 0] * xc + R_WC[1, 1] * yc + R_WC[1, 2] * zc
        dz = R_WC[2, 0] * xc + R_WC[2, 1] * yc + R_WC[2, 2] * zc
        return RETURN, dx + ox, dy + oy, dz + oz
    if d == np.inf:
        if no_return_range > 0.0:
            norm = math.sqrt(x_scale * x_scale + y_scale * y_scale + 1.0)
            xc, yc, zc = x_scale / norm, y_scale / norm, 1.0 / norm
            dx = R_WC[0, 0] * xc + R_WC[0, 1] * yc + R_WC[0, 2] * zc
            dy = R_WC[1, 0] * xc + R_WC[1, 1] * yc + R_WC[1, 2] * zc
            dz = R_WC[2, 0] * xc + R_WC[2, 1] * yc + R_WC[2, 2] * zc
            return NO_RETURN_CARVED, ox + dx * no_return_range, oy + dy * no_return_range, oz + dz * no_return_range
        return NO_RETURN, np.nan, np.nan, np.nan
    if d == 0.0:
        return TOO_CLOSE, np.nan, np.nan, np.nan
    return INVALID, np.nan, np.nan, np.nan


@njit
def back_project_pixels(depth, x_scale, y_scale, R_WC, p_WC, no_return_range, points_W, no_return):
    """Back-project every pixel of a depth image into world points (:func:`pixel_point`).

    Args:
        depth: (height, width) float32 or float64.
        points_W: (height * width, 3) float64, written (NaN rows for pixels with no point).
        no_return: (height * width,) bool, written: the pixel is a no-return ray carved to ``no_return_range``.

    Returns:
        counts (3,) int64: pixels too close (0), invalid (NaN), with no return (+inf).
    """
    height, width = depth.shape
    counts = np.zeros(3, dtype=np.int64)
    ox, oy, oz = p_WC[0], p_WC[1], p_WC[2]
    for row in range(height):
        for column in range(width):
            index = row * width + column
            kind, x, y, z = pixel_point(
                np.float64(depth[row, column]), x_scale[column], y_scale[row], R_WC, ox, oy, oz, no_return_range
            )
            points_W[index, 0], points_W[index, 1], points_W[index, 2] = x, y, z
            no_return[index] = kind == NO_RETURN_CARVED
            if kind == NO_RETURN_CARVED:
                counts[NO_RETURN] += 1
            elif kind != RETURN:
                counts[kind] += 1
    return counts


def back_project_depth(
    depth: np.ndarray, intrinsics: PinholeIntrinsics, X_WC: np.ndarray, no_return_range: float = -1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`back_project_pixels` on validated arguments: (points_W, no_return, counts)."""
    x_scale, y_scale = intrinsics.pixel_scales()
    points_W = np.empty((depth.size, 3), dtype=np.float64)
    no_return = np.empty(depth.size, dtype=np.bool_)
    counts = back_project_pixels(
        np.ascontiguousarray(depth),
        x_scale,
        y_scale,
        np.ascontiguousarray(X_WC[:3, :3]),
        np.ascontiguousarray(X_WC[:3, 3]),
        float(no_return_range),
        points_W,
        no_return,
    )
    return points_W, no_return, counts


def back_project(depth: ArrayLike, intrinsics: object, X_WC: ArrayLike) -> np.ndarray:
    """World points of every pixel of a depth image, row by row: (height * width, 3) float64.

    Args:
        depth: (height, width) float32/float64 depth in metres (Drake's convention).
        intrinsics: a :class:`PinholeIntrinsics` or any object :meth:`PinholeIntrinsics.from_any` takes.
        X_WC: pose of the camera in the world: a 4x4 array or a pydrake ``RigidTransform``.

    Returns:
        The points; NaN rows where the pixel has no finite positive depth.

    Raises:
        InvalidSensorDataError: bad intrinsics, image or pose (the message names it).
    """
    camera = PinholeIntrinsics.from_any(intrinsics)
    image = validate_depth(depth, camera.height, camera.width)
    pose = validate_rigid_transform(X_WC, "X_WC", InvalidSensorDataError)
    return back_project_depth(image, camera, pose)[0]


__all__ = ["PinholeIntrinsics", "back_project"]
