"""Belief-side pieces of the toy-train scenario: the planned sweep and the question's key.

Everything here reads the belief and never the true scene. The belief is the
core :class:`~drake_belief.posterior.Posterior` that the stack's BeliefFusion
holds (``stack.fusion.EvalFusion(context).posterior``); the planning queries
are the library's (:func:`drake_belief.expected_information_gain`,
:func:`drake_belief.systems.sweep.plan_disambiguating_sweep`).

- :func:`type_key` is the question: the type of a fused hypothesis (one car
  or two);
- :func:`plan_sweep` wraps the library's planned sweep for the demo's driver:
  the Panda's positions as a trajectory in absolute time, starting at
  ``start_time`` from home, the cells the hand is predicted to sweep, and the
  figures the planner computed;
- :func:`scripted_sweep` is its documented fallback, used only where the
  planner rejects every pass (two of the first six seeds, see
  :func:`plan_sweep`): a pass placed from the belief by hand-set rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.trajectories import PiecewisePolynomial

from drake_belief.errors import InvalidParameterError, NoSolutionError
from drake_belief.posterior import Posterior
from drake_belief.systems.actions import key_coverage
from drake_belief.systems.hand import capsule_swept_cells, hand_rotation
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.options import SweepOptions
from drake_belief.systems.planning import BeliefPlanningModel
from drake_belief.systems.robot_motion import align_knots
from drake_belief.systems.scenes.panda import (
    PANDA_HAND_CAPSULE_OFFSET,
    PANDA_HAND_FRAME,
    PANDA_HAND_HALF_LENGTH,
    PANDA_HAND_HALF_SEGMENT,
    PANDA_HAND_RADIUS,
)
from drake_belief.systems.scenes.table_top import PANDA_HOME_POSITIONS, BuildPandaTablePlanningModel
from drake_belief.systems.sweep import SweepPlan as LibrarySweepPlan
from drake_belief.systems.sweep import hand_ik, plan_disambiguating_sweep

# The sweep's hand: pointing down, its long (finger-to-finger) y axis along the
# world's y (along the train, to within the pose's +-20 degrees), passing along x
# from the robot's side towards the board. A pass whose hand end stays off the
# engine (where both types agree, which the planner rejects) reaches into the
# second car's place. With the long axis along the pass instead, the hand's far
# end reached the board at the end of every pass; turned with the train's yaw,
# its end swung into the board's cells on trains yawed towards the board
# (seed 3, -12 degrees: every pass at risk 1).
R_WHAND = hand_rotation()
# The hand frame's height above the disagreement region's top (m). The cells
# wholly inside the hand lie 0 to 6 cm below its frame: the frame at most
# 5 cm above the second car's top cells keeps some of them inside the hand
# (6 cm above, no cell of the car is, and the pass tells nothing); 3 cm above,
# the fingers reach the table on some passes. Where both 4 and 5 cm were tried
# (seeds 0, 1, 2, 4, 5), the planner chose 5 cm each time, so only 5 cm is
# tried: every candidate costs seconds of motion-cell queries.
#
# Every candidate is evaluated with the fine query (half-cell steps): the
# library's coarse screen (``screen_query``) counts a looser set of touched
# cells, in which the engine's seen face or the board lies next to every
# pass here, so it rejected all of them (seed 0: 15 of 15 at risk >= 0.999,
# while the fine query accepted 2).
HAND_HEIGHT_OFFSETS = (0.05,)
# How far each pass's waypoints run past the disagreement region's ends (m):
# negative, they stop 1 cm short of them. The hand is 10 cm wide, so it still
# covers the region's ends; the library's default (6 cm) put the hand into the
# board's cells whenever the train stands nearer the board (seeds 2 and 3:
# every pass at risk 1; 2 cm was still too far at seed 3).
PASS_MARGIN = -0.01


def type_key(label) -> int:
    """The type of a BeliefFusion hypothesis label (type, sample): 0 one car, 1 two cars."""
    return int(label[0])


def type_coverage(posterior: Posterior, num_types: int = 2) -> np.ndarray:
    """(num_types, num_cells): P(cell covered | type t) of the train (the library's :func:`key_coverage`)."""
    return key_coverage(posterior, 0, type_key, list(range(num_types)))


def planning_model() -> BeliefPlanningModel:
    """The planning plant: the Panda and the table (the rest is the belief's), with its collision checker."""
    return BuildPandaTablePlanningModel()


@dataclass
class TrainSweep:
    """The planned sweep, as the demo's driver needs it.

    Attributes:
        trajectory: the Panda's 9 positions over absolute time, from home at
            ``start_time`` back to home.
        swept_cells: flat indices of the cells wholly inside the robot along it
            (the evidence a contact-free sweep gives).
        figures: what the planner computed for the chosen pass (for the report):
            its axis, offset, height, duration (s), risk, gain (bits), gain per
            second, and how many candidates were tried and rejected.
        plan: the library's :class:`~drake_belief.systems.sweep.SweepPlan`
            with every candidate's figures.
    """

    trajectory: PiecewisePolynomial
    swept_cells: np.ndarray
    figures: dict = field(default_factory=dict)
    plan: LibrarySweepPlan | None = None


def plan_sweep(
    posterior: Posterior,
    *,
    start_time: float,
    model: BeliefPlanningModel | None = None,
    R_WHand: RotationMatrix | None = None,
    hand_height_offsets=HAND_HEIGHT_OFFSETS,
    num_offsets: int = 5,
    fallback: bool = True,
    period: float | None = None,
) -> TrainSweep:
    """The sweep that best tells one car from two, planned on the fused belief (the library's planner).

    Calls :func:`~drake_belief.systems.sweep.plan_disambiguating_sweep` with
    the question :func:`type_key`, passes along x (from the robot's side towards
    the board, through the board's shadow), the hand pointing down with its long
    axis along the pass, the Panda starting from and returning to home. Stuff
    counts where the grid saw it occupied (the planner's ``stuff_cells``), so
    the board and the engine's seen face make a pass risky, the cells seen free
    do not.

    Args:
        posterior: the fused posterior (``BeliefFusion.EvalFusion(context).posterior``).
        start_time: when the motion starts (absolute simulation time).
        model: the planning model (default: :func:`planning_model`, built anew).
        R_WHand: the hand's orientation during the pass (default: ``R_WHAND``).
        hand_height_offsets: hand frame heights above the disagreement region's top.
        num_offsets: cross positions of the passes.
        fallback: when the planner rejects every pass, use :func:`scripted_sweep`
            (its figures say ``"planner": "scripted"`` and why) instead of raising.
        period: the occupancy filter's period: the planned trajectory's knots
            are moved to its multiples (:func:`~drake_belief.systems.robot_motion.align_knots`,
            each segment a whole number of periods, none faster), so that the
            filter, which takes the motion between its updates as linear in
            joint space, records the cells the plan predicts; None: the
            planner's timing.

    Returns:
        A :class:`TrainSweep`.

    Which seeds need the fallback (measured; see ``tests/test_train_demo.py``):
    the planner finds a pass at seeds 0, 1, 2, 4 and 5 and rejects every pass at
    seeds 3 and 6 (trains yawed 12 and 20 degrees towards the board: the passes
    that reach the second car's place also touch the engine's seen face or the
    board's cells).

    Raises:
        InvalidParameterError: without ``fallback``, every candidate pass was
            rejected (the message gives each one's reason); with it, the types
            disagree nowhere.
    """
    model = planning_model() if model is None else model
    grid = posterior.grid
    R_WHand = R_WHAND if R_WHand is None else R_WHand
    query = RobotCellQuery(model.diagram, model.robot_model_instances, grid)
    plan = plan_disambiguating_sweep(
        posterior,
        query,
        PANDA_HOME_POSITIONS.tolist(),
        hand_frame=PANDA_HAND_FRAME,
        object=0,
        key=type_key,
        checker=model.checker,
        options=SweepOptions(
            R_WHand=R_WHand,
            start_time=start_time,
            axes=(0,),
            num_offsets=num_offsets,
            hand_height_offsets=tuple(hand_height_offsets),
            margin=PASS_MARGIN,
        ),
    )
    if plan.best is None:
        reasons = sorted({c.rejected for c in plan.candidates if c.rejected})
        why = (
            f"{len(plan.candidates)} planned passes, all rejected "
            f"({'; '.join(reasons) or 'the types disagree on no cell'})"
        )
        if not fallback:
            raise InvalidParameterError(f"no sweep found: {why}")
        sweep = scripted_sweep(posterior, model=model, start_time=start_time)
        sweep.figures["fallback_because"] = why
        sweep.plan = plan
        return sweep
    best = plan.best
    trajectory = plan.trajectory
    assert trajectory is not None, "a plan with a best pass has its trajectory"
    # The driver follows the trajectory from its start time: the library's starts at 0, holding home.
    if trajectory.start_time() < start_time - 1e-9:
        times = [t for t in trajectory.get_segment_times() if t >= start_time - 1e-9]
        knots = np.column_stack([trajectory.value(t).reshape(-1) for t in times])
        trajectory = PiecewisePolynomial.FirstOrderHold(times, knots)
    if period is not None:
        trajectory = align_knots(trajectory, period)
    swept = np.flatnonzero(query.motion_cells(trajectory).inside.reshape(-1))
    # Knots: start, above the first waypoint, the pass's waypoints, above the last, home.
    segment_times = trajectory.get_segment_times()
    figures = {
        "planner": "plan_disambiguating_sweep",
        "axis": int(best.axis),
        "offset": float(best.offset),
        "height": float(best.height),
        "duration": float(trajectory.end_time() - start_time),
        "pass_start": float(segment_times[2]),
        "pass_end": float(segment_times[-3]),
        "risk": float(best.risk),
        "known_contact": float(best.known_contact),
        "gain_bits": float(best.gain),
        "gain_per_second": float(best.gain_per_second),
        "candidates": len(plan.candidates),
        "rejected": sum(c.rejected is not None for c in plan.candidates),
        "predicted_swept_cells": int(swept.size),
    }
    return TrainSweep(trajectory, swept, figures, plan)


# -- the sweep --------------------------------------------------------------------------------------
SWEEP_HEIGHT = 0.118  # hand frame height: the fingertips 1 cm above the table
CLEARANCE = 0.012  # between the hand's end and the nearest cell the types share
APPROACH_HEIGHT = 0.30


def _hand_ik(model: BeliefPlanningModel, position, R_WHand, q_guess) -> np.ndarray:
    """Panda positions with the hand frame at ``position`` and orientation ``R_WHand``, near ``q_guess``.

    Raises:
        NoSolutionError: no solution (a RuntimeError; the message names the position).
    """
    plant = model.plant
    q = hand_ik(plant, plant.CreateDefaultContext(), plant.GetFrameByName(PANDA_HAND_FRAME), R_WHand, position, q_guess)
    if q is None:
        raise NoSolutionError(f"inverse kinematics found no Panda configuration with the hand at {tuple(position)}")
    # pydrake's stubs type the solution as ndarray[float64, ...] (float64 as the shape).
    return cast(np.ndarray, q)


def scripted_sweep(
    posterior: Posterior,
    *,
    model: BeliefPlanningModel,
    start_time: float,
    q_start: np.ndarray | None = None,
    threshold: float = 0.3,
    timing: tuple[float, float, float, float, float] = (1.0, 0.5, 2.0, 0.5, 1.0),
) -> TrainSweep:
    """A scripted sweep of the hand through the cells where the train's types disagree (the fallback).

    From the posterior: the disagreement region R (cells covered under two cars
    with probability at least ``threshold`` more than under one car) and the
    train's axis (the principal axis of the cells both types cover, i.e. the
    engine, through the mean of R). The hand points down at ``SWEEP_HEIGHT``,
    its long axis along the train, placed along the axis so that its end stays
    ``CLEARANCE`` off the farthest cell both types share plus one diagonal cell
    (where the engine's face may be). It sweeps across the train, from the
    robot's side of R to R's middle, or to the last waypoint before its capsule
    would touch a cell the grid holds occupied (p_j > 0.6: the board, the
    engine's seen face): the cells wholly inside it then cover part of every
    two-car hypothesis' second car.

    Args:
        posterior: the fused posterior (core).
        model: the planning model (its plant is used for IK).
        start_time: when the motion starts (absolute simulation time).
        q_start: the Panda's positions at the start (default: home).
        threshold: minimum coverage difference for a cell of R.
        timing: seconds to approach (above the start), lower, sweep, lift, return.

    Returns:
        A :class:`TrainSweep`.

    Raises:
        InvalidParameterError: the types do not disagree anywhere (nothing to sweep).
    """
    grid = posterior.grid
    coverage = type_coverage(posterior)
    region = np.flatnonzero(coverage[1] - coverage[0] >= threshold)
    shared = np.flatnonzero(np.minimum(coverage[0], coverage[1]) >= 0.5)
    if region.size == 0 or shared.size == 0:
        raise InvalidParameterError("the train's types disagree on no cell: there is nothing to sweep")
    region_xy = grid.flat_cell_center(region)[:, :2]
    shared_xy = grid.flat_cell_center(shared)[:, :2]
    # The train's axis: from the shared cells' centre towards the region's.
    origin = shared_xy.mean(axis=0)
    direction = region_xy.mean(axis=0) - origin
    direction /= np.linalg.norm(direction)
    across = np.array([direction[1], -direction[0]])
    if across[0] < 0:  # sweep away from the robot (its base is at the origin)
        across = -across
    shared_end = float(np.max((shared_xy - origin) @ direction)) + math.sqrt(2.0) * grid.resolution
    s_hand = shared_end + PANDA_HAND_HALF_LENGTH + CLEARANCE
    region_across = (region_xy - origin) @ across
    start_across = float(region_across.min()) - PANDA_HAND_RADIUS - 0.02
    end_across = float(region_across.mean())
    yaw = math.atan2(-direction[0], direction[1])  # hand y axis along the train
    base = origin + s_hand * direction
    approach, lower, sweep, lift, back = timing
    home = PANDA_HOME_POSITIONS.copy() if q_start is None else np.asarray(q_start, dtype=float)
    times, knots = [start_time], [home]
    steps = max(2, int(math.ceil((end_across - start_across) / 0.025)) + 1)
    positions = [np.array([*(base + a * across), SWEEP_HEIGHT]) for a in np.linspace(start_across, end_across, steps)]
    # Stop short of anything seen occupied (the board, the engine's seen face): the sweep
    # ends at the last waypoint whose capsule touches no cell with the grid's p_j > 0.6.
    axis = np.array([direction[0], direction[1], 0.0])
    seen_occupied = np.asarray(posterior.evidence_probabilities()).reshape(-1) > 0.6
    reached = len(positions)
    for k, position in enumerate(positions):
        centre = position - np.array([0.0, 0.0, PANDA_HAND_CAPSULE_OFFSET])
        if seen_occupied[
            capsule_swept_cells(
                grid, centre[None], axis, touched=True, radius=PANDA_HAND_RADIUS, half_segment=PANDA_HAND_HALF_SEGMENT
            )
        ].any():
            reached = max(k, 2)
            break
    positions = positions[:reached]
    # The hand is symmetric under a half turn about its axis: take the turn the arm reaches.
    for turn in (0.0, math.pi, -math.pi):
        R_WHand = hand_rotation(yaw + turn)
        try:
            q = _hand_ik(model, (*positions[0][:2], APPROACH_HEIGHT), R_WHand, home)
            break
        except RuntimeError:
            if turn == -math.pi:
                raise
    times.append(start_time + approach)
    knots.append(q)
    for t, position in zip(np.linspace(lower, lower + sweep, steps), positions):
        q = _hand_ik(model, position, R_WHand, q)
        times.append(start_time + approach + float(t))
        knots.append(q)
    q = _hand_ik(model, (*positions[-1][:2], APPROACH_HEIGHT), R_WHand, q)
    times.append(start_time + approach + lower + sweep + lift)
    knots.append(q)
    times.append(start_time + approach + lower + sweep + lift + back)
    knots.append(home)
    trajectory = PiecewisePolynomial.FirstOrderHold(times, np.column_stack(knots))
    capsule_centres = np.array([[p[0], p[1], p[2] - PANDA_HAND_CAPSULE_OFFSET] for p in positions])
    # Densify the sweep's capsule centres to 1 cm steps for the prediction.
    dense = np.concatenate(
        [np.linspace(a, b, 4, endpoint=False) for a, b in zip(capsule_centres[:-1], capsule_centres[1:])]
        + [capsule_centres[-1:]]
    )
    swept = capsule_swept_cells(grid, dense, axis, radius=PANDA_HAND_RADIUS, half_segment=PANDA_HAND_HALF_SEGMENT)
    figures = {
        "planner": "scripted",
        "pass_start": start_time + approach + lower,
        "pass_end": start_time + approach + lower + sweep,
        "region_cells": int(region.size),
        "hand_yaw": yaw,
        "hand_along_train": s_hand,
        "sweep_from": [float(v) for v in positions[0]],
        "sweep_to": [float(v) for v in positions[-1]],
        "predicted_swept_cells": int(swept.size),
        "predicted_region_cells_swept": int(np.intersect1d(swept, region).size),
        "waypoints_kept": f"{reached} of {steps}",
        "duration": float(times[-1] - start_time),
    }
    return TrainSweep(trajectory, swept, figures)


__all__ = [
    "HAND_HEIGHT_OFFSETS",
    "PASS_MARGIN",
    "R_WHAND",
    "TrainSweep",
    "plan_sweep",
    "planning_model",
    "scripted_sweep",
    "type_coverage",
    "type_key",
]
