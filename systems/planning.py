"""Belief obstacles for Drake's planners: the cells to avoid as boxes in a planning plant.

:func:`belief_obstacle_mask` takes the cells whose fused occupancy is at least
a threshold (optionally counting unobserved cells as occupied);
:func:`drake_belief.cells_to_boxes` merges them into few boxes;
:func:`BuildBeliefPlanningModel` registers those boxes as collision geometry in
a planning plant built with ``RobotDiagramBuilder`` *before* ``Finalize``, and
returns a ``SceneGraphCollisionChecker`` on it (``docs/design.md``, "Planning
with the belief"). The belief boxes are grown by their own padding
(:func:`belief_box_padding`), apart from the checker's environment padding,
so that a configuration the checker calls free touches no cell of the mask
as :class:`~drake_belief.systems.motion.RobotCellQuery` counts touched cells.
The same plant serves ``KinematicTrajectoryOptimization`` with
``MinimumDistanceLowerBoundConstraint``, ``IrisZo`` and GCS. The sweep that
settles a question is in :mod:`drake_belief.systems.sweep`.

Adding shapes to an existing ``SceneGraphCollisionChecker`` re-applies its
collision filters on every add, so its cost grows far faster than the number
of boxes; registered in a plant before ``Finalize`` each box is still one
proximity geometry, and Drake's SceneGraph keeps a collision-filter entry for
every pair of those (and copies it into every context), so the cost grows
with the square of the geometry count (the README's Performance section
gives the figures, ``benchmarks/planning_model_scale.py`` measures them).
Hence few boxes: :func:`merge_boxes` merges runs whose union is a box before
they are registered; keep their number in the hundreds (a table-top
posterior gives tens to a few hundred, see ``benchmarks/planning_queries.py``).
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Box, ProximityProperties
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, RigidBody, SpatialInertia
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

from drake_belief.errors import InvalidParameterError, InvalidProbabilityError, InvalidTypeError
from drake_belief.planning import cells_to_boxes, check_posterior
from drake_belief.posterior import Posterior
from drake_belief.systems.motion_checks import check_max_step
from drake_belief.systems.robot_geometry import robot_geometry_ids
from drake_belief.voxel_grid import VoxelGrid

_SQRT3_2 = 0.5 * math.sqrt(3.0)


class ThresholdAtPriorWarning(UserWarning):
    """An obstacle threshold at or below the grid's prior: every cell never observed counts as an obstacle."""


