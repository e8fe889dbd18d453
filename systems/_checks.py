"""Checks the systems share: constructor parameters and values read at input ports.

Every message names the system and, for a port, the port ("ObjectFilter input
'detections' ..."), so a bad value in a diagram is easy to trace.
"""

from __future__ import annotations

import math
import numbers
from typing import TypeVar, overload

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Context, InputPort

from drake_belief._validation import validate_rigid_transform
from drake_belief.errors import InvalidGeometryError, InvalidParameterError, InvalidSensorDataError


def check_period(owner: str, period: object, name: str = "period") -> float:
    """``period`` as a float; a positive finite real number (not a bool).

    Raises:
        InvalidParameterError: names ``owner`` and the value.
    """
    if isinstance(period, bool) or not isinstance(period, numbers.Real) or not math.isfinite(period) or period <= 0:
        raise InvalidParameterError(f"{owner} {name} must be positive and finite, got {period!r}")
    return float(period)


def check_integer(value: object, name: str, minimum: int) -> int:
    """``value`` as an int; an integer (not a bool) of at least ``minimum``.

    Raises:
        InvalidParameterError: names the parameter and the value.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        kind = {0: "a non-negative integer", 1: "a positive integer"}.get(minimum, f"an integer >= {minimum}")
        raise InvalidParameterError(f"{name} must be {kind}, got {value!r}")
    return int(value)


def check_unit_interval(value: object, name: str) -> float:
    """``value`` as a float; a real number (not a bool) in [0, 1].

    Raises:
        InvalidParameterError: names the parameter and the value (NaN included).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 <= float(value) <= 1.0:
        raise InvalidParameterError(f"{name} must be a number in [0, 1], got {value!r}")
    return float(value)


def check_positive(value: object, name: str) -> float:
    """``value`` as a float; a positive finite real number (not a bool).

    Raises:
        InvalidParameterError: names the parameter and the value.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= 0:
        raise InvalidParameterError(f"{name} must be positive and finite, got {value!r}")
    return float(value)


def pose_matrix(value: object, name: str) -> np.ndarray:
    """A rigid pose as a new 4x4 float64 array: a RigidTransform (anything with ``GetAsMatrix4()``) or a 4x4 array.

    The core's check (:func:`drake_belief._validation.validate_rigid_transform`, one tolerance for the whole package).

    Raises:
        InvalidGeometryError: names ``name`` when the value is not 4x4 numbers,
            not finite, or not rigid (rotation part orthonormal with
            determinant +1, bottom row 0 0 0 1, within RIGID_TOLERANCE).
    """
    return np.array(validate_rigid_transform(value, name, InvalidGeometryError))


def as_rigid_transform(value: object, name: str) -> RigidTransform:
    """``value`` as a RigidTransform: a RigidTransform as is, else a 4x4 pose checked by :func:`pose_matrix`.

    Raises:
        InvalidGeometryError: names ``name`` (see :func:`pose_matrix`).
    """
    if isinstance(value, RigidTransform):
        return value
    array = pose_matrix(value, name)
    # Within the tolerance above, but perhaps not within Drake's own (a few ulps): project.
    # pydrake's stubs type matrix arguments as ndarray[float64, ...] (the dtype where the shape goes), which no
    # array matches.
    return RigidTransform(  # pyright: ignore[reportCallIssue]
        RotationMatrix.ProjectToRotationMatrix(array[:3, :3]),  # pyright: ignore[reportArgumentType]
        array[:3, 3],  # pyright: ignore[reportArgumentType]
    )


def port_name(owner: str, port: InputPort) -> str:
    """``"<owner> input '<port>'"``, the prefix of every message about a port's value."""
    return f"{owner} input '{port.get_name()}'"


_Value = TypeVar("_Value")


@overload
def read_input(
    owner: str,
    port: InputPort,
    context: Context,
    expected: type[_Value],
    description: str,
    *,
    error: type[Exception] = InvalidSensorDataError,
) -> _Value | None: ...


@overload
def read_input(
    owner: str,
    port: InputPort,
    context: Context,
    expected: tuple[type[_Value], ...],
    description: str,
    *,
    error: type[Exception] = InvalidSensorDataError,
) -> _Value | None: ...


def read_input(
    owner: str,
    port: InputPort,
    context: Context,
    expected: type | tuple[type, ...],
    description: str,
    *,
    error: type[Exception] = InvalidSensorDataError,
) -> object | None:
    """The value at an abstract input port, or None when it is not connected.

    Raises:
        error: the value is not an instance of ``expected`` (the message names
            the port, ``description`` of what it must be, and what it got).
    """
    if not port.HasValue(context):
        return None
    value = port.Eval(context)
    if not isinstance(value, expected):
        raise error(f"{port_name(owner, port)} must be {description}, got {type(value).__name__}")
    return value


def as_float_array(value: object, where: str, what: str) -> np.ndarray:
    """``np.asarray(value, float64)``, with a clear InvalidSensorDataError for non-numbers.

    Raises:
        InvalidSensorDataError: "``where`` has ``what`` <value>, which is not numbers".
    """
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidSensorDataError(f"{where} has {what} {value!r}, which is not numbers") from None
