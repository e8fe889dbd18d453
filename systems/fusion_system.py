"""BeliefFusion: the paper's combine-on-demand (:func:`drake_belief.fuse`) as a stateless Drake system.

The object filter's Gaussians become weighted, voxelised pose samples
(:func:`drake_belief.hypotheses.sample_objects`, end of Sec. V), which are fused
with the occupancy grid by :func:`drake_belief.fuse` (Eqn 14 for the object
posterior, Eqns 6 and 10 for the cell posterior). Both outputs are views of the
one :class:`~drake_belief.Posterior`; this module computes no equation.

The samples come from a generator seeded at construction and created afresh
for every computation, so equal inputs give equal outputs, and Drake's cache
keeps them until the object belief changes: an occupancy change alone re-fuses
the cached samples.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort, ValueProducer

from drake_belief.fusion import fuse
from drake_belief.grid import OccupancyGrid, VoxelGrid
from drake_belief.hypotheses import SampledObject, sample_objects
from drake_belief.object_filter import initial_state
from drake_belief.objects import ObjectSpec, validate_object_specs
from drake_belief.systems._checks import check_integer, read_input
from drake_belief.systems.messages import (
    FusionResult,
    ObjectBeliefMessage,
    OccupancyMessage,
    empty_fusion_result,
    posterior_messages,
)

_logger = logging.getLogger(__name__)


@dataclass
class _Hypotheses:
    """The cached samples of one object belief, with the filter's means (for types without samples)."""

    objects: list[SampledObject]
    means: list[np.ndarray]


