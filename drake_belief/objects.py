"""The object model: candidate types made of parts, object descriptions and detections.

An object has a finite set of candidate types (shapes), each one or more parts
(:class:`BoxPart`, :class:`CylinderPart`, :class:`SpherePart`,
:class:`CapsulePart`, :class:`MeshPart`; see :mod:`drake_belief.parts`) at
poses in the object frame O, and a pose (x, y, z, yaw) of O in the
world (see :mod:`drake_belief.poses`). A :class:`Detection` is one measurement
of that pose with a covariance and a likelihood of each type; the object
filter (:mod:`drake_belief.object_filter`) integrates detections.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from drake_belief.errors import InvalidParameterError, InvalidSensorDataError
from drake_belief.parts import PART_TYPES, BoxPart, CapsulePart, CylinderPart, MeshPart, ObjectPart, SpherePart


@dataclass(frozen=True)
class ObjectType:
    """A candidate type (shape) of an object: a name and one or more parts of any shapes, mixed.

    The object frame O is at the part a detector sees (for a toy train, the
    engine), so every type of one object shares the detected pose. The type
    covers the cells whose centres lie in at least one of its parts.
    """

    name: str
    parts: tuple[ObjectPart, ...]


@dataclass(frozen=True)
class ObjectSpec:
    """What the object filter knows of one object before any detection.

    Attributes:
        name: unique object name (detections refer to it).
        types: candidate types.
        type_prior: prior over types (normalised).
        initial_pose: (x, y, z, yaw) mean before the first detection.
        initial_covariance: 4x4 covariance before the first detection.
    """

    name: str
    types: tuple[ObjectType, ...]
    type_prior: tuple[float, ...]
    initial_pose: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    initial_covariance: np.ndarray = field(default_factory=lambda: np.diag([1.0, 1.0, 1.0, 10.0]))


@dataclass(frozen=True)
class Detection:
    """One detection of an object by a perception pipeline.

    Attributes:
        object_name: which object (an ObjectSpec name).
        pose: measured (x, y, z, yaw) of the object frame in W.
        covariance: 4x4 positive-definite covariance of that measurement.
        type_likelihoods: P(detection | type t) for each of the object's types.
        time: when the measurement was taken (seconds), or None. A filter that
            sees the same timed detection on several steps (a detector slower
            than the filter) integrates it once.
    """

    object_name: str
    pose: np.ndarray
    covariance: np.ndarray
    type_likelihoods: np.ndarray
    time: float | None = None


def is_positive_definite(matrix: np.ndarray, size: int = 4) -> bool:
    """A finite, symmetric ``size`` x ``size`` matrix with a Cholesky factor.

    Symmetric as ``np.allclose(matrix, matrix.T, atol=1e-12)`` tests it (1e-12 + 1e-5 |m_kj| per entry),
    written out: the object filter asks this at every step, where ``np.allclose``'s overhead shows.
    """
    if matrix.shape != (size, size) or not np.isfinite(matrix).all():
        return False
    if not (np.abs(matrix - matrix.T) <= 1e-12 + 1e-5 * np.abs(matrix.T)).all():
        return False
    try:
        np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        return False
    return True


def _float_array(value: object, error: type[Exception], where: str, what: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{where} has {what} {value!r}, which is not numbers") from None


def validate_object_specs(objects: Sequence[ObjectSpec]) -> tuple[ObjectSpec, ...]:
    """Check the object descriptions (unique names, types with parts, priors, covariances).

    Raises:
        InvalidParameterError: (a ValueError) the message names the object and the bad field.
    """
    specs = tuple(objects)
    names = set()
    for k, spec in enumerate(specs):
        if not isinstance(spec, ObjectSpec):
            raise InvalidParameterError(f"objects[{k}] must be an ObjectSpec, got {type(spec).__name__}")
        if not isinstance(spec.name, str) or not spec.name:
            raise InvalidParameterError(f"objects[{k}] needs a non-empty name, got {spec.name!r}")
        if spec.name in names:
            raise InvalidParameterError(f"object name {spec.name!r} appears twice")
        names.add(spec.name)
        if len(spec.types) == 0:
            raise InvalidParameterError(f"object {spec.name!r} has no candidate types")
        for type_ in spec.types:
            if not isinstance(type_, ObjectType):
                raise InvalidParameterError(
                    f"types of object {spec.name!r} must be ObjectTypes, got {type(type_).__name__}"
                )
            if not isinstance(type_.parts, (tuple, list)):
                raise InvalidParameterError(
                    f"parts of type {type_.name!r} of object {spec.name!r} must be a tuple of parts, "
                    f"got {type(type_.parts).__name__}"
                )
            if len(type_.parts) == 0:
                raise InvalidParameterError(f"type {type_.name!r} of object {spec.name!r} has no parts")
            for part in type_.parts:
                if not isinstance(part, PART_TYPES):
                    raise InvalidParameterError(
                        f"parts of type {type_.name!r} of object {spec.name!r} must be "
                        f"{', '.join(t.__name__ for t in PART_TYPES)}, got {type(part).__name__}"
                    )
        prior = _float_array(spec.type_prior, InvalidParameterError, f"object {spec.name!r}", "type prior")
        prior = prior.reshape(-1)
        if prior.shape != (len(spec.types),):
            raise InvalidParameterError(
                f"object {spec.name!r} has {len(spec.types)} types but {prior.shape[0]} type prior entries"
            )
        if not np.all(np.isfinite(prior)) or np.any(prior < 0) or not prior.max() > 0:  # no sum: it may overflow
            raise InvalidParameterError(
                f"type prior of object {spec.name!r} must be non-negative, not all zero: {prior}"
            )
        pose = _float_array(spec.initial_pose, InvalidParameterError, f"object {spec.name!r}", "initial pose")
        if pose.reshape(-1).shape != (4,) or not np.all(np.isfinite(pose)):
            raise InvalidParameterError(
                f"initial pose of object {spec.name!r} must be 4 finite numbers, got {spec.initial_pose!r}"
            )
        covariance = _float_array(
            spec.initial_covariance, InvalidParameterError, f"object {spec.name!r}", "initial covariance"
        )
        if not is_positive_definite(covariance):
            raise InvalidParameterError(
                f"initial covariance of object {spec.name!r} must be a symmetric positive-definite 4x4, "
                f"got {covariance.tolist()!r}"
            )
    return specs


def validate_detection(
    detection: object, specs: Sequence[ObjectSpec], index_of: Mapping[str, int], where: str = "detection"
) -> int:
    """Check one detection against the objects; returns the index of its object.

    Args:
        detection: the Detection to check.
        specs: the objects.
        index_of: object name -> index into ``specs``.
        where: how messages name the detection (for example
            "ObjectFilter input 'detections': detection 3").

    Raises:
        InvalidSensorDataError: names the detection and what is wrong with it:
            an unknown object, a pose that is not 4 finite numbers, a covariance
            that is not a symmetric positive-definite 4x4, wrong type
            likelihoods (all zero included), a time that is not a finite number.
    """
    if not isinstance(detection, Detection):
        raise InvalidSensorDataError(f"{where} must be a Detection, got {type(detection).__name__}")
    if detection.object_name not in index_of:
        raise InvalidSensorDataError(
            f"{where} names unknown object {detection.object_name!r}; known objects are {sorted(index_of)}"
        )
    i = index_of[detection.object_name]
    where += f" (object {detection.object_name!r})"
    pose = _float_array(detection.pose, InvalidSensorDataError, where, "pose").reshape(-1)
    if pose.shape != (4,) or not np.all(np.isfinite(pose)):
        raise InvalidSensorDataError(f"{where} has pose {detection.pose!r}; it must be 4 finite numbers x, y, z, yaw")
    covariance = _float_array(detection.covariance, InvalidSensorDataError, where, "covariance")
    if not is_positive_definite(covariance):
        raise InvalidSensorDataError(
            f"{where} has a covariance that is not a symmetric positive-definite 4x4: {covariance.tolist()}"
        )
    likelihoods = _float_array(detection.type_likelihoods, InvalidSensorDataError, where, "type likelihoods").reshape(
        -1
    )
    count = len(specs[i].types)
    if likelihoods.shape != (count,) or not np.all(np.isfinite(likelihoods)) or np.any(likelihoods < 0):
        raise InvalidSensorDataError(
            f"{where} needs {count} non-negative type likelihoods, got {detection.type_likelihoods!r}"
        )
    if likelihoods.sum() <= 0:
        raise InvalidSensorDataError(f"{where} has type likelihoods that are all zero: {likelihoods.tolist()}")
    if detection.time is not None:
        time = detection.time
        if (
            isinstance(time, bool)
            or not isinstance(time, (numbers.Real, np.ndarray))
            or np.ndim(time) != 0
            or not math.isfinite(float(time))
        ):
            raise InvalidSensorDataError(f"{where} has time {time!r}; it must be a finite number or None")
    return i


__all__ = [
    "BoxPart",
    "CapsulePart",
    "CylinderPart",
    "MeshPart",
    "ObjectPart",
    "SpherePart",
    "Detection",
    "ObjectSpec",
    "ObjectType",
    "is_positive_definite",
    "validate_detection",
    "validate_object_specs",
]