def _check_threshold(value, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidProbabilityError(f"{name} must be a number in [0, 1], got {value!r}") from None
    if not 0.0 <= number <= 1.0:  # also NaN
        raise InvalidProbabilityError(f"{name} must lie in [0, 1], got {value!r}")
    return number


def belief_obstacle_mask(
    posterior: Posterior, threshold: float = 0.5, *, unobserved_occupied: bool = False
) -> np.ndarray:
    """Bool mask of ``grid.shape``: fused occupancy P(m_j occupied | z, w) >= ``threshold``.

    A cell never observed (nor swept) sits at the grid's prior psi (or above,
    in an object's footprint), so a ``threshold`` at or below psi takes every
    such cell, as ``unobserved_occupied=True`` would; with
    ``unobserved_occupied=False`` and some cell unobserved that is warned
    about (:class:`ThresholdAtPriorWarning`, naming the threshold, the prior
    and the count): give a threshold above the prior, or
    ``unobserved_occupied=True`` to count them on purpose. (With the default
    prior 0.5, the default threshold 0.5 is such a call.)

    Args:
        posterior: a fused :class:`~drake_belief.posterior.Posterior`.
        threshold: in [0, 1].
        unobserved_occupied: also count cells never observed (nor swept) as
            occupied, as a cautious planner would.

    Raises:
        InvalidProbabilityError: a threshold outside [0, 1] (named in the message).
        InvalidParameterError: an ``unobserved_occupied`` that is not a bool.
        InvalidTypeError: a posterior that is not a ``Posterior``.

    Warns:
        ThresholdAtPriorWarning: ``threshold`` <= the grid's prior, some cell is
            unobserved and ``unobserved_occupied`` is False.
    """
    check_posterior(posterior)
    value = _check_threshold(threshold, "threshold")
    if not isinstance(unobserved_occupied, (bool, np.bool_)):
        raise InvalidParameterError(f"unobserved_occupied must be a bool, got {unobserved_occupied!r}")
    unobserved = ~(posterior.observed | posterior.swept)
    if not unobserved_occupied:
        grid = posterior.evidence_grid()
        # An unobserved cell's occupancy is the stored prior (float32 log-odds) or more.
        prior = min(grid.prior, grid.effective_prior)
        count = int(np.count_nonzero(unobserved))
        if value <= prior and count:
            warnings.warn(
                f"belief_obstacle_mask: threshold {value!r} is at or below the grid's prior {grid.prior!r}, so "
                f"all {count} unobserved cells count as obstacles; give a threshold above the prior, or "
                "unobserved_occupied=True to count them on purpose",
                ThresholdAtPriorWarning,
                stacklevel=2,
            )
    mask = np.asarray(posterior.occupancy) >= value
    if unobserved_occupied:
        mask = mask | unobserved
    return mask


def belief_box_padding(resolution: float, max_step: float | None = None) -> float:
    """How far to grow belief boxes so that the checker's "free" means "no cell of the mask touched".

    :class:`~drake_belief.systems.motion.RobotCellQuery` counts a cell as
    touched when its centre lies within t = (sqrt(3)/2)·h + d/2 of the robot's
    geometry (h the resolution, d <= ``max_step`` the most any geometry point
    moves between two samples; ``cells_at`` uses d = 0). A cell's box grown by
    m on every side holds every point within h/2 + m of the cell's centre, so a
    robot that touches the cell meets the grown box once h/2 + m >= t:

        m = (sqrt(3)/2 - 1/2)·h + max_step/2,

    which is (sqrt(3)/2 - 1/4)·h ~ 0.616·h at the query's default ``max_step``
    of h/2 (12.3 mm at 2 cm). The union of grown boxes is the union of the grown
    cells, so merging first changes nothing.

    Args:
        resolution: the grid's cell size h (m).
        max_step: the ``RobotCellQuery``'s ``max_step`` (default h/2, its default).

    Raises:
        InvalidParameterError: a resolution or ``max_step`` that is not positive and finite.
    """
    h = check_finite_number(resolution, "resolution", positive=True)
    step = check_max_step(max_step, h)
    return (_SQRT3_2 - 0.5) * h + 0.5 * step


def check_boxes(boxes: object, name: str = "boxes") -> np.ndarray:
    """``boxes`` as a float64 (N, 2, 3) array of axis-aligned boxes (lower, upper corners), each of positive size.

    Raises:
        InvalidParameterError: not numbers, not of shape (N, 2, 3), a corner that
            is not finite, or an upper corner not above its lower one (the box and
            its corners are named). Drake's ``Box`` would end the process on the
            last two.
    """
    try:
        array = np.asarray(boxes, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be numbers of shape (N, 2, 3), got {boxes!r}") from None
    if array.ndim != 3 or array.shape[1:] != (2, 3):
        raise InvalidParameterError(f"{name} must have shape (N, 2, 3), got {array.shape}")
    finite = np.all(np.isfinite(array), axis=(1, 2))
    if not np.all(finite):
        n = int(np.argmin(finite))
        raise InvalidParameterError(f"{name}[{n}] has a corner that is not finite: {array[n].tolist()}")
    positive = np.all(array[:, 1] > array[:, 0], axis=1)
    if not np.all(positive):
        n = int(np.argmin(positive))
        raise InvalidParameterError(
            f"{name}[{n}] has a non-positive size: lower {array[n, 0].tolist()}, upper {array[n, 1].tolist()}"
        )
    return array


def _check_color(color: object) -> np.ndarray | None:
    if color is None:
        return None
    try:
        rgba = np.asarray(color, dtype=np.float64)
    except (TypeError, ValueError):
        rgba = np.zeros(0)
    if rgba.shape != (4,) or not np.all((rgba >= 0.0) & (rgba <= 1.0)):
        raise InvalidParameterError(f"color must be None or 4 numbers in [0, 1] (RGBA), got {color!r}")
    return rgba


def AddBoxObstacles(
    plant: MultibodyPlant,
    boxes: np.ndarray,
    *,
    name: str = "belief_box",
    color: Sequence[float] | None = (0.9, 0.3, 0.2, 0.4),
    padding: float = 0.0,
    own_body: bool = False,
) -> list:
    """Registers axis-aligned boxes (N, 2, 3) (lower, upper corners in the world), each grown by
    ``padding`` on every side, as collision geometry of a plant that is not finalised yet. Returns their geometry ids.

    The boxes sit on the world body (anchored geometry, the cheapest for
    Drake's queries), or, with ``own_body``, on a body of their own, ``name``,
    in a model instance ``name``, welded to the world: a checker can then pad
    the robot against them apart from the rest of the environment (as
    :func:`BuildBeliefPlanningModel` does). Geometry on a body other than the
    world's is dynamic in SceneGraph, so each collision check updates its
    poses: with 227 boxes, checks took about 1.8x as long as with the same
    boxes on the world body (pydrake 1.51). Each box is one proximity geometry
    (and, with ``color``, one illustration geometry); see
    :func:`BuildBeliefPlanningModel` for what that costs per box.

    Raises:
        InvalidParameterError: boxes as :func:`check_boxes` refuses them, a
            ``name`` that is not a non-empty string (or, with ``own_body``,
            that names a model instance the plant has), a bad ``color``, a
            ``padding`` that is not finite or shrinks a box to nothing, an
            ``own_body`` that is not a bool, or a plant that is finalised or
            has no SceneGraph.
        InvalidTypeError: a plant that is not a ``MultibodyPlant``.
    """
    if not isinstance(plant, MultibodyPlant):
        raise InvalidTypeError(f"plant must be a MultibodyPlant, got {type(plant).__name__}")
    array = check_boxes(boxes)
    if not isinstance(name, str) or not name:
        raise InvalidParameterError(f"name must be a non-empty string, got {name!r}")
    rgba = _check_color(color)
    grow = check_finite_number(padding, "padding")
    grown = array + np.array([-grow, grow])[None, :, None]
    if array.shape[0] and not np.all(grown[:, 1] > grown[:, 0]):
        raise InvalidParameterError(f"padding {padding!r} shrinks some box to nothing")
    if not isinstance(own_body, (bool, np.bool_)):
        raise InvalidParameterError(f"own_body must be a bool, got {own_body!r}")
    if plant.is_finalized():
        raise InvalidParameterError("the plant is finalised: register belief boxes before Finalize")
    if not plant.geometry_source_is_registered():
        raise InvalidParameterError("the plant is not registered with a SceneGraph, so it can hold no geometry")
    body = plant.world_body()
    if own_body:
        if plant.HasModelInstanceNamed(name):
            raise InvalidParameterError(f"the plant already has a model instance named {name!r}: give another name")
        body = plant.AddRigidBody(name, plant.AddModelInstance(name), SpatialInertia.Zero())
        plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform())
    ids = []
    for n, (lower, upper) in enumerate(grown):
        X_WB = RigidTransform(0.5 * (lower + upper))
        shape = Box(*(upper - lower))
        ids.append(plant.RegisterCollisionGeometry(body, X_WB, shape, f"{name}_{n}", ProximityProperties()))
        if rgba is not None:
            # pydrake's stubs type the colour as ndarray[float64, ...] (the dtype where the shape goes).
            plant.RegisterVisualGeometry(body, X_WB, shape, f"{name}_{n}_visual", rgba)  # pyright: ignore[reportArgumentType]
    return ids


@dataclass
class BeliefPlanningModel:
    """A planning plant with the belief's obstacles, and a collision checker on it.

    Attributes:
        checker: a ``SceneGraphCollisionChecker``; ``checker.model()`` is the
            ``RobotDiagram`` (plant and scene graph), ``checker.plant()`` its plant.
        robot_model_instances: the robot's model instances in that plant.
        boxes: (N, 2, 3) the obstacle boxes (world frame) before padding:
            the merged cell boxes (or the boxes given).
        belief_padding: how far each box was grown on every side when it was
            registered (the registered geometry is ``boxes`` grown by it).
        belief_body: the body the boxes sit on: the world body, or, with an
            environment padding, a body of their own (see :func:`BuildBeliefPlanningModel`).
    """

    checker: SceneGraphCollisionChecker
    robot_model_instances: list[ModelInstanceIndex]
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    belief_padding: float = 0.0
    belief_body: RigidBody | None = None

    @property
    def diagram(self):
        return self.checker.model()

    @property
    def plant(self) -> MultibodyPlant:
        return self.checker.plant()


def merge_boxes(boxes: np.ndarray) -> np.ndarray:
    """Fewer axis-aligned boxes with exactly the same union: runs of boxes merged where their union is a box.

    Two boxes merge when they have the same extent (equal floats) along two
    axes and overlap or touch along the third; this is repeated along x, y and
    z until nothing merges. Boxes of one cell each (or the greedy boxes of
    :func:`~drake_belief.cells_to_boxes`) that line up merge into one per run;
    boxes that merge with nothing are returned as they are. The union, and so
    every collision answer against it, is unchanged. About linear in the
    number of boxes (a sort per pass).

    Raises:
        InvalidParameterError: boxes as :func:`check_boxes` refuses them.
    """
    array = check_boxes(boxes)
    count = -1
    while array.shape[0] != count:
        count = array.shape[0]
        for axis in range(3):
            array = _merge_along(array, axis)
    return array


def _merge_along(boxes: np.ndarray, axis: int) -> np.ndarray:
    """One pass of :func:`merge_boxes` along ``axis``."""
    if boxes.shape[0] < 2:
        return boxes
    others = [a for a in range(3) if a != axis]
    keys = np.concatenate([boxes[:, 0, others], boxes[:, 1, others]], axis=1)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    order = np.lexsort((boxes[:, 0, axis], group.reshape(-1)))
    merged = []
    current = boxes[order[0]].copy()
    current_group = group.reshape(-1)[order[0]]
    for n in order[1:]:
        box, box_group = boxes[n], group.reshape(-1)[n]
        if box_group == current_group and box[0, axis] <= current[1, axis]:
            current[1, axis] = max(current[1, axis], box[1, axis])
        else:
            merged.append(current)
            current, current_group = box.copy(), box_group
    merged.append(current)
    return np.array(merged)


def _check_callable(value: object, name: str, optional: bool = False) -> None:
    if (value is None and optional) or callable(value):
        return
    kind = "None or a function" if optional else "a function"
    raise InvalidTypeError(f"{name} must be {kind} of the plant, got {value!r}")


def check_finite_number(value: object, name: str, positive: bool = False) -> float:
    """``value`` as a float: a finite real number (not a bool), and positive with ``positive``.

    Raises:
        InvalidParameterError: names ``name`` and the value.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        number = float("nan")
    else:
        number = float(value)
    if not math.isfinite(number) or (positive and number <= 0.0):
        kind = "positive and finite" if positive else "a finite number"
        raise InvalidParameterError(f"{name} must be {kind}, got {value!r}")
    return number


def BuildBeliefPlanningModel(
    add_robot: Callable[[MultibodyPlant], Sequence[ModelInstanceIndex]],
    *,
    grid: VoxelGrid | None = None,
    mask: np.ndarray | None = None,
    boxes: np.ndarray | None = None,
    add_environment: Callable[[MultibodyPlant], None] | None = None,
    edge_step_size: float = 0.05,
    env_collision_padding: float = 0.0,
    self_collision_padding: float = 0.0,
    belief_padding: float | None = None,
    merge: bool = True,
) -> BeliefPlanningModel:
    """Builds a planning plant (``RobotDiagramBuilder``) with belief boxes registered before ``Finalize``.

    Give either ``grid`` and ``mask`` (cells to avoid, merged with
    :func:`~drake_belief.cells_to_boxes`) or ``boxes`` (with ``grid`` too for
    the default padding). With ``merge`` the boxes are first merged by
    :func:`merge_boxes` (the same union, so the same collision answers, with
    fewer geometries).

    Padding: the belief boxes are grown by ``belief_padding`` on every side
    (:func:`AddBoxObstacles`), and the checker pads the robot against them by
    nothing more; ``env_collision_padding`` pads the robot against the
    environment that ``add_environment`` adds (and anything else in the
    plant), not the belief boxes. So raising one never pads the other. With
    an environment padding of 0 (the default) the boxes sit on the world body;
    with another, on a body of their own welded to the world, whose padding
    against the robot the checker sets to 0 (``model.belief_body``; its
    geometry is dynamic in SceneGraph, which made collision checks about 1.8x
    slower with 227 boxes). The
    default, :func:`belief_box_padding` of ``grid.resolution``, makes a
    configuration the checker calls free touch no cell of the mask as a
    :class:`~drake_belief.systems.motion.RobotCellQuery` on that grid (at its
    default ``max_step``) counts touched cells, so the risk
    (:func:`~drake_belief.systems.motion_risk.motion_collision_probability`)
    counts none of them there. The checker tests configurations (edges at
    ``edge_step_size``); the risk tests a motion at its own samples
    (``query.motion_cells(path).configurations``), so the promise holds for a
    path whose samples the checker calls free.

    Cost: Drake's SceneGraph (pydrake 1.51) keeps a collision-filter entry for
    every pair of proximity geometries, whatever filters are declared and
    whichever bodies they sit on, and copies that table into every context the
    checker makes, so time and memory grow with the square of the number of
    geometries (the README's Performance section gives the figures;
    ``benchmarks/planning_model_scale.py`` measures them). Fewer, merged boxes
    are the only lever; keep their number in the hundreds.

    Args:
        add_robot: adds the robot to the plant and returns its model instances
            (for example ``lambda plant: [AddPanda(plant, visuals="none")]``).
        grid, mask: the belief's grid and the cells to avoid (a bool mask or flat indices).
        boxes: (N, 2, 3) boxes instead of a mask.
        add_environment: adds known fixed geometry (a table...) to the plant.
        edge_step_size, env_collision_padding, self_collision_padding: the
            checker's parameters (a negative self padding tolerates the
            overlaps of a coarse collision model, such as panda_collision.urdf's
            link5 / link7 spheres by about 3 mm with the hand pointing down);
            the environment padding leaves the belief boxes out.
        belief_padding: how far to grow each belief box (m); default
            ``belief_box_padding(grid.resolution)``, or 0 for ``boxes`` given
            without a grid. ``model.belief_padding`` holds the value used.
        merge: merge the boxes first (default True); ``model.boxes`` holds
            the boxes registered.

    Raises:
        InvalidParameterError: neither grid and mask nor boxes; bad boxes (see
            :func:`check_boxes`); an ``edge_step_size`` that is not positive and
            finite, or a padding that is not finite (Drake's checker would end
            the process on these), a ``belief_padding`` that shrinks a box to
            nothing; ``add_robot`` returning no model instance or
            one not in the plant; a ``merge`` that is not a bool.
        InvalidTypeError: ``add_robot`` or ``add_environment`` not callable.
    """
    _check_callable(add_robot, "add_robot")
    _check_callable(add_environment, "add_environment", optional=True)
    step = check_finite_number(edge_step_size, "edge_step_size", positive=True)
    env_padding = check_finite_number(env_collision_padding, "env_collision_padding")
    self_padding = check_finite_number(self_collision_padding, "self_collision_padding")
    if not isinstance(merge, (bool, np.bool_)):
        raise InvalidParameterError(f"merge must be a bool, got {merge!r}")
    if grid is not None and not isinstance(grid, VoxelGrid):
        raise InvalidTypeError(f"grid must be a VoxelGrid, got {type(grid).__name__}")
    if belief_padding is not None:
        padding = check_finite_number(belief_padding, "belief_padding")
    else:
        padding = 0.0 if grid is None else belief_box_padding(grid.resolution)
    if boxes is None:
        if grid is None or mask is None:
            raise InvalidParameterError("give grid and mask, or boxes")
        boxes = cells_to_boxes(grid, mask)
    array = merge_boxes(boxes) if merge else check_boxes(boxes)
    if array.shape[0] and not np.all(array[:, 1] - array[:, 0] > -2.0 * padding):
        raise InvalidParameterError(f"belief_padding {belief_padding!r} shrinks some box to nothing")
    builder = RobotDiagramBuilder(0.0)
    plant = builder.plant()
    instances = list(add_robot(plant))
    if not instances:
        raise InvalidParameterError("add_robot returned no model instance")
    robot_geometry_ids(plant, instances)  # names a bad model instance
    if add_environment is not None:
        add_environment(plant)
    own_body = env_padding != 0.0
    AddBoxObstacles(plant, array, padding=padding, own_body=own_body)
    plant.Finalize()
    diagram = builder.Build()
    # pydrake's stubs give only the CollisionCheckerParams constructor, not the keyword form it binds (and documents).
    checker = SceneGraphCollisionChecker(  # pyright: ignore[reportCallIssue]
        model=diagram,  # pyright: ignore[reportCallIssue]
        robot_model_instances=instances,  # pyright: ignore[reportCallIssue]
        edge_step_size=step,  # pyright: ignore[reportCallIssue]
        env_collision_padding=env_padding,  # pyright: ignore[reportCallIssue]
        self_collision_padding=self_padding,  # pyright: ignore[reportCallIssue]
    )
    belief = plant.world_body()
    if own_body:
        # The belief boxes carry their own padding in their geometry: none of the environment's on top.
        belief = plant.GetBodyByName("belief_box", plant.GetModelInstanceByName("belief_box"))
        for instance in instances:
            for index in plant.GetBodyIndices(instance):
                checker.SetPaddingBetween(index, belief.index(), 0.0)
    return BeliefPlanningModel(checker, instances, array, padding, belief)


__all__ = [
    "AddBoxObstacles",
    "BeliefPlanningModel",
    "BuildBeliefPlanningModel",
    "ThresholdAtPriorWarning",
    "belief_box_padding",
    "belief_obstacle_mask",
    "check_boxes",
    "check_finite_number",
    "merge_boxes",
]
