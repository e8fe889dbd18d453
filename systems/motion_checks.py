"""The argument checks of :class:`~drake_belief.systems.motion.RobotCellQuery`: its parameters and its motions.

Every configuration Drake is given is checked here first (finite, of the
plant's size, within the position limits widened by a tolerance), as is every
motion's sample count: a NaN would end the process in Drake's ``SetPositions``,
and a motion needing millions of samples would exhaust memory. The messages
name the argument, the joint and the value.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from pydrake.multibody.plant import MultibodyPlant
from pydrake.trajectories import PiecewisePolynomial, Trajectory

from drake_belief.errors import InvalidParameterError

# The largest excess over a position limit that a configuration may have (rad or m).
JOINT_LIMIT_TOLERANCE = 1e-6
# The most samples a motion may need (each costs Drake's kinematics and about 3 KB).
MAX_SAMPLES = 50_000


def as_float(value: object) -> float:
    """``value`` as a float; NaN for anything that is not a real number (a bool, a string), for the caller to name."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return float("nan")
    try:
        return float(value)  # pyright: ignore[reportArgumentType]
    except (TypeError, ValueError):
        return float("nan")


def check_max_step(max_step: object, resolution: float) -> float:
    """``max_step`` as a positive finite float; half of ``resolution`` when it is None.

    Raises:
        InvalidParameterError: not a positive finite number (named).
    """
    step = 0.5 * resolution if max_step is None else as_float(max_step)
    if not np.isfinite(step) or step <= 0.0:
        raise InvalidParameterError(f"max_step must be positive and finite, got {max_step!r}")
    return step


def check_joint_limit_tolerance(joint_limit_tolerance: object) -> float:
    """``joint_limit_tolerance`` as a non-negative float (``math.inf`` included).

    Raises:
        InvalidParameterError: a bool, NaN, a negative number or not a number (named).
    """
    try:
        tolerance = float(joint_limit_tolerance)  # pyright: ignore[reportArgumentType]
    except (TypeError, ValueError):
        tolerance = float("nan")
    if isinstance(joint_limit_tolerance, bool) or not tolerance >= 0.0:
        raise InvalidParameterError(
            f"joint_limit_tolerance must be a non-negative number, got {joint_limit_tolerance!r}"
        )
    return tolerance


def check_max_samples(max_samples: object) -> int:
    """``max_samples`` as a positive int.

    Raises:
        InvalidParameterError: a bool, a non-integer or one below 1 (named).
    """
    if isinstance(max_samples, bool) or not isinstance(max_samples, (int, np.integer)) or max_samples < 1:
        raise InvalidParameterError(f"max_samples must be a positive integer, got {max_samples!r}")
    return int(max_samples)


def position_names(plant: MultibodyPlant) -> list[str]:
    """A name per position of ``plant`` for messages: ``joint 'name'`` (with ``[k]`` for a multi-position joint)."""
    names = [f"position {k}" for k in range(plant.num_positions())]
    for joint_index in plant.GetJointIndices():
        joint = plant.get_joint(joint_index)
        for k in range(joint.num_positions()):
            suffix = f"[{k}]" if joint.num_positions() > 1 else ""
            names[joint.position_start() + k] = f"joint {joint.name()!r}{suffix}"
    return names


def check_configuration_shape(values: ArrayLike, name: str, num_positions: int) -> np.ndarray:
    """``values`` as a float64 (N, num_positions) array, N >= 1: one configuration (a vector) or a stack of them.

    Only the shape is checked; :func:`check_configuration_values` checks the values.

    Raises:
        InvalidParameterError: not numbers, none (an empty stack), or not of
            ``num_positions`` positions (``name`` and the shape named).
    """
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be numbers, got {values!r}") from None
    if array.ndim == 1:
        array = array.reshape(1, -1)
    if array.ndim != 2 or array.shape[1] != num_positions:
        raise InvalidParameterError(
            f"{name} must hold configurations of the plant's {num_positions} positions, got shape {np.shape(values)}"
        )
    if array.shape[0] == 0:
        raise InvalidParameterError(f"{name} must hold at least one configuration, got shape {np.shape(values)}")
    return array


def check_configuration_values(
    array: np.ndarray,
    name: str,
    lower: np.ndarray,
    upper: np.ndarray,
    names: list[str],
    times: np.ndarray | None = None,
) -> None:
    """Raise unless every row of (N, n) ``array`` is finite and within [``lower``, ``upper``] (the widened limits).

    Raises:
        InvalidParameterError: names ``name``, the first bad position (by
            ``names``), its value, and its row (or its time, from ``times``).
    """
    bad = ~np.isfinite(array) | (array < lower) | (array > upper)
    if not np.any(bad):
        return
    s, k = (int(i) for i in np.argwhere(bad)[0])
    where = f"at t = {float(times[s])!r}" if times is not None else f"in configuration {s}"
    value = float(array[s, k])
    if not np.isfinite(value):
        raise InvalidParameterError(f"{name} must be finite: {names[k]} is {value!r} {where}")
    raise InvalidParameterError(
        f"{name}: {names[k]} is {value!r} {where}, outside its limits [{lower[k]!r}, {upper[k]!r}] (with the tolerance)"
    )


def trajectory_times(motion: Trajectory, num_positions: int, max_samples: int) -> np.ndarray:
    """The sorted first sample times of ``motion``: its start, end and (piecewise polynomial) break times.

    Raises:
        InvalidParameterError: a trajectory not of ``num_positions`` x 1, with
            non-finite start or end times, or with more segments than
            ``max_samples`` allows (the size, times or count named).
    """
    if motion.rows() != num_positions or motion.cols() != 1:
        raise InvalidParameterError(
            f"the trajectory has size {motion.rows()}x{motion.cols()}; the plant has {num_positions} positions"
        )
    start, end = motion.start_time(), motion.end_time()
    if not (np.isfinite(start) and np.isfinite(end)):
        raise InvalidParameterError(f"the trajectory's times must be finite, got [{start!r}, {end!r}]")
    times = [start, end]
    if isinstance(motion, PiecewisePolynomial):
        if motion.get_number_of_segments() + 1 > max_samples:
            raise InvalidParameterError(
                f"the trajectory has {motion.get_number_of_segments()} segments; "
                f"the query takes at most max_samples = {max_samples} samples"
            )
        times += list(motion.get_segment_times())
    return np.unique(np.clip(np.asarray(times, dtype=np.float64), start, end))


def check_knot_count(count: int, max_samples: int) -> None:
    """Raise unless a sequence of ``count`` configurations fits in ``max_samples`` samples (both named)."""
    if count > max_samples:
        raise InvalidParameterError(
            f"configurations holds {count} configurations; the query takes at most max_samples = {max_samples} samples"
        )


def check_sample_total(total: float, max_samples: int, name: str, limit: float) -> None:
    """Raise unless splitting a motion into steps of at most ``limit`` m leaves at most ``max_samples`` samples."""
    if not total <= max_samples:
        raise InvalidParameterError(
            f"{name} would need {total:.4g} samples to keep every step within {limit:.3g} m; "
            f"the query takes at most max_samples = {max_samples}"
        )


__all__ = [
    "JOINT_LIMIT_TOLERANCE",
    "MAX_SAMPLES",
    "as_float",
    "check_configuration_shape",
    "check_configuration_values",
    "check_joint_limit_tolerance",
    "check_knot_count",
    "check_max_samples",
    "check_max_step",
    "check_sample_total",
    "position_names",
    "trajectory_times",
]
