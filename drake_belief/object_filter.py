"""The object filter: per object, type probabilities and a Gaussian pose per type.

Each object has a finite set of candidate types (shapes) and a pose
(x, y, z, yaw) of the frame a detector sees. For every type the filter keeps a
Gaussian over that pose; a detection (a measured pose with its covariance and a
likelihood of each type) is one Kalman step per type with the identity
measurement model, with the yaw innovation wrapped into [-pi, pi), and a Bayes
step on the types (the object filter of the paper's Sec. V):

    P(t | z_1..k)  ∝  P(t | z_1..k-1) · P(z_k | t) · N(z_k; mu_t, S_t)

where S_t = P_t + R is the innovation covariance. Between steps every pose
covariance grows by the process noise (objects are static but may be nudged).

Two forms, as filterpy has them: :func:`predict` and :func:`update` act on
arrays (one Gaussian) and return new ones; :class:`ObjectFilterState` holds
every object's types and Gaussians and integrates whole detections.

Gating: a detection whose squared Mahalanobis distance to every type's
Gaussian (with S_t) exceeds ``gate`` is rejected (not integrated) and counted.
The default is the 0.999 quantile of the chi-square distribution with 4
degrees of freedom, so a detection that fits is rejected once in 1000.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drake_belief.errors import InvalidParameterError
from drake_belief.objects import Detection, ObjectSpec, is_positive_definite
from drake_belief.poses import wrap_angle

YAW = 3  # index of the yaw in a pose (x, y, z, yaw)
DEFAULT_GATE = 18.4668269529  # chi-square quantile 0.999, 4 degrees of freedom


# -- procedural form -------------------------------------------------------------------------------
def _checked(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be numbers, got {value!r}") from None
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise InvalidParameterError(f"{name} must be a finite array of shape {shape}, got {value!r}")
    return array


def predict(
    mean: np.ndarray, covariance: np.ndarray, process_noise_covariance: np.ndarray, dt: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Prediction of a static object: the mean stays, the covariance grows by ``Q * dt``.

    Returns:
        ``(mean, covariance + process_noise_covariance * dt)`` (new arrays).
    """
    mean_array = _checked(mean, (4,), "mean")
    covariance_array = _checked(covariance, (4, 4), "covariance")
    noise = _checked(process_noise_covariance, (4, 4), "process_noise_covariance")
    if (
        isinstance(dt, bool)
        or not isinstance(dt, (int, float, np.floating, np.integer))
        or not math.isfinite(dt)
        or dt < 0
    ):
        raise InvalidParameterError(f"dt must be a non-negative finite number, got {dt!r}")
    return mean_array.copy(), covariance_array + noise * float(dt)


def _innovation(mean, covariance, measurement, measurement_covariance):
    innovation = np.asarray(measurement, dtype=np.float64) - mean
    innovation[YAW] = wrap_angle(innovation[YAW])
    return innovation, covariance + measurement_covariance


def mahalanobis_squared(
    mean: np.ndarray, covariance: np.ndarray, measurement: np.ndarray, measurement_covariance: np.ndarray
) -> float:
    """Squared Mahalanobis distance of a measurement, v^T S^-1 v with v the wrapped innovation, S = P + R."""
    innovation, innovation_covariance = _innovation(mean, covariance, measurement, measurement_covariance)
    return float(innovation @ np.linalg.solve(innovation_covariance, innovation))


