"""The object filter: per object, type probabilities and a Gaussian pose per type.

Each object has a finite set of candidate types (shapes) and a pose
(x, y, z, yaw) of the frame a detector sees; roll and pitch are not modelled
(objects rest upright). For every type the filter keeps a Gaussian over that
pose; a detection (a measurement of some of the pose's components with its
covariance, and a likelihood of each type) is one Kalman step per type whose
measurement model H selects the components the detection observes
(``Detection.observed``: all four, or a subset such as a centroid detector's
x, y, z), with the yaw innovation wrapped into [-pi, pi), and a Bayes step on
the types (the object filter of the paper's Sec. V):

    P(t | z_1..k)  ∝  P(t | z_1..k-1) · P(z_k | t) · N(H z_k; H mu_t, S_t)

where S_t = H P_t H^T + R is the innovation covariance. A component a
detection does not observe keeps its mean and variance (but for its
correlation with observed ones, none with diagonal covariances). A type's
rotational symmetry about z (``ObjectType.symmetry``: k-fold, or continuous)
makes the filter wrap its yaw innovations modulo 2 pi / k, or not track its
yaw at all (detections' yaws are ignored for it; its yaw mean and variance
stay). Between steps every pose covariance grows by the process noise
(objects are static but may be nudged).

Two forms, as filterpy has them: :func:`predict` and :func:`update` act on
arrays (one Gaussian) and return new ones; :class:`ObjectFilterState` holds
every object's types and Gaussians and integrates whole detections. The
Kalman step itself lives in :mod:`drake_belief._kalman`.

Gating: a detection whose squared Mahalanobis distance to every type's
Gaussian (with S_t, over the components compared) exceeds the gate is
rejected (not integrated) and counted. ``gate`` is given for four components;
the default is the 0.999 quantile of the chi-square distribution with 4
degrees of freedom, so a detection that fits is rejected once in 1000, and a
detection comparing m components is held to the m-dof quantile of the same
tail probability (:func:`gate_log_tail`, :func:`detection_log_fit`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drake_belief._kalman import (
    YAW,
    check_dt,
    checked_array,
    checked_covariance,
    checked_step,
    chi_square_log_survival,
    kalman_step,
    log_density,
    mahalanobis,
    noise_covariance,
    padded_covariance,
    step_components,
    symmetry_period,
    tracked_components,
    wrap_period,
    wrapped_innovation,
)
from drake_belief._validation import is_real, validate_real_numbers
from drake_belief.errors import InvalidParameterError, InvalidSensorDataError, InvalidTypeError
from drake_belief.objects import (
    POSE_COMPONENTS,
    Detection,
    ObjectSpec,
    check_symmetry,
    is_positive_definite,
    observed_covariance,
    observed_mask,
    validate_object_specs,
)
from drake_belief.poses import wrap_angle

DEFAULT_GATE = 18.4668269529  # chi-square quantile 0.999, 4 degrees of freedom
_ALL_COMPONENTS = np.ones(4, dtype=bool)
_ALL_COMPONENTS.setflags(write=False)


# -- argument checks ---------------------------------------------------------------------------------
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
    mean_array = checked_array(mean, (4,), "mean")
    covariance_array = checked_covariance(covariance, "covariance")
    noise = noise_covariance(process_noise_covariance, "process_noise_covariance")
    return mean_array.copy(), covariance_array + noise * check_dt(dt)


def gate_log_tail(gate: float) -> float:
    """log P(chi-square_4 > gate): a detection comparing m components passes at the m-dof quantile of this tail.

    Raises:
        InvalidParameterError: a gate :func:`check_gate` refuses.
    """
    return chi_square_log_survival(check_gate(gate), 4)


def mahalanobis_squared(
    mean: np.ndarray,
    covariance: np.ndarray,
    measurement: np.ndarray,
    measurement_covariance: np.ndarray,
    *,
    observed: Sequence[str] | Sequence[bool] | None = None,
    symmetry: int | str = 1,
) -> float:
    """Squared Mahalanobis distance of a measurement, v^T S^-1 v with v the wrapped innovation, S = P + R.

    Over the observed components the type tracks (see :func:`update`); 0 when there are none.

    Raises:
        InvalidParameterError: as :func:`update`.
    """
    mean, covariance, measurement, noise, components, symmetry = checked_step(
        mean, covariance, measurement, measurement_covariance, observed, symmetry
    )
    period = symmetry_period(symmetry)
    return mahalanobis(*wrapped_innovation(mean, covariance, measurement, noise, components, period))


def update(
    mean: np.ndarray,
    covariance: np.ndarray,
    measurement: np.ndarray,
    measurement_covariance: np.ndarray,
    *,
    observed: Sequence[str] | Sequence[bool] | None = None,
    symmetry: int | str = 1,
) -> tuple[np.ndarray, np.ndarray, float]:
    """One Kalman step for a direct measurement of some of (x, y, z, yaw), the yaw innovation wrapped.

    The measurement model is z = H x + noise with H the rows of the identity of
    the components compared: those ``observed`` (names or a bool mask, default
    all four) that the type tracks (every one but the yaw of a ``symmetry ==
    "continuous"`` type). With v = z_H - H mu (its yaw wrapped into
    [-pi / k, pi / k) for a k-fold ``symmetry``), S = H P H^T + R and
    K = P H^T S^-1: mu' = mu + K v (yaw wrapped into [-pi, pi)),
    P' = (I - K H) P (I - K H)^T + K R K^T (Joseph form, symmetrised). A
    component not compared changes only through its correlation with the
    compared ones in P (not at all when P is block diagonal between them); a
    continuous type's yaw does not change at all (its row of K is zero).

    Args:
        mean, covariance: the prior Gaussian over (x, y, z, yaw).
        measurement: 4 numbers (x, y, z, yaw); only the observed ones are read
            (the others may be anything, NaN included).
        measurement_covariance: R of the observed components, m x m in pose
            order, or a 4x4 of which only the observed rows and columns are read.
        observed: which components the measurement has (default: all four).
        symmetry: the type's rotational symmetry about z (an int k >= 1 or "continuous").

    Returns:
        The new mean, the new covariance and log N(v; 0, S), the measurement's
        log-likelihood over the components compared (0 when there are none).

    Raises:
        InvalidParameterError: arrays of the wrong shape, not real numbers or not
            finite (where read), a covariance or measurement covariance that is not
            symmetric positive definite (singular or indefinite: no Cholesky
            factor), a bad ``observed`` or ``symmetry``.
    """
    mean, covariance, measurement, noise, components, symmetry = checked_step(
        mean, covariance, measurement, measurement_covariance, observed, symmetry
    )
    return kalman_step(mean, covariance, measurement, noise, components, symmetry)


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
        noise = noise_covariance(process_noise_covariance, "process_noise_covariance")
        self.covariances += noise * check_dt(dt)

    def integrate(
        self,
        object_index: int,
        num_types: int,
        detection: Detection,
        *,
        gate: float = DEFAULT_GATE,
        symmetries: Sequence[int | str] | None = None,
    ) -> bool:
        """Integrate one detection of object ``object_index``, in place; see :func:`integrate_detection`."""
        return integrate_detection(self, object_index, num_types, detection, gate=gate, symmetries=symmetries)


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


def _checked_detection(
    detection: object, num_types: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float | None, np.ndarray]:
    """A detection's pose (4,; 0 where not observed), symmetrised covariance padded to a 4x4 (zeros where not
    observed), type likelihoods (num_types,), time and observed mask (4,)."""
    if not isinstance(detection, Detection):
        raise InvalidTypeError(f"detection must be a Detection, got {type(detection).__name__}")
    where = f"detection of object {detection.object_name!r}"
    full = detection.observed == POSE_COMPONENTS  # the common case: no masks to apply
    mask = _ALL_COMPONENTS if full else observed_mask(detection.observed, f"{where}: observed")
    names = ", ".join(n for n, keep in zip(POSE_COMPONENTS, mask) if keep)
    pose = validate_real_numbers(detection.pose, f"{where}: pose", InvalidSensorDataError).reshape(-1)
    if pose.shape != (4,) or not np.all(np.isfinite(pose[mask])):
        raise InvalidSensorDataError(
            f"{where} has pose {detection.pose!r}; it must be 4 numbers x, y, z, yaw, finite where observed ({names})"
        )
    covariance = validate_real_numbers(detection.covariance, f"{where}: covariance", InvalidSensorDataError)
    block = covariance if full else observed_covariance(covariance, mask)
    count = int(mask.sum())
    if block is None or not is_positive_definite(block, count):
        raise InvalidSensorDataError(
            f"{where} has a covariance that is not a symmetric positive-definite {count}x{count} of its observed "
            f"components ({names}; or a 4x4 whose observed block is one): {covariance.tolist()!r}"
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
    symmetric = 0.5 * (block + block.T)
    if full:
        return pose, symmetric, likelihoods, time, mask
    return np.where(mask, pose, 0.0), padded_covariance(symmetric, mask), likelihoods, time, mask


def _checked_symmetries(symmetries: Sequence[int | str] | None, num_types: int) -> tuple[int | str, ...]:
    if symmetries is None:
        return (1,) * num_types
    if isinstance(symmetries, str) or not isinstance(symmetries, Sequence):
        raise InvalidParameterError(f"symmetries must be a sequence of one symmetry per type, got {symmetries!r}")
    if len(symmetries) != num_types:
        raise InvalidParameterError(f"symmetries must have {num_types} entries (one per type), got {symmetries!r}")
    return tuple(check_symmetry(s, f"symmetries[{t}]") for t, s in enumerate(symmetries))


def _checked_object(state: object, object_index: object, num_types: object, symmetries) -> tuple[int, int, tuple]:
    """The object index, type count and symmetries, checked, with the state's Gaussians of that object."""
    if not isinstance(state, ObjectFilterState):
        raise InvalidTypeError(f"state must be an ObjectFilterState, got {type(state).__name__}")
    i = _count(object_index, "object_index (an object of the filter state)", 0, state.num_objects - 1)
    count = _count(num_types, "num_types", 1, int(state.type_probabilities.shape[1]))
    checked_symmetries = _checked_symmetries(symmetries, count)
    prior = state.type_probabilities[i, :count]
    if not np.all(np.isfinite(prior)) or np.any(prior < 0) or not prior.max() > 0:
        raise InvalidParameterError(
            f"the type probabilities of object {i} in the filter state must be non-negative and finite, not all zero, "
            f"got {prior.tolist()}"
        )
    for t in range(count):
        if not np.all(np.isfinite(state.means[i, t])) or not is_positive_definite(state.covariances[i, t]):
            raise InvalidParameterError(
                f"the filter state's Gaussian of object {i}, type {t} must have a finite mean and a symmetric "
                f"positive-definite covariance, got mean {state.means[i, t].tolist()} and covariance "
                f"{state.covariances[i, t].tolist()}"
            )
    return i, count, checked_symmetries


