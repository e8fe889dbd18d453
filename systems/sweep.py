"""The disambiguating sweep: a hand pass, planned on the fused belief, that settles a question about an object.

:func:`plan_disambiguating_sweep` finds where an object's hypotheses disagree
(cells covered under some values of ``key`` and not others, weighted by the
posterior: :func:`disagreement_map`), proposes straight hand passes along and
across the object's own axis at heights taken from where that disagreement
is (:mod:`drake_belief.systems.sweep_candidates`), follows each with inverse
kinematics (:func:`hand_ik`, a piecewise-linear joint trajectory), ends it
before the robot would touch what the camera saw occupied, rejects those whose
collision probability with anything but that object exceeds a threshold (or
that touch the object where its hypotheses agree, or collide with the
environment), and ranks the rest by how much of the question they clear and
by expected information gain per second of motion (``docs/design.md``,
"Planning with the belief"). Each evaluated candidate costs its inverse
kinematics and its motion cells (see :mod:`drake_belief.systems.motion`);
only the ``max_evaluated`` most promising are evaluated. Belief obstacles for
Drake's planners are in :mod:`drake_belief.systems.planning`.
"""

from __future__ import annotations

import math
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
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.planning import (
    collision_probability,
    expected_information_gain,
)
from drake_belief.posterior import Posterior
from drake_belief.systems.hand import hand_rotation
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.motion_risk import check_ignore_objects, check_posterior_and_query
from drake_belief.systems.options import SweepOptions, check_options
from drake_belief.systems.planning import check_finite_number
from drake_belief.systems.sweep_candidates import (
    HandExtent,
    PassLine,
    class_coverage,
    cleared_share,
    disagreement_map,
    hand_extent,
    no_pass_reason,
    object_yaw,
    pass_heights,
    pass_lines,
    rank_passes,
)


@dataclass
class SweepCandidate:
    """One candidate pass and what was computed for it.

    Attributes:
        direction: ``"along"`` or ``"across"`` the object's axis.
        yaw: the pass's direction in the world (radians from x towards y).
        offset: the pass line's distance from the region's centre line, across the pass (m).
        height: the hand frame's height (m).
        waypoints: (K, 3) hand positions of the pass as planned (its end included).
        potential: the question's mass within the hand's box along the planned pass (orders the candidates).
        kept: how many waypoints the pass keeps (``kept_waypoints``; fewer than
            ``waypoints`` when truncated or when inverse kinematics failed
            part-way; 0 before evaluation).
        trajectory: the joint trajectory, or None when it was not built.
        length: the kept pass's length (m).
        duration: seconds of motion (without the initial hold).
        risk: collision probability with anything but the object (stuff
            counted as :func:`plan_disambiguating_sweep` says).
        unobserved_cells: touched cells never observed (what the pass explores).
        known_contact: collision probability within the cells that every value
            of ``key`` covers (touching the object where it certainly is).
        gain: expected information gain (bits) of the cells wholly inside the robot.
        gain_per_second: gain / duration.
        cleared: the share of the question's mass the pass clears when it
            meets nothing (:func:`cleared_share`).
        truncated: why the pass was shortened, or None.
        rejected: why it was rejected, or None.
        rejection: the kind of rejection: ``"ik"``, ``"short"``, ``"risk"``,
            ``"known contact"``, ``"environment"`` or ``"no gain"`` (None when kept).
        evaluated: inverse kinematics and motion cells were computed (only the
            ``max_evaluated`` most promising candidates are).
        screened: evaluated again with the fine query after the screen.
        configurations: the motion's sampled joint positions (None before evaluation).
        environment_checked: the collision checker was asked about them (it
            is asked lazily, in rank order, so only about the passes that could be chosen).
        kept_waypoints: (kept, 3) the hand positions the pass keeps: the
            planned ones up to the truncation, and where a segment would touch
            what blocks it, the farthest clear point of 1/4, 1/2 or 3/4 of it.
    """

    direction: str
    yaw: float
    offset: float
    height: float
    waypoints: np.ndarray
    potential: float = 0.0
    kept: int = 0
    trajectory: PiecewisePolynomial | None = None
    length: float = 0.0
    duration: float = float("nan")
    risk: float = float("nan")
    unobserved_cells: int = 0
    known_contact: float = float("nan")
    gain: float = 0.0
    gain_per_second: float = 0.0
    cleared: float = 0.0
    truncated: str | None = None
    rejected: str | None = None
    rejection: str | None = None
    evaluated: bool = False
    screened: bool = False
    configurations: np.ndarray | None = None
    environment_checked: bool = False
    kept_waypoints: np.ndarray | None = None

    @property
    def pass_waypoints(self) -> np.ndarray:
        """The waypoints the pass keeps (its end is the last; empty before evaluation)."""
        return self.kept_waypoints if self.kept_waypoints is not None else np.zeros((0, 3))


