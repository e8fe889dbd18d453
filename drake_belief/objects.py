"""The object model: candidate types made of parts, object descriptions and detections.

An object has a finite set of candidate types (shapes), each one or more parts
(:class:`BoxPart`, :class:`CylinderPart`, :class:`SpherePart`,
:class:`CapsulePart`, :class:`MeshPart`; see :mod:`drake_belief.parts`) at
poses in the object frame O, and a pose (x, y, z, yaw) of O in the
world (see :mod:`drake_belief.poses`). A :class:`Detection` is one measurement
of that pose, or of some of its components (a centroid detector measures
(x, y, z) only), with a covariance and a likelihood of each type; the object
filter (:mod:`drake_belief.object_filter`) integrates detections. A type may
declare its rotational symmetry about z (``ObjectType(..., symmetry=k)`` or
``symmetry="continuous"``). Roll and pitch are not modelled: objects rest
upright, rotated about the world z axis only.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from drake_belief.errors import InvalidParameterError, InvalidSensorDataError
from drake_belief.parts import PART_TYPES, BoxPart, CapsulePart, CylinderPart, MeshPart, ObjectPart, SpherePart

POSE_COMPONENTS = ("x", "y", "z", "yaw")  # the components of a pose, in order
CONTINUOUS_SYMMETRY = "continuous"  # ObjectType.symmetry of a shape symmetric under every rotation about z


def check_symmetry(symmetry: object, where: str = "ObjectType.symmetry") -> int | str:
    """``symmetry`` as stored: an int k >= 1 (k-fold about z; 1: none) or ``"continuous"``.

    Raises:
        InvalidParameterError: anything else (a bool, a float, 0, a negative int, another string); names the value.
    """
    if isinstance(symmetry, str):
        if symmetry == CONTINUOUS_SYMMETRY:
            return symmetry
    elif isinstance(symmetry, (int, np.integer)) and not isinstance(symmetry, (bool, np.bool_)) and symmetry >= 1:
        return int(symmetry)
    raise InvalidParameterError(
        f"{where} must be an integer k >= 1 (k-fold symmetry about z; 1: none) or {CONTINUOUS_SYMMETRY!r}, "
        f"got {symmetry!r}"
    )


def yaw_period(symmetry: int | str) -> float | None:
    """The period of a type's yaw: 2 pi / k for k-fold symmetry, None for continuous symmetry (yaw not tracked).

    Raises:
        InvalidParameterError: a symmetry :func:`check_symmetry` refuses.
    """
    checked = check_symmetry(symmetry, "symmetry")
    return None if checked == CONTINUOUS_SYMMETRY else 2.0 * math.pi / int(checked)


@dataclass(frozen=True)
class ObjectType:
    """A candidate type (shape) of an object: a name and one or more parts of any shapes, mixed.

    The object frame O is at the part a detector sees (for a toy train, the
    engine), so every type of one object shares the detected pose. The type
    covers the cells whose centres lie in at least one of its parts.

    ``symmetry`` is the shape's rotational symmetry about the object frame's z
    axis: an int k >= 1 when rotating it by 2 pi / k leaves it unchanged (1,
    the default: no symmetry; 4: a square box), or ``"continuous"``
    (:data:`CONTINUOUS_SYMMETRY`: a cylinder, a bottle, a can). The object
    filter tracks a k-fold type's yaw modulo 2 pi / k (a detected yaw and
    one 2 pi / k away are the same) and does not track a continuous type's
    yaw at all (its yaw mean and variance are left as they are by detections).
    Declaring a symmetry the parts do not have is the caller's error.

    Raises:
        InvalidParameterError: a symmetry that is neither an int k >= 1 nor ``"continuous"`` (named).
    """

    name: str
    parts: tuple[ObjectPart, ...]
    symmetry: int | str = 1

    def __post_init__(self):
        object.__setattr__(self, "symmetry", check_symmetry(self.symmetry, f"ObjectType {self.name!r}: symmetry"))


@dataclass(frozen=True)
class ObjectSpec:
    """What the object filter knows of one object before any detection.

    Attributes:
        name: unique object name (detections refer to it).
        types: candidate types.
        type_prior: prior over types (normalised).
        initial_pose: (x, y, z, yaw) mean before the first detection.
        initial_covariance: 4x4 covariance before the first detection (a
            component no detection observes, and a continuously symmetric
            type's yaw, keep their variance, grown only by the process noise).
    """

    name: str
    types: tuple[ObjectType, ...]
    type_prior: tuple[float, ...]
    initial_pose: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    initial_covariance: np.ndarray = field(default_factory=lambda: np.diag([1.0, 1.0, 1.0, 10.0]))


def observed_components(observed: object, where: str = "Detection.observed") -> tuple[str, ...]:
    """The observed pose components as a tuple of names in pose order (a subset of ``("x", "y", "z", "yaw")``).

    Args:
        observed: component names (any order, each at most once, at least
            one), or a bool mask of length 4 over (x, y, z, yaw).
        where: how the message names the value.

    Raises:
        InvalidSensorDataError: an unknown or repeated name, an empty set, a
            mask that is not 4 bools, or anything else; names the value.
    """
    if isinstance(observed, str):  # a single name: not iterated letter by letter
        observed = (observed,)
    try:
        items = tuple(observed)  # type: ignore[arg-type]
    except TypeError:
        raise InvalidSensorDataError(
            f"{where} must be names from {POSE_COMPONENTS} or a bool mask of length 4, got {observed!r}"
        ) from None
    if items and all(isinstance(v, (bool, np.bool_)) for v in items):
        if len(items) != 4:
            raise InvalidSensorDataError(f"{where} as a bool mask must have 4 entries (x, y, z, yaw), got {observed!r}")
        names = tuple(n for n, keep in zip(POSE_COMPONENTS, items) if keep)
    elif all(isinstance(v, str) for v in items):
        unknown = [v for v in items if v not in POSE_COMPONENTS]
        if unknown:
            raise InvalidSensorDataError(f"{where} has unknown components {unknown!r}; they are {POSE_COMPONENTS}")
        if len(set(items)) != len(items):
            raise InvalidSensorDataError(f"{where} names a component twice: {observed!r}")
        names = tuple(n for n in POSE_COMPONENTS if n in items)
    else:
        raise InvalidSensorDataError(
            f"{where} must be names from {POSE_COMPONENTS} or a bool mask of length 4, got {observed!r}"
        )
    if not names:
        raise InvalidSensorDataError(f"{where} observes no component; it needs at least one of {POSE_COMPONENTS}")
    return names


def observed_mask(observed: object, where: str = "Detection.observed") -> np.ndarray:
    """(4,) bool mask over (x, y, z, yaw) of :func:`observed_components`.

    Raises:
        InvalidSensorDataError: as :func:`observed_components`.
    """
    names = observed_components(observed, where)
    return np.array([n in names for n in POSE_COMPONENTS])


def observed_covariance(covariance: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    """The m x m block of the m observed components (``mask``): ``covariance`` itself when it is m x m,
    the observed rows and columns of a 4x4; None for any other shape."""
    count = int(mask.sum())
    if covariance.shape == (count, count):
        return covariance
    if covariance.shape == (4, 4):
        return covariance[np.ix_(mask, mask)]
    return None


@dataclass(frozen=True)
class Detection:
    """One detection of an object by a perception pipeline.

    A detection measures some of the pose components (x, y, z, yaw), by default
    all four; a centroid detector gives ``observed=("x", "y", "z")``. Roll and
    pitch are never measured: objects rest upright.

    Attributes:
        object_name: which object (an ObjectSpec name).
        pose: measured (x, y, z, yaw) of the object frame in W, always 4
            numbers; the observed ones must be finite, the others are ignored
            (any value, NaN included).
        covariance: covariance of the observed components: an m x m symmetric
            positive-definite matrix for the m observed components in pose
            order, or a 4x4 of which only the observed rows and columns are
            read (the others are ignored); with all four observed, a 4x4.
        type_likelihoods: P(detection | type t) for each of the object's types.
        time: when the measurement was taken (seconds), or None. A filter that
            sees the same timed detection on several steps (a detector slower
            than the filter) integrates it once.
        observed: which components the detection measures: names from
            ``("x", "y", "z", "yaw")`` or a bool mask of length 4; stored as
            the tuple of names in pose order.

    Raises:
        InvalidSensorDataError: (on construction) an ``observed`` that
            :func:`observed_components` refuses; the other fields are checked
            where the detection is used (:func:`validate_detection`).
    """

    object_name: str
    pose: np.ndarray
    covariance: np.ndarray
    type_likelihoods: np.ndarray
    time: float | None = None
    observed: tuple[str, ...] = POSE_COMPONENTS

    def __post_init__(self):
        object.__setattr__(self, "observed", observed_components(self.observed))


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
            an unknown object, a bad ``observed``, a pose that is not 4 numbers
            finite where observed, a covariance that is not a symmetric
            positive-definite m x m of the m observed components (or a 4x4 whose
            observed block is), wrong type likelihoods (all zero included), a
            time that is not a finite number.
    """
    if not isinstance(detection, Detection):
        raise InvalidSensorDataError(f"{where} must be a Detection, got {type(detection).__name__}")
    if detection.object_name not in index_of:
        raise InvalidSensorDataError(
            f"{where} names unknown object {detection.object_name!r}; known objects are {sorted(index_of)}"
        )
    i = index_of[detection.object_name]
    where += f" (object {detection.object_name!r})"
    mask = observed_mask(detection.observed, f"{where}: observed")
    pose = _float_array(detection.pose, InvalidSensorDataError, where, "pose").reshape(-1)
    if pose.shape != (4,) or not np.all(np.isfinite(pose[mask])):
        raise InvalidSensorDataError(
            f"{where} has pose {detection.pose!r}; it must be 4 numbers x, y, z, yaw, finite where observed "
            f"({', '.join(detection.observed)})"
        )
    covariance = _float_array(detection.covariance, InvalidSensorDataError, where, "covariance")
    block = observed_covariance(covariance, mask)
    if block is None or not is_positive_definite(block, int(mask.sum())):
        count = int(mask.sum())
        raise InvalidSensorDataError(
            f"{where} has a covariance that is not a symmetric positive-definite {count}x{count} of its observed "
            f"components ({', '.join(detection.observed)}; or a 4x4 whose observed block is one): {covariance.tolist()}"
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
    "CONTINUOUS_SYMMETRY",
    "POSE_COMPONENTS",
    "BoxPart",
    "CapsulePart",
    "CylinderPart",
    "MeshPart",
    "ObjectPart",
    "SpherePart",
    "Detection",
    "ObjectSpec",
    "ObjectType",
    "check_symmetry",
    "is_positive_definite",
    "observed_components",
    "observed_covariance",
    "observed_mask",
    "validate_detection",
    "validate_object_specs",
    "yaw_period",
]
