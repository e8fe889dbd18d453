"""ObjectFilter: per object, type probabilities and a Gaussian pose per type (the object filter).

Each object has a finite set of candidate types (shapes) and a pose
(x, y, z, yaw) of the frame a detector sees. For every type the filter keeps a
Gaussian over that pose; a detection (a measured pose with its covariance and a
likelihood of each type) is one Kalman step per type with the identity
measurement model, with the yaw innovation wrapped into [-pi, pi), and a Bayes
step on the types:

    P(t | z_1..k)  ∝  P(t | z_1..k-1) · P(z_k | t) · N(z_k; mu_t, S_t)

where S_t = P_t + R is the innovation covariance. Between steps every pose
covariance grows by the process noise (objects are static but may be nudged).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort, State

from drake_belief.errors import InvalidSensorDataError
from drake_belief.systems._checks import as_float_array, check_period, read_input
from drake_belief.systems.messages import Detection, ObjectBeliefMessage, ObjectSpec, wrap_angle

_YAW = 3  # index of the yaw in a pose (x, y, z, yaw)


# -- validation ------------------------------------------------------------------------------------
def _is_positive_definite(matrix: np.ndarray) -> bool:
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)) or not np.allclose(matrix, matrix.T, atol=1e-12):
        return False
    try:
        np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        return False
    return True


def validate_object_specs(objects: Sequence[ObjectSpec]) -> tuple[ObjectSpec, ...]:
    """Check the object descriptions (unique names, types with boxes, priors, covariances).

    Raises:
        ValueError: the message names the object and the bad field.
    """
    specs = tuple(objects)
    names = set()
    for k, spec in enumerate(specs):
        if not isinstance(spec, ObjectSpec):
            raise ValueError(f"objects[{k}] must be an ObjectSpec, got {type(spec).__name__}")
        if not isinstance(spec.name, str) or not spec.name:
            raise ValueError(f"objects[{k}] needs a non-empty name, got {spec.name!r}")
        if spec.name in names:
            raise ValueError(f"object name {spec.name!r} appears twice")
        names.add(spec.name)
        if len(spec.types) == 0:
            raise ValueError(f"object {spec.name!r} has no candidate types")
        for type_ in spec.types:
            if len(type_.parts) == 0:
                raise ValueError(f"type {type_.name!r} of object {spec.name!r} has no boxes")
            for part in type_.parts:
                size = np.asarray(part.size, dtype=np.float64)
                if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
                    raise ValueError(f"a box of type {type_.name!r} of object {spec.name!r} has size {part.size!r}")
                X_OB = np.asarray(part.X_OB, dtype=np.float64)
                if X_OB.shape != (4, 4) or not np.all(np.isfinite(X_OB)):
                    raise ValueError(f"a box of type {type_.name!r} of object {spec.name!r} has a bad X_OB")
        prior = np.asarray(spec.type_prior, dtype=np.float64).reshape(-1)
        if prior.shape != (len(spec.types),):
            raise ValueError(
                f"object {spec.name!r} has {len(spec.types)} types but {prior.shape[0]} type prior entries"
            )
        if not np.all(np.isfinite(prior)) or np.any(prior < 0) or prior.sum() <= 0:
            raise ValueError(f"type prior of object {spec.name!r} must be non-negative, not all zero: {prior}")
        pose = np.asarray(spec.initial_pose, dtype=np.float64).reshape(-1)
        if pose.shape != (4,) or not np.all(np.isfinite(pose)):
            raise ValueError(
                f"initial pose of object {spec.name!r} must be 4 finite numbers, got {spec.initial_pose!r}")
        if not _is_positive_definite(np.asarray(spec.initial_covariance, dtype=np.float64)):
            raise ValueError(f"initial covariance of object {spec.name!r} must be a symmetric positive-definite 4x4")
    return specs


def validate_detection(detection: object, index: int, specs: Sequence[ObjectSpec], index_of: dict) -> int:
    """Check one detection against the objects; returns the index of its object.

    Raises:
        InvalidSensorDataError: names the detection and what is wrong with it.
    """
    where = f"ObjectFilter input 'detections': detection {index}"
    if not isinstance(detection, Detection):
        raise InvalidSensorDataError(f"{where} must be a messages.Detection, got {type(detection).__name__}")
    if detection.object_name not in index_of:
        raise InvalidSensorDataError(
            f"{where} names unknown object {detection.object_name!r}; known objects are {sorted(index_of)}"
        )
    i = index_of[detection.object_name]
    where += f" (object {detection.object_name!r})"
    pose = as_float_array(detection.pose, where, "pose").reshape(-1)
    if pose.shape != (4,) or not np.all(np.isfinite(pose)):
        raise InvalidSensorDataError(f"{where} has pose {detection.pose!r}; it must be 4 finite numbers x, y, z, yaw")
    covariance = as_float_array(detection.covariance, where, "covariance")
    if not _is_positive_definite(covariance):
        raise InvalidSensorDataError(
            f"{where} has a covariance that is not a symmetric positive-definite 4x4: {covariance.tolist()}"
        )
    likelihoods = as_float_array(detection.type_likelihoods, where, "type likelihoods").reshape(-1)
    count = len(specs[i].types)
    if likelihoods.shape != (count,) or not np.all(np.isfinite(likelihoods)) or np.any(likelihoods < 0):
        raise InvalidSensorDataError(
            f"{where} needs {count} non-negative type likelihoods, got {detection.type_likelihoods!r}"
        )
    if likelihoods.sum() <= 0:
        raise InvalidSensorDataError(f"{where} has type likelihoods that are all zero")
    if detection.time is not None:
        time = detection.time
        if isinstance(time, bool) or not isinstance(time, (numbers.Real, np.ndarray)) or np.ndim(time) != 0 \
                or not math.isfinite(float(time)):
            raise InvalidSensorDataError(f"{where} has time {time!r}; it must be a finite number or None")
    return i


# -- state and pure helpers ----------------------------------------------------------------------
@dataclass
class ObjectFilterState:
    """The filter's state, as fixed-size arrays (types padded to the largest type count).

    Attributes:
        type_probabilities: (O, T) P(type t); 0 for padding.
        means: (O, T, 4) pose means (x, y, z, yaw), yaw in [-pi, pi).
        covariances: (O, T, 4, 4) pose covariances.
        num_detections: (O,) detections integrated so far.
        last_detection_time: (O,) time of the newest integrated timed detection (-inf: none).
    """

    type_probabilities: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    num_detections: np.ndarray
    last_detection_time: np.ndarray

    def copy(self) -> ObjectFilterState:
        return ObjectFilterState(*(np.array(a, copy=True) for a in (
            self.type_probabilities, self.means, self.covariances, self.num_detections, self.last_detection_time)))


def initial_state(specs: Sequence[ObjectSpec]) -> ObjectFilterState:
    """The state before any detection: the type priors and the initial Gaussians."""
    count = len(specs)
    width = max((len(s.types) for s in specs), default=1)
    probabilities = np.zeros((count, width))
    means = np.zeros((count, width, 4))
    covariances = np.tile(np.eye(4), (count, width, 1, 1))
    for i, spec in enumerate(specs):
        prior = np.asarray(spec.type_prior, dtype=np.float64)
        types = len(spec.types)
        probabilities[i, :types] = prior / prior.sum()
        mean = np.asarray(spec.initial_pose, dtype=np.float64).copy()
        mean[_YAW] = wrap_angle(mean[_YAW])
        means[i, :types] = mean
        covariances[i, :types] = np.asarray(spec.initial_covariance, dtype=np.float64)
    return ObjectFilterState(probabilities, means, covariances, np.zeros(count, dtype=np.int64),
                             np.full(count, -np.inf))


def kalman_update(mean: np.ndarray, covariance: np.ndarray, measurement: np.ndarray,
                  measurement_covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """One Kalman step for a direct measurement of (x, y, z, yaw), the yaw innovation wrapped.

    Returns:
        The new mean (yaw wrapped), the new covariance (Joseph form, symmetrised)
        and log N(innovation; 0, S), the measurement's log-likelihood.
    """
    innovation = np.asarray(measurement, dtype=np.float64) - mean
    innovation[_YAW] = wrap_angle(innovation[_YAW])
    innovation_covariance = covariance + measurement_covariance
    gain = np.linalg.solve(innovation_covariance, covariance).T  # P S^-1 (S and P symmetric)
    new_mean = mean + gain @ innovation
    new_mean[_YAW] = wrap_angle(new_mean[_YAW])
    identity_minus_gain = np.eye(4) - gain
    new_covariance = identity_minus_gain @ covariance @ identity_minus_gain.T + gain @ measurement_covariance @ gain.T
    new_covariance = 0.5 * (new_covariance + new_covariance.T)
    _, log_determinant = np.linalg.slogdet(innovation_covariance)
    mahalanobis = float(innovation @ np.linalg.solve(innovation_covariance, innovation))
    log_likelihood = -0.5 * (mahalanobis + log_determinant + 4.0 * math.log(2.0 * math.pi))
    return new_mean, new_covariance, log_likelihood


def integrate_detection(state: ObjectFilterState, object_index: int, num_types: int, detection: Detection) -> None:
    """Kalman step of every type's Gaussian and Bayes step on the types, in place."""
    i = object_index
    measurement = np.asarray(detection.pose, dtype=np.float64).reshape(4)
    covariance = np.asarray(detection.covariance, dtype=np.float64)
    # Validated symmetric to 1e-12; made exactly symmetric so the Kalman step keeps P symmetric.
    measurement_covariance = 0.5 * (covariance + covariance.T)
    likelihoods = np.asarray(detection.type_likelihoods, dtype=np.float64).reshape(-1)
    log_weights = np.full(num_types, -np.inf)
    with np.errstate(divide="ignore"):
        log_prior = np.log(state.type_probabilities[i, :num_types]) + np.log(likelihoods)
    for t in range(num_types):
        mean, covariance, log_likelihood = kalman_update(
            state.means[i, t], state.covariances[i, t], measurement, measurement_covariance
        )
        state.means[i, t] = mean
        state.covariances[i, t] = covariance
        log_weights[t] = log_prior[t] + log_likelihood
    peak = np.max(log_weights)
    if np.isfinite(peak):
        weights = np.exp(log_weights - peak)
        state.type_probabilities[i, :num_types] = weights / weights.sum()
    # else: the detection rules out every type the filter still believes in; it
    # carries no usable type evidence, so the type probabilities stay as they were.
    state.num_detections[i] += 1
    if detection.time is not None:
        state.last_detection_time[i] = max(state.last_detection_time[i], float(detection.time))


