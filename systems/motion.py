"""The grid cells a robot motion sweeps, and those wholly inside the robot along it.

A motion is a joint trajectory (a pydrake ``Trajectory``, or a sequence of
configurations joined by straight lines in joint space). Two cell sets matter
to planning with the belief (``docs/design.md``, "Planning with the belief"):

- **touched** cells, which the robot's collision geometry may meet at some
  instant: a cell counts when its centre is within (sqrt(3)/2)·res (+ the
  sampling slack below) of the geometry, so any cell the geometry reaches into
  counts (conservative). These are the cells whose contents a motion risks
  hitting (:func:`drake_belief.collision_probability`);
- **inside** cells, wholly inside the robot at some sampled instant (centre at
  signed distance <= -(sqrt(3)/2)·res, as ``cells_inside``): the evidence
  that an executed, contact-free motion gives (Sec. VI-C of the paper). They
  are taken at every knot of the motion and wherever the robot has moved half
  a cell since, so a piecewise motion's inside cells are the union of its
  pieces': what ``OccupancyGridFilter`` records between its updates.

**Sampling so that no cell is skipped.** A point p of a body moves, under a
revolute joint k's rate q̇_k, at speed |q̇_k| · dist(p, axis_k), and under a
prismatic one at |q̇_k|. Two bounds of dist(p, axis_k) serve:

- L_k (:func:`displacement_bounds`), configuration independent: the distance
  from joint k's origin to any collision-geometry point outboard of it,
  computed down the kinematic tree with the triangle inequality from the
  fixed joint-frame offsets and each geometry's bounding sphere (its OBB's
  centre and half-diagonal). Between two samples every geometry point
  travels at most D = sum_k L_k |Δq_k|.
- the lever arm r_gk(q) at a sample: the distance from geometry g's bounding
  sphere centre to joint k's axis, plus the sphere's radius, from Drake's
  body poses. Along the piece to the next sample r_gk grows by at most the
  travel of g relative to joint k, which only joints outboard of k cause, so
  by at most D; every point of g then travels at most
  d = max_g sum_k |Δq_k| (r_gk(q) + D) (and at most D).

|Δq_k| is the joint path length between the samples (exact for straight
joint-space segments; the samples include every break time of a piecewise
trajectory). The motion is first split until D <= 8 ``max_step``, then until
d <= ``max_step`` (default res / 2). Any point reached between two samples
then lies within d/2 of its position at one of them, so testing at the
samples with the threshold (sqrt(3)/2)·res + d/2 finds every touched cell.
(For the benchmark's 2 s Panda pass at 2 cm the lever arms cut the samples
from 534 to 396: L_k is the whole arm's reach for the shoulder joints, about
1.26 m, while the hand is about 0.6 m from their axes.)

**The tests at the samples.** ``method="kernel"`` (the default): spheres,
cylinders, boxes, capsules, ``Convex`` shapes (Drake's distance is to their
convex hull) and closed convex ``Mesh`` links (see
``drake_belief.systems.kernel_shapes``) are tested by the compiled sweep of
``drake_belief._cell_sweep``, which computes the signed distance Drake
computes (closed form, or exactly over a polytope's faces and edges) at the
cell centres of each shape's bounding box and capsule, for all samples at
once, from the shapes' world poses at the samples (Drake's kinematics:
``EvalBodyPoseInWorld`` per body, X_BG from the inspector). A cylinder capped
by two balls of its radius (every link of ``panda_collision.urdf``) is one
capsule for the touch test (the same cells for thresholds >= 0). Distances
within 1e-9 m of a threshold are decided by Drake's query, so the cells equal
Drake's. Other shapes (non-convex or open meshes, ellipsoids, half spaces) go
to Drake's point queries (``drake_points_within_distance``, which equals a
query per cell centre), with a warning naming the first geometry of each such
shape kind, as every shape does with ``method="drake"``, the reference path.

Cost (``benchmarks/planning_queries.py``; the README's Performance section
gives its figures): the sampling (Drake's body poses at every sample, driven
from Python) and the kernel (mostly visiting the rows of cells near each shape
at every sample); Drake's point queries (``method="drake"``) are two orders of
magnitude slower for the same cells.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex, RevoluteJoint
from pydrake.trajectories import PiecewisePolynomial, Trajectory

from drake_belief import _cell_sweep, _shape_distance
from drake_belief._workspace import validate_threads
from drake_belief.errors import InvalidParameterError, InvalidTypeError
from drake_belief.systems.kernel_shapes import compile_shapes, kernel_shape, warn_slow_shape
from drake_belief.systems.motion_checks import (
    JOINT_LIMIT_TOLERANCE,
    MAX_SAMPLES,
    as_float,
    check_configuration_shape,
    check_configuration_values,
    check_joint_limit_tolerance,
    check_knot_count,
    check_max_samples,
    check_max_step,
    check_sample_total,
    position_names,
    trajectory_times,
)
from drake_belief.systems.robot_geometry import (
    capsule_shapes,
    displacement_bounds,
    drake_points_within_distance,
    geometry_snapshot,
    robot_geometry_ids,
    within_some_sphere,
)
from drake_belief.voxel_grid import VoxelGrid

_SQRT3_2 = np.sqrt(3.0) / 2.0
_METHODS = ("kernel", "drake")
# ``sample`` first splits a motion by the configuration-independent bound into pieces of this many steps.
_COARSE = 8.0
# Room for the sweep's undecided rows at first (a part with more is swept again with room for all).
_AMBIGUOUS_ROOM = 4096


@dataclass(frozen=True)
class MotionCells:
    """The cells of one motion.

    Attributes:
        touched: bool array of ``grid.shape``: cells the robot's geometry may meet
            at some instant (conservative, see the module docstring).
        inside: bool array of ``grid.shape``: cells wholly inside the robot at some sample.
        times: (S,) the sample times (for a sequence of configurations: their
            index, fractional between them).
        configurations: (S, n) the sampled joint positions.
        max_displacement: the bound d on any geometry point's travel between two samples (m).
        threshold: the distance used for ``touched`` ((sqrt(3)/2)·res + d/2).
    """

    touched: np.ndarray
    inside: np.ndarray
    times: np.ndarray
    configurations: np.ndarray
    max_displacement: float
    threshold: float


class RobotCellQuery:
    """Answers "which cells does the robot touch / fill" at configurations and along motions.

    Args:
        diagram: a Diagram holding ``plant`` and ``scene_graph`` with the
            plant's geometry poses connected (for example a
            ``RobotDiagram`` from ``RobotDiagramBuilder``, whose own plant and
            scene graph are used when those are not given).
        robot_model_instances: the robot's model instances.
        grid: the voxel grid.
        plant, scene_graph: the diagram's plant and scene graph (default:
            ``diagram.plant()`` and ``diagram.scene_graph()``).
        max_step: the largest travel of any geometry point between two samples
            (m); default half a cell.
        joint_limit_tolerance: how far (rad or m) a configuration may lie
            outside the plant's position limits (default
            :data:`JOINT_LIMIT_TOLERANCE`); ``math.inf`` turns the check off.
        max_samples: the most samples one motion may need (default :data:`MAX_SAMPLES`).
        method: ``"kernel"`` (default): spheres, cylinders, boxes, capsules,
            ``Convex`` shapes and closed convex ``Mesh`` shapes are tested by
            the compiled sweep of ``drake_belief._cell_sweep`` (Drake's
            signed distance at every cell of each shape's bounds, all samples
            at once; distances within 1e-9 m of a threshold are decided by
            Drake's query, so the cells equal Drake's), other shapes by Drake's
            point queries (logged once per shape kind); ``"drake"``: every
            shape by Drake's point queries (``drake_points_within_distance``),
            the reference.
        threads: how many threads sweep the robot's shapes at once, in
            parts by link (method ``"kernel"``; default: as many as cast a
            scan's rays, 2 where two cores are available). The cells do not
            depend on it.

    Raises:
        InvalidParameterError: a non-positive ``max_step``, a negative or NaN
            ``joint_limit_tolerance``, a ``max_samples`` that is not a positive
            integer, an unknown ``method``, a ``threads`` that is not an int
            from 1 to 64, or an unsupported robot joint.
        InvalidParameterError: a model instance that is not in the plant.
    """

    def __init__(
        self,
        diagram,
        robot_model_instances: Sequence[ModelInstanceIndex],
        grid: VoxelGrid,
        *,
        plant: MultibodyPlant | None = None,
        scene_graph=None,
        max_step: float | None = None,
        joint_limit_tolerance: float = JOINT_LIMIT_TOLERANCE,
        max_samples: int = MAX_SAMPLES,
        method: str = "kernel",
        threads: int | None = None,
    ):
        if method not in _METHODS:
            raise InvalidParameterError(f"method must be one of {_METHODS}, got {method!r}")
        self._threads = validate_threads(threads)
        if not isinstance(grid, VoxelGrid):
            raise InvalidTypeError(f"grid must be a VoxelGrid, got {type(grid).__name__}")
        if plant is None and not callable(getattr(diagram, "plant", None)):
            raise InvalidTypeError(
                f"diagram must be a RobotDiagram (or give plant and scene_graph), got {type(diagram).__name__}"
            )
        if plant is not None and not isinstance(plant, MultibodyPlant):
            raise InvalidTypeError(f"plant must be a MultibodyPlant, got {type(plant).__name__}")
        self._plant = plant if plant is not None else diagram.plant()
        self._scene_graph = scene_graph if scene_graph is not None else diagram.scene_graph()
        self._grid = grid
        self._instances = list(robot_model_instances)
        self._ids = robot_geometry_ids(self._plant, self._instances)
        self._max_step = check_max_step(max_step, grid.resolution)
        tolerance = check_joint_limit_tolerance(joint_limit_tolerance)
        self._max_samples = check_max_samples(max_samples)
        self._lower_limits = np.asarray(self._plant.GetPositionLowerLimits(), dtype=np.float64) - tolerance
        self._upper_limits = np.asarray(self._plant.GetPositionUpperLimits(), dtype=np.float64) + tolerance
        self._position_names = position_names(self._plant)
        self._inside_step = 0.5 * grid.resolution
        self._context = diagram.CreateDefaultContext()
        self._plant_context = self._plant.GetMyMutableContextFromRoot(self._context)
        self._scene_graph_context = self._scene_graph.GetMyContextFromRoot(self._context)
        inspector = self._scene_graph.model_inspector()
        self._bounds = displacement_bounds(self._plant, inspector, self._instances)
        # A bounding sphere per robot geometry, in its body's frame: a cheap test of "near the grid".
        bodies, centres, radii = [], [], []
        for geometry_id in self._ids:
            obb = inspector.GetObbInGeometryFrame(geometry_id)
            if obb is None:
                raise InvalidParameterError(f"robot geometry {inspector.GetName(geometry_id)!r} is unbounded")
            bodies.append(int(self._plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id)).index()))
            centres.append(inspector.GetPoseInFrame(geometry_id).multiply(obb.pose().translation()))
            radii.append(float(np.linalg.norm(obb.half_width())))
        self._sphere_bodies = bodies
        self._sphere_centres_B = np.array(centres).reshape(-1, 3)
        self._sphere_radii = np.array(radii)
        # The compiled kernel's shapes (method "kernel"): primitives and convex polytopes, each with its
        # body and the pose in it of the kernel's frame; the others go to Drake's queries, said once.
        self._method = method
        fast, shapes = [], []
        for g, geometry_id in enumerate(self._ids if method == "kernel" else []):
            shape = inspector.GetShape(geometry_id)
            compiled, reason = kernel_shape(shape)
            if compiled is None:
                warn_slow_shape(shape, inspector.GetName(geometry_id), reason)
            else:
                fast.append(g)
                shapes.append(compiled)
        self._slow = np.array([g for g in range(len(self._ids)) if g not in set(fast)], dtype=np.int64)
        self._fast = np.array(fast, dtype=np.int64)
        self._fast_ids = [self._ids[g] for g in fast]
        self._kinds, self._params, X_GS, self._hulls = compile_shapes(shapes)
        # Robot joints for the configuration-dependent bound of ``sample``: for each position k, its
        # joint's kind, child frame and axis, and which geometries it moves (A[g, k]).
        positions = self._plant.num_positions()
        self._revolute = np.zeros(positions, dtype=bool)
        self._prismatic = np.zeros(positions, dtype=bool)
        self._axes_M = np.zeros((positions, 3))
        self._X_CM = np.tile(np.eye(4)[:3], (positions, 1, 1))
        joint_bodies = np.zeros(positions, dtype=np.int64)
        self._moves = np.zeros((len(bodies), positions), dtype=bool)
        for k in np.flatnonzero(self._bounds):
            joint = next(
                j
                for j in (self._plant.get_joint(i) for i in self._plant.GetJointIndices())
                if j.num_positions() == 1 and j.position_start() == k
            )
            outboard = {int(b) for b in self._plant.GetBodiesKinematicallyAffectedBy([joint.index()])}
            self._moves[:, k] = [b in outboard for b in bodies]
            if joint.type_name() == "revolute":
                self._revolute[k] = True
                self._axes_M[k] = cast(RevoluteJoint, joint).revolute_axis()
                self._X_CM[k] = joint.frame_on_child().GetFixedPoseInBodyFrame().GetAsMatrix34()
                joint_bodies[k] = int(joint.child_body().index())
            else:
                self._prismatic[k] = True
        self._pose_bodies = sorted(set(bodies) | {int(b) for b in joint_bodies[self._revolute]})
        self._pose_body_objects = [self._plant.get_body(BodyIndex(b)) for b in self._pose_bodies]
        self._shape_body = np.array([self._pose_bodies.index(bodies[g]) for g in fast], dtype=np.int64)
        self._sphere_pose = np.array([self._pose_bodies.index(b) for b in bodies], dtype=np.int64)
        self._joint_pose = np.array(
            [self._pose_bodies.index(b) if r else 0 for b, r in zip(joint_bodies, self._revolute)], dtype=np.int64
        )
        X_BG = np.array([inspector.GetPoseInFrame(self._ids[g]).GetAsMatrix34() for g in fast]).reshape(-1, 3, 4)
        # X_BS = X_BG X_GS: the kernel's frame of each shape in its body.
        self._X_BG = np.concatenate(
            [X_BG[:, :, :3] @ X_GS[:, :, :3], (X_BG[:, :, :3] @ X_GS[:, :, 3:]) + X_BG[:, :, 3:]], axis=2
        )
        self._touch_shapes = capsule_shapes(self._kinds, self._params, self._X_BG, [bodies[g] for g in fast])

    @property
    def grid(self) -> VoxelGrid:
        return self._grid

    @property
    def plant(self) -> MultibodyPlant:
        return self._plant

    @property
    def robot_model_instances(self) -> list[ModelInstanceIndex]:
        """The robot's model instances (in the order given)."""
        return list(self._instances)

    @property
    def scene_graph(self):
        """The scene graph holding the plant's geometry (its inspector gives the robot's shapes)."""
        return self._scene_graph

    @property
    def displacement_bounds(self) -> np.ndarray:
        """L_k of :func:`displacement_bounds` (m per unit of each position)."""
        return self._bounds

    def check_configurations(self, values: ArrayLike, name: str) -> np.ndarray:
        """``values`` as a float64 (N, num_positions) array: one configuration (a vector) or a stack of them.

        Raises:
            InvalidParameterError: not numbers, none (an empty stack), not of
                the plant's number of positions, not finite, or outside the
                position limits by more than the tolerance (the message names
                ``name``, and the joint and value).
        """
        array = check_configuration_shape(values, name, self._plant.num_positions())
        self._check_values(array, name)
        return array

    def check_configuration(self, value: ArrayLike, name: str) -> np.ndarray:
        """``value`` as a float64 (num_positions,) array: exactly one configuration, checked as above."""
        array = self.check_configurations(value, name)
        if array.shape[0] != 1:
            raise InvalidParameterError(f"{name} must be one configuration, got shape {np.shape(value)}")
        return array[0]

    def _check_values(self, array: np.ndarray, name: str, times: np.ndarray | None = None) -> None:
        """Raise unless every row of (N, n) ``array`` is finite and within the widened position limits."""
        check_configuration_values(array, name, self._lower_limits, self._upper_limits, self._position_names, times)

    def sample(self, motion) -> tuple[np.ndarray, np.ndarray, float]:
        """(times, configurations, max displacement) of ``motion``, sampled as the module docstring says."""
        times, configurations, displacement, _, _ = self._sample(motion)
        return times, configurations, displacement

    def _body_poses(self, configurations: np.ndarray) -> np.ndarray:
        """(S, B, 3, 4) world poses of the bodies the queries need, at each configuration (Drake's kinematics)."""
        X_WB = np.empty((configurations.shape[0], len(self._pose_bodies), 3, 4))
        for s, q in enumerate(configurations):
            self._set_positions(q)
            for b, body in enumerate(self._pose_body_objects):
                X_WB[s, b] = self._plant.EvalBodyPoseInWorld(self._plant_context, body).GetAsMatrix34()
        return X_WB

    def _lever_arms(self, X_WB: np.ndarray) -> np.ndarray:
        """(S, G, n) r[s, g, k]: how far a point of geometry g moves per unit of position k, at sample s.

        Revolute k moving g: the distance from g's bounding-sphere centre to
        joint k's axis plus the sphere's radius; prismatic k moving g: 1; else 0.
        """
        return _shape_distance.lever_arms(
            np.ascontiguousarray(X_WB),
            self._sphere_pose,
            self._sphere_centres_B,
            self._sphere_radii,
            self._joint_pose,
            self._X_CM,
            self._axes_M,
            self._moves,
            self._revolute,
            self._prismatic,
        )

    def _steps(self, q: np.ndarray, arms: np.ndarray) -> np.ndarray:
        """(S - 1,) bound on any geometry point's travel between consecutive samples (module docstring)."""
        if q.shape[0] < 2:
            return np.zeros(0)
        delta = np.abs(np.diff(q, axis=0))
        conservative = delta @ self._bounds
        # Over an interval, a lever arm grows by at most the travel of the geometry relative to the joint,
        # which outboard joints cause and the conservative bound covers.
        grown = arms[:-1] + conservative[:, None, None] * (self._moves & self._revolute[None, :])[None]
        return np.minimum(conservative, np.einsum("sgk,sk->sg", grown, delta).max(axis=1, initial=0.0))

    def _sample(self, motion) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
        """``sample``, with the body poses at the samples (``_body_poses``) and the (S - 1,) step bounds."""
        n = self._plant.num_positions()
        if isinstance(motion, Trajectory):
            times = trajectory_times(motion, n, self._max_samples)
            trajectory = motion
            name = "the trajectory"
        else:
            knots = self.check_configurations(motion, "configurations")
            check_knot_count(knots.shape[0], self._max_samples)
            if knots.shape[0] == 1:
                return np.zeros(1), knots, 0.0, self._body_poses(knots), np.zeros(0)
            times = np.arange(knots.shape[0], dtype=np.float64)
            trajectory = PiecewisePolynomial.FirstOrderHold(times, knots.T)
            name = "configurations"

        def evaluate(t):
            # Every value Drake will be given is checked first (a NaN would abort the process in SetPositions).
            t = np.asarray(t, dtype=np.float64)
            values = np.asarray(trajectory.vector_values(t.tolist())).T.reshape(-1, n)
            self._check_values(values, name, t)
            return values

        def split(times, q, step, limit):
            long = np.flatnonzero(step > limit)
            if long.size == 0:
                return times, q, False
            # Split each long interval into as many pieces as its bound asks for, counted before allocating.
            wanted = np.ceil(step[long] / limit)
            total = float(times.shape[0] + np.sum(wanted - 1.0))
            check_sample_total(total, self._max_samples, name, limit)
            pieces = wanted.astype(int)
            new_times = np.concatenate(
                [times[i] + (times[i + 1] - times[i]) * np.arange(1, m) / m for i, m in zip(long, pieces)]
            )
            times = np.union1d(times, new_times)
            return times, evaluate(times), True

        q = evaluate(times)
        # First by the configuration-independent bound, to pieces of at most 8 steps (no kinematics needed) ...
        for _ in range(40):
            times, q, again = split(times, q, np.abs(np.diff(q, axis=0)) @ self._bounds, _COARSE * self._max_step)
            if not again:
                break
        # ... then by the lever arms at each piece's start, until every piece is at most max_step.
        X_WB = self._body_poses(q)
        arms = self._lever_arms(X_WB)
        for _ in range(40):
            new_times, new_q, again = split(times, q, self._steps(q, arms), self._max_step)
            if not again:
                break
            fresh = ~np.isin(new_times, times)
            X_fresh = self._body_poses(new_q[fresh])
            poses = np.empty((new_times.shape[0],) + X_WB.shape[1:])
            poses[fresh] = X_fresh
            poses[~fresh] = X_WB
            lever = np.empty((new_times.shape[0],) + arms.shape[1:])
            lever[fresh] = self._lever_arms(X_fresh)
            lever[~fresh] = arms
            times, q, X_WB, arms = new_times, new_q, poses, lever
        steps = self._steps(q, arms)
        return times, q, float(steps.max(initial=0.0)), X_WB, steps

    def _set_positions(self, q: np.ndarray) -> None:
        # Every caller checked q; a non-finite one here would end the process (Drake's DRAKE_DEMAND).
        assert np.all(np.isfinite(q))
        # pydrake's stubs type vector arguments as ndarray[float64, ...], which no array matches.
        self._plant.SetPositions(self._plant_context, q)  # pyright: ignore[reportArgumentType]

    def _geometry_spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """World centres (G, 3) and radii (G,) of spheres bounding each robot geometry, now."""
        poses = self._plant.get_body_poses_output_port().Eval(self._plant_context)
        rotations = np.array([poses[b].rotation().matrix() for b in self._sphere_bodies])
        translations = np.array([poses[b].translation() for b in self._sphere_bodies])
        centres = np.einsum("gij,gj->gi", rotations, self._sphere_centres_B) + translations
        return centres, self._sphere_radii

    def _candidates(self, lower, upper, exclude):
        """(K, 3) indices of cells whose centres lie in some box [lower_g, upper_g], not in ``exclude``."""
        grid = self._grid
        shape = np.array(grid.shape)
        # grid.index_range_of_box, for every box at once.
        begin = np.clip(np.ceil((lower - grid.origin) / grid.resolution - 0.5 - 1e-9), 0, shape).astype(np.int64)
        end = np.clip(np.floor((upper - grid.origin) / grid.resolution - 0.5 + 1e-9) + 1, 0, shape).astype(np.int64)
        boxes = np.flatnonzero(np.all(end > begin, axis=1))
        if boxes.size == 0:
            return np.zeros((0, 3), dtype=np.int64)
        mask = np.zeros(grid.shape, dtype=bool)
        for g in boxes:
            mask[begin[g, 0] : end[g, 0], begin[g, 1] : end[g, 1], begin[g, 2] : end[g, 2]] = True
        mask &= ~exclude
        return np.argwhere(mask)

    def cells_at(self, q, *, threshold: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(touched, inside) bool masks at one configuration (touched at (sqrt(3)/2)·res unless given)."""
        q_checked = self.check_configuration(q, "q")
        limit = _SQRT3_2 * self._grid.resolution if threshold is None else as_float(threshold)
        if not np.isfinite(limit):
            raise InvalidParameterError(f"threshold must be finite, got {threshold!r}")
        return self._cells(q_checked.reshape(1, -1), limit, np.ones(1, dtype=bool))

    def _cells(
        self, configurations: np.ndarray, threshold: float, take_inside: np.ndarray, X_WB=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(touched, inside) over the configurations: touched at ``threshold``, inside at the ``take_inside`` ones."""
        touched = np.zeros(self._grid.shape, dtype=bool)
        inside = np.zeros(self._grid.shape, dtype=bool)
        if self._fast.size:
            self._kernel_cells(configurations, threshold, take_inside, touched, inside, X_WB)
        if self._slow.size:
            for q, take in zip(configurations, take_inside):
                self._accumulate(q, touched, inside if take else None, threshold, self._slow)
        return touched, inside

    def _shape_poses(self, X_WB: np.ndarray) -> np.ndarray:
        """(S, G, 3, 4) world poses X_WG of the kernel's shapes, from the body poses of ``_body_poses``."""
        X_WB = X_WB[:, self._shape_body]
        R_WB, p_WB = X_WB[..., :3], X_WB[..., 3]
        X_WG = np.empty((X_WB.shape[0], self._fast.size, 3, 4))
        X_WG[..., :3] = R_WB @ self._X_BG[:, :, :3]
        X_WG[..., 3] = (R_WB @ self._X_BG[:, :, 3:])[..., 0] + p_WB
        return X_WG

    def _kernel_cells(self, configurations, threshold, take_inside, touched, inside, X_WB=None) -> None:
        """Add the kernel shapes' cells to the empty ``touched`` and ``inside`` (flat views are written in place)."""
        grid = self._grid
        X_WG = self._shape_poses(self._body_poses(configurations) if X_WB is None else X_WB)
        depth = -_SQRT3_2 * grid.resolution
        flat_touched, flat_inside = touched.reshape(-1), inside.reshape(-1)
        # Capsules in place of capped cylinders: the same cells for thresholds >= 0 (see ``capsule_shapes``).
        touch = self._touch_shapes if threshold >= 0.0 else (np.arange(self._kinds.size), self._kinds, self._params)
        arguments = (np.asarray(grid.shape, dtype=np.int64), np.asarray(grid.origin, dtype=np.float64))
        arguments += (
            float(grid.resolution),
            float(threshold),
            depth,
            np.ascontiguousarray(take_inside, dtype=np.bool_),
        )
        inside_shapes = (np.arange(self._kinds.size), self._kinds, self._params)  # (shape g has pose g)
        rows = _cell_sweep.sweep_cells_shared(
            X_WG,
            touch,
            inside_shapes,
            arguments,
            flat_touched,
            flat_inside,
            self._hulls.arrays(),
            self._threads,
            _AMBIGUOUS_ROOM,
        )
        # Distances within 1e-9 m of a threshold: Drake's query decides, as in the reference.
        open_rows = rows[np.where(rows[:, 2] == 0, ~flat_touched[rows[:, 1]], ~flat_inside[rows[:, 1]])]
        for sample in np.unique(open_rows[:, 0]):
            mine = open_rows[open_rows[:, 0] == sample]
            self._set_positions(configurations[sample])
            query_object = self._scene_graph.get_query_output_port().Eval(self._scene_graph_context)
            for test, mask, limit in ((0, flat_touched, threshold), (1, flat_inside, depth)):
                cells = mine[mine[:, 2] == test, 1]
                if cells.size:
                    near = drake_points_within_distance(
                        query_object, self._fast_ids, grid.flat_cell_center(cells), limit
                    )
                    mask[cells[near]] = True

    def _accumulate(self, q, touched, inside, threshold, geometries=None):
        """Drake's point queries (the reference path): add the cells of ``geometries`` (indices; default all)."""
        if not self._ids:
            return
        geometries = np.arange(len(self._ids)) if geometries is None else geometries
        ids = [self._ids[g] for g in geometries]
        self._set_positions(q)
        centres, radii = self._geometry_spheres()
        centres, radii = centres[geometries], radii[geometries]
        reach = radii + threshold
        touch_candidates = self._candidates(centres - reach[:, None], centres + reach[:, None], touched)
        touch_points = self._grid.cell_center(touch_candidates)
        # Only cells within some geometry's bounding sphere (+ the threshold) can be within the threshold of it.
        keep = within_some_sphere(touch_points, centres, reach)
        touch_candidates, touch_points = touch_candidates[keep], touch_points[keep]
        if touch_candidates.shape[0] == 0 and inside is None:
            return  # nothing of the robot is near the grid's remaining cells
        query_object = self._scene_graph.get_query_output_port().Eval(self._scene_graph_context)
        snapshot = geometry_snapshot(query_object, ids)
        if touch_candidates.shape[0]:
            near = drake_points_within_distance(query_object, ids, touch_points, threshold, snapshot=snapshot)
            touched[tuple(touch_candidates[near].T)] = True
        if inside is None:
            return
        # A cell wholly inside the robot has its centre at least ``depth`` inside some geometry's sphere.
        depth = _SQRT3_2 * self._grid.resolution
        shrunk = radii - depth
        deep_enough = shrunk > 0
        if not np.any(deep_enough):
            return
        centres, shrunk = centres[deep_enough], shrunk[deep_enough]
        inside_candidates = self._candidates(centres - shrunk[:, None], centres + shrunk[:, None], inside)
        inside_points = self._grid.cell_center(inside_candidates)
        keep = within_some_sphere(inside_points, centres, shrunk)
        if np.any(keep):
            deep = drake_points_within_distance(query_object, ids, inside_points[keep], -depth, snapshot=snapshot)
            found = inside_candidates[keep][deep]
            inside[tuple(found.T)] = True

    def motion_cells(self, motion) -> MotionCells:
        """The touched and inside cells of a motion (a ``Trajectory`` or a sequence of configurations).

        Raises:
            InvalidParameterError: a trajectory or configurations whose size differs
                from the plant's positions (the size is named), an empty stack of
                configurations, a non-finite value or one outside the position
                limits (the joint and value are named), non-finite trajectory
                times, or a motion that would need more than ``max_samples``
                samples (the count is named).
        """
        times, configurations, displacement, X_WB, between = self._sample(motion)
        threshold = _SQRT3_2 * self._grid.resolution + 0.5 * displacement
        steps = np.r_[0.0, between]
        # Inside cells are evidence at any subset of instants: they are taken again only once the
        # robot has moved by half a cell since the last time (sound, and half the queries), and at
        # every knot (start, end, break times), so that a piecewise motion's inside cells are the
        # union of its pieces' (the occupancy filter records a motion piece by piece).
        if isinstance(motion, Trajectory):
            knots = np.isin(times, trajectory_times(motion, self._plant.num_positions(), self._max_samples))
        else:
            knots = np.isin(times, np.arange(round(float(times[-1])) + 1))
        take_inside = np.zeros(configurations.shape[0], dtype=bool)
        travelled = np.inf
        for s, step in enumerate(steps):
            travelled += step
            if travelled >= self._inside_step or knots[s]:
                take_inside[s] = True
                travelled = 0.0
        touched, inside = self._cells(configurations, threshold, take_inside, X_WB)
        for array in (touched, inside, times, configurations):
            array.setflags(write=False)
        return MotionCells(touched, inside, times, configurations, displacement, threshold)


__all__ = [
    "MotionCells",
    "RobotCellQuery",
]
