"""Argument checks shared by several modules of the core (private; every check raises a named error)."""

from __future__ import annotations

import math
from typing import Any, TypeGuard, cast

import numpy as np

from drake_belief.errors import (
    InvalidGeometryError,
    InvalidHypothesesError,
    InvalidParameterError,
    InvalidSensorDataError,
)

ArrayLike = np.typing.ArrayLike

# A coordinate in grid units must have a spacing (ulp) of at most 2**-20 of a cell, so that casting a ray from it
# lands in the right cells: |units| < 2**32.
MAX_GRID_UNITS = 2.0**32


def is_real(value: object) -> TypeGuard[int | float | np.integer | np.floating]:
    """A Python or numpy int or float, not a bool (a type guard: the checker then knows it is a number)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def real_array_or_none(values: object) -> np.ndarray | None:
    """``values`` as an array if it holds real numbers (an integer or float dtype), else None.

    The one rule for "real numbers": a bool array (True would read as 1),
    strings (``"0.5"`` would parse), complex numbers, objects and ragged
    sequences are not real numbers and are refused rather than converted.
    """
    try:
        array = np.asarray(values)
    except (TypeError, ValueError):  # ragged
        return None
    return array if array.dtype.kind in "iuf" else None


def validate_real_numbers(values: object, name: str, error: type[Exception] = InvalidParameterError) -> np.ndarray:
    """``values`` as float64, from real numbers only (:func:`real_array_or_none`).

    Raises:
        ``error``: "``name`` must be real numbers", with the value.
    """
    array = real_array_or_none(values)
    if array is None:
        raise error(f"{name} must be real numbers, got {values!r}")
    return np.asarray(array, dtype=np.float64)


def validate_real_array(values: ArrayLike, name: str, error: type[Exception] = InvalidParameterError) -> np.ndarray:
    """``values`` as a float64 array, from an array of ints or floats only (:func:`real_array_or_none`).

    Raises:
        ``error``: the message names ``name`` and the dtype (or the value, for a ragged sequence).
    """
    array = real_array_or_none(values)
    if array is None:
        try:
            got = f"dtype {np.asarray(values).dtype}"
        except (TypeError, ValueError):  # ragged
            got = repr(values)
        raise error(f"{name} must be an array of numbers (int or float), got {got}")
    return array.astype(np.float64, copy=False)


def validate_flag(value: object, name: str, error: type[Exception] = InvalidParameterError) -> bool:
    """``value`` as a bool; only a Python or numpy bool is one (not 0, 1, None or a string).

    Raises:
        ``error``: the message names ``name`` and the value.
    """
    if not isinstance(value, (bool, np.bool_)):
        raise error(f"{name} must be a bool (True or False), got {value!r}")
    return bool(value)


def as_matrix4(X: object) -> object:
    """``X.GetAsMatrix4()`` for an object that has it (a pydrake ``RigidTransform``), else ``X`` unchanged.

    The core takes such objects wherever it takes a 4x4 pose, without importing pydrake.
    """
    # Any: ``hasattr`` does not tell the type checker that ``X`` has the method.
    return cast(Any, X).GetAsMatrix4() if hasattr(X, "GetAsMatrix4") else X


# How far a 4x4 pose may be from a rigid transform, per entry: |R^T R - I| and |bottom row - (0 0 0 1)| at most
# this, with det R > 0. A pose stored as float32 (a file's, a depth camera driver's) is off by about 1e-7 per entry,
# and a chain of a few dozen float64 compositions by far less, so such poses pass; a scale or shear of 1e-6 moves a
# point 1 m away by a micrometre, far below any grid cell, so what passes is rigid for every use here. (Drake's own
# RigidTransform check is a few ulps, so the systems project an accepted array onto a rotation before handing it to
# Drake.)
RIGID_TOLERANCE = 1e-6


def rigid_transform_mask(poses: np.ndarray) -> np.ndarray:
    """(N,) bool: which of the finite float64 poses (N, 4, 4) are rigid within :data:`RIGID_TOLERANCE`."""
    rotations = poses[:, :3, :3]
    gram = np.swapaxes(rotations, 1, 2) @ rotations
    return (
        np.all(np.abs(gram - np.eye(3)) <= RIGID_TOLERANCE, axis=(1, 2))
        & (np.linalg.det(rotations) > 0.0)
        & np.all(np.abs(poses[:, 3] - (0.0, 0.0, 0.0, 1.0)) <= RIGID_TOLERANCE, axis=1)
    )


def not_rigid_message(name: str, pose: np.ndarray) -> str:
    """The message of every "not a rigid transform" error, naming ``name`` and the value."""
    return (
        f"{name} must be a rigid transform (orthonormal rotation with determinant +1, last row 0 0 0 1, "
        f"within {RIGID_TOLERANCE:g}), got {pose.tolist()!r}"
    )


def validate_rigid_transform(X: object, name: str, error: type[Exception] = InvalidParameterError) -> np.ndarray:
    """``X`` as a float64 4x4 array, checked to be a finite rigid transform (within :data:`RIGID_TOLERANCE`).

    ``X`` may be a 4x4 array or a pydrake ``RigidTransform`` (anything with
    ``GetAsMatrix4()``); pydrake is not imported. The array is ``X``'s own
    where it already is a float64 array.

    Raises:
        ``error``: not 4x4 numbers, not finite, or not rigid; the message names ``name`` and the value.
    """
    try:
        pose = np.asarray(as_matrix4(X), dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{name} must be a RigidTransform or a 4x4 homogeneous transform, got {X!r}") from None
    if pose.shape != (4, 4):
        raise error(f"{name} must be a RigidTransform or a 4x4 homogeneous transform, got shape {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise error(f"{name} must be finite, got {pose.tolist()!r}")
    if not rigid_transform_mask(pose[np.newaxis])[0]:
        raise error(not_rigid_message(name, pose))
    return pose


def check_object_index(count: int, index: object) -> int:
    """``index`` as an int; an integer (not a bool) in [0, count) naming one of ``count`` fused objects.

    Raises:
        InvalidParameterError: names the index and the count.
    """
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < count:
        raise InvalidParameterError(f"object index {index!r} is out of range for {count} fused objects")
    return int(index)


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
    """Three finite numbers as a float64 array (3,); not bools or strings (``True`` is not 1 m)."""
    try:
        raw = np.asarray(value)
        real = raw.dtype != np.bool_ and (np.issubdtype(raw.dtype, np.floating) or np.issubdtype(raw.dtype, np.integer))
        array = raw.astype(np.float64).reshape(-1) if real else np.zeros(0)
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


def validate_resolution_and_yaws(resolution: float, yaws: int | ArrayLike) -> tuple[float, np.ndarray]:
    """A checked cell size, and the yaw of every bin: ``yaws`` bins evenly spaced, or the given yaws.

    Raises:
        InvalidGeometryError: a resolution that is not positive and finite, a
            bin count below 1, no yaws or a non-finite yaw.
    """
    res = float(resolution)
    if not math.isfinite(res) or res <= 0:
        raise InvalidGeometryError(f"resolution must be positive and finite, got {resolution!r}")
    if isinstance(yaws, (int, np.integer)) and not isinstance(yaws, bool):
        if yaws < 1:
            raise InvalidGeometryError(f"yaws must be a bin count >= 1 or an array of yaws, got {yaws!r}")
        return res, 2.0 * np.pi * np.arange(int(yaws)) / int(yaws)
    yaw_array = np.asarray(yaws, dtype=np.float64).reshape(-1)
    if yaw_array.size == 0 or not np.all(np.isfinite(yaw_array)):
        raise InvalidGeometryError(f"yaws must be finite and not empty, got {yaws!r}")
    return res, yaw_array


def validate_type_gaussians(
    name: str | None, count: int, type_probabilities: ArrayLike, means: ArrayLike, covariances: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An object's type probabilities (T,), pose means (T, 4) and covariances (T, 4, 4) as float64 arrays.

    The probabilities are returned as given (not normalised).

    Args:
        name: the object's name (for the messages).
        count: T, the object's number of types.
        type_probabilities, means, covariances: the filter's belief of the object.

    Raises:
        InvalidHypothesesError: not numbers, shapes other than (T,), (T, 4) and
            (T, 4, 4), or type probabilities negative, non-finite or all zero.
    """
    what = f"object {name!r}: type probabilities, means and covariances"
    # Arrays of ints or floats only: a bool (True would read as 1) or a string ("0.5" would parse) is refused.
    probabilities = validate_real_array(type_probabilities, f"{what} (type probabilities)", InvalidHypothesesError)
    mean_array = validate_real_array(means, f"{what} (means)", InvalidHypothesesError)
    covariance_array = validate_real_array(covariances, f"{what} (covariances)", InvalidHypothesesError)
    shapes = (probabilities.shape, mean_array.shape, covariance_array.shape)
    if shapes != ((count,), (count, 4), (count, 4, 4)):
        raise InvalidHypothesesError(
            f"object {name!r} has {count} types, but its type probabilities, means and covariances have shapes {shapes}"
        )
    if not np.all(np.isfinite(probabilities)) or np.any(probabilities < 0) or probabilities.sum() <= 0:
        raise InvalidHypothesesError(
            f"type probabilities of object {name!r} must be non-negative and finite, not all zero: "
            f"{probabilities.tolist()}"
        )
    return probabilities, mean_array, covariance_array
