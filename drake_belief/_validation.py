"""Argument checks shared by the grid and the camera (private; every check raises a named error)."""

from __future__ import annotations

import math

import numpy as np

from drake_belief.errors import InvalidParameterError, InvalidSensorDataError

ArrayLike = np.typing.ArrayLike

# A coordinate in grid units must have a spacing (ulp) of at most 2**-20 of a cell, so that casting a ray from it
# lands in the right cells: |units| < 2**32.
MAX_GRID_UNITS = 2.0**32


def is_real(value: object) -> bool:
    """A Python or numpy int or float, not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def as_matrix4(X: object) -> object:
    """``X.GetAsMatrix4()`` for a pydrake ``RigidTransform`` (or anything with that method), else ``X``."""
    get = getattr(X, "GetAsMatrix4", None)
    if callable(get):
        return get()
    return X


def validate_rigid_transform(X: object, name: str, error: type[Exception] = InvalidParameterError) -> np.ndarray:
    """``X`` as a float64 4x4 array, checked to be a finite rigid transform.

    ``X`` may be a 4x4 array or a pydrake ``RigidTransform`` (anything with
    ``GetAsMatrix4()``); pydrake is not imported.

    Raises:
        ``error``: not 4x4, not finite, or not rigid (orthonormal rotation with
            determinant +1, last row 0 0 0 1); the message names ``name`` and the value.
    """
    try:
        pose = np.asarray(as_matrix4(X), dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{name} must be a 4x4 homogeneous transform, got {X!r}") from None
    if pose.shape != (4, 4):
        raise error(f"{name} must be a 4x4 homogeneous transform, got shape {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise error(f"{name} must be finite, got {pose.tolist()!r}")
    rotation = pose[:3, :3]
    if (
        not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6)
        or np.linalg.det(rotation) < 0.0
        or not np.array_equal(pose[3], [0.0, 0.0, 0.0, 1.0])
    ):
        raise error(f"{name} must be a rigid transform (orthonormal rotation, last row 0 0 0 1), got {pose.tolist()!r}")
    return pose


def validate_points(points_W: ArrayLike, name: str = "points_W") -> np.ndarray:
    """An (N, 3) real array as C-ordered float64."""
    array = np.asarray(points_W)
    real = np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)
    if array.dtype == np.bool_ or not real:
        raise InvalidSensorDataError(f"{name} must be a real float (or integer) array, got dtype {array.dtype}")
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidSensorDataError(f"{name} must have shape (N, 3), got {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float64)


def validate_vector3(value: ArrayLike, name: str) -> np.ndarray:
    """Three finite numbers as a float64 array (3,)."""
    try:
        array = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidSensorDataError(f"{name} must be three finite numbers, got {value!r}") from None
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise InvalidSensorDataError(f"{name} must be three finite numbers, got {value!r}")
    return array


def validate_max_range(max_range: float | None) -> float:
    """The max range as a float; -1.0 (OctoMap's "no limit") for None or +inf."""
    if max_range is None:
        return -1.0
    if not is_real(max_range):
        raise InvalidSensorDataError(f"max_range must be a positive number or None, got {max_range!r}")
    value = float(max_range)
    if not value > 0.0:  # also rejects NaN
        raise InvalidSensorDataError(f"max_range must be positive, got {max_range!r}")
    if math.isinf(value):
        return -1.0
    return value


def validate_depth(depth: ArrayLike, height: int, width: int) -> np.ndarray:
    """A (height, width) float32/float64 depth image in Drake's convention (no negative values)."""
    image = np.asarray(depth)
    if image.dtype not in (np.float32, np.float64):
        raise InvalidSensorDataError(f"depth image must be float32 or float64 (metres), got dtype {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 1:  # Drake's ImageDepth32F.data is (height, width, 1)
        image = image[:, :, 0]
    if image.ndim != 2:
        raise InvalidSensorDataError(f"depth image must have shape (height, width), got {image.shape}")
    if image.shape != (height, width):
        raise InvalidSensorDataError(
            f"depth image shape {image.shape} disagrees with the intrinsics' (height, width) = ({height}, {width})"
        )
    with np.errstate(invalid="ignore"):
        negative = image < 0.0
    if np.any(negative):
        row, column = (int(v) for v in np.argwhere(negative)[0])
        raise InvalidSensorDataError(
            f"depth image holds a negative value {float(image[row, column])!r} at pixel (row {row}, column {column}); "
            "Drake's convention is 0 too close, +inf too far, NaN invalid"
        )
    return image