def update(
    mean: np.ndarray, covariance: np.ndarray, measurement: np.ndarray, measurement_covariance: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """One Kalman step for a direct measurement of (x, y, z, yaw), the yaw innovation wrapped.

    With v = wrap(z - mu), S = P + R and K = P S^-1: mu' = mu + K v (yaw wrapped),
    P' = (I - K) P (I - K)^T + K R K^T (Joseph form, symmetrised).

    Returns:
        The new mean, the new covariance and log N(v; 0, S), the measurement's log-likelihood.

    Raises:
        InvalidParameterError: arrays of the wrong shape or not finite, or a
            measurement covariance that is not symmetric positive definite.
    """
    mean = _checked(mean, (4,), "mean")
    covariance = _checked(covariance, (4, 4), "covariance")
    measurement = _checked(measurement, (4,), "measurement")
    measurement_covariance = _checked(measurement_covariance, (4, 4), "measurement_covariance")
    if not is_positive_definite(measurement_covariance):
        raise InvalidParameterError(
            f"measurement_covariance must be symmetric positive definite, got {measurement_covariance.tolist()!r}"
        )
    return _update(mean, covariance, measurement, measurement_covariance)


def _update(mean, covariance, measurement, measurement_covariance):
    innovation, innovation_covariance = _innovation(mean, covariance, measurement, measurement_covariance)
    gain = np.linalg.solve(innovation_covariance, covariance).T  # P S^-1 (S and P symmetric)
    new_mean = mean + gain @ innovation
    new_mean[YAW] = wrap_angle(new_mean[YAW])
    identity_minus_gain = np.eye(4) - gain
    new_covariance = identity_minus_gain @ covariance @ identity_minus_gain.T + gain @ measurement_covariance @ gain.T
    new_covariance = 0.5 * (new_covariance + new_covariance.T)
    _, log_determinant = np.linalg.slogdet(innovation_covariance)
    mahalanobis = float(innovation @ np.linalg.solve(innovation_covariance, innovation))
    log_likelihood = -0.5 * (mahalanobis + log_determinant + 4.0 * math.log(2.0 * math.pi))
    return new_mean, new_covariance, log_likelihood


kalman_update = update  # the name of the update in earlier versions


# -- the state of every object ----------------------------------------------------------------------
@dataclass
class ObjectFilterState:
    """The filter's state, as fixed-size arrays (types padded to the largest type count).

    Attributes:
        type_probabilities: (O, T) P(type t); 0 for padding.
        means: (O, T, 4) pose means (x, y, z, yaw), yaw in [-pi, pi).
        covariances: (O, T, 4, 4) pose covariances.
        num_detections: (O,) detections integrated so far.
        last_detection_time: (O,) time of the newest integrated timed detection (-inf: none).
        num_rejected: (O,) detections rejected by the gate so far.
    """

    type_probabilities: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    num_detections: np.ndarray
    last_detection_time: np.ndarray
    num_rejected: np.ndarray | None = None

    def __post_init__(self):
        if self.num_rejected is None:
            self.num_rejected = np.zeros(np.shape(self.num_detections), dtype=np.int64)

    def copy(self) -> ObjectFilterState:
        return ObjectFilterState(
            *(
                np.array(a, copy=True)
                for a in (
                    self.type_probabilities,
                    self.means,
                    self.covariances,
                    self.num_detections,
                    self.last_detection_time,
                    self.num_rejected,
                )
            )
        )

    def predict(self, process_noise_covariance: np.ndarray, dt: float) -> None:
        """Grow every pose covariance by ``process_noise_covariance * dt``, in place."""
        self.covariances += process_noise_covariance * dt

    def integrate(self, object_index: int, num_types: int, detection: Detection, *, gate: float = DEFAULT_GATE) -> bool:
        """Integrate one validated detection of object ``object_index``, in place; see :func:`integrate_detection`."""
        return integrate_detection(self, object_index, num_types, detection, gate=gate)


def initial_state(specs: Sequence[ObjectSpec]) -> ObjectFilterState:
    """The state before any detection: the type priors and the initial Gaussians (specs validated)."""
    count = len(specs)
    width = max((len(s.types) for s in specs), default=1)
    probabilities = np.zeros((count, width))
    means = np.zeros((count, width, 4))
    covariances = np.tile(np.eye(4), (count, width, 1, 1))
    for i, spec in enumerate(specs):
        prior = np.asarray(spec.type_prior, dtype=np.float64)
        types = len(spec.types)
        probabilities[i, :types] = prior / prior.sum()
        mean = np.asarray(spec.initial_pose, dtype=np.float64).reshape(4).copy()
        mean[YAW] = wrap_angle(mean[YAW])
        means[i, :types] = mean
        covariances[i, :types] = np.asarray(spec.initial_covariance, dtype=np.float64)
    return ObjectFilterState(
        probabilities,
        means,
        covariances,
        np.zeros(count, dtype=np.int64),
        np.full(count, -np.inf),
        np.zeros(count, dtype=np.int64),
    )


def check_gate(gate: object) -> float:
    """``gate`` as a float: a positive number (``math.inf`` turns gating off).

    Raises:
        InvalidParameterError: names the value.
    """
    if (
        isinstance(gate, bool)
        or not isinstance(gate, (int, float, np.integer, np.floating))
        or math.isnan(gate)
        or gate <= 0
    ):
        raise InvalidParameterError(f"gate (a squared Mahalanobis distance) must be positive, got {gate!r}")
    return float(gate)


def integrate_detection(
    state: ObjectFilterState, object_index: int, num_types: int, detection: Detection, *, gate: float = DEFAULT_GATE
) -> bool:
    """Kalman step of every type's Gaussian and Bayes step on the types, in place.

    The detection must be valid (:func:`drake_belief.objects.validate_detection`).
    When its squared Mahalanobis distance exceeds ``gate`` for every type of
    non-zero probability, nothing is integrated and ``num_rejected`` counts it
    (the caller reports it: :class:`drake_belief.systems.ObjectFilter` logs
    the first rejection as a warning).

    Returns:
        True when the detection was integrated, False when the gate rejected it.
    """
    i = object_index
    measurement = np.asarray(detection.pose, dtype=np.float64).reshape(4)
    covariance = np.asarray(detection.covariance, dtype=np.float64)
    # Validated symmetric to 1e-12; made exactly symmetric so the Kalman step keeps P symmetric.
    measurement_covariance = 0.5 * (covariance + covariance.T)
    live = [t for t in range(num_types) if state.type_probabilities[i, t] > 0.0] or list(range(num_types))
    distances = [
        mahalanobis_squared(state.means[i, t], state.covariances[i, t], measurement, measurement_covariance)
        for t in live
    ]
    if min(distances) > gate:
        assert state.num_rejected is not None  # set by __post_init__
        state.num_rejected[i] += 1
        return False
    likelihoods = np.asarray(detection.type_likelihoods, dtype=np.float64).reshape(-1)
    log_weights = np.full(num_types, -np.inf)
    with np.errstate(divide="ignore"):
        log_prior = np.log(state.type_probabilities[i, :num_types]) + np.log(likelihoods)
    for t in range(num_types):
        mean, new_covariance, log_likelihood = _update(
            state.means[i, t], state.covariances[i, t], measurement, measurement_covariance
        )
        state.means[i, t] = mean
        state.covariances[i, t] = new_covariance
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
    return True


__all__ = [
    "DEFAULT_GATE",
    "ObjectFilterState",
    "check_gate",
    "initial_state",
    "integrate_detection",
    "kalman_update",
    "mahalanobis_squared",
    "predict",
    "update",
]
