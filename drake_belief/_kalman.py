"""The Kalman step of the object filter on some of the pose components (private to the package).

A pose is (x, y, z, yaw); a measurement observes a subset of those components
(a bool mask), and a type of rotational symmetry k about z tracks its yaw
modulo 2 pi / k, or not at all for continuous symmetry. Here: the argument
checks shared by :mod:`drake_belief.object_filter`, the wrapped innovation, the
Gaussian log-density, the Joseph-form Kalman step with H the rows of the
identity of the compared components, and the chi-square tail the gate uses.
A measurement covariance is passed as a 4x4 read only on the compared rows.
"""

from __future__ import annotations

import math

import numpy as np

from drake_belief._validation import is_real, validate_real_numbers
from drake_belief.errors import InvalidParameterError, InvalidSensorDataError
from drake_belief.objects import (
    CONTINUOUS_SYMMETRY,
    check_symmetry,
    is_positive_definite,
    observed_covariance,
    observed_mask,
)
from drake_belief.poses import wrap_angle

YAW = 3  # index of the yaw in a pose (x, y, z, yaw)
TWO_PI = 2.0 * math.pi


def checked_array(
    value, shape: tuple[int, ...], name: str, error: type[Exception] = InvalidParameterError
) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape``, or ``error`` naming it."""
    array = validate_real_numbers(value, name, error)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise error(f"{name} must be a finite array of shape {shape}, got {value!r}")
    return array


def checked_covariance(value, name: str, error: type[Exception] = InvalidParameterError) -> np.ndarray:
    """A finite symmetric positive-definite 4x4 (it has a Cholesky factor): singular and indefinite ones are refused."""
    matrix = checked_array(value, (4, 4), name, error)
    if not is_positive_definite(matrix):
        raise error(f"{name} must be symmetric positive definite (a Cholesky factor), got {matrix.tolist()!r}")
    return matrix


def noise_covariance(value, name: str) -> np.ndarray:
    """A finite symmetric positive semi-definite 4x4 (zero noise allowed; every eigenvalue >= -1e-12 of the largest)."""
    matrix = checked_array(value, (4, 4), name)
    if not np.allclose(matrix, matrix.T, atol=1e-12):
        raise InvalidParameterError(f"{name} must be symmetric, got {matrix.tolist()!r}")
    eigenvalues = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
    if eigenvalues[0] < -1e-12 * max(float(np.abs(eigenvalues).max()), 1e-300):
        raise InvalidParameterError(
            f"{name} must be positive semi-definite (a covariance), got {matrix.tolist()!r} "
            f"with eigenvalue {float(eigenvalues[0])!r}"
        )
    return matrix


def check_dt(dt: object) -> float:
    """``dt`` as a float: a non-negative finite number."""
    if not is_real(dt) or not math.isfinite(dt) or dt < 0:
        raise InvalidParameterError(f"dt must be a non-negative finite number, got {dt!r}")
    return float(dt)


def wrap_period(angle: float, period: float) -> float:
    """``angle`` minus the multiple of ``period`` that lands it in [-period / 2, period / 2).

    For ``period`` 2 pi this is :func:`drake_belief.poses.wrap_angle` (exact at the float edges).
    """
    if period == TWO_PI:
        return float(wrap_angle(float(angle)))
    remainder = math.fmod(float(angle), period)
    if remainder >= 0.5 * period:
        remainder -= period
    elif remainder < -0.5 * period:
        remainder += period
    return remainder


def chi_square_log_survival(x: float, dof: int) -> float:
    """log P(X > x) for X chi-square with ``dof`` in 0..4 degrees of freedom (closed forms; 0 for dof 0 or x <= 0).

    Accurate far into the tail (no underflow: erfc is taken in its scaled form for large arguments).

    Raises:
        InvalidParameterError: a dof outside 0..4 or an x that is NaN.
    """
    if isinstance(dof, bool) or not isinstance(dof, (int, np.integer)) or not 0 <= dof <= 4:
        raise InvalidParameterError(f"dof must be an integer in 0..4 (pose components compared), got {dof!r}")
    value = float(x)
    if math.isnan(value):
        raise InvalidParameterError(f"x must be a number, got {x!r}")
    if dof == 0 or value <= 0.0:
        return 0.0
    if math.isinf(value):
        return -math.inf
    half = 0.5 * value
    if dof == 2:
        return -half
    if dof == 4:
        return -half + math.log1p(half)
    t = math.sqrt(half)  # odd dof: erfc(t) = exp(-t^2) erfcx(t)
    if t < 26.0:
        scaled = math.erfc(t) * math.exp(half)
    else:  # the asymptotic series of erfcx; relative error below 15 / (8 t^6) < 1e-8
        scaled = (1.0 - 0.5 / half + 0.75 / half**2) / (t * math.sqrt(math.pi))
    if dof == 3:
        scaled += 2.0 * t / math.sqrt(math.pi)
    return -half + math.log(scaled)


def tracked_components(symmetry: int | str) -> np.ndarray:
    """(4,) the components a type of this symmetry tracks: all but the yaw of a continuous one."""
    return np.array([True, True, True, symmetry != CONTINUOUS_SYMMETRY])


def symmetry_period(symmetry: int | str) -> float:
    """The period the yaw innovation is wrapped by: 2 pi / k (2 pi for no symmetry or a continuous one)."""
    return TWO_PI if symmetry in (1, CONTINUOUS_SYMMETRY) else TWO_PI / int(symmetry)


def padded_covariance(block: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The observed block placed in a 4x4 (zeros elsewhere, never read)."""
    full = np.zeros((4, 4))
    full[np.ix_(mask, mask)] = block
    return full


