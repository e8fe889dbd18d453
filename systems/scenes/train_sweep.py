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
  figures the planner computed, or, when no pass is worth taking, why.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from drake_belief.posterior import Posterior
from drake_belief.systems.actions import key_coverage
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.options import SweepOptions
from drake_belief.systems.planning import BeliefPlanningModel
from drake_belief.systems.robot_motion import align_knots
from drake_belief.systems.scenes.panda import (
    PANDA_HAND_FRAME,
)
from drake_belief.systems.scenes.table_top import PANDA_HOME_POSITIONS, BuildPandaTablePlanningModel
from drake_belief.systems.sweep import SweepPlan as LibrarySweepPlan
from drake_belief.systems.sweep import plan_disambiguating_sweep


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
            ``start_time`` back to home; None when no pass is worth taking
            (``figures["reason"]`` says why).
        swept_cells: flat indices of the cells wholly inside the robot along it
            (the evidence a contact-free sweep gives; empty without a trajectory).
        figures: what the planner computed for the chosen pass (for the report):
            its direction (along or across the train), yaw, offset, height,
            length, duration (s), risk, gain (bits), gain per second, the share
            of the question it clears, and how many candidates were made,
            evaluated and rejected; ``found`` and ``reason``.
        plan: the library's :class:`~drake_belief.systems.sweep.SweepPlan`
            with every candidate's figures.
    """

    trajectory: PiecewisePolynomial | None
    swept_cells: np.ndarray
    figures: dict = field(default_factory=dict)
    plan: LibrarySweepPlan | None = None

    @property
    def found(self) -> bool:
        """Did the planner find a pass worth taking."""
        return self.trajectory is not None


def plan_sweep(
    posterior: Posterior,
    *,
    start_time: float,
    model: BeliefPlanningModel | None = None,
    options: SweepOptions | None = None,
    period: float | None = None,
) -> TrainSweep:
    """The sweep that best tells one car from two, planned on the fused belief (the library's planner).

    Calls :func:`~drake_belief.systems.sweep.plan_disambiguating_sweep` with
    the question :func:`type_key`, the Panda's hand frame, starting from and
    returning to home; the passes run along and across the train's axis, at
    heights from where the second car's place is (the planner's defaults).
    Stuff counts where the grid saw it occupied (the planner's
    ``stuff_cells``), so the board and the engine's seen face make a pass
    risky, the cells seen free do not; a pass that would touch them is
    shortened.

    Args:
        posterior: the fused posterior (``BeliefFusion.EvalFusion(context).posterior``).
        start_time: when the motion starts (absolute simulation time).
        model: the planning model (default: :func:`planning_model`, built anew).
        options: the planner's options (default: the library's, starting at
            ``start_time``); their ``start_time`` is replaced by ``start_time``.
        period: the occupancy filter's period: the planned trajectory's knots
            are moved to its multiples (:func:`~drake_belief.systems.robot_motion.align_knots`,
            each segment a whole number of periods, none faster), so that the
            filter, which takes the motion between its updates as linear in
            joint space, records the cells the plan predicts; None: the
            planner's timing.

    Returns:
        A :class:`TrainSweep`; without a trajectory when no pass is worth
        taking (``figures["reason"]`` says why).
    """
    model = planning_model() if model is None else model
    grid = posterior.grid
    options = dataclasses.replace(options or SweepOptions(), start_time=start_time)
    query = RobotCellQuery(model.diagram, model.robot_model_instances, grid)
    plan = plan_disambiguating_sweep(
        posterior,
        query,
        PANDA_HOME_POSITIONS.tolist(),
        hand_frame=PANDA_HAND_FRAME,
        object=0,
        key=type_key,
        checker=model.checker,
        options=options,
    )
    counts = {
        "candidates": len(plan.candidates),
        "evaluated": sum(c.evaluated for c in plan.candidates),
        "rejected": sum(c.rejected is not None for c in plan.candidates),
    }
    best = plan.best
    if best is None or plan.trajectory is None:
        figures = {"planner": "plan_disambiguating_sweep", "found": False, "reason": plan.reason, **counts}
        return TrainSweep(None, np.zeros(0, dtype=np.int64), figures, plan)
    trajectory = plan.trajectory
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
        "found": True,
        "reason": None,
        "direction": best.direction,
        "yaw": float(best.yaw),
        "offset": float(best.offset),
        "height": float(best.height),
        "length": float(best.length),
        "truncated": best.truncated,
        "duration": float(trajectory.end_time() - start_time),
        "pass_start": float(segment_times[2]),
        "pass_end": float(segment_times[-3]),
        "risk": float(best.risk),
        "known_contact": float(best.known_contact),
        "gain_bits": float(best.gain),
        "gain_per_second": float(best.gain_per_second),
        "cleared": float(best.cleared),
        **counts,
        "predicted_swept_cells": int(swept.size),
    }
    return TrainSweep(trajectory, swept, figures, plan)


__all__ = [
    "TrainSweep",
    "plan_sweep",
    "planning_model",
    "type_coverage",
    "type_key",
]
