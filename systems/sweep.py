"""The disambiguating sweep: a hand pass, planned on the fused belief, that settles a question about an object.

:func:`plan_disambiguating_sweep` finds where an object's hypotheses disagree
(cells covered under some values of ``key`` and not others, weighted by the
posterior: :func:`disagreement_map`), proposes straight hand passes through
that region (inverse kinematics to waypoints along each pass,
:func:`hand_ik`, a piecewise-linear joint trajectory), rejects those whose
collision probability with anything but that object exceeds a threshold (or
that touch the object where its hypotheses agree, or collide with the
environment), and ranks the rest by expected information gain per second of
motion (``docs/design.md``, "Planning with the belief"). Each candidate costs
its motion cells (see :mod:`drake_belief.systems.motion`) and its inverse
kinematics: the arm-sweep example screens 15 passes with a coarse query and
refines 2. Belief obstacles for Drake's planners are in
:mod:`drake_belief.systems.planning`.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.planning import SceneGraphCollisionChecker
from pydrake.solvers import Solve
from pydrake.systems.framework import Context
from pydrake.trajectories import PiecewisePolynomial

from drake_belief._validation import check_object_index
from drake_belief.dense_fusion import DenseObjectPosterior
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.planning import (
    check_posterior,
    collision_probability,
    expected_information_gain,
    hypothesis_key_classes,
)
from drake_belief.posterior import Posterior
from drake_belief.systems.hand import hand_rotation
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.motion_risk import check_ignore_objects, check_posterior_and_query
from drake_belief.systems.options import SweepOptions, check_options
from drake_belief.systems.planning import check_finite_number


def class_coverage(
    posterior: Posterior, object: int, key: Callable[[Hashable], Hashable] | None
) -> tuple[np.ndarray, np.ndarray]:
    """(P(class) (Y,), coverage (Y, cells)): P(cell j in the footprint | class y, z, w) for object ``object``.

    Raises:
        InvalidParameterError: a bad object index, or a dense object (its hypotheses have no footprint list).
        InvalidTypeError: a posterior that is not a ``Posterior``.
    """
    check_posterior(posterior)
    index = check_object_index(len(posterior.objects), object)
    object_posterior = posterior.objects[index]
    if isinstance(object_posterior, DenseObjectPosterior):
        raise InvalidParameterError(f"class_coverage needs an explicit object; object {index} is dense")
    classes, count = hypothesis_key_classes(object_posterior.labels, key, f"object {index}")
    belief = object_posterior.belief
    cells = posterior.grid.num_cells
    probabilities = np.asarray(object_posterior.probabilities)
    class_probability = np.bincount(classes, weights=probabilities, minlength=count)
    entry_class = np.repeat(classes, belief.footprint_sizes)
    entry_weight = np.repeat(probabilities, belief.footprint_sizes)
    coverage = np.bincount(
        entry_class * cells + belief.footprint_indices, weights=entry_weight, minlength=count * cells
    ).reshape(count, cells)
    with np.errstate(invalid="ignore", divide="ignore"):
        coverage = np.where(class_probability[:, None] > 0, coverage / class_probability[:, None], 0.0)
    return class_probability, coverage


def disagreement_map(posterior: Posterior, object: int, key: Callable[[Hashable], Hashable] | None) -> np.ndarray:
    """Array of ``grid.shape``: d_j = sum_y P(y) |P(j covered | y) - P(j covered)|.

    Large where a cell is covered under some values of ``key`` and not others
    (weighted by the posterior); 0 where every value agrees.
    """
    class_probability, coverage = class_coverage(posterior, object, key)
    mean = (class_probability[:, None] * coverage).sum(axis=0)
    values = (class_probability[:, None] * np.abs(coverage - mean[None, :])).sum(axis=0)
    return values.reshape(posterior.grid.shape)


@dataclass
class SweepCandidate:
    """One candidate pass and what was computed for it.

    Attributes:
        axis: 0 (along x) or 1 (along y).
        offset: the pass's fixed horizontal coordinate across ``axis`` (m).
        height: the hand frame's height (m).
        waypoints: (K, 3) hand positions of the pass.
        trajectory: the joint trajectory, or None when IK failed.
        duration: seconds of motion (without the initial hold).
        risk: collision probability with anything but the object (stuff
            counted as :func:`plan_disambiguating_sweep` says).
        unobserved_cells: touched cells never observed (what the pass explores).
        known_contact: collision probability within the cells that every value
            of ``key`` covers (touching the object where it certainly is).
        gain: expected information gain (bits) of the cells wholly inside the robot.
        gain_per_second: gain / duration.
        rejected: why it was rejected, or None.
        screened: evaluated again with the fine query after the screen.
    """

    axis: int
    offset: float
    height: float
    waypoints: np.ndarray
    trajectory: PiecewisePolynomial | None = None
    duration: float = float("nan")
    risk: float = float("nan")
    unobserved_cells: int = 0
    known_contact: float = float("nan")
    gain: float = 0.0
    gain_per_second: float = 0.0
    rejected: str | None = None
    screened: bool = False


@dataclass
class SweepPlan:
    """The result of :func:`plan_disambiguating_sweep`.

    Attributes:
        trajectory: the chosen joint trajectory (None when every candidate was rejected).
        chosen: index of the chosen candidate in ``candidates`` (or None).
        candidates: every candidate with its figures.
        disagreement: the disagreement map it planned through.
    """

    trajectory: PiecewisePolynomial | None
    chosen: int | None
    candidates: list[SweepCandidate]
    disagreement: np.ndarray

    @property
    def best(self) -> SweepCandidate | None:
        return None if self.chosen is None else self.candidates[self.chosen]


def _finite_vector(value: object, size: int, name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        array = np.zeros(0)
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise InvalidParameterError(f"{name} must be {size} finite numbers, got {value!r}")
    return array


def hand_ik(plant, context, hand_frame, R_WHand, position, q_guess, tolerance=1e-3):
    """Joint positions with ``hand_frame`` at ``position`` (within ``tolerance``) and orientation ``R_WHand``
    (within 0.01 rad), nearest ``q_guess``; None when IK finds none.

    Raises:
        InvalidParameterError: a position that is not 3 finite numbers, a
            ``q_guess`` that is not the plant's number of finite positions, or a
            tolerance that is not a non-negative finite number (checked before
            Drake sees them: a NaN bound ends the process).
        InvalidTypeError: ``R_WHand`` not a ``RotationMatrix``.
    """
    target = _finite_vector(position, 3, "position")
    q_guess = _finite_vector(q_guess, plant.num_positions(), "q_guess")
    tolerance = check_finite_number(tolerance, "tolerance")
    if tolerance < 0.0:
        raise InvalidParameterError(f"tolerance must be non-negative, got {tolerance!r}")
    if not isinstance(R_WHand, RotationMatrix):
        raise InvalidTypeError(f"R_WHand must be a RotationMatrix, got {type(R_WHand).__name__}")
    ik = InverseKinematics(plant, context)
    # pydrake's stubs type vector and matrix arguments as ndarray[float64, ...], which no array matches.
    ik.AddPositionConstraint(hand_frame, np.zeros(3), plant.world_frame(), target - tolerance, target + tolerance)  # pyright: ignore[reportArgumentType]
    ik.AddOrientationConstraint(hand_frame, RotationMatrix(), plant.world_frame(), R_WHand, 0.01)
    program = ik.get_mutable_prog()
    program.AddQuadraticErrorCost(np.eye(plant.num_positions()), q_guess, ik.q())  # pyright: ignore[reportArgumentType, reportCallIssue]
    program.SetInitialGuess(ik.q(), q_guess)  # pyright: ignore[reportArgumentType, reportCallIssue]
    result = Solve(program)
    return result.GetSolution(ik.q()) if result.is_success() else None


def plan_disambiguating_sweep(
    posterior: Posterior,
    query: RobotCellQuery,
    start: Sequence[float],
    *,
    hand_frame: str,
    object: int = 0,
    key: Callable[[Hashable], Hashable] | None = None,
    checker: SceneGraphCollisionChecker | None = None,
    screen_query: RobotCellQuery | None = None,
    options: SweepOptions | None = None,
) -> SweepPlan:
    """Plans a hand pass that best tells the values of ``key`` of one object apart.

    The tuning knobs (named below as fields) are those of ``options``, a
    :class:`~drake_belief.systems.SweepOptions`.

    1. The disagreement map (:func:`disagreement_map`); its region is the cells
       at >= 1/4 of its maximum.
    2. Candidates: for each axis in ``axes``, ``num_offsets`` cross positions
       evenly from the region's lower to its upper bound across the axis,
       widened by ``lateral_spread`` on both sides (a hand is wide: the pass
       that reaches into the region may have its axis outside it), and for
       each hand height (the region's top plus ``hand_height_offsets``, for a
       hand pointing down whose inside reaches that far below its frame), a
       straight pass over the region's extent (+ ``margin``) with waypoints
       ``waypoint_spacing`` apart. The trajectory: hold ``start`` until
       ``start_time``, move above the first waypoint at ``approach_height``
       (``move_time``), lower, pass at ``hand_speed``, lift, and return to
       ``start``, piecewise linear in joint space between IK solutions.
    3. Figures per candidate, from its motion cells (:class:`RobotCellQuery`):
       ``risk``, collision probability of its touched cells (minus the robot's
       cells at ``start``) with anything except the object
       (``ignore_objects``); ``known_contact``, collision probability within
       cells that every key value covers with probability >= 1/2; ``gain``,
       :func:`~drake_belief.expected_information_gain` of its inside cells
       (the evidence a contact-free pass gives). In all three, stuff counts
       only in cells observed with p_j >= ``stuff_threshold`` (and in
       unobserved cells with ``count_unobserved``), objects everywhere
       (``stuff_cells``): under the independent-cell model, the hundreds of
       cells a pass crosses at OctoMap's clamped free value (0.12) or tens of
       unseen cells at the prior would make contact all but certain (0.88^300
       is 2e-17), so every pass would be rejected and none could inform.
    4. Rejected: IK failure, ``risk`` or ``known_contact`` above
       ``risk_threshold``, a sampled configuration in collision (with
       ``checker``), or no gain. The rest are ranked by gain per second.

    Args:
        posterior: the fused belief (on ``query.grid``).
        query: the robot's :class:`RobotCellQuery` (its plant is used for IK).
        start: the robot's current configuration.
        hand_frame: the name of the robot's hand frame in ``query``'s plant (the
            frame that ``R_WHand`` orients and the pass moves; for example
            ``"panda_hand"`` for the Franka Panda).
        object, key: the object and the question (for example its type: ``key=lambda label: label[0]``).
        checker: optional collision checker of the environment (same plant
            positions) to reject passes that hit known geometry (robot
            self-contact is not counted).
        screen_query: optional coarser :class:`RobotCellQuery` (a larger
            ``max_step``: fewer samples, a looser touched threshold) to
            evaluate every candidate with first; the ``refine`` best are then
            evaluated with ``query`` and the best of those is chosen.
        options: the :class:`~drake_belief.systems.SweepOptions` (hand
            orientation, candidate passes, timing, thresholds); None: the
            defaults.

    Returns:
        A :class:`SweepPlan`.

    Raises:
        InvalidParameterError: options that are not a SweepOptions (a dict
            included), a hand frame the plant does not have, a bad object index
            or start configuration, a failing key, a query (or screen query) on
            another grid than the posterior's.
        InvalidTypeError: a posterior, query, screen query or checker of the wrong type.
    """
    options = check_options(options, SweepOptions, "plan_disambiguating_sweep options")
    check_posterior_and_query(posterior, query)
    if screen_query is not None:
        check_posterior_and_query(posterior, screen_query)
    if checker is not None and not isinstance(checker, SceneGraphCollisionChecker):
        raise InvalidTypeError(f"checker must be None or a SceneGraphCollisionChecker, got {type(checker).__name__}")
    index = check_object_index(len(posterior.objects), object)
    plant = query.plant
    if not isinstance(hand_frame, str) or not hand_frame or not plant.HasFrameNamed(hand_frame):
        raise InvalidParameterError(f"hand_frame must name a frame of the query's plant, got {hand_frame!r}")
    q_start = query.check_configuration(start, "start")
    grid = query.grid
    R_WHand = options.R_WHand
    if R_WHand is None:
        R_WHand = hand_rotation()
    disagreement = disagreement_map(posterior, index, key)
    class_probability, coverage = class_coverage(posterior, index, key)
    agreed = (coverage[class_probability > 0].min(axis=0) >= 0.5).reshape(grid.shape)
    candidates: list[SweepCandidate] = []
    peak = float(disagreement.max())
    if peak <= 0.0:
        return SweepPlan(None, None, candidates, disagreement)
    region = disagreement >= 0.25 * peak
    ijk = np.argwhere(region)
    centres = grid.cell_center(ijk)
    half = 0.5 * grid.resolution
    lower, upper = centres.min(axis=0) - half, centres.max(axis=0) + half
    plant_context = plant.CreateDefaultContext()
    sweep = _SweepContext(
        posterior=posterior,
        q_start=q_start,
        object_index=index,
        key=key,
        agreed=agreed,
        plant=plant,
        plant_context=plant_context,
        hand_frame=plant.GetFrameByName(hand_frame),
        R_WHand=R_WHand,
        checker=checker,
        options=options,
    )
    for axis in options.axes:
        across = 1 - axis
        for offset in np.linspace(
            lower[across] - options.lateral_spread, upper[across] + options.lateral_spread, options.num_offsets
        ):
            offset = float(offset)
            for dz in options.hand_height_offsets:
                height = float(upper[2] + dz)
                along = np.arange(
                    lower[axis] - options.margin, upper[axis] + options.margin + 1e-9, options.waypoint_spacing
                )
                waypoints = np.zeros((along.shape[0], 3))
                waypoints[:, axis] = along
                waypoints[:, across] = offset
                waypoints[:, 2] = height
                candidate = SweepCandidate(axis, offset, height, waypoints)
                candidates.append(candidate)
                _evaluate_candidate(candidate, query if screen_query is None else screen_query, sweep)
    ranked = sorted(
        (n for n, c in enumerate(candidates) if c.rejected is None), key=lambda n: -candidates[n].gain_per_second
    )
    if screen_query is not None:
        # The screen's touched cells are a superset (looser threshold) and its inside cells a subset
        # (fewer samples) of the fine query's: the best screened passes are evaluated again, finely.
        refine = options.refine
        for n in ranked[:refine]:
            old = candidates[n]
            fine = SweepCandidate(old.axis, old.offset, old.height, old.waypoints)
            _evaluate_candidate(fine, query, sweep)
            fine.screened = True
            candidates[n] = fine
        ranked = sorted(
            (n for n in ranked[:refine] if candidates[n].rejected is None), key=lambda n: -candidates[n].gain_per_second
        )
    if not ranked:
        return SweepPlan(None, None, candidates, disagreement)
    chosen = ranked[0]
    return SweepPlan(candidates[chosen].trajectory, chosen, candidates, disagreement)


@dataclass(frozen=True)
class _SweepContext:
    """What every candidate of one :func:`plan_disambiguating_sweep` call is evaluated against."""

    posterior: Posterior
    q_start: np.ndarray
    object_index: int
    key: Callable[[Hashable], Hashable] | None
    agreed: np.ndarray  # cells every key value covers with probability >= 1/2
    plant: MultibodyPlant
    plant_context: Context
    hand_frame: Frame
    R_WHand: RotationMatrix
    checker: SceneGraphCollisionChecker | None
    options: SweepOptions


def _hits_environment(checker: SceneGraphCollisionChecker, configurations: np.ndarray) -> bool:
    """Does some configuration put a robot body into non-robot geometry (self-contact is not asked)."""
    for q in configurations:
        clearance = checker.CalcRobotClearance(q, 0.01)
        distances = clearance.distances()
        if distances.size == 0 or distances.min() >= 0.0:
            continue
        for distance, other in zip(distances, clearance.other_indices()):
            if distance < 0.0 and not checker.IsPartOfRobot(checker.get_body(other)):
                return True
    return False


def _evaluate_candidate(candidate: SweepCandidate, query: RobotCellQuery, sweep: _SweepContext) -> None:
    """Fills in ``candidate``'s trajectory and figures from ``query``'s motion cells, or why it is rejected."""
    options = sweep.options
    posterior, q_start, index, key = sweep.posterior, sweep.q_start, sweep.object_index, sweep.key
    approach_height, hand_speed = options.approach_height, options.hand_speed
    move_time, start_time, threshold = options.move_time, options.start_time, options.risk_threshold
    waypoints = candidate.waypoints
    above_first = waypoints[0].copy()
    above_first[2] = approach_height
    above_last = waypoints[-1].copy()
    above_last[2] = approach_height
    knots, q = [], q_start
    for position in [above_first, *waypoints, above_last]:
        q = hand_ik(sweep.plant, sweep.plant_context, sweep.hand_frame, sweep.R_WHand, position, q)
        if q is None:
            candidate.rejected = f"no IK solution with the hand at {tuple(np.round(position, 3))}"
            return
        knots.append(q)
    lower_time = max(0.25, (approach_height - waypoints[0, 2]) / (2 * hand_speed))
    pass_time = max(0.25, np.linalg.norm(waypoints[-1] - waypoints[0]) / hand_speed)
    times = [0.0, start_time, start_time + move_time, start_time + move_time + lower_time]
    times += list(times[-1] + pass_time * np.linspace(0, 1, len(waypoints))[1:])
    times += [times[-1] + lower_time, times[-1] + lower_time + move_time]
    configurations = [q_start, q_start, *knots, q_start]
    if start_time <= 0.0:
        times, configurations = times[1:], configurations[1:]
    trajectory = PiecewisePolynomial.FirstOrderHold(times, np.column_stack(configurations))
    candidate.trajectory = trajectory
    candidate.duration = float(times[-1] - max(start_time, 0.0))
    cells = query.motion_cells(trajectory)
    own, _ = query.cells_at(q_start)
    touched = cells.touched & ~own
    known = posterior.observed | posterior.swept
    stuff = known & (posterior.evidence_probabilities() >= options.stuff_threshold)
    if options.count_unobserved:
        stuff |= ~known
    ignore = check_ignore_objects([index], len(posterior.objects))
    candidate.risk = collision_probability(posterior, touched, ignore_objects=ignore, stuff_cells=stuff)
    candidate.unobserved_cells = int(np.count_nonzero(touched & ~known))
    candidate.known_contact = collision_probability(posterior, touched & sweep.agreed, stuff_cells=stuff)
    candidate.gain = expected_information_gain(posterior, cells.inside, object=index, key=key, stuff_cells=stuff)
    candidate.gain_per_second = candidate.gain / candidate.duration
    if candidate.risk > threshold:
        candidate.rejected = f"collision probability {candidate.risk:.3g} with anything but the object > {threshold}"
    elif candidate.known_contact > threshold:
        candidate.rejected = (
            f"touches the object where its hypotheses agree (probability {candidate.known_contact:.3g})"
        )
    elif sweep.checker is not None and _hits_environment(sweep.checker, cells.configurations):
        candidate.rejected = "a sampled configuration collides with the environment"
    elif candidate.gain <= 0.0:
        candidate.rejected = "no information gain"


__all__ = [
    "SweepCandidate",
    "SweepPlan",
    "class_coverage",
    "disagreement_map",
    "hand_ik",
    "plan_disambiguating_sweep",
]