@dataclass
class SweepPlan:
    """The result of :func:`plan_disambiguating_sweep`.

    Attributes:
        trajectory: the chosen joint trajectory (None when no pass is worth taking).
        chosen: index of the chosen candidate in ``candidates`` (or None).
        candidates: every candidate with its figures (those not evaluated too).
        disagreement: the disagreement map it planned through.
        reason: why no pass was chosen (the rejections counted by kind, or
            that the values of ``key`` disagree nowhere); None when one was.
        object_yaw: the object's axis (radians) the passes were laid along and across.
        hand: the hand's extent about its frame (:class:`HandExtent`), None when nothing was planned.
    """

    trajectory: PiecewisePolynomial | None
    chosen: int | None
    candidates: list[SweepCandidate]
    disagreement: np.ndarray
    reason: str | None = None
    object_yaw: float = 0.0
    hand: HandExtent | None = None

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
    :class:`~drake_belief.systems.SweepOptions`; nothing is a particular
    robot's: ``hand_frame`` is the caller's and the heights derive from that
    hand's collision geometry.

    1. The disagreement map (:func:`disagreement_map`, the question's mass);
       its region is the cells at >= 1/4 of its maximum. The object's axis is
       the principal axis of its expected occupancy in the horizontal plane.
    2. Candidates (:func:`~drake_belief.systems.sweep_candidates.pass_lines`):
       for each of ``directions`` (along or across that axis; the hand,
       oriented ``R_PHand`` in the pass frame, turns with the pass),
       ``num_offsets`` lines across the region (widened by ``lateral_spread``),
       each over the region's extent along the pass (+ ``margin``), with
       waypoints at most ``waypoint_spacing`` apart, the pass's end included;
       at each height that puts the lowest cells the hand holds wholly inside
       (its collision geometry's depth below the frame, ``hand_depth``) at
       the ``height_quantiles`` of the height distribution of the question's
       mass. Of a line's two senses of travel, the one whose hand box (the
       hand's collision geometry's bounds) holds more of the question's mass
       before it meets what blocks it is taken: its ``potential``.
    3. The ``max_evaluated`` candidates of the highest potential (and above
       ``min_potential`` of the best one's) are evaluated: inverse
       kinematics (a half turn of the hand about the vertical is tried when
       the first pose fails; the first pass pose is checked against
       ``checker`` at once), and the
       motion cells (:class:`RobotCellQuery`) of the approach, of each pass
       segment in turn and of the retreat. With ``truncate``, the pass ends at
       the first waypoint whose next segment's touched cells (the whole
       robot's: the wrist too) meet a cell seen occupied (or one the object
       covers under every value of ``key``), at the farthest clear quarter of
       that segment (two halvings); it ends where inverse kinematics first
       fails too. A kept pass shorter than
       ``min_pass_length`` is rejected. The trajectory: hold ``start`` until
       ``start_time``, move above the first waypoint at ``approach_height``
       (``move_time``), lower, pass at ``hand_speed`` (taking at least
       ``min_pass_duration``), lift, and return to ``start``, piecewise linear
       in joint space between IK solutions.
    4. Figures per candidate, from its motion cells: ``risk``, collision
       probability of its touched cells (minus the robot's cells at
       ``start``) with anything except the object; ``known_contact``,
       collision probability within cells that every key value covers with
       probability >= 1/2; ``gain``,
       :func:`~drake_belief.expected_information_gain` of its inside cells
       (the evidence a contact-free pass gives), on ``posterior`` itself (the
       hypothesis set the execution is judged on: nothing is resampled);
       ``cleared`` (:func:`cleared_share`). In the first three, stuff counts
       only in cells observed with p_j >= ``stuff_threshold`` (and in
       unobserved cells with ``count_unobserved``), objects everywhere:
       under the independent-cell model, the hundreds of cells a pass crosses
       at OctoMap's clamped free value (0.12) or tens of unseen cells at the
       prior would make contact all but certain (0.88^300 is 2e-17), so every
       pass would be rejected and none could inform.
    5. Rejected: IK failure, a pass too short, ``risk`` or ``known_contact``
       above ``risk_threshold``, or no gain. Of the rest, those clearing at
       least ``min_cleared`` of the question's mass (or, when none does, those
       clearing the most) are ranked by gain per second, and the first whose
       sampled configurations stay off the environment (``checker``; asked in
       rank order, a pass that fails is rejected and the rest ranked again) is chosen.

    Args:
        posterior: the fused belief (on ``query.grid``).
        query: the robot's :class:`RobotCellQuery` (its plant is used for IK
            and its scene graph for the hand's geometry).
        start: the robot's current configuration.
        hand_frame: the name of the robot's hand frame in ``query``'s plant (the
            frame the pass moves; for example ``"panda_hand"`` for the Franka Panda).
        object, key: the object and the question (for example its type: ``key=lambda label: label[0]``).
        checker: optional collision checker of the environment (same plant
            positions) to reject passes that hit known geometry (robot
            self-contact is not counted).
        screen_query: optional coarser :class:`RobotCellQuery` (a larger
            ``max_step``: fewer samples, a looser touched threshold) to
            evaluate the candidates with first; the ``refine`` best are then
            evaluated with ``query`` and the best of those is chosen.
        options: the :class:`~drake_belief.systems.SweepOptions`; None: the defaults.

    Returns:
        A :class:`SweepPlan`; when no pass is worth taking, its ``best`` is
        None and its ``reason`` says why.

    Raises:
        InvalidParameterError: options that are not a SweepOptions (a dict
            included), a hand frame the plant does not have, a hand body
            without collision geometry or with a shape whose extent is not
            computed (a mesh: give the hand primitive shapes), a bad object
            index or start configuration, a failing key, a query (or screen
            query) on another grid than the posterior's.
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
    R_PHand = hand_rotation() if options.R_PHand is None else options.R_PHand
    frame = plant.GetFrameByName(hand_frame)
    disagreement = disagreement_map(posterior, index, key)
    class_probability, coverage = class_coverage(posterior, index, key)
    agreed = (coverage[class_probability > 0].min(axis=0) >= 0.5).reshape(grid.shape)
    candidates: list[SweepCandidate] = []
    peak = float(disagreement.max())
    if peak <= 0.0:
        return SweepPlan(
            None, None, candidates, disagreement, reason=f"the values of key disagree on no cell of object {index}"
        )
    region = disagreement >= 0.25 * peak
    extent = hand_extent(plant, query.scene_graph, frame, R_PHand)
    if options.hand_depth is not None:
        extent = HandExtent(tuple(options.hand_depth), extent.along, extent.across)  # type: ignore[arg-type]
    expected = (class_probability[:, None] * coverage).sum(axis=0)
    occupied = expected > 0
    yaw = object_yaw(grid.flat_cell_center(np.flatnonzero(occupied))[:, :2], expected[occupied])
    known = posterior.observed | posterior.swept
    # A pass ends before the robot touches what was seen occupied or where the object certainly is.
    blocking = (posterior.observed & (posterior.evidence_probabilities() >= options.stuff_threshold)) | agreed
    stuff = known & (posterior.evidence_probabilities() >= options.stuff_threshold)
    if options.count_unobserved:
        stuff |= ~known
    lines = pass_lines(
        grid,
        disagreement,
        region,
        blocking,
        axis_yaw=yaw,
        directions=options.directions,
        heights=pass_heights(grid, disagreement, extent, options.height_quantiles),
        extent=extent,
        num_offsets=options.num_offsets,
        lateral_spread=options.lateral_spread,
        margin=options.margin,
        spacing=options.waypoint_spacing,
    )
    candidates = [_candidate(line) for line in lines]
    sweep = _SweepContext(
        posterior=posterior,
        q_start=q_start,
        object_index=index,
        key=key,
        agreed=agreed,
        region=region,
        blocking=blocking,
        stuff=stuff,
        plant=plant,
        plant_context=plant.CreateDefaultContext(),
        hand_frame=frame,
        R_PHand=R_PHand,
        checker=checker,
        options=options,
        min_length=grid.resolution if options.min_pass_length is None else options.min_pass_length,
        query=query,
        own=query.cells_at(q_start)[0],
    )
    # A candidate whose hand box holds none of the question's mass (or starts in an obstacle) cannot gain;
    # one that holds a small share of what the best holds is not worth its inverse kinematics.
    bar = options.min_potential * max((c.potential for c in candidates), default=0.0)
    promising = [n for n in range(len(candidates)) if candidates[n].potential > max(bar, 0.0)]
    order = sorted(promising, key=lambda n: -candidates[n].potential)[: options.max_evaluated]
    for n in order:
        _evaluate_candidate(candidates[n], query if screen_query is None else screen_query, sweep)
    accepted = [n for n in order if candidates[n].rejected is None]
    if screen_query is None:
        ranked = _clear_ranked(accepted, candidates, sweep, 1)
    else:
        # The screen's touched cells are a superset (looser threshold) and its inside cells a subset
        # (fewer samples) of the fine query's: the best screened passes are evaluated again, finely.
        screened = _clear_ranked(accepted, candidates, sweep, options.refine)
        for n in screened:
            fine = _candidate(candidates[n])
            _evaluate_candidate(fine, query, sweep)
            fine.screened = True
            candidates[n] = fine
        ranked = _clear_ranked([n for n in screened if candidates[n].rejected is None], candidates, sweep, 1)
    if not ranked:
        return SweepPlan(None, None, candidates, disagreement, no_pass_reason(candidates), yaw, extent)
    chosen = ranked[0]
    return SweepPlan(candidates[chosen].trajectory, chosen, candidates, disagreement, None, yaw, extent)


