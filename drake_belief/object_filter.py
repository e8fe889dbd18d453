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

from drake_belief._validation import is_real, validate_real_numbers
from drake_belief.errors import InvalidParameterError, InvalidSensorDataError, InvalidTypeError
from drake_belief.objects import Detection, ObjectSpec, is_positive_definite, validate_object_specs
from drake_belief.poses import wrap_angle

YAW = 3  # index of the yaw in a pose (x, y, z, yaw)
DEFAULT_GATE = 18.4668269529  # chi-square quantile 0.999, 4 degrees of freedom


# -- argument checks ---------------------------------------------------------------------------------
def _checked(value, shape: tuple[int, ...], name: str, error: type[Exception] = InvalidParameterError) -> np.ndarray:
    array = validate_real_numbers(value, name, error)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise error(f"{name} must be a finite array of shape {shape}, got {value!r}")
    return array


def _covariance(value, name: str, error: type[Exception] = InvalidParameterError) -> np.ndarray:
    """A finite symmetric positive-definite 4x4 (it has a Cholesky factor): singular and indefinite ones are refused."""
    matrix = _checked(value, (4, 4), name, error)
    if not is_positive_definite(matrix):
        raise error(f"{name} must be symmetric positive definite (a Cholesky factor), got {matrix.tolist()!r}")
    return matrix


def _noise_covariance(value, name: str) -> np.ndarray:
    """A finite symmetric positive semi-definite 4x4 (zero noise allowed; every eigenvalue >= -1e-12 of the largest)."""
    matrix = _checked(value, (4, 4), name)
    if not np.allclose(matrix, matrix.T, atol=1e-12):
        raise InvalidParameterError(f"{name} must be symmetric, got {matrix.tolist()!r}")
    eigenvalues = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
    if eigenvalues[0] < -1e-12 * max(float(np.abs(eigenvalues).max()), 1e-300):
        raise InvalidParameterError(
            f"{name} must be positive semi-definite (a covariance), got {matrix.tolist()!r} "
            f"with eigenvalue {float(eigenvalues[0])!r}"
        )
    return matrix


def _check_dt(dt: object) -> float:
    if not is_real(dt) or not math.isfinite(dt) or dt < 0:
        raise InvalidParameterError(f"dt must be a non-negative finite number, got {dt!r}")
    return float(dt)


def _count(value: object, name: str, low: int, high: int) -> int:
    """An int (not a bool or a float) in [low, high]."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise InvalidParameterError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def _normalised(values: np.ndarray) -> np.ndarray:
    """Non-negative finite weights, not all zero, normalised without overflow (divided by the largest first)."""
    scaled = values / float(values.max())
    return scaled / float(scaled.sum())


# -- procedural form -------------------------------------------------------------------------------
def predict(
    mean: np.ndarray, covariance: np.ndarray, process_noise_covariance: np.ndarray, dt: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Prediction of a static object: the mean stays, the covariance grows by ``Q * dt``.

    Returns:
        ``(mean, covariance + process_noise_covariance * dt)`` (new arrays).

    Raises:
        InvalidParameterError: a mean that is not 4 finite numbers, a covariance
            that is not symmetric positive definite, a process noise that is not
            symmetric positive semi-definite (zero is allowed), or a ``dt`` that is
            not a non-negative finite number.
    """
    mean_array = _checked(mean, (4,), "mean")
    covariance_array = _covariance(covariance, "covariance")
    noise = _noise_covariance(process_noise_covariance, "process_noise_covariance")
    return mean_array.copy(), covariance_array + noise * _check_dt(dt)


def _innovation(mean, covariance, measurement, measurement_covariance):
    innovation = np.asarray(measurement, dtype=np.float64) - mean
    innovation[YAW] = wrap_angle(innovation[YAW])
    return innovation, covariance + measurement_covariance


def _mahalanobis_squared(mean, covariance, measurement, measurement_covariance) -> float:
    innovation, innovation_covariance = _innovation(mean, covariance, measurement, measurement_covariance)
    return float(innovation @ np.linalg.solve(innovation_covariance, innovation))


def _checked_step(mean, covariance, measurement, measurement_covariance):
    return (
        _checked(mean, (4,), "mean"),
        _covariance(covariance, "covariance"),
        _checked(measurement, (4,), "measurement"),
        _covariance(measurement_covariance, "measurement_covariance"),
    )


def mahalanobis_squared(
    mean: np.ndarray, covariance: np.ndarray, measurement: np.ndarray, measurement_covariance: np.ndarray
) -> float:
    """Squared Mahalanobis distance of a measurement, v^T S^-1 v with v the wrapped innovation, S = P + R.

    Raises:
        InvalidParameterError: as :func:`update`.
    """
    return _mahalanobis_squared(*_checked_step(mean, covariance, measurement, measurement_covariance))


