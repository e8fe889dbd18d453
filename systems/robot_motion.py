"""The robot's recorded motion as evidence: the cells wholly inside it along the motion between filter updates.

:class:`RobotMotionEvidence` is what :class:`~drake_belief.systems.OccupancyGridFilter`
asks for the robot's swept cells when it is given a
:class:`~drake_belief.systems.RobotCellQuery`: the filter records the robot's
configurations (at its updates, and ``motion_substeps`` times per period), and
the evidence of the motion between two updates is
``query.motion_cells(recorded configurations).inside``, the motion taken as
**linear in joint space between recorded configurations**. That is the
computation the sweep planner predicts its cells with
(:func:`~drake_belief.systems.sweep.plan_disambiguating_sweep` on the same
query), so a piecewise-linear trajectory with a knot at every one of the
filter's record times (:func:`align_knots`) is recorded exactly as it was
predicted.

The query is on the planner's model of the robot (a ``RobotDiagram``; the
scene's own plant may be simulated or kinematic and hold more than the
robot): the scene plant's positions are mapped to the query plant's by model
instance (the robot's instances, in the same order, with the same number of
positions each; the query plant's other positions keep their defaults).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.trajectories import PiecewisePolynomial

from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.systems.motion import RobotCellQuery


class RobotMotionEvidence:
    """The cells wholly inside the robot along a recorded motion, from a :class:`RobotCellQuery`.

    Args:
        query: the RobotCellQuery on the robot's model (its grid is the filter's).
        plant: the scene's MultibodyPlant (whose positions are recorded).
        robot_model_instances: the robot's model instances in ``plant``, in the
            order of ``query.robot_model_instances``.

    Raises:
        InvalidTypeError: a query that is not a RobotCellQuery.
        InvalidParameterError: a different number of model instances, or an
            instance whose number of positions differs between the plants (named).
    """

    def __init__(
        self, query: RobotCellQuery, plant: MultibodyPlant, robot_model_instances: Sequence[ModelInstanceIndex]
    ):
        if not isinstance(query, RobotCellQuery):
            raise InvalidTypeError(f"robot_query must be a RobotCellQuery, got {type(query).__name__}")
        instances = list(robot_model_instances)
        theirs = query.robot_model_instances
        if len(instances) != len(theirs):
            raise InvalidParameterError(
                f"robot_query has {len(theirs)} robot model instances, the filter {len(instances)}: give the "
                "same robot's instances, in the same order"
            )
        for mine, other in zip(instances, theirs):
            if plant.num_positions(mine) != query.plant.num_positions(other):
                raise InvalidParameterError(
                    f"robot model instance {plant.GetModelInstanceName(mine)!r} has {plant.num_positions(mine)} "
                    f"positions, but robot_query's {query.plant.GetModelInstanceName(other)!r} has "
                    f"{query.plant.num_positions(other)}"
                )
        self._query = query
        self._plant = plant
        self._pairs = list(zip(instances, theirs))
        self._defaults = np.asarray(query.plant.GetPositions(query.plant.CreateDefaultContext()), dtype=np.float64)

    @property
    def query(self) -> RobotCellQuery:
        return self._query

    def configuration(self, positions: np.ndarray) -> np.ndarray:
        """The query plant's configuration for the scene plant's ``positions`` (checked by the caller)."""
        q = self._defaults.copy()
        for mine, other in self._pairs:
            # pydrake's stubs type vectors as ndarray[float64, ...] (float64 as the shape), which no array matches.
            values = self._plant.GetPositionsFromArray(mine, positions)  # pyright: ignore[reportArgumentType]
            self._query.plant.SetPositionsInArray(other, values, q)  # pyright: ignore[reportArgumentType]
        return q

    def inside_cells(self, configurations: Sequence[np.ndarray]) -> np.ndarray:
        """Bool array of the grid's shape: the cells wholly inside the robot along the motion linear in joint
        space through ``configurations`` (query configurations; repeated ones are dropped).

        Raises:
            InvalidParameterError: a configuration outside the query plant's limits (from the query).
        """
        stack = np.asarray(configurations, dtype=np.float64).reshape(len(configurations), -1)
        keep = np.r_[True, np.any(stack[1:] != stack[:-1], axis=1)]
        return np.asarray(self._query.motion_cells(stack[keep]).inside)


def align_knots(
    trajectory: PiecewisePolynomial, period: float, *, start_time: float | None = None
) -> PiecewisePolynomial:
    """The same joint path, piecewise linear, with its knots moved to multiples of ``period`` and a knot at
    every multiple in between.

    Each segment keeps its order and takes a whole number of periods (at least
    one, and at least as long as it was), so no joint moves faster than it
    did; a segment of n periods gets n - 1 knots on its straight line, one per
    period. The first knot goes to ``start_time`` (default: the trajectory's
    start, rounded up to a multiple of ``period``). An
    :class:`~drake_belief.systems.OccupancyGridFilter` of that period, which
    takes the motion between its updates as linear in joint space, then
    records the cells ``RobotCellQuery.motion_cells`` finds along the result:
    each of its pieces is one update interval.

    Raises:
        InvalidTypeError: not a PiecewisePolynomial.
        InvalidParameterError: a period that is not a positive finite number.
    """
    if not isinstance(trajectory, PiecewisePolynomial):
        raise InvalidTypeError(f"trajectory must be a PiecewisePolynomial, got {type(trajectory).__name__}")
    if isinstance(period, bool) or not isinstance(period, (int, float)) or not (math.isfinite(period) and period > 0):
        raise InvalidParameterError(f"period must be a positive finite number, got {period!r}")
    times = np.asarray(trajectory.get_segment_times(), dtype=np.float64)
    values = [trajectory.value(t).reshape(-1) for t in times]
    tick = math.ceil(times[0] / period - 1e-9) if start_time is None else round(start_time / period)
    ticks, knots = [tick], [values[0]]
    for duration, a, b in zip(np.diff(times), values[:-1], values[1:]):
        pieces = max(1, math.ceil(duration / period - 1e-9))
        for j in range(1, pieces + 1):
            ticks.append(tick + j)
            knots.append(b if j == pieces else a + (b - a) * (j / pieces))
        tick += pieces
    return PiecewisePolynomial.FirstOrderHold([k * period for k in ticks], np.column_stack(knots))


__all__ = [
    "RobotMotionEvidence",
    "align_knots",
]