def _candidate(line: PassLine | SweepCandidate) -> SweepCandidate:
    """A fresh (not evaluated) candidate of a pass line (or of another candidate's line)."""
    return SweepCandidate(line.direction, line.yaw, line.offset, line.height, line.waypoints, line.potential)


def _clear_ranked(indices: list[int], candidates: list[SweepCandidate], sweep: _SweepContext, count: int) -> list[int]:
    """The first ``count`` of :func:`rank_passes` whose sampled configurations stay off the environment.

    The collision checker is asked lazily, in rank order (it is the costliest
    check and only the chosen passes need it); a pass that fails it is
    rejected and the ranking is made again without it (its share cleared may
    have set the bar).
    """
    accepted = list(indices)
    while True:
        ranked = rank_passes(
            [candidates[n].cleared for n in accepted],
            [candidates[n].gain_per_second for n in accepted],
            sweep.options.min_cleared,
        )
        ranked = [accepted[r] for r in ranked]
        clear = []
        for n in ranked[:count]:
            candidate = candidates[n]
            if sweep.checker is not None and candidate.configurations is not None and not candidate.environment_checked:
                candidate.environment_checked = True
                if _hits_environment(sweep.checker, candidate.configurations):
                    candidate.rejection = "environment"
                    candidate.rejected = "a sampled configuration collides with the environment"
                    break
            clear.append(n)
        else:
            return clear
        accepted = [n for n in accepted if candidates[n].rejected is None]