def update(
    mean: np.ndarray, covariance: np.ndarray, measurement: np.ndarray, measurement_covariance: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """One Kalman step for a direct measurement of (x, y, z, yaw), the yaw innovation wrapped.

    With v = wrap(z - mu), S = P + R and K = P S^-1: mu' = mu + K v (yaw wrapped),
    P' = (I - K) P (I - K)^T + K R K^T (Joseph form, symmetrised).

    Returns:
        The new mean, the new covariance and log N(v; 0, S), the measurement's log-likelihood.

    Raises:
        InvalidParameterError: arrays of the wrong shape, not real numbers or not
            finite, or a covariance or measurement covariance that is not
            symmetric positive definite (singular or indefinite: no Cholesky factor).
    """
    return _update(*_checked_step(mean, covariance, measurement, measurement_covariance))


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

    Raises:
        InvalidParameterError: arrays that are not numbers or whose shapes disagree (named).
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
        self.type_probabilities = validate_real_numbers(self.type_probabilities, "type_probabilities")
        self.means = validate_real_numbers(self.means, "means")
        self.covariances = validate_real_numbers(self.covariances, "covariances")
        self.last_detection_time = validate_real_numbers(self.last_detection_time, "last_detection_time")
        shape = self.type_probabilities.shape
        if len(shape) != 2 or shape[1] < 1:
            raise InvalidParameterError(f"type_probabilities must have shape (objects, types), got shape {shape}")
        count = shape[0]
        expected = {
            "means": (self.means, shape + (4,)),
            "covariances": (self.covariances, shape + (4, 4)),
            "num_detections": (self.num_detections, (count,)),
            "last_detection_time": (self.last_detection_time, (count,)),
            "num_rejected": (self.num_rejected, (count,)),
        }
        for name, (array, wanted) in expected.items():
            if np.shape(array) != wanted:
                raise InvalidParameterError(
                    f"{name} must have shape {wanted} (type_probabilities has shape {shape}), got {np.shape(array)}"
                )
        for name in ("num_detections", "num_rejected"):
            counts = np.asarray(getattr(self, name))
            if counts.dtype.kind not in "iu":
                raise InvalidParameterError(f"{name} must be integer counts, got dtype {counts.dtype}")
            setattr(self, name, counts)

    @property
    def num_objects(self) -> int:
        return int(self.type_probabilities.shape[0])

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
        """Grow every pose covariance by ``process_noise_covariance * dt``, in place.

        Raises:
            InvalidParameterError: a process noise that is not a symmetric positive
                semi-definite 4x4 or a ``dt`` that is not a non-negative finite
                number; the state is left unchanged.
        """
        noise = _noise_covariance(process_noise_covariance, "process_noise_covariance")
        self.covariances += noise * _check_dt(dt)

    def integrate(self, object_index: int, num_types: int, detection: Detection, *, gate: float = DEFAULT_GATE) -> bool:
        """Integrate one detection of object ``object_index``, in place; see :func:`integrate_detection`."""
        return integrate_detection(self, object_index, num_types, detection, gate=gate)


def initial_state(specs: Sequence[ObjectSpec]) -> ObjectFilterState:
    """The state before any detection: the type priors and the initial Gaussians.

    Raises:
        InvalidParameterError: bad object descriptions (:func:`drake_belief.objects.validate_object_specs`).
    """
    specs = validate_object_specs(specs)
    count = len(specs)
    width = max((len(s.types) for s in specs), default=1)
    probabilities = np.zeros((count, width))
    means = np.zeros((count, width, 4))
    covariances = np.tile(np.eye(4), (count, width, 1, 1))
    for i, spec in enumerate(specs):
        types = len(spec.types)
        probabilities[i, :types] = _normalised(np.asarray(spec.type_prior, dtype=np.float64).reshape(-1))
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
        InvalidParameterError: NaN, zero, negative, or not a number (a bool included); names the value.
    """
    if not is_real(gate) or math.isnan(gate) or gate <= 0:
        raise InvalidParameterError(f"gate (a squared Mahalanobis distance) must be positive, got {gate!r}")
    return float(gate)


def _checked_detection(detection: object, num_types: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float | None]:
    """A detection's pose (4,), symmetrised covariance (4, 4), type likelihoods (num_types,) and time."""
    if not isinstance(detection, Detection):
        raise InvalidTypeError(f"detection must be a Detection, got {type(detection).__name__}")
    where = f"detection of object {detection.object_name!r}"
    pose = validate_real_numbers(detection.pose, f"{where}: pose", InvalidSensorDataError).reshape(-1)
    if pose.shape != (4,) or not np.all(np.isfinite(pose)):
        raise InvalidSensorDataError(f"{where} has pose {detection.pose!r}; it must be 4 finite numbers x, y, z, yaw")
    covariance = validate_real_numbers(detection.covariance, f"{where}: covariance", InvalidSensorDataError)
    if not is_positive_definite(covariance):
        raise InvalidSensorDataError(
            f"{where} has a covariance that is not a symmetric positive-definite 4x4: {covariance.tolist()!r}"
        )
    likelihoods = validate_real_numbers(
        detection.type_likelihoods, f"{where}: type likelihoods", InvalidSensorDataError
    )
    likelihoods = likelihoods.reshape(-1)
    if likelihoods.shape != (num_types,) or not np.all(np.isfinite(likelihoods)) or np.any(likelihoods < 0):
        raise InvalidSensorDataError(
            f"{where} needs {num_types} non-negative finite type likelihoods, got {detection.type_likelihoods!r}"
        )
    if not likelihoods.max() > 0:
        raise InvalidSensorDataError(f"{where} has type likelihoods that are all zero: {likelihoods.tolist()}")
    time = detection.time
    if time is not None:
        if isinstance(time, np.ndarray) and time.ndim == 0:
            time = time[()]
        if not is_real(time) or not math.isfinite(time):
            raise InvalidSensorDataError(f"{where} has time {detection.time!r}; it must be a finite number or None")
        time = float(time)
    # Validated symmetric to 1e-12; made exactly symmetric so the Kalman step keeps P symmetric.
    return pose, 0.5 * (covariance + covariance.T), likelihoods, time


def integrate_detection(
    state: ObjectFilterState, object_index: int, num_types: int, detection: Detection, *, gate: float = DEFAULT_GATE
) -> bool:
    """Kalman step of every type's Gaussian and Bayes step on the types, in place.

    When the detection's squared Mahalanobis distance exceeds ``gate`` for every
    type of non-zero probability, nothing is integrated and ``num_rejected``
    counts it (the caller reports it: :class:`drake_belief.systems.ObjectFilter`
    logs the first rejection as a warning).

    Returns:
        True when the detection was integrated, False when the gate rejected it.

    Raises:
        InvalidTypeError: ``state`` is not an ObjectFilterState or ``detection`` not a Detection.
        InvalidParameterError: an object index or type count that is not an
            integer in range (a bool or a float included), a bad ``gate``, or a
            state whose Gaussians of this object are not finite with symmetric
            positive-definite covariances.
        InvalidSensorDataError: a detection whose pose is not 4 finite numbers,
            whose covariance is not symmetric positive definite, whose type
            likelihoods are not ``num_types`` non-negative finite numbers (not all
            zero), or whose time is not a finite number or None.

        Every check is made before anything is written: a rejected call leaves the state unchanged.
    """
    if not isinstance(state, ObjectFilterState):
        raise InvalidTypeError(f"state must be an ObjectFilterState, got {type(state).__name__}")
    i = _count(object_index, "object_index (an object of the filter state)", 0, state.num_objects - 1)
    num_types = _count(num_types, "num_types", 1, int(state.type_probabilities.shape[1]))
    gate = check_gate(gate)
    measurement, measurement_covariance, likelihoods, time = _checked_detection(detection, num_types)
    prior = state.type_probabilities[i, :num_types]
    if not np.all(np.isfinite(prior)) or np.any(prior < 0) or not prior.max() > 0:
        raise InvalidParameterError(
            f"the type probabilities of object {i} in the filter state must be non-negative and finite, not all zero, "
            f"got {prior.tolist()}"
        )
    for t in range(num_types):
        if not np.all(np.isfinite(state.means[i, t])) or not is_positive_definite(state.covariances[i, t]):
            raise InvalidParameterError(
                f"the filter state's Gaussian of object {i}, type {t} must have a finite mean and a symmetric "
                f"positive-definite covariance, got mean {state.means[i, t].tolist()} and covariance "
                f"{state.covariances[i, t].tolist()}"
            )
    live = [t for t in range(num_types) if prior[t] > 0.0]
    distances = [
        _mahalanobis_squared(state.means[i, t], state.covariances[i, t], measurement, measurement_covariance)
        for t in live
    ]
    if min(distances) > gate:
        assert state.num_rejected is not None  # set by __post_init__
        state.num_rejected[i] += 1
        return False
    log_weights = np.full(num_types, -np.inf)
    with np.errstate(divide="ignore"):
        log_prior = np.log(prior) + np.log(likelihoods)
    new_means = np.empty((num_types, 4))
    new_covariances = np.empty((num_types, 4, 4))
    for t in range(num_types):
        new_means[t], new_covariances[t], log_likelihood = _update(
            state.means[i, t], state.covariances[i, t], measurement, measurement_covariance
        )
        log_weights[t] = log_prior[t] + log_likelihood
    # Everything is computed: from here on nothing can fail, and the state is written.
    state.means[i, :num_types] = new_means
    state.covariances[i, :num_types] = new_covariances
    peak = np.max(log_weights)
    if np.isfinite(peak):
        weights = np.exp(log_weights - peak)
        state.type_probabilities[i, :num_types] = weights / weights.sum()
    # else: the detection rules out every type the filter still believes in; it
    # carries no usable type evidence, so the type probabilities stay as they were.
    state.num_detections[i] += 1
    if time is not None:
        state.last_detection_time[i] = max(state.last_detection_time[i], time)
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
