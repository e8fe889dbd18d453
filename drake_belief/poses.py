"""Poses of objects resting on a surface: (x, y, z, yaw) and their 4x4 transforms.

A pose (x, y, z, yaw) is the transform X_WO with translation (x, y, z) and a
rotation by ``yaw`` about the world z axis. Yaw angles live in [-pi, pi); the
mean of several yaws is their circular mean (the angle of the mean unit vector).
"""

from __future__ import annotations

import math

import numpy as np

from drake_belief._jit import njit
from drake_belief._validation import (
    as_matrix4,  # public here: the core's one conversion of Drake poses
    validate_real_numbers,
)
from drake_belief.errors import InvalidParameterError

ArrayLike = np.typing.ArrayLike

_TWO_PI = 2.0 * np.pi


def pose_from_xyz_yaw(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    """4x4 pose with translation (x, y, z) and a rotation by ``yaw`` about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]])


def pose_to_matrix(pose_xyzyaw: ArrayLike) -> np.ndarray:
    """4x4 X_WO of a pose (x, y, z, yaw), rotation about world z by yaw; (N, 4, 4) of an (N, 4) array."""
    poses = np.asarray(pose_xyzyaw, dtype=np.float64)
    if poses.ndim == 1:
        return pose_from_xyz_yaw(*(float(v) for v in poses))
    # Many at once: the same entries as pose_from_xyz_yaw, without a Python loop.
    c, s = np.cos(poses[:, 3]), np.sin(poses[:, 3])
    X = np.zeros((poses.shape[0], 4, 4))
    X[:, 0, 0], X[:, 0, 1], X[:, 1, 0], X[:, 1, 1] = c, -s, s, c
    X[:, 2, 2] = X[:, 3, 3] = 1.0
    X[:, :3, 3] = poses[:, :3]
    return X


def matrix_to_pose(X_WO: object) -> np.ndarray:
    """(x, y, z, yaw) of a 4x4 pose (yaw from the rotation's x axis projected on the xy plane)."""
    X = np.asarray(as_matrix4(X_WO), dtype=np.float64)
    return np.array([X[0, 3], X[1, 3], X[2, 3], np.arctan2(X[1, 0], X[0, 0])])


def wrap_angle(angle: ArrayLike) -> np.ndarray:
    """Angle(s) wrapped into [-pi, pi), as float64: ``angle`` minus the multiple of 2 pi that lands it there.

    Every finite input lands in the range, the float edges included (-pi stays
    -pi, pi and -pi - ulp become -pi and pi - ulp), and an angle already in the
    range is returned unchanged. The remainder is exact for the float 2 pi
    (``fmod``, then one exact shift by 2 pi: Sterbenz), so no rounding can push
    the result onto pi, as ``(a + pi) % (2 pi) - pi`` can.

    Raises:
        InvalidParameterError: an angle that is not a finite real number (named).
    """
    if isinstance(angle, (float, np.floating)):  # one angle (the filter's yaws): the same steps on a Python float
        value = float(angle)
        if not math.isfinite(value):
            raise InvalidParameterError(f"angle must be finite, got {value!r}")
        remainder = math.fmod(value, _TWO_PI)
        if remainder >= math.pi:
            remainder -= _TWO_PI
        elif remainder < -math.pi:
            remainder += _TWO_PI
        return np.float64(remainder)  # pyright: ignore[reportReturnType]  # a numpy scalar, as for any 0-d input
    angles = validate_real_numbers(angle, "angle")
    if not np.all(np.isfinite(angles)):
        bad = angles.reshape(-1)[np.argmin(np.isfinite(angles).reshape(-1))]
        raise InvalidParameterError(f"angle must be finite, got {float(bad)!r}")
    remainder = np.fmod(angles, _TWO_PI)  # exact, in (-2 pi, 2 pi) with the sign of the angle
    remainder = np.where(remainder >= np.pi, remainder - _TWO_PI, remainder)  # [pi, 2 pi) -> [-pi, 0), exact
    return np.where(remainder < -np.pi, remainder + _TWO_PI, remainder)  # (-2 pi, -pi) -> (0, pi), exact


def _checked_poses(value: object, name: str) -> np.ndarray:
    poses = validate_real_numbers(value, name)
    if poses.size == 0 or (poses.ndim == 1 and poses.shape[0] == 4):
        poses = poses.reshape(-1, 4)
    if poses.ndim != 2 or poses.shape[1] != 4 or not np.all(np.isfinite(poses)):
        raise InvalidParameterError(f"{name} must be finite poses (x, y, z, yaw) of shape (N, 4), got {poses.shape}")
    return poses


def _scaled_weights(value: object, count: int) -> np.ndarray:
    """(count,) non-negative finite weights divided by the largest (so that no sum of them overflows)."""
    weights = validate_real_numbers(value, "weights").reshape(-1)
    if weights.shape != (count,) or not np.all(np.isfinite(weights)) or np.any(weights < 0):
        raise InvalidParameterError(f"weights must be {count} non-negative finite numbers, got {value!r}")
    peak = float(weights.max()) if count else 0.0
    return weights / peak if peak > 0.0 else weights


@njit
def type_sums(types, weights, poses, sin, cos, count):  # pragma: no cover (compiled)
    """((6, count) per-type sums of w, w x, w y, w z, w sin(yaw), w cos(yaw); (count,) samples per type).

    One pass, in sample order: the sums ``np.bincount(types, weights=w * v)`` makes, to the bit (each
    product rounded, then added in order). Types must lie in [0, count).
    """
    sums = np.zeros((6, count))
    samples = np.zeros(count, dtype=np.int64)
    for i in range(types.shape[0]):
        t = types[i]
        w = weights[i]
        sums[0, t] += w * 1.0
        sums[1, t] += w * poses[i, 0]
        sums[2, t] += w * poses[i, 1]
        sums[3, t] += w * poses[i, 2]
        sums[4, t] += w * sin[i]
        sums[5, t] += w * cos[i]
        samples[t] += 1
    return sums, samples


def circular_mean_pose(poses_xyzyaw: ArrayLike, weights: ArrayLike) -> np.ndarray:
    """Weighted mean of (N, 4) poses (x, y, z, yaw); the yaw as a circular mean, in [-pi, pi).

    The weights are normalised here (divided by the largest first, so that huge
    weights cannot overflow); already-normalised weights give the same mean.

    Raises:
        InvalidParameterError: poses that are not finite (N, 4), or weights that
            are not N non-negative finite numbers, not all zero.
    """
    poses = _checked_poses(poses_xyzyaw, "poses_xyzyaw")
    w = _scaled_weights(weights, poses.shape[0])
    if not w.size or not w.max() > 0.0:
        raise InvalidParameterError(f"weights must not all be zero (or empty), got {w.tolist()[:8]}")
    w = w / w.sum()
    mean = np.empty(4)
    # Explicit sums, not BLAS products (see the project's note on threaded BLAS on hot paths).
    mean[:3] = (w[:, None] * poses[:, :3]).sum(axis=0)
    mean[3] = wrap_angle(np.arctan2((w * np.sin(poses[:, 3])).sum(), (w * np.cos(poses[:, 3])).sum()))
    return mean


def type_mean_poses(poses_xyzyaw: ArrayLike, types: ArrayLike, weights: ArrayLike, fallback: ArrayLike) -> np.ndarray:
    """(T, 4) weighted circular mean pose of each type's samples (``fallback[t]`` for a type without samples).

    A type whose samples all have weight 0 (all ruled out) gets their unweighted mean.
    """
    return mean_poses(poses_xyzyaw, types, weights, fallback)[1]


def mean_poses(
    poses_xyzyaw: ArrayLike, types: ArrayLike, weights: ArrayLike, fallback: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """The weighted circular mean pose of all samples, (4,), and of each type's, (T, 4), in one pass.

    The overall mean is :func:`circular_mean_pose` of all samples with the
    weights normalised (``fallback`` averaged when every weight is 0); the
    per-type means are :func:`type_mean_poses`.
    """
    means = np.array(_checked_poses(fallback, "fallback"))
    count = means.shape[0]
    poses = _checked_poses(poses_xyzyaw, "poses")
    type_array = np.asarray(types).reshape(-1)
    if type_array.shape != (poses.shape[0],) or (type_array.size and not np.issubdtype(type_array.dtype, np.integer)):
        raise InvalidParameterError(f"types must be {poses.shape[0]} integers, got {types!r}")
    types = type_array.astype(np.int64)
    weights = _scaled_weights(weights, poses.shape[0])  # the means do not change with the scale
    inside = (types >= 0) & (types < count)
    if not inside.all():  # samples of no listed type count for no mean
        poses, types, weights = poses[inside], types[inside], weights[inside]
    if poses.shape[0] == 0:
        return means.mean(axis=0) if count else np.zeros(4), means
    sin, cos = np.sin(poses[:, 3]), np.cos(poses[:, 3])
    per_type, samples = type_sums(types, weights, poses, sin, cos, count)
    overall = per_type.sum(axis=1)
    unweighted = (per_type[0] <= 0.0) & (samples > 0)
    if unweighted.any():  # a type whose samples all weigh 0: their unweighted mean
        ones = np.where(unweighted[types], 1.0, 0.0)
        per_type[:, unweighted] = type_sums(types, ones, poses, sin, cos, count)[0][:, unweighted]
    present = samples > 0
    totals = per_type[0, present]
    for a in range(3):
        means[present, a] = per_type[1 + a, present] / totals
    means[present, 3] = wrap_angle(np.arctan2(per_type[4, present] / totals, per_type[5, present] / totals))
    mean = np.empty(4)
    if overall[0] > 0.0:
        mean[:3] = overall[1:4] / overall[0]
        mean[3] = wrap_angle(np.arctan2(overall[4] / overall[0], overall[5] / overall[0]))
    else:
        mean = circular_mean_pose(poses, np.full(poses.shape[0], 1.0 / poses.shape[0]))
    return mean, means


__all__ = [
    "as_matrix4",
    "circular_mean_pose",
    "matrix_to_pose",
    "mean_poses",
    "pose_from_xyz_yaw",
    "pose_to_matrix",
    "type_mean_poses",
    "type_sums",
    "wrap_angle",
]