def predict(state: ObjectFilterState, process_noise_covariance: np.ndarray, dt: float) -> None:
    """Grow every pose covariance by ``process_noise_covariance * dt``, in place."""
    state.covariances += process_noise_covariance * dt


def belief_message(specs: tuple[ObjectSpec, ...], state: ObjectFilterState) -> ObjectBeliefMessage:
    """The ``object_belief`` value of a state (independent copies of the arrays)."""
    counts = [len(s.types) for s in specs]
    return ObjectBeliefMessage(
        specs=specs,
        type_probabilities=[state.type_probabilities[i, :c].copy() for i, c in enumerate(counts)],
        means=[state.means[i, :c].copy() for i, c in enumerate(counts)],
        covariances=[state.covariances[i, :c].copy() for i, c in enumerate(counts)],
        num_detections=state.num_detections.copy(),
    )


# -- the system ------------------------------------------------------------------------------------
class ObjectFilter(LeafSystem):
    """The object filter: type probabilities and a Gaussian pose per type, per object.

    .. pydrake_system::

        name: ObjectFilter
        input_ports:
        - detections
        output_ports:
        - object_belief

    ``detections`` is abstract: a list of :class:`~drake_belief.systems.messages.Detection`
    (an empty list, or an unconnected port, means nothing was seen). Every
    ``period`` seconds the filter grows each pose covariance by the process
    noise and integrates the detections on the port, in order. A detection
    with a ``time`` is integrated only when it is strictly newer than every
    timed detection of its object integrated before it (in earlier steps or
    earlier in this list); otherwise it is skipped, so a slower detector can
    hold its output over several filter steps. Detections without a time are
    always integrated.
    ``object_belief`` is a :class:`~drake_belief.systems.messages.ObjectBeliefMessage`.

    Args:
        objects: one ObjectSpec per object (names unique).
        period: update period in seconds.
        process_noise: standard deviations (x, y, z in m, yaw in rad) of the
            pose random walk per sqrt(second); the covariance grows by
            diag(process_noise**2) * period every step.

    Raises:
        ValueError: bad object descriptions, period or process noise.
        InvalidSensorDataError: (during an update) a detection of an unknown
            object, a covariance that is not positive definite, a non-finite
            pose, wrong type likelihoods, a time that is not a finite number,
            or fields that are not numbers; the message names the port, the
            detection and the value, and nothing of the step is integrated.
    """

    def __init__(
        self,
        objects: Sequence[ObjectSpec],
        period: float,
        *,
        process_noise: Sequence[float] = (1e-3, 1e-3, 1e-3, 1e-2),
    ):
        super().__init__()
        self._specs = validate_object_specs(objects)
        noise = np.asarray(process_noise, dtype=np.float64).reshape(-1)
        if noise.shape != (4,) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(f"process_noise must be 4 non-negative numbers, got {process_noise!r}")
        self._period = check_period("ObjectFilter", period)
        self._process_noise_covariance = np.diag(noise**2)
        self._index_of = {spec.name: i for i, spec in enumerate(self._specs)}
        self._num_types = [len(spec.types) for spec in self._specs]

        self._detections_port = self.DeclareAbstractInputPort("detections", AbstractValue.Make([]))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(initial_state(self._specs)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._Update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._Update)  # one step on demand (tests, scripts)
        self._belief_port = self.DeclareAbstractOutputPort(
            "object_belief",
            lambda: AbstractValue.Make(belief_message(self._specs, initial_state(self._specs))),
            self._CalcObjectBelief,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)},
        )

    @property
    def objects(self) -> tuple[ObjectSpec, ...]:
        return self._specs

    @property
    def period(self) -> float:
        return self._period

    def get_detections_input_port(self) -> InputPort:
        return self._detections_port

    def get_object_belief_output_port(self) -> OutputPort:
        return self._belief_port

    def get_filter_state(self, context: Context) -> ObjectFilterState:
        """The state in a context (do not modify it)."""
        return context.get_abstract_state(self._state_index).get_value()

    def set_filter_state(self, context: Context, state: ObjectFilterState) -> None:
        context.get_mutable_abstract_state(self._state_index).set_value(state.copy())

    def _read_detections(self, context: Context) -> list:
        value = read_input("ObjectFilter", self._detections_port, context, (list, tuple), "a list of Detection")
        return [] if value is None else list(value)

    def _Update(self, context: Context, state: State) -> None:
        detections = self._read_detections(context)
        object_indices = [validate_detection(d, k, self._specs, self._index_of) for k, d in enumerate(detections)]
        new_state = self.get_filter_state(context).copy()
        predict(new_state, self._process_noise_covariance, self._period)
        for detection, i in zip(detections, object_indices):
            # Against the newest detection integrated so far, this step's included.
            if detection.time is not None and float(detection.time) <= new_state.last_detection_time[i]:
                continue
            integrate_detection(new_state, i, self._num_types[i], detection)
        state.get_mutable_abstract_state(self._state_index).set_value(new_state)

    def _CalcObjectBelief(self, context: Context, output: AbstractValue) -> None:
        output.set_value(belief_message(self._specs, self.get_filter_state(context)))


__all__ = [
    "ObjectFilter",
    "ObjectFilterState",
    "belief_message",
    "initial_state",
    "integrate_detection",
    "kalman_update",
    "predict",
    "validate_detection",
    "validate_object_specs",
]
