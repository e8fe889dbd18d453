"""Plan under a risk bound: motions whose collision probability under the fused belief stays at most ε (OMPL).

:func:`PlanUnderRisk` finds a joint-space path (knots joined by straight
lines) from a start to a goal that the model's checker finds free of the
known geometry and of self collision, and whose **risk** under the fused
belief is at most ``risk_bound``. A path's risk is
:func:`~drake_belief.systems.motion_risk.motion_collision_probability` of the
whole path: the collision probability of the *union* of the cells it touches
(never a sum of its edges' risks), exact under the fused model
(``docs/design.md``, "Planning with the belief").

**Why this planner.** The risk of a path is not a sum over its edges: two
edges through one possible object pose carry that pose's probability once,
and two edges through different cells of low probability compound. A tree
planner that checks edges one by one cannot bound it, so the constraint is
split into a part a state validity checker can test and a check of whole
paths:

1. *Cells that no path may touch.* A path that touches cell j has risk at
   least P(j occupied) (the union contains j), so every cell whose own risk
   exceeds the bound is forbidden from the start; this is exact, not a
   heuristic. A state is valid when the checker finds it free and the cells
   it touches (at the motion cells' distance, plus a quarter cell for the
   travel between OMPL's checks) avoid the forbidden cells, apart from the
   robot's own cells at the start (those are the robot's, as in
   ``motion_collision_probability``).
2. *RRT-Connect* (OMPL's ``og.RRTConnect``) searches that space: for a 7-dof
   arm it is the fastest way OMPL has to a first feasible path (two trees,
   greedy connection), and the bound, not optimality, is the constraint.
3. *The whole path is checked exactly*: its risk is computed by
   ``motion_collision_probability``. Above the bound, the touched cells of
   highest own risk that bring the path to the bound when left out (the
   fewest, found by bisection over the cells sorted by their risk) join the
   forbidden cells and RRT-Connect runs again, until the time limit. So the
   union of many small risks is handled path by path, lazily.
4. *Shortening that never breaks the bound*: the straight joint-space
   motion is tried first (free in the checker and within the bound, nothing
   is shorter); a path found by RRT-Connect is shortened by OMPL's
   ``PathSimplifier`` under the same validity checker (``reduceVertices``:
   shortcuts between random vertices, then its whole ``simplify`` for a tenth
   of the time limit), and the shortest of those paths whose own exact risk
   is still at most the bound is kept. An asymptotically optimal
   planner (RRT*, BIT*) would spend the time limit refining a cost that is
   not the constraint, and each of its state checks costs a cell query;
   shortcutting gets most of the length for a fraction of the checks.

With ``risk_bound=1`` nothing is forbidden: the result is the straight
motion when the checker finds it free, else RRT-Connect's path in the
checker, shortened. With ``risk_bound=0`` only cells of zero
risk may be touched.

**Infeasible is an answer.** When no path within the time limit meets the
bound, ``solved`` is False, ``configurations`` is the least-risk path found
(planned with the checker alone if nothing else was found) with its
``risk``, and ``blocking_cells`` are the unseen cells of that path carrying
most of its risk: the fewest unseen touched cells, by their own risk, whose
removal from the path's cells would bring it within the bound (all its
unseen cells of non-zero risk when that is not enough): the place to look
first.

OMPL comes with the ``planning`` extra (``pip install drake-belief[planning]``);
without it :func:`PlanUnderRisk` raises :class:`MissingDependencyError`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_belief.errors import InvalidParameterError, InvalidProbabilityError, InvalidTypeError, MissingDependencyError
from drake_belief.planning import collision_probability, flat_cells
from drake_belief.posterior import Posterior
from drake_belief.systems.motion import RobotCellQuery
from drake_belief.systems.motion_risk import motion_collision_probability
from drake_belief.systems.planning import BeliefPlanningModel

__all__ = ["RiskPlan", "PlanUnderRisk", "cell_risks"]

_SQRT3_2 = math.sqrt(3.0) / 2.0


def _ompl():
    """OMPL's ``base``, ``geometric`` and ``util`` modules, or a MissingDependencyError naming the extra."""
    try:
        from ompl import base, geometric, util
    except ImportError as error:
        raise MissingDependencyError(
            "PlanUnderRisk needs OMPL: install the 'planning' extra (pip install 'drake-belief[planning]', "
            f"which brings ompl>=2); importing it failed: {error}"
        ) from error
    return base, geometric, util