def wrapped_innovation(mean, covariance, measurement, measurement_covariance, components, period):
    """Innovation v and its covariance S = P + R over ``components`` (indices), the yaw wrapped modulo ``period``."""
    if components.size == 4:  # every component: no index arrays
        innovation = measurement - mean
        innovation[YAW] = wrap_period(innovation[YAW], period)
        return innovation, covariance + measurement_covariance
    innovation = measurement[components] - mean[components]
    if components.size and components[-1] == YAW:
        innovation[-1] = wrap_period(innovation[-1], period)
    rows = np.ix_(components, components)
    return innovation, covariance[rows] + measurement_covariance[rows]


def mahalanobis(innovation: np.ndarray, innovation_covariance: np.ndarray) -> float:
    """v^T S^-1 v; 0 for no components."""
    if innovation.size == 0:
        return 0.0
    return float(innovation @ np.linalg.solve(innovation_covariance, innovation))


def log_density(
    innovation: np.ndarray, innovation_covariance: np.ndarray, distance: float | None = None
) -> tuple[float, float]:
    """(v^T S^-1 v, log N(v; 0, S)); (0, 0) for no components. ``distance``: v^T S^-1 v when known already."""
    if innovation.size == 0:
        return 0.0, 0.0
    if distance is None:
        distance = mahalanobis(innovation, innovation_covariance)
    _, log_determinant = np.linalg.slogdet(innovation_covariance)
    return distance, -0.5 * (distance + log_determinant + innovation.size * math.log(TWO_PI))


_COMPONENTS: dict[tuple[bytes, int | str], np.ndarray] = {}


def step_components(mask: np.ndarray, symmetry: int | str) -> np.ndarray:
    """Indices of the components a Kalman step compares: observed (``mask``) and tracked by the type (read-only)."""
    key = (np.asarray(mask, dtype=bool).tobytes(), symmetry)
    components = _COMPONENTS.get(key)
    if components is None:
        components = np.flatnonzero(mask & tracked_components(symmetry))
        components.setflags(write=False)
        _COMPONENTS[key] = components  # at most 16 masks x the symmetries in use
    return components


def checked_step(mean, covariance, measurement, measurement_covariance, observed, symmetry):
    """The arguments of a procedural step checked: (mean, covariance, measurement with 0 where not observed,
    the measurement covariance padded to a 4x4, the components compared, the symmetry)."""
    try:
        mask = observed_mask(observed, "observed") if observed is not None else np.ones(4, dtype=bool)
    except InvalidSensorDataError as error:  # an argument here, not sensor data
        raise InvalidParameterError(str(error)) from None
    symmetry = check_symmetry(symmetry, "symmetry")
    measurement_array = validate_real_numbers(measurement, "measurement", InvalidParameterError)
    if measurement_array.shape != (4,) or not np.all(np.isfinite(measurement_array[mask])):
        raise InvalidParameterError(
            f"measurement must be 4 numbers x, y, z, yaw, finite where observed, got {measurement!r}"
        )
    noise = validate_real_numbers(measurement_covariance, "measurement_covariance", InvalidParameterError)
    block = observed_covariance(noise, mask)
    count = int(mask.sum())
    if block is None or not is_positive_definite(block, count):
        raise InvalidParameterError(
            f"measurement_covariance must be a symmetric positive-definite {count}x{count} of the observed "
            f"components (or a 4x4 whose observed block is one), got {noise.tolist()!r}"
        )
    return (
        checked_array(mean, (4,), "mean"),
        checked_covariance(covariance, "covariance"),
        np.where(mask, measurement_array, 0.0),
        padded_covariance(0.5 * (block + block.T), mask),
        step_components(mask, symmetry),
        symmetry,
    )


def kalman_step(
    mean, covariance, measurement, measurement_covariance, components, symmetry, innovation=None, distance=None
):
    """The Kalman step over ``components``; the measurement covariance is a 4x4 read on those rows only.

    ``innovation``: the ``(v, S)`` of :func:`wrapped_innovation` and ``distance`` v^T S^-1 v, when the
    caller has them already.
    """
    if innovation is None:
        innovation = wrapped_innovation(
            mean, covariance, measurement, measurement_covariance, components, symmetry_period(symmetry)
        )
    if components.size == 0:
        return mean.copy(), covariance.copy(), 0.0
    v, innovation_covariance = innovation
    full = components.size == 4
    gain = np.linalg.solve(innovation_covariance, covariance if full else covariance[components]).T  # P H^T S^-1
    if symmetry == CONTINUOUS_SYMMETRY:
        gain[YAW] = 0.0  # the yaw is not tracked: no correlation moves it
    new_mean = mean + gain @ v
    new_mean[YAW] = wrap_angle(new_mean[YAW])
    if full:
        identity_minus_gain = np.eye(4) - gain
        noise = measurement_covariance
    else:
        identity_minus_gain = np.eye(4)
        identity_minus_gain[:, components] -= gain
        noise = measurement_covariance[np.ix_(components, components)]
    new_covariance = identity_minus_gain @ covariance @ identity_minus_gain.T + gain @ noise @ gain.T
    new_covariance = 0.5 * (new_covariance + new_covariance.T)
    _, log_likelihood = log_density(v, innovation_covariance, distance)
    return new_mean, new_covariance, log_likelihood


__all__ = [
    "TWO_PI",
    "YAW",
    "check_dt",
    "checked_array",
    "checked_covariance",
    "checked_step",
    "chi_square_log_survival",
    "wrapped_innovation",
    "kalman_step",
    "log_density",
    "mahalanobis",
    "noise_covariance",
    "padded_covariance",
    "step_components",
    "symmetry_period",
    "tracked_components",
    "wrap_period",
]
