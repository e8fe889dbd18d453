"""ObjectFilter: the core object filter (:mod:`drake_belief.object_filter`) as a Drake system.

The maths (Kalman step per type, Bayes step on the types, process noise,
gating) lives in the core; this system keeps the filter's state in the Context,
reads the detections port and publishes the belief.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import AbstractStateIndex, Context, InputPort, LeafSystem, OutputPort, State

from drake_belief._validation import real_array_or_none
from drake_belief.errors import InvalidParameterError, InvalidSensorDataError
from drake_belief.object_filter import (
    DEFAULT_GATE,
    ObjectFilterState,
    check_gate,
    detection_log_fit,
    initial_state,
)
from drake_belief.objects import ObjectSpec, validate_detection, validate_object_specs
from drake_belief.systems._checks import check_period, read_input
from drake_belief.systems.messages import ObjectBeliefMessage

_logger = logging.getLogger(__name__)


def belief_message(specs: tuple[ObjectSpec, ...], state: ObjectFilterState) -> ObjectBeliefMessage:
    """The ``object_belief`` value of a state (independent copies of the arrays)."""
    counts = [len(s.types) for s in specs]
    return ObjectBeliefMessage(
        specs=specs,
        type_probabilities=[state.type_probabilities[i, :c].copy() for i, c in enumerate(counts)],
        means=[state.means[i, :c].copy() for i, c in enumerate(counts)],
        covariances=[state.covariances[i, :c].copy() for i, c in enumerate(counts)],
        num_detections=state.num_detections.copy(),
        rejected_detections=None if state.num_rejected is None else state.num_rejected.copy(),
    )


class ObjectFilter(LeafSystem):
    """The object filter: type probabilities and a Gaussian pose per type, per object.

    .. pydrake_system::

        name: ObjectFilter
        input_ports:
        - detections (optional)
        output_ports:
        - object_belief

    ``detections`` is abstract: a list of :class:`~drake_belief.objects.Detection`
    (an empty list, or an unconnected port, means nothing was seen). Every
    ``period`` seconds the filter grows each pose covariance by the process
    noise and integrates the detections on the port, in order
    (:func:`drake_belief.object_filter.integrate_detection`): each type's
    Gaussian is updated on the components the detection observes
    (``Detection.observed``; a position-only detection leaves the yaw as it
    was) and its yaw tracked modulo 2 pi / k for a k-fold symmetric type, not
    at all for a continuously symmetric one (``ObjectType.symmetry``). Roll
    and pitch are not modelled: objects rest upright. A detection
    with a ``time`` is integrated only when it is strictly newer than every
    timed detection of its object integrated before it (in earlier steps or
    earlier in this list); otherwise it is skipped, so a slower detector can
    hold its output over several filter steps. Detections without a time are
    always integrated, unless the gate rejects them: a detection farther than
    ``gate`` (squared Mahalanobis distance; for a detection compared on fewer
    than four components, the chi-square quantile of as many degrees of
    freedom with the same tail probability) from every type's Gaussian is
    counted in the state's ``num_rejected`` and not integrated; the first
    rejection logs a warning. Several new timed reports of one object with the
    same time (a detector's clutter beside the true report: at most one of them
    is the object) are associated by nearest neighbour: only the one nearest
    the belief (the smallest squared Mahalanobis distance to a type's Gaussian
    of non-zero probability, as a chi-square tail probability when the reports
    observe different components; the first of equals) goes on to the gate, and the
    others are counted in ``num_rejected`` too.
    ``object_belief`` is a :class:`~drake_belief.systems.messages.ObjectBeliefMessage`;
    its ``rejected_detections`` is that count per object (a detector's clutter
    and wrong-object reports end there when they are outside the gate).

    Args:
        objects: one ObjectSpec per object (names unique).
        period: update period in seconds.
        process_noise: standard deviations (x, y, z in m, yaw in rad) of the
            pose random walk per sqrt(second); the covariance grows by
            diag(process_noise**2) * period every step.
        gate: squared Mahalanobis distance beyond which a detection of all
            four components is rejected (default: the chi-square 0.999
            quantile for 4 degrees of freedom, 18.47; with fewer components
            the quantile of the same tail: 16.27, 13.82, 10.83 for 3, 2, 1;
            ``math.inf`` turns gating off).

    Raises:
        InvalidParameterError: bad object descriptions, period, process noise or gate.
        InvalidSensorDataError: (during an update) a detection of an unknown
            object, a bad ``observed``, a covariance that is not positive
            definite on the observed components, a pose not finite where
            observed, wrong type likelihoods, a time that is not a finite number,
            or fields that are not numbers; the message names the port, the
            detection and the value, and nothing of the step is integrated.
    """

    def __init__(
        self,
        objects: Sequence[ObjectSpec],
        period: float,
        *,
        process_noise: Sequence[float] = (1e-3, 1e-3, 1e-3, 1e-2),
        gate: float = DEFAULT_GATE,
    ):
        super().__init__()
        self._specs = validate_object_specs(objects)
        noise = real_array_or_none(process_noise)  # bools, strings: not standard deviations
        if noise is None:
            raise InvalidParameterError(f"process_noise must be 4 non-negative numbers, got {process_noise!r}")
        noise = noise.astype(np.float64).reshape(-1)
        if noise.shape != (4,) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise InvalidParameterError(f"process_noise must be 4 non-negative numbers, got {process_noise!r}")
        self._period = check_period("ObjectFilter", period)
        self._gate = check_gate(gate)
        self._process_noise_covariance = np.diag(noise**2)
        self._index_of = {spec.name: i for i, spec in enumerate(self._specs)}
        self._num_types = [len(spec.types) for spec in self._specs]
        self._symmetries = [tuple(t.symmetry for t in spec.types) for spec in self._specs]
        self._warned_rejected = False  # logging only; not state

        self._detections_port = self.DeclareAbstractInputPort("detections", AbstractValue.Make([]))
        # An int, as pydrake's stubs of get_abstract_state take it (the ticket below takes an AbstractStateIndex).
        self._state_index = int(self.DeclareAbstractState(AbstractValue.Make(initial_state(self._specs))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._Update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._Update)  # one step on demand (tests, scripts)
        self._belief_port = self.DeclareAbstractOutputPort(
            "object_belief",
            lambda: AbstractValue.Make(belief_message(self._specs, initial_state(self._specs))),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._CalcObjectBelief,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={self.abstract_state_ticket(AbstractStateIndex(self._state_index))},
        )

    @property
    def objects(self) -> tuple[ObjectSpec, ...]:
        return self._specs

    @property
    def period(self) -> float:
        return self._period

    @property
    def gate(self) -> float:
        return self._gate

    def get_detections_input_port(self) -> InputPort:
        return self._detections_port

    def get_object_belief_output_port(self) -> OutputPort:
        return self._belief_port

    def get_filter_state(self, context: Context) -> ObjectFilterState:
        """The state in a context (do not modify it); ``num_rejected`` counts the gated detections."""
        return cast(ObjectFilterState, context.get_abstract_state(self._state_index).get_value())

    def set_filter_state(self, context: Context, state: ObjectFilterState) -> None:
        context.get_mutable_abstract_state(self._state_index).set_value(state.copy())

    def _Update(self, context: Context, state: State) -> None:
        value = read_input("ObjectFilter", self._detections_port, context, (list, tuple), "a list of Detection")
        detections = [] if value is None else list(value)
        object_indices = [
            validate_detection(d, self._specs, self._index_of, f"ObjectFilter input 'detections': detection {k}")
            for k, d in enumerate(detections)
        ]
        new_state = self.get_filter_state(context).copy()
        new_state.predict(self._process_noise_covariance, self._period)
        not_nearest = self._not_nearest(new_state, detections, object_indices)
        for k, (detection, i) in enumerate(zip(detections, object_indices)):
            if k in not_nearest:
                assert new_state.num_rejected is not None  # set by ObjectFilterState.__post_init__
                new_state.num_rejected[i] += 1
                continue
            # Against the newest detection integrated so far, this step's included.
            if detection.time is not None and float(detection.time) <= new_state.last_detection_time[i]:
                continue
            try:
                integrated = new_state.integrate(
                    i, self._num_types[i], detection, gate=self._gate, symmetries=self._symmetries[i]
                )
            except InvalidSensorDataError as error:  # what the core refuses beyond validate_detection (bools)
                raise InvalidSensorDataError(f"ObjectFilter input 'detections': detection {k}: {error}") from None
            if not integrated and not self._warned_rejected:
                self._warned_rejected = True
                _logger.warning(
                    "ObjectFilter: rejected a detection of object %r at pose %s: farther than the "
                    "gate (squared Mahalanobis distance %.3g) from every type's Gaussian; later "
                    "rejections are only counted in the filter state's num_rejected",
                    detection.object_name,
                    np.asarray(detection.pose).tolist(),
                    self._gate,
                )
        state.get_mutable_abstract_state(self._state_index).set_value(new_state)

    def _not_nearest(self, state: ObjectFilterState, detections: list, object_indices: list[int]) -> set[int]:
        """Positions in ``detections`` of the new timed reports that another report of the same object and time beats.

        A report is new when its time is after the object's newest integrated one;
        of each (object, time) group of new reports all but the one nearest the
        belief (squared Mahalanobis distance, minimised over the types of non-zero
        probability; the first of equals) are returned.
        """
        groups: dict[tuple[int, float], list[int]] = {}
        for k, (detection, i) in enumerate(zip(detections, object_indices)):
            if detection.time is not None and float(detection.time) > state.last_detection_time[i]:
                groups.setdefault((i, float(detection.time)), []).append(k)
        beaten: set[int] = set()
        for (i, _), members in groups.items():
            if len(members) < 2:
                continue
            fits = [
                detection_log_fit(state, i, self._num_types[i], detections[k], symmetries=self._symmetries[i])
                for k in members
            ]
            nearest = members[int(np.argmax(fits))]
            beaten.update(k for k in members if k != nearest)
        return beaten

    def _CalcObjectBelief(self, context: Context, output: AbstractValue) -> None:
        output.set_value(belief_message(self._specs, self.get_filter_state(context)))


__all__ = ["ObjectFilter", "ObjectFilterState", "belief_message", "validate_object_specs"]