@dataclass
class RiskPlan:
    """The result of :func:`PlanUnderRisk`.

    Attributes:
        solved: whether ``configurations`` meets the bound.
        configurations: (K, n) the path's knots (straight joint-space lines
            between them), the least-risk path found when not solved; (0, n)
            when no path was found at all.
        risk: ``motion_collision_probability`` of ``configurations`` (with the
            given ``stuff_cells``); NaN when there is no path.
        planning_seconds: wall-clock time spent.
        blocking_cells: sorted flat indices of the unseen cells carrying most
            of the path's risk when not solved (see the module docstring);
            empty when solved.
        risk_bound: the bound asked for.
        iterations: how many times RRT-Connect ran.
    """

    solved: bool
    configurations: np.ndarray
    risk: float
    planning_seconds: float
    blocking_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    risk_bound: float = 0.05
    iterations: int = 0


def cell_risks(posterior: Posterior, stuff_cells=None) -> np.ndarray:
    """Flat (num_cells,) each cell's own risk: ``collision_probability`` of that cell alone.

    P(m_j occupied | z, w) (``posterior.occupancy``) where stuff counts, and
    P(some object covers j) (``posterior.object_cell_probability()``) elsewhere.
    """
    occupancy = np.asarray(posterior.occupancy, dtype=np.float64).reshape(-1)
    if stuff_cells is None:
        return occupancy.copy()
    objects = np.asarray(posterior.object_cell_probability(), dtype=np.float64).reshape(-1)
    stuff = np.zeros(posterior.grid.num_cells, dtype=bool)
    stuff[flat_cells(posterior.grid, stuff_cells, "stuff_cells")] = True
    return np.where(stuff, occupancy, objects)