def _innovations(state: ObjectFilterState, i: int, symmetries: tuple, measurement, noise, mask) -> list:
    """Per type: (components compared, (v, S), v^T S^-1 v) of the detection against the type's Gaussian."""
    result = []
    for t, symmetry in enumerate(symmetries):
        components = step_components(mask, symmetry)
        innovation = wrapped_innovation(
            state.means[i, t], state.covariances[i, t], measurement, noise, components, symmetry_period(symmetry)
        )
        result.append((components, innovation, mahalanobis(*innovation)))
    return result


def _log_fit(state: ObjectFilterState, i: int, innovations: list) -> float:
    """max over the types of non-zero probability of log P(chi-square_m > d_t), m the components compared."""
    best = -math.inf
    for t, (components, _, distance) in enumerate(innovations):
        if state.type_probabilities[i, t] > 0.0:
            best = max(best, chi_square_log_survival(distance, int(components.size)))
    return best


def detection_log_fit(
    state: ObjectFilterState,
    object_index: int,
    num_types: int,
    detection: Detection,
    *,
    symmetries: Sequence[int | str] | None = None,
) -> float:
    """How well a detection fits object ``object_index``'s belief: a log tail probability, 0 (best) to -inf.

    For each type of non-zero probability, d_t is the squared Mahalanobis
    distance of the detection over the m_t components compared (those it
    observes that the type tracks) and its fit is log P(chi-square with m_t
    degrees of freedom > d_t) (0 when nothing is compared); the detection's fit
    is the best over the types. :func:`integrate_detection` rejects a detection
    whose fit is below :func:`gate_log_tail` of its gate; among reports that
    compare the same components it orders them as their distances do.

    Raises:
        As :func:`integrate_detection` (but for the gate).
    """
    i, count, checked_symmetries = _checked_object(state, object_index, num_types, symmetries)
    measurement, noise, _, _, mask = _checked_detection(detection, count)
    return _log_fit(state, i, _innovations(state, i, checked_symmetries, measurement, noise, mask))