class BeliefFusion(LeafSystem):
    """Query-time fusion of the object filter and the occupancy grid (no state, no events).

    .. pydrake_system::

        name: BeliefFusion
        input_ports:
        - object_belief (optional)
        - occupancy
        output_ports:
        - object_posterior
        - occupancy_posterior

    ``object_belief`` is ObjectFilter's :class:`~drake_belief.systems.messages.ObjectBeliefMessage`
    (unconnected: the objects' initial Gaussians and type priors); ``occupancy`` is
    OccupancyGridFilter's :class:`~drake_belief.systems.messages.OccupancyMessage` (required).
    Two cache entries: the voxelised samples depend on ``object_belief`` only, the
    fusion on the samples and ``occupancy``; both outputs are views of the fusion.

    ``object_posterior`` is an :class:`~drake_belief.systems.messages.ObjectPosteriorMessage`,
    ``occupancy_posterior`` an :class:`~drake_belief.systems.messages.OccupancyPosteriorMessage`.
    When the evidence rules out every hypothesis of some object, both carry
    ``consistent=False``, a message, and the filter-only belief
    (``fuse(..., on_inconsistent="filter")``); a warning is logged the first time.

    Args:
        objects: the ObjectSpecs, as given to the ObjectFilter.
        grid: the voxel grid of the occupancy filter (a VoxelGrid, or an OccupancyGrid whose grid is taken).
        num_samples: pose samples per object type.
        seed: seed of the pose samples (the same inputs give the same outputs).
        robot_cells_exclude_objects: the cells the robot occupies now cannot
            hold an object (Sec. VI-C): ``fuse(..., robot_cells=...)``.
    """

    def __init__(self, objects: Sequence[ObjectSpec], grid: VoxelGrid | OccupancyGrid, *, num_samples: int = 64,
                 seed: int = 0, robot_cells_exclude_objects: bool = True):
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

        prior = initial_state(self._specs)
        counts = [len(s.types) for s in self._specs]
        self._prior_belief = ObjectBeliefMessage(
            self._specs, [prior.type_probabilities[i, :c] for i, c in enumerate(counts)],
            [prior.means[i, :c] for i, c in enumerate(counts)],
            [prior.covariances[i, :c] for i, c in enumerate(counts)], prior.num_detections)
        self._object_belief_port = self.DeclareAbstractInputPort(
            "object_belief", AbstractValue.Make(self._prior_belief))
        self._occupancy_port = self.DeclareAbstractInputPort(
            "occupancy", AbstractValue.Make(OccupancyMessage(OccupancyGrid(grid), np.zeros(grid.shape, dtype=bool))))
        self._hypotheses_cache = self.DeclareCacheEntry(
            "voxelised pose samples of object_belief",
            ValueProducer(allocate=lambda: AbstractValue.Make(_Hypotheses([], [])), calc=self._CalcHypotheses),
            prerequisites_of_calc={self.input_port_ticket(self._object_belief_port.get_index())})
        placeholder = empty_fusion_result(self._specs, grid)
        self._fusion_cache = self.DeclareCacheEntry(
            "fusion of the samples and occupancy",
            ValueProducer(allocate=lambda: AbstractValue.Make(placeholder), calc=self._CalcFusion),
            prerequisites_of_calc={self._hypotheses_cache.ticket(),
                                   self.input_port_ticket(self._occupancy_port.get_index())})
        fused = {self._fusion_cache.ticket()}
        self._object_posterior_port = self.DeclareAbstractOutputPort(
            "object_posterior", lambda: AbstractValue.Make(placeholder.object_posterior),
            lambda context, out: out.set_value(self.EvalFusion(context).object_posterior), prerequisites_of_calc=fused)
        self._occupancy_posterior_port = self.DeclareAbstractOutputPort(
            "occupancy_posterior", lambda: AbstractValue.Make(placeholder.occupancy_posterior),
            lambda context, out: out.set_value(self.EvalFusion(context).occupancy_posterior),
            prerequisites_of_calc=fused)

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
        """Both outputs at once and the core Posterior (the cached computation)."""
        return self._fusion_cache.Eval(context)

    def _CalcHypotheses(self, context: Context, value: AbstractValue) -> None:
        belief = read_input("BeliefFusion", self._object_belief_port, context, ObjectBeliefMessage,
                            "an ObjectBeliefMessage", error=TypeError) or self._prior_belief
        where = "BeliefFusion input 'object_belief'"
        if [s.name for s in belief.specs] != [s.name for s in self._specs]:
            raise ValueError(f"{where} describes objects {[s.name for s in belief.specs]}, "
                             f"expected {[s.name for s in self._specs]}")
        for theirs, ours in zip(belief.specs, self._specs):
            if [t.name for t in theirs.types] != [t.name for t in ours.types]:
                raise ValueError(f"{where}: object {ours.name!r} has types {[t.name for t in theirs.types]}, "
                                 f"expected {[t.name for t in ours.types]}")
        sampled = sample_objects(self._specs, belief.type_probabilities, belief.means, belief.covariances,
                                 self._grid, self._num_samples, np.random.default_rng(self._seed))
        value.set_value(_Hypotheses(sampled, [np.asarray(m, dtype=np.float64) for m in belief.means]))

    def _CalcFusion(self, context: Context, value: AbstractValue) -> None:
        occupancy = read_input("BeliefFusion", self._occupancy_port, context, OccupancyMessage,
                               "an OccupancyMessage", error=TypeError)
        if occupancy is None:
            raise RuntimeError("BeliefFusion input port 'occupancy' is not connected (connect OccupancyGridFilter)")
        if occupancy.occupancy.grid != self._grid:
            raise ValueError(f"BeliefFusion input 'occupancy' has grid {occupancy.occupancy.grid!r}, "
                             f"expected {self._grid!r}")
        hypotheses = self._hypotheses_cache.Eval(context)
        robot_cells = np.asarray(occupancy.robot_cells, dtype=bool)
        posterior = fuse([s.belief for s in hypotheses.objects], occupancy.occupancy,
                         robot_cells=robot_cells if self._robot_cells_exclude_objects else None,
                         on_inconsistent="filter", rng=np.random.default_rng((self._seed, 1)))
        if not posterior.consistent and not self._warned_inconsistent:
            self._warned_inconsistent = True
            _logger.warning("BeliefFusion: inconsistent evidence, reporting the filter-only belief: %s",
                            posterior.message)
        value.set_value(posterior_messages(self._specs, hypotheses.objects, hypotheses.means, posterior, robot_cells))


__all__ = ["BeliefFusion", "FusionResult"]
