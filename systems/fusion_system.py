"""BeliefFusion: the paper's combine-on-demand, as a stateless Drake system.

The object filter's Gaussians are turned into weighted pose samples (end of
Sec. V): for object i and type t with filter probability P(t) and pose
Gaussian N(mu_t, P_t), N poses are drawn and each is voxelised into a
footprint; each sample is one hypothesis of weight P(t) / N. The samples of
all objects are fused with the occupancy grid by :func:`drake_belief.fuse`
(Eqn 14 for the object posterior, Eqns 6 and 10 for the cell posterior).

The samples come from a generator seeded at construction and created afresh
for every computation, so equal inputs give equal outputs, and Drake's cache
can keep the result until an input changes.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort, ValueProducer

from drake_belief.belief import ObjectBelief
from drake_belief.errors import InconsistentEvidenceError
from drake_belief.footprints import boxes_footprints
from drake_belief.fusion import fuse
from drake_belief.grid import OccupancyGrid, VoxelGrid
from drake_belief.systems._checks import check_integer, read_input
from drake_belief.systems.messages import (
    ObjectBeliefMessage,
    ObjectPosteriorMessage,
    ObjectSpec,
    OccupancyMessage,
    OccupancyPosteriorMessage,
    circular_mean_pose,
    pose_to_matrix,
    type_mean_poses,
    wrap_angle,
)
from drake_belief.systems.object_filter import belief_message, initial_state, validate_object_specs

_logger = logging.getLogger(__name__)


@dataclass
class FusionResult:
    """Both outputs of one fusion (the value of BeliefFusion's cache entry)."""

    object_posterior: ObjectPosteriorMessage
    occupancy_posterior: OccupancyPosteriorMessage


# -- pure helpers ----------------------------------------------------------------------------------
def sample_poses(
    mean: np.ndarray, covariance: np.ndarray, count: int, rng: np.random.Generator,
    standard_normal: np.ndarray | None = None,
) -> np.ndarray:
    """(count, 4) samples of (x, y, z, yaw) from a Gaussian, the yaw wrapped into [-pi, pi).

    With ``standard_normal`` ((count, 4) draws of N(0, I)) the samples are
    ``mean + L z`` for the Cholesky factor L of the covariance, and ``rng`` is
    not used: the types of one object share these draws (common random
    numbers), so their fused weights differ by the types' shapes, not by which
    type happened to get luckier samples.
    """
    mean_array = np.asarray(mean, dtype=np.float64)
    if standard_normal is None:
        standard_normal = rng.standard_normal((count, mean_array.shape[0]))
    factor = np.linalg.cholesky(np.asarray(covariance, dtype=np.float64))
    samples = mean_array + np.asarray(standard_normal, dtype=np.float64)[:count] @ factor.T
    samples[:, 3] = wrap_angle(samples[:, 3])
    return samples


def sampled_object_beliefs(
    belief: ObjectBeliefMessage, grid: VoxelGrid, num_samples: int, rng: np.random.Generator
) -> list[ObjectBelief]:
    """One ObjectBelief per object: ``num_samples`` voxelised pose samples per type of non-zero probability.

    Each sample has filter weight P(type) / num_samples and carries its type
    index (``types``), its X_WO (``poses``) and, as its label, (type, sample).
    """
    return [object_belief for object_belief, _ in _sample_objects(belief, grid, num_samples, rng)]


def _sample_objects(
    belief: ObjectBeliefMessage, grid: VoxelGrid, num_samples: int, rng: np.random.Generator
) -> list[tuple[ObjectBelief, np.ndarray]]:
    """Per object, the ObjectBelief of :func:`sampled_object_beliefs` and its (H, 4) samples (x, y, z, yaw)."""
    result = []
    for i, spec in enumerate(belief.specs):
        index_chunks, size_chunks, weight_chunks, type_chunks, pose_chunks, matrix_chunks = [], [], [], [], [], []
        labels = []
        shared_draws = rng.standard_normal((num_samples, 4))
        for t, object_type in enumerate(spec.types):
            probability = float(belief.type_probabilities[i][t])
            if probability <= 0.0:
                continue
            poses = sample_poses(belief.means[i][t], belief.covariances[i][t], num_samples, rng,
                                 standard_normal=shared_draws)
            X_WOs = pose_to_matrix(poses)
            indices, offsets = boxes_footprints(grid, [part.size for part in object_type.parts],
                                                [part.X_OB for part in object_type.parts], X_WOs)
            index_chunks.append(indices)
            size_chunks.append(np.diff(offsets))
            weight_chunks.append(np.full(num_samples, probability / num_samples))
            type_chunks.append(np.full(num_samples, t, dtype=np.int64))
            pose_chunks.append(poses)
            matrix_chunks.append(X_WOs)
            labels.extend((t, k) for k in range(num_samples))
        offsets = np.zeros(sum(c.shape[0] for c in size_chunks) + 1, dtype=np.int64)
        if size_chunks:
            np.cumsum(np.concatenate(size_chunks), out=offsets[1:])
        object_belief = ObjectBelief.from_flat(
            np.concatenate(index_chunks) if index_chunks else np.zeros(0, dtype=np.int64), offsets,
            np.concatenate(weight_chunks) if weight_chunks else np.zeros(0), labels=labels, name=spec.name,
            poses=np.concatenate(matrix_chunks) if matrix_chunks else np.zeros((0, 4, 4)),
            types=np.concatenate(type_chunks) if type_chunks else np.zeros(0, dtype=np.int64),
        )
        result.append((object_belief, np.concatenate(pose_chunks) if pose_chunks else np.zeros((0, 4))))
    return result


def with_robot_cells_excluded(occupancy: OccupancyGrid, robot_cells: np.ndarray) -> OccupancyGrid:
    """A copy of the grid in which the robot's current cells count as swept (they hold no object)."""
    if not np.any(robot_cells):
        return occupancy
    excluded = occupancy.copy()
    excluded.mark_swept(np.asarray(robot_cells, dtype=bool))
    return excluded


def _type_cell_maps(grid: VoxelGrid, belief: ObjectBelief, probabilities: np.ndarray, num_types: int) -> np.ndarray:
    """(num_types, num_cells) float64: P(object covers cell j with type t), from hypothesis probabilities."""
    sizes = belief.footprint_sizes
    keys = np.repeat(belief.types, sizes) * grid.num_cells + belief.footprint_indices
    values = np.bincount(keys, weights=np.repeat(probabilities, sizes), minlength=num_types * grid.num_cells)
    return values.reshape(num_types, grid.num_cells)


def fuse_beliefs(
    specs: tuple[ObjectSpec, ...],
    grid: VoxelGrid,
    belief: ObjectBeliefMessage,
    occupancy: OccupancyMessage,
    *,
    num_samples: int,
    seed: int,
    robot_cells_exclude_objects: bool = True,
) -> FusionResult:
    """Fuse the filters' outputs: the whole computation of :class:`BeliefFusion`.

    Raises nothing on inconsistent evidence: the result then has
    ``consistent=False``, a message, and the filter-only belief.
    """
    rng = np.random.default_rng(seed)
    sampled = _sample_objects(belief, grid, num_samples, rng)
    beliefs = [object_belief for object_belief, _ in sampled]
    robot_cells = np.asarray(occupancy.robot_cells, dtype=bool)
    grid_probabilities = occupancy.occupancy.fusion_probabilities()
    evidence = occupancy.occupancy
    evidence_probabilities = grid_probabilities
    if robot_cells_exclude_objects and np.any(robot_cells):
        evidence = with_robot_cells_excluded(occupancy.occupancy, robot_cells)
        # What evidence.fusion_probabilities() gives: the robot's cells count as swept.
        evidence_probabilities = np.where(robot_cells, evidence.swept_occupancy, grid_probabilities)
    consistent, message = True, ""
    try:
        posterior = fuse(beliefs, evidence, rng=rng)
        probabilities = [p.probabilities for p in posterior.objects]
    except InconsistentEvidenceError as error:
        consistent, message = False, str(error)
        probabilities = [b.probabilities for b in beliefs]

    names = tuple(spec.name for spec in specs)
    type_probabilities, sample_poses_list, sample_types, sample_weights = [], [], [], []
    mean_poses, type_mean_poses_list = [], []
    object_cells = np.zeros((len(specs),) + grid.shape, dtype=np.float32)
    object_type_cells = []
    for i, (spec, (object_belief, poses), weights) in enumerate(zip(specs, sampled, probabilities)):
        types = object_belief.types
        weights = np.array(weights, dtype=np.float64)
        type_probabilities.append(np.bincount(types, weights=weights, minlength=len(spec.types)))
        sample_poses_list.append(poses)
        sample_types.append(types.copy())
        sample_weights.append(weights)
        mean_poses.append(circular_mean_pose(poses, weights))
        type_mean_poses_list.append(type_mean_poses(poses, types, weights, belief.means[i]))
        per_type = _type_cell_maps(grid, object_belief, weights, len(spec.types))
        # min(., 1) guards rounding above 1 (the sum over one object's hypotheses is a probability).
        object_cells[i] = np.minimum(per_type.sum(axis=0), 1.0).reshape(grid.shape)
        object_type_cells.append(np.minimum(per_type, 1.0).reshape((len(spec.types),) + grid.shape)
                                 .astype(np.float32))
    # Eqns 6 and 10: P(occupied) = s_j + p_j (1 - s_j), s_j the probability that some object is there.
    object_total = np.minimum(object_cells.sum(axis=0, dtype=np.float64), 1.0)
    occupied = object_total + evidence_probabilities * (1.0 - object_total)
    return FusionResult(
        object_posterior=ObjectPosteriorMessage(
            names=names,
            type_probabilities=type_probabilities,
            sample_poses=sample_poses_list,
            sample_types=sample_types,
            sample_weights=sample_weights,
            mean_poses=mean_poses,
            consistent=consistent,
            message=message,
            type_mean_poses=type_mean_poses_list,
        ),
        occupancy_posterior=OccupancyPosteriorMessage(
            grid=grid,
            occupied=occupied,
            object_cells=object_cells,
            object_type_cells=object_type_cells,
            robot_cells=robot_cells.copy(),
            observed=np.array(occupancy.occupancy.observed, copy=True),
            grid_probabilities=grid_probabilities,
            consistent=consistent,
            message=message,
            swept=np.array(occupancy.occupancy.swept, copy=True),
        ),
    )


def empty_result(specs: tuple[ObjectSpec, ...], grid: VoxelGrid) -> FusionResult:
    """A placeholder of the right types (what the ports allocate)."""
    zeros = np.zeros(grid.shape)
    return FusionResult(
        ObjectPosteriorMessage(
            names=tuple(s.name for s in specs),
            type_probabilities=[np.asarray(s.type_prior, dtype=np.float64) / np.sum(s.type_prior) for s in specs],
            sample_poses=[np.zeros((0, 4)) for _ in specs],
            sample_types=[np.zeros(0, dtype=np.int64) for _ in specs],
            sample_weights=[np.zeros(0) for _ in specs],
            mean_poses=[np.asarray(s.initial_pose, dtype=np.float64) for s in specs],
        ),
        OccupancyPosteriorMessage(
            grid=grid,
            occupied=zeros,
            object_cells=np.zeros((len(specs),) + grid.shape, dtype=np.float32),
            object_type_cells=[np.zeros((len(s.types),) + grid.shape, dtype=np.float32) for s in specs],
            robot_cells=np.zeros(grid.shape, dtype=bool),
            observed=np.zeros(grid.shape, dtype=bool),
            grid_probabilities=zeros,
        ),
    )


# -- the system ------------------------------------------------------------------------------------
class BeliefFusion(LeafSystem):
    """Query-time fusion of the object filter and the occupancy grid (no state, no events).

    .. pydrake_system::

        name: BeliefFusion
        input_ports:
        - object_belief
        - occupancy
        output_ports:
        - object_posterior
        - occupancy_posterior

    ``object_belief`` is ObjectFilter's
    :class:`~drake_belief.systems.messages.ObjectBeliefMessage` (an unconnected
    port means the filter's prior: the objects' initial Gaussians and type
    priors); ``occupancy`` is OccupancyGridFilter's
    :class:`~drake_belief.systems.messages.OccupancyMessage` (required). Both
    outputs come from one cached computation, which depends on the two inputs
    only: evaluating an output twice without an input change fuses once.

    ``object_posterior`` is an :class:`~drake_belief.systems.messages.ObjectPosteriorMessage`,
    ``occupancy_posterior`` an :class:`~drake_belief.systems.messages.OccupancyPosteriorMessage`.
    When the evidence rules out every hypothesis of some object (e.g. the grid
    says free wherever the filter puts it), both carry ``consistent=False``, a
    message, and the filter-only belief; a warning is logged the first time.

    Args:
        objects: the ObjectSpecs, as given to the ObjectFilter.
        grid: the voxel grid of the occupancy filter (a VoxelGrid, or an
            OccupancyGrid whose grid is taken).
        num_samples: pose samples per object type.
        seed: seed of the pose samples (the same inputs give the same outputs).
        robot_cells_exclude_objects: the cells the robot occupies now cannot
            hold an object (Sec. VI-C): fusion treats them as swept.
    """

    def __init__(
        self,
        objects: Sequence[ObjectSpec],
        grid: VoxelGrid | OccupancyGrid,
        *,
        num_samples: int = 64,
        seed: int = 0,
        robot_cells_exclude_objects: bool = True,
    ):
        super().__init__()
        self._specs = validate_object_specs(objects)
        if isinstance(grid, OccupancyGrid):
            grid = grid.grid
        if not isinstance(grid, VoxelGrid):
            raise TypeError(f"grid must be a VoxelGrid or OccupancyGrid, got {type(grid).__name__}")
        self._grid = grid
        self._num_samples = check_integer(num_samples, "num_samples", 1)
        self._seed = check_integer(seed, "seed", 0)
        self._robot_cells_exclude_objects = bool(robot_cells_exclude_objects)
        self._warned_inconsistent = False  # logging only; not state

        self._prior_belief = belief_message(self._specs, initial_state(self._specs))
        self._object_belief_port = self.DeclareAbstractInputPort(
            "object_belief", AbstractValue.Make(self._prior_belief))
        self._occupancy_port = self.DeclareAbstractInputPort(
            "occupancy", AbstractValue.Make(OccupancyMessage(OccupancyGrid(grid), np.zeros(grid.shape, dtype=bool))))
        inputs = {
            self.input_port_ticket(self._object_belief_port.get_index()),
            self.input_port_ticket(self._occupancy_port.get_index()),
        }
        placeholder = empty_result(self._specs, grid)
        self._fusion_cache = self.DeclareCacheEntry(
            "fusion of object_belief and occupancy",
            ValueProducer(allocate=lambda: AbstractValue.Make(placeholder), calc=self._CalcFusion),
            prerequisites_of_calc=inputs,
        )
        self._object_posterior_port = self.DeclareAbstractOutputPort(
            "object_posterior", lambda: AbstractValue.Make(placeholder.object_posterior),
            self._CalcObjectPosterior, prerequisites_of_calc=inputs)
        self._occupancy_posterior_port = self.DeclareAbstractOutputPort(
            "occupancy_posterior", lambda: AbstractValue.Make(placeholder.occupancy_posterior),
            self._CalcOccupancyPosterior, prerequisites_of_calc=inputs)

    @property
    def grid(self) -> VoxelGrid:
        return self._grid

    @property
    def objects(self) -> tuple[ObjectSpec, ...]:
        return self._specs

    def get_object_belief_input_port(self) -> InputPort:
        return self._object_belief_port

    def get_occupancy_input_port(self) -> InputPort:
        return self._occupancy_port

    def get_object_posterior_output_port(self) -> OutputPort:
        return self._object_posterior_port

    def get_occupancy_posterior_output_port(self) -> OutputPort:
        return self._occupancy_posterior_port

    def EvalFusion(self, context: Context) -> FusionResult:
        """Both outputs at once (the cached computation)."""
        return self._fusion_cache.Eval(context)

    def _read_inputs(self, context: Context) -> tuple[ObjectBeliefMessage, OccupancyMessage]:
        occupancy = read_input("BeliefFusion", self._occupancy_port, context, OccupancyMessage,
                               "an OccupancyMessage", error=TypeError)
        if occupancy is None:
            raise RuntimeError("BeliefFusion input port 'occupancy' is not connected (connect OccupancyGridFilter)")
        if occupancy.occupancy.grid != self._grid:
            raise ValueError(
                f"BeliefFusion input 'occupancy' has grid {occupancy.occupancy.grid!r}, expected {self._grid!r}"
            )
        belief = read_input("BeliefFusion", self._object_belief_port, context, ObjectBeliefMessage,
                            "an ObjectBeliefMessage", error=TypeError)
        if belief is None:
            belief = self._prior_belief
        self._check_belief_matches_objects(belief)
        return belief, occupancy

    def _check_belief_matches_objects(self, belief: ObjectBeliefMessage) -> None:
        """The incoming belief is of this system's objects: same names, same types (names and counts)."""
        where = "BeliefFusion input 'object_belief'"
        if tuple(s.name for s in belief.specs) != tuple(s.name for s in self._specs):
            raise ValueError(
                f"{where} describes objects {[s.name for s in belief.specs]}, "
                f"expected {[s.name for s in self._specs]}"
            )
        for i, (theirs, ours) in enumerate(zip(belief.specs, self._specs)):
            their_types, our_types = [t.name for t in theirs.types], [t.name for t in ours.types]
            if their_types != our_types:
                raise ValueError(
                    f"{where}: object {ours.name!r} has types {their_types}, expected {our_types}")
            count = len(our_types)
            shapes = (np.shape(belief.type_probabilities[i]), np.shape(belief.means[i]),
                      np.shape(belief.covariances[i]))
            if shapes != ((count,), (count, 4), (count, 4, 4)):
                raise ValueError(
                    f"{where}: object {ours.name!r} has {count} types, but its type probabilities, means and "
                    f"covariances have shapes {shapes}")

    def _CalcFusion(self, context: Context, value: AbstractValue) -> None:
        belief, occupancy = self._read_inputs(context)
        result = fuse_beliefs(self._specs, self._grid, belief, occupancy, num_samples=self._num_samples,
                              seed=self._seed, robot_cells_exclude_objects=self._robot_cells_exclude_objects)
        if not result.object_posterior.consistent and not self._warned_inconsistent:
            self._warned_inconsistent = True
            _logger.warning("BeliefFusion: inconsistent evidence, reporting the filter-only belief: %s",
                            result.object_posterior.message)
        value.set_value(result)

    def _CalcObjectPosterior(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._fusion_cache.Eval(context).object_posterior)

    def _CalcOccupancyPosterior(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._fusion_cache.Eval(context).occupancy_posterior)


__all__ = ["BeliefFusion", "FusionResult", "fuse_beliefs", "sample_poses", "sampled_object_beliefs"]