def _check_bound(value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidProbabilityError(f"risk_bound must be a number in [0, 1], got {value!r}") from None
    if not 0.0 <= number <= 1.0:  # also NaN
        raise InvalidProbabilityError(f"risk_bound must lie in [0, 1], got {value!r}")
    return number


def _fewest_cells_to_bound(posterior, cells: np.ndarray, candidates: np.ndarray, risks, bound: float, stuff):
    """The fewest of ``candidates``, by their own ``risks`` (descending), whose removal from ``cells`` brings it to
    ``bound``.

    Bisection over the prefix length (removing cells never raises the risk); all the candidates when even that is
    not enough, at least one.
    """
    order = candidates[np.argsort(-np.asarray(risks)[candidates], kind="stable")]

    def within(count: int) -> bool:
        rest = np.setdiff1d(cells, order[:count], assume_unique=True)
        return collision_probability(posterior, rest, stuff_cells=stuff) <= bound

    low, high = 0, order.shape[0]
    if not within(high):
        return order
    while low < high:
        middle = (low + high) // 2
        if within(middle):
            high = middle
        else:
            low = middle + 1
    return order[: max(low, 1)]


def _length(configurations: np.ndarray) -> float:
    """Joint-space length of the straight lines between the knots."""
    return float(np.linalg.norm(np.diff(configurations, axis=0), axis=1).sum())


def PlanUnderRisk(
    model: BeliefPlanningModel,
    query: RobotCellQuery,
    posterior: Posterior,
    q_start,
    q_goal,
    risk_bound: float = 0.05,
    stuff_cells=None,
    time_limit: float = 5.0,
    seed: int = 0,
) -> RiskPlan:
    """A path from ``q_start`` to ``q_goal`` whose collision probability under ``posterior`` is at most ``risk_bound``.

    See the module docstring for the method and why.

    Args:
        model: a :class:`~drake_belief.systems.planning.BeliefPlanningModel`;
            its checker keeps the known geometry and the robot itself out of collision.
        query: the robot's :class:`~drake_belief.systems.motion.RobotCellQuery`
            (its plant has the model's positions).
        posterior: the fused :class:`~drake_belief.posterior.Posterior`, on ``query.grid``.
        q_start, q_goal: configurations of the plant's positions.
        risk_bound: ε in [0, 1].
        stuff_cells: where stuff counts, as in :func:`drake_belief.collision_probability`
            (None: everywhere, the literal model).
        time_limit: seconds for the whole search (positive).
        seed: seeds OMPL's random number generator.

    Returns:
        A :class:`RiskPlan`; ``risk`` is ``motion_collision_probability`` of
        ``configurations`` with ``stuff_cells``, exactly.

    Raises:
        MissingDependencyError: OMPL is not installed (the ``planning`` extra).
        InvalidProbabilityError: a bound outside [0, 1].
        InvalidParameterError: configurations of the wrong size or not finite,
            a start or goal in collision in the checker or outside the joint
            limits, a non-positive time limit, a posterior on another grid,
            a query whose plant has another number of positions.
        InvalidTypeError: a model, query or posterior of the wrong type.
    """
    began = time.perf_counter()
    if not isinstance(model, BeliefPlanningModel):
        raise InvalidTypeError(f"model must be a BeliefPlanningModel, got {type(model).__name__}")
    if not isinstance(query, RobotCellQuery):
        raise InvalidTypeError(f"query must be a RobotCellQuery, got {type(query).__name__}")
    if not isinstance(posterior, Posterior):
        raise InvalidTypeError(f"posterior must be a Posterior, got {type(posterior).__name__}")
    if posterior.grid != query.grid:
        raise InvalidParameterError(f"the posterior is on grid {posterior.grid!r}, the query on {query.grid!r}")
    bound = _check_bound(risk_bound)
    try:
        limit = float(time_limit)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"time_limit must be a positive number of seconds, got {time_limit!r}") from None
    if not limit > 0.0 or not math.isfinite(limit):
        raise InvalidParameterError(f"time_limit must be positive and finite, got {time_limit!r}")
    checker = model.checker
    n = model.plant.num_positions()
    if query.plant.num_positions() != n:
        raise InvalidParameterError(
            f"the query's plant has {query.plant.num_positions()} positions, the model's plant {n}"
        )
    (start,) = query.check_configurations(q_start, "q_start")
    (goal,) = query.check_configurations(q_goal, "q_goal")
    lower = np.asarray(model.plant.GetPositionLowerLimits(), dtype=np.float64)
    upper = np.asarray(model.plant.GetPositionUpperLimits(), dtype=np.float64)
    for name, q in (("q_start", start), ("q_goal", goal)):
        if np.any(q < lower - 1e-9) or np.any(q > upper + 1e-9):
            raise InvalidParameterError(f"{name} {q.tolist()} lies outside the joint limits")
        if not checker.CheckConfigCollisionFree(q):
            raise InvalidParameterError(f"{name} {q.tolist()} is in collision in the model's checker")
    stuff = None if stuff_cells is None else flat_cells(posterior.grid, stuff_cells, "stuff_cells")
    ob, og, ou = _ompl()

    grid = query.grid
    risks = cell_risks(posterior, stuff)
    own = query.cells_at(start)[0].reshape(-1)
    forbidden = (risks > bound) & ~own
    touch = _SQRT3_2 * grid.resolution + 0.25 * grid.resolution  # the motion cells' distance for half-cell steps

    # -- OMPL's problem: the plant's joint limits (infinite ones as +-pi around the start and goal) --------------
    finite_low = np.where(np.isfinite(lower), lower, np.minimum(start, goal) - math.pi)
    finite_high = np.where(np.isfinite(upper), upper, np.maximum(start, goal) + math.pi)
    finite_high = np.maximum(finite_high, finite_low + 1e-9)  # OMPL refuses empty ranges
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for k in range(n):
        bounds.setLow(k, float(finite_low[k]))
        bounds.setHigh(k, float(finite_high[k]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)

    def to_array(state) -> np.ndarray:
        return np.fromiter((state[k] for k in range(n)), dtype=np.float64, count=n)

    def valid(state) -> bool:
        q = to_array(state)
        # pydrake's stubs type vector arguments as ndarray[float64, ...], which no array matches.
        if not checker.CheckConfigCollisionFree(q):  # pyright: ignore[reportArgumentType]
            return False
        if not use_forbidden[0]:
            return True
        touched, _ = query.cells_at(q, threshold=touch)
        return not np.any(forbidden[touched.reshape(-1)])

    use_forbidden = [True]
    setup.setStateValidityChecker(valid)
    states = []
    for q in (start, goal):
        state = space.allocState()
        for k in range(n):
            state[k] = float(q[k])
        states.append(state)
    setup.setStartAndGoalStates(states[0], states[1])
    information = setup.getSpaceInformation()
    step = float(checker.edge_step_size())
    information.setStateValidityCheckingResolution(min(0.5, step / max(space.getMaximumExtent(), 1e-9)))
    setup.setPlanner(og.RRTConnect(information))
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed))  # OMPL logs an error when its generators have started already; the seed still holds

    def remaining() -> float:
        return limit - (time.perf_counter() - began)

    def path_of(path) -> np.ndarray:
        return np.array([to_array(path.getState(i)) for i in range(path.getStateCount())])

    def path_array() -> np.ndarray:
        return path_of(setup.getSolutionPath())

    def risk_of(configurations: np.ndarray) -> float:
        return motion_collision_probability(posterior, query, configurations, stuff_cells=stuff)

    best: tuple[float, np.ndarray] | None = None
    solved = False
    iterations = 0
    try:
        # The straight joint-space motion first: when it is free and within the bound, nothing is shorter.
        if checker.CheckEdgeCollisionFree(start, goal):  # pyright: ignore[reportArgumentType]
            straight = np.array([start, goal])
            best = (risk_of(straight), straight)
            solved = best[0] <= bound
        while not solved and remaining() > 0.0:
            setup.clear()
            iterations += 1
            setup.solve(max(remaining(), 1e-3))
            if not setup.haveExactSolutionPath():
                break
            raw = path_array()
            raw_risk = risk_of(raw)
            if best is None or raw_risk < best[0]:
                best = (raw_risk, raw)
            if raw_risk <= bound:
                solved = True
                if remaining() > 0.0 and raw.shape[0] > 2:
                    # Shortcuts between random vertices under the same validity checker, then OMPL's whole
                    # simplification for a tenth of the time limit; the shortest result within the bound is kept.
                    path = setup.getSolutionPath()
                    simplifier = setup.getPathSimplifier()
                    simplifier.reduceVertices(path)
                    reduced = path_of(path)
                    if remaining() > 0.0:
                        simplifier.simplify(path, max(min(remaining(), 0.1 * limit), 1e-3))
                    for short in sorted((path_of(path), reduced), key=_length):
                        if _length(short) < _length(best[1]) and short.shape[0] >= 2:
                            short_risk = risk_of(short)
                            if short_risk <= bound:
                                best = (short_risk, short)
                                break
                break
            # Over the bound: forbid the touched cells of highest risk that bring this path within it, and again.
            cells = flat_cells(grid, query.motion_cells(raw).touched & ~own.reshape(grid.shape))
            fresh = cells[~forbidden[cells]]
            if fresh.size == 0:
                break
            forbidden[_fewest_cells_to_bound(posterior, cells, fresh, risks, bound, stuff)] = True
        if best is None:
            # Nothing under the forbidden cells: the checker's own path, for its risk and blocking cells.
            use_forbidden[0] = False
            setup.clear()
            setup.solve(max(remaining(), min(1.0, limit)))  # at most a second past the limit
            if setup.haveExactSolutionPath():
                raw = path_array()
                best = (risk_of(raw), raw)
    finally:
        ou.setLogLevel(level)

    if best is None:
        return RiskPlan(
            False, np.zeros((0, n)), math.nan, time.perf_counter() - began, risk_bound=bound, iterations=iterations
        )
    risk, configurations = best
    blocking = np.zeros(0, dtype=np.int64)
    if not solved:
        cells = flat_cells(grid, query.motion_cells(configurations).touched & ~own.reshape(grid.shape))
        observed = np.asarray(posterior.observed).reshape(-1)
        unseen = cells[~observed[cells] & (risks[cells] > 0.0)]
        if unseen.size:
            blocking = np.sort(_fewest_cells_to_bound(posterior, cells, unseen, risks, bound, stuff))
    configurations.setflags(write=False)
    return RiskPlan(
        solved, configurations, float(risk), time.perf_counter() - began, blocking, bound, iterations=iterations
    )