def integrate_detection(
    state: ObjectFilterState,
    object_index: int,
    num_types: int,
    detection: Detection,
    *,
    gate: float = DEFAULT_GATE,
    symmetries: Sequence[int | str] | None = None,
) -> bool:
    """Kalman step of every type's Gaussian and Bayes step on the types, in place.

    Each type's Kalman step (:func:`update`) compares the components the
    detection observes (``detection.observed``) that the type tracks (all but
    the yaw of a continuously symmetric type), its yaw innovation wrapped
    modulo 2 pi / k for a k-fold type (``symmetries[t]``, from
    :attr:`drake_belief.objects.ObjectType.symmetry`; default: no symmetry).
    The Bayes step on the types uses each type's likelihood over the
    components every type of the object compares (the yaw only when no type is
    continuously symmetric: a yaw a symmetric type cannot explain is no
    evidence against it), times ``detection.type_likelihoods``.

    Gating: ``gate`` is the squared Mahalanobis distance threshold of a
    detection compared on all four components; one compared on m components
    is held to the chi-square quantile of m degrees of freedom with the same
    tail probability (for the default, the 0.999 quantile: 18.47, 16.27,
    13.82, 10.83 for 4, 3, 2, 1 components). When the detection is outside
    the gate for every type of non-zero probability (:func:`detection_log_fit`
    below :func:`gate_log_tail`), nothing is integrated and ``num_rejected``
    counts it (the caller reports it: :class:`drake_belief.systems.ObjectFilter`
    logs the first rejection as a warning).

    Returns:
        True when the detection was integrated, False when the gate rejected it.

    Raises:
        InvalidTypeError: ``state`` is not an ObjectFilterState or ``detection`` not a Detection.
        InvalidParameterError: an object index or type count that is not an
            integer in range (a bool or a float included), a bad ``gate``, bad
            ``symmetries`` (not one :func:`~drake_belief.objects.check_symmetry`
            value per type), or a state whose Gaussians of this object are not
            finite with symmetric positive-definite covariances.
        InvalidSensorDataError: a detection whose ``observed`` is bad, whose
            pose is not 4 numbers finite where observed, whose covariance is not
            symmetric positive definite on the observed components, whose type
            likelihoods are not ``num_types`` non-negative finite numbers (not all
            zero), or whose time is not a finite number or None.

        Every check is made before anything is written: a rejected call leaves the state unchanged.
    """
    i, num_types, checked_symmetries = _checked_object(state, object_index, num_types, symmetries)
    gate = check_gate(gate)
    measurement, measurement_covariance, likelihoods, time, mask = _checked_detection(detection, num_types)
    prior = state.type_probabilities[i, :num_types]
    innovations = _innovations(state, i, checked_symmetries, measurement, measurement_covariance, mask)
    if _log_fit(state, i, innovations) < gate_log_tail(gate):
        assert state.num_rejected is not None  # set by __post_init__
        state.num_rejected[i] += 1
        return False
    common = mask.copy()
    for symmetry in checked_symmetries:
        common &= tracked_components(symmetry)
    common_components = np.flatnonzero(common)
    log_weights = np.full(num_types, -np.inf)
    with np.errstate(divide="ignore"):
        log_prior = np.log(prior) + np.log(likelihoods)
    new_means = np.empty((num_types, 4))
    new_covariances = np.empty((num_types, 4, 4))
    for t, symmetry in enumerate(checked_symmetries):
        mean, covariance = state.means[i, t], state.covariances[i, t]
        components, innovation, distance = innovations[t]
        new_means[t], new_covariances[t], log_likelihood = kalman_step(
            mean, covariance, measurement, measurement_covariance, components, symmetry, innovation, distance
        )
        if components.size != common_components.size:  # the type compares more than every type does
            common_innovation = wrapped_innovation(
                mean, covariance, measurement, measurement_covariance, common_components, symmetry_period(symmetry)
            )
            _, log_likelihood = log_density(*common_innovation)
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
    "chi_square_log_survival",
    "detection_log_fit",
    "gate_log_tail",
    "initial_state",
    "integrate_detection",
    "kalman_update",
    "mahalanobis_squared",
    "predict",
    "update",
    "wrap_period",
]