@dataclass(frozen=True)
class _SweepContext:
    """What every candidate of one :func:`plan_disambiguating_sweep` call is evaluated against."""

    posterior: Posterior
    q_start: np.ndarray
    object_index: int
    key: Callable[[Hashable], Hashable] | None
    agreed: np.ndarray  # cells every key value covers with probability >= 1/2
    region: np.ndarray  # the question's region: the disagreement map at >= 1/4 of its maximum
    blocking: np.ndarray  # cells seen occupied or agreed: a pass ends before touching one
    stuff: np.ndarray  # cells where stuff counts in the risk
    plant: MultibodyPlant
    plant_context: Context
    hand_frame: Frame
    R_PHand: RotationMatrix
    checker: SceneGraphCollisionChecker | None
    options: SweepOptions
    min_length: float
    query: RobotCellQuery  # the fine query, whose cells at the start are ``own``
    own: np.ndarray  # the robot's touched cells at the start (never counted against a pass)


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
    candidate.evaluated = True
    options = sweep.options
    posterior, q_start, index, key = sweep.posterior, sweep.q_start, sweep.object_index, sweep.key
    approach_height, hand_speed = options.approach_height, options.hand_speed
    move_time, start_time, threshold = options.move_time, options.start_time, options.risk_threshold
    waypoints = candidate.waypoints

    def above(position: np.ndarray) -> np.ndarray:
        return np.array([position[0], position[1], approach_height])

    def ik(position: np.ndarray, guess: np.ndarray, R_WHand: RotationMatrix) -> np.ndarray | None:
        q = hand_ik(sweep.plant, sweep.plant_context, sweep.hand_frame, R_WHand, position, guess)
        return None if q is None else np.asarray(q, dtype=np.float64)

    def reject(kind: str, why: str) -> None:
        candidate.rejection, candidate.rejected = kind, why

    # The hand turned with the pass; a half turn about the vertical when the arm cannot reach that pose.
    R_WHand, q_above = None, None
    for turn in (0.0, math.pi):
        R_WHand = RotationMatrix.MakeZRotation(candidate.yaw + turn).multiply(sweep.R_PHand)
        q_above = ik(above(waypoints[0]), q_start, R_WHand)
        if q_above is not None:
            break
    if q_above is None or R_WHand is None:
        return reject("ik", f"no IK solution with the hand at {tuple(np.round(above(waypoints[0]), 3))}")
    q_first = ik(waypoints[0], q_above, R_WHand)
    if q_first is None:
        return reject("ik", f"no IK solution with the hand at {tuple(np.round(waypoints[0], 3))}")
    if sweep.checker is not None and _hits_environment(sweep.checker, q_first[None]):
        return reject("environment", "the pass's first configuration collides with the environment")
    own = sweep.own if query is sweep.query else query.cells_at(q_start)[0]
    pieces = [query.motion_cells(np.stack([q_start, q_above, q_first]))]
    knots, kept = [q_first], [waypoints[0]]
    for k in range(1, waypoints.shape[0]):
        q_next = ik(waypoints[k], knots[-1], R_WHand)
        if q_next is None:
            candidate.truncated = f"no IK solution with the hand at {tuple(np.round(waypoints[k], 3))}"
            break
        segment = query.motion_cells(np.stack([knots[-1], q_next]))
        if options.truncate and np.any(segment.touched & ~own & sweep.blocking):
            candidate.truncated = f"the robot would touch a cell seen occupied or of the object after waypoint {k - 1}"
            # The farthest of 1/4, 1/2, 3/4 of the segment that is clear (two halvings) ends the pass instead.
            low, high, best = 0.0, 1.0, None
            for _ in range(2):
                middle = 0.5 * (low + high)
                point = kept[-1] + middle * (waypoints[k] - kept[-1])
                q_point = ik(point, knots[-1], R_WHand)
                part = None if q_point is None else query.motion_cells(np.stack([knots[-1], q_point]))
                if q_point is not None and part is not None and not np.any(part.touched & ~own & sweep.blocking):
                    low, best = middle, (point, q_point, part)
                else:
                    high = middle
            if best is not None:
                kept.append(best[0])
                knots.append(best[1])
                pieces.append(best[2])
            break
        pieces.append(segment)
        knots.append(q_next)
        kept.append(waypoints[k])
    candidate.kept = len(kept)
    candidate.kept_waypoints = np.array(kept)
    kept = candidate.kept_waypoints
    candidate.length = float(np.linalg.norm(kept[-1] - kept[0]))
    if candidate.length < sweep.min_length - 1e-9:
        why = candidate.truncated or "the planned pass"
        return reject("short", f"a pass of {candidate.length:.3f} m ({why}) is shorter than {sweep.min_length:.3f} m")
    q_lift = ik(above(kept[-1]), knots[-1], R_WHand)
    if q_lift is None:
        return reject("ik", f"no IK solution with the hand at {tuple(np.round(above(kept[-1]), 3))}")
    pieces.append(query.motion_cells(np.stack([knots[-1], q_lift, q_start])))
    lower_time = max(0.25, (approach_height - kept[0, 2]) / (2 * hand_speed))
    pass_time = max(options.min_pass_duration, candidate.length / hand_speed)
    times = [0.0, start_time, start_time + move_time, start_time + move_time + lower_time]
    travelled = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(kept, axis=0), axis=1))]
    times += list(times[-1] + pass_time * travelled[1:] / max(travelled[-1], 1e-12))
    times += [times[-1] + lower_time, times[-1] + lower_time + move_time]
    configurations = [q_start, q_start, q_above, *knots, q_lift, q_start]
    if start_time <= 0.0:
        times, configurations = times[1:], configurations[1:]
    candidate.trajectory = PiecewisePolynomial.FirstOrderHold(times, np.column_stack(configurations))
    candidate.duration = float(times[-1] - max(start_time, 0.0))
    touched = np.logical_or.reduce([p.touched for p in pieces]) & ~own
    inside = np.logical_or.reduce([p.inside for p in pieces])
    known = posterior.observed | posterior.swept
    ignore = check_ignore_objects([index], len(posterior.objects))
    candidate.risk = collision_probability(posterior, touched, ignore_objects=ignore, stuff_cells=sweep.stuff)
    candidate.unobserved_cells = int(np.count_nonzero(touched & ~known))
    candidate.known_contact = collision_probability(posterior, touched & sweep.agreed, stuff_cells=sweep.stuff)
    candidate.gain = expected_information_gain(posterior, inside, object=index, key=key, stuff_cells=sweep.stuff)
    candidate.gain_per_second = candidate.gain / candidate.duration
    candidate.cleared = cleared_share(posterior, index, key, inside, sweep.region)
    candidate.configurations = np.concatenate([p.configurations for p in pieces])
    if candidate.risk > threshold:
        reject("risk", f"collision probability {candidate.risk:.3g} with anything but the object > {threshold}")
    elif candidate.known_contact > threshold:
        reject(
            "known contact",
            f"touches the object where its hypotheses agree (probability {candidate.known_contact:.3g})",
        )
    elif candidate.gain <= 0.0:
        reject("no gain", "no information gain")


__all__ = [
    "SweepCandidate",
    "SweepPlan",
    "hand_ik",
    "plan_disambiguating_sweep",
]
