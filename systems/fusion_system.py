"""BeliefFusion: the paper's combine-on-demand (:func:`drake_belief.fuse`) as a Drake system.

The object filter's Gaussians become weighted, voxelised pose samples
(:func:`drake_belief.sampling.draw_sample_set`, end of Sec. V), which are fused
with the occupancy grid by :func:`drake_belief.fuse` (Eqn 14 for the object
posterior, Eqns 6 and 10 for the cell posterior). Both outputs are views of the
one :class:`~drake_belief.Posterior`; this module computes no equation.

The sample sets are kept: the system's one abstract state holds each object's
:class:`~drake_belief.sampling.PoseSampleSet`, stored by a per-step (and a
forced) unrestricted update from the set the outputs used. A kept set serves
while the filter's Gaussians stay within the tolerance of
:class:`~drake_belief.sampling.SamplingOptions` (``redraw_mean_mahalanobis``,
``redraw_covariance_ratio``) of the Gaussians it was drawn for: the same poses
and footprints, re-weighted to the new Gaussian
(:func:`~drake_belief.sampling.reweighted`), so a plan scored on a set is judged
on that set. Beyond the tolerance (or with no set stored yet) a set is drawn
afresh, seeded from the system's seed and the Gaussians
(:func:`~drake_belief.sampling.sample_set_seed`) and adapted to the grid's
evidence at that moment. A change of the grid redraws a kept set only when it
leaves the set unrepresentative (``SamplingOptions.redraw_ess_fraction``:
:meth:`~drake_belief.sampling.SamplingOptions.unrepresentative`). Equal states
and inputs give equal outputs.

An object whose pose the filter knows only coarsely can instead be given a
dense pose belief (``dense_objects={"train": DensePoseOptions(yaw_bins=16)}``):
a :class:`~drake_belief.DensePoseBelief` over every anchor cell of the grid for
each (type, yaw bin) pair, its prior the filter's Gaussian per type times the
type probability (:func:`drake_belief._typed_dense.typed_dense_belief`), fused by FFT
correlation (:func:`drake_belief.fuse_dense`) instead of over pose samples.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    AbstractStateIndex,
    Context,
    InputPort,
    LeafSystem,
    OutputPort,
    State,
    ValueProducer,
)

from drake_belief._typed_dense import object_type_templates, typed_dense_belief
from drake_belief._validation import is_real
from drake_belief.dense import template_extents
from drake_belief.errors import InvalidGeometryError, InvalidParameterError, InvalidTypeError, MissingPortError
from drake_belief.fusion import fuse
from drake_belief.grid import OccupancyGrid
from drake_belief.hypotheses import SampledObject
from drake_belief.object_filter import initial_state
from drake_belief.objects import ObjectSpec, validate_object_specs
from drake_belief.posterior import Posterior
from drake_belief.sampling import PoseSampleSet, SamplingOptions, draw_sample_set, reweighted, sample_set_seed
from drake_belief.systems._checks import check_integer, read_input
from drake_belief.systems.messages import (
    DenseHypotheses,
    FusionResult,
    ObjectBeliefMessage,
    OccupancyMessage,
    empty_fusion_result,
    posterior_messages,
)
from drake_belief.voxel_grid import VoxelGrid

_logger = logging.getLogger(__name__)

# Untracked matter in space nobody has seen, as a Poisson process of lumps per cubic metre (each lump
# occupies its cell): a contact set's cell without evidence holds stuff with 1 - exp(-density res^3)
# (``fuse(..., contact_stuff_prior=...)``; docs/design.md, "Contact sets"). One lump per cubic metre: a
# workspace whose matter is the believed objects and known geometry, but for a rare unknown thing.
DEFAULT_CONTACT_STUFF_DENSITY = 1.0


def contact_stuff_prior(density: float | None, grid: VoxelGrid) -> float | None:
    """The per-cell stuff prior 1 - exp(-density res^3) of ``density`` lumps per cubic metre (None: None).

    Raises:
        InvalidParameterError: a density that is not a positive finite number, nor None.
    """
    if density is None:
        return None
    if not (is_real(density) and math.isfinite(float(density)) and float(density) > 0.0):
        raise InvalidParameterError(
            f"contact_stuff_density must be a positive finite number (per cubic metre) or None, got {density!r}"
        )
    return float(-math.expm1(-float(density) * grid.resolution**3))


@dataclass(frozen=True)
class DensePoseOptions:
    """BeliefFusion's option for an object whose pose the filter knows only coarsely: a dense pose belief.

    The object's belief becomes a :class:`~drake_belief.DensePoseBelief` over
    every anchor cell of the grid for each (type, yaw bin) pair: bin
    ``t * yaw_bins + k`` is type t at yaw ``2 pi k / yaw_bins``, its template the
    union of the type's boxes' cells at that yaw
    (:func:`drake_belief._typed_dense.object_type_templates`).

    Attributes:
        yaw_bins: number of yaw bins per type (a positive integer).
        support_stddevs: the prior is zero where the object's centre is
            farther than this many (per-axis) standard deviations from the
            filter's mean, so that the object is fused jointly only with
            objects that can reach the cells it may cover (an unbounded
            Gaussian would touch every object on the grid); None keeps the
            whole Gaussian. See :func:`drake_belief._typed_dense.typed_dense_belief`.

    Raises:
        InvalidParameterError: ``yaw_bins`` not a positive integer, or
            ``support_stddevs`` neither None nor positive and finite (names it).
    """

    yaw_bins: int = 16
    support_stddevs: float | None = 5.0

    def __post_init__(self):
        value = self.yaw_bins
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InvalidParameterError(f"DensePoseOptions.yaw_bins must be a positive integer, got {value!r}")
        object.__setattr__(self, "yaw_bins", int(value))
        cutoff = self.support_stddevs
        if cutoff is not None:
            if (
                isinstance(cutoff, bool)
                or not isinstance(cutoff, (int, float, np.integer, np.floating))
                or not math.isfinite(cutoff)
                or cutoff <= 0
            ):
                raise InvalidParameterError(
                    f"DensePoseOptions.support_stddevs must be None or positive and finite, got {cutoff!r}"
                )
            object.__setattr__(self, "support_stddevs", float(cutoff))


@dataclass
class _DenseTemplates:
    """What a dense object's beliefs share: templates per (type, yaw) bin, their centres, the yaws."""

    templates: np.ndarray
    centers: np.ndarray
    yaws: np.ndarray
    support_stddevs: float | None


@dataclass
class _Hypotheses:
    """The cached hypotheses of one object belief (samples, or a dense belief per dense object), with the
    filter's means (for types without samples)."""

    objects: list[SampledObject | DenseHypotheses]
    means: list[np.ndarray]
    sets: tuple[PoseSampleSet | None, ...] = ()


@dataclass(frozen=True)
class _SampleSets:
    """BeliefFusion's state: each object's kept pose-sample set (None: none yet, or a dense object)."""

    sets: tuple[PoseSampleSet | None, ...]


class BeliefFusion(LeafSystem):
    """Query-time fusion of the object filter and the occupancy grid; its state is the kept sample sets.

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
    Two cache entries: the sample sets depend on ``object_belief``, the kept sets
    (the state) and, when a set is drawn, ``occupancy``; the fusion on the sets
    and ``occupancy``; both outputs are views of the fusion. A per-step and a
    forced unrestricted update store the sets the outputs used (module docstring).

    ``object_posterior`` is an :class:`~drake_belief.systems.messages.ObjectPosteriorMessage`,
    ``occupancy_posterior`` an :class:`~drake_belief.systems.messages.OccupancyPosteriorMessage`.
    The message's ``contact_sets`` (link contacts, kept by the occupancy
    filter) are passed on as ``fuse(..., contact_sets=...)``, with the stuff
    prior of ``contact_stuff_density`` for their cells without evidence
    (docs/design.md, "Contact sets").
    When the evidence rules out every hypothesis of some object, or the
    contact sets cannot all hold (every cell known free and no hypothesis
    reaching one), both carry ``consistent=False``, a message, and the
    filter-only belief (``fuse(..., on_inconsistent="filter")``); a warning is
    logged the first time, and :attr:`inconsistent_count` counts such fusions.

    Args:
        objects: the ObjectSpecs, as given to the ObjectFilter.
        grid: the voxel grid of the occupancy filter (a VoxelGrid, or an OccupancyGrid whose grid is taken).
        num_samples: pose samples per object type (an adapted set may hold up to
            ``SamplingOptions.max_sample_factor`` times as many, where fewer cannot represent the posterior).
        seed: seed of the pose samples (the same state and inputs give the same outputs).
        sampling: :class:`~drake_belief.sampling.SamplingOptions`: the
            proposal's adaptation to the grid and the tolerance within which
            a kept sample set serves a moved Gaussian (default: its defaults).
        contact_stuff_density: untracked matter in unseen space, lumps per
            cubic metre (default :data:`DEFAULT_CONTACT_STUFF_DENSITY`): a
            contact set's cell without evidence holds stuff with
            1 - exp(-density res^3) (:func:`contact_stuff_prior`, passed as
            ``fuse(..., contact_stuff_prior=...)``); None: the grid's prior,
            the literal model. Used only with contact sets (link contacts), so
            point contacts are unaffected.
        robot_cells_exclude_objects: the cells the robot occupies now cannot
            hold an object (Sec. VI-C): ``fuse(..., robot_cells=...)``.
        dense_objects: optional mapping from object name to
            :class:`DensePoseOptions`: those objects get a dense pose belief
            (see the module docstring) instead of pose samples. Their entries
            in ``object_posterior`` hold the fused type probabilities (summed
            over each type's bins), the mean pose and each type's mean pose
            under the dense posterior (circular mean yaw over the bins; the
            filter's mean for a type with no posterior mass), and empty
            sample arrays (``sample_poses`` (0, 4), ``sample_types`` and
            ``sample_weights`` (0,)); their ``object_type_cells`` are each
            type's bins convolved with their templates
            (:func:`drake_belief._typed_dense.bin_group_overlaps`). The filter's
            position and yaw variances are used per axis; cross-covariances
            are dropped (:func:`drake_belief._typed_dense.typed_dense_belief`).

    Raises:
        InvalidParameterError: a ``contact_stuff_density`` that is not a
            positive finite number nor None;
            ``dense_objects`` not a mapping, or naming an
            unknown object (the message names it and lists the objects).
        TypeError: a ``dense_objects`` value that is not a DensePoseOptions.
        InvalidGeometryError: a dense object's type whose template (at some
            yaw bin) does not fit the grid (names the object and the type).
    """

    def __init__(
        self,
        objects: Sequence[ObjectSpec],
        grid: VoxelGrid | OccupancyGrid,
        *,
        num_samples: int = 64,
        seed: int = 0,
        robot_cells_exclude_objects: bool = True,
        dense_objects: Mapping[str, DensePoseOptions] | None = None,
        sampling: SamplingOptions | None = None,
        contact_stuff_density: float | None = DEFAULT_CONTACT_STUFF_DENSITY,
    ):
        super().__init__()
        self._specs = validate_object_specs(objects)
        if isinstance(grid, OccupancyGrid):
            grid = grid.grid
        if not isinstance(grid, VoxelGrid):
            raise InvalidTypeError(f"grid must be a VoxelGrid or OccupancyGrid, got {type(grid).__name__}")
        self._grid = grid
        self._contact_stuff_prior = contact_stuff_prior(contact_stuff_density, grid)
        self._num_samples = check_integer(num_samples, "num_samples", 1)
        self._seed = check_integer(seed, "seed", 0)
        self._robot_cells_exclude_objects = bool(robot_cells_exclude_objects)
        self._dense = self._dense_templates(dense_objects)
        sampling = SamplingOptions() if sampling is None else sampling
        if not isinstance(sampling, SamplingOptions):
            raise InvalidTypeError(f"sampling must be SamplingOptions, got {type(sampling).__name__}")
        self._sampling = sampling
        self._warned_inconsistent = False  # logging only; not state
        self._inconsistent_count = 0  # a diagnostic only; not state
        self._kept_samples: dict[int, tuple] = {}  # per object: the last (set, Gaussians, re-weighed set); not state

        prior = initial_state(self._specs)
        counts = [len(s.types) for s in self._specs]
        self._prior_belief = ObjectBeliefMessage(
            self._specs,
            [prior.type_probabilities[i, :c] for i, c in enumerate(counts)],
            [prior.means[i, :c] for i, c in enumerate(counts)],
            [prior.covariances[i, :c] for i, c in enumerate(counts)],
            prior.num_detections,
        )
        self._object_belief_port = self.DeclareAbstractInputPort(
            "object_belief", AbstractValue.Make(self._prior_belief)
        )
        self._occupancy_port = self.DeclareAbstractInputPort(
            "occupancy", AbstractValue.Make(OccupancyMessage(OccupancyGrid(grid), np.zeros(grid.shape, dtype=bool)))
        )
        # An int, as pydrake's stubs of get_abstract_state take it (the ticket below takes an AbstractStateIndex).
        self._state_index = int(
            self.DeclareAbstractState(AbstractValue.Make(_SampleSets(tuple(None for _ in self._specs))))
        )
        self.DeclarePerStepUnrestrictedUpdateEvent(self._UpdateSampleSets)
        self.DeclareForcedUnrestrictedUpdateEvent(self._UpdateSampleSets)
        self._hypotheses_cache = self.DeclareCacheEntry(
            "voxelised pose samples of object_belief",
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            ValueProducer(allocate=lambda: AbstractValue.Make(_Hypotheses([], [])), calc=self._CalcHypotheses),  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={
                self.input_port_ticket(self._object_belief_port.get_index()),
                self.input_port_ticket(self._occupancy_port.get_index()),
                self.abstract_state_ticket(AbstractStateIndex(self._state_index)),
            },
        )
        placeholder = empty_fusion_result(self._specs, grid)
        self._fusion_cache = self.DeclareCacheEntry(
            "fusion of the samples and occupancy",
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            ValueProducer(allocate=lambda: AbstractValue.Make(placeholder), calc=self._CalcFusion),  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={
                self._hypotheses_cache.ticket(),
                self.input_port_ticket(self._occupancy_port.get_index()),
            },
        )
        fused = {self._fusion_cache.ticket()}
        self._object_posterior_port = self.DeclareAbstractOutputPort(
            "object_posterior",
            lambda: AbstractValue.Make(placeholder.object_posterior),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._CalcObjectPosterior,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc=fused,
        )
        self._occupancy_posterior_port = self.DeclareAbstractOutputPort(
            "occupancy_posterior",
            lambda: AbstractValue.Make(placeholder.occupancy_posterior),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._CalcOccupancyPosterior,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc=fused,
        )

    def _dense_templates(self, dense_objects) -> dict[int, _DenseTemplates]:
        """Validate ``dense_objects`` and build each dense object's templates (object index -> templates)."""
        if dense_objects is None:
            return {}
        if not isinstance(dense_objects, Mapping):
            raise InvalidParameterError(
                f"dense_objects must be a mapping from object name to DensePoseOptions, got "
                f"{type(dense_objects).__name__}"
            )
        names = [s.name for s in self._specs]
        for name, options in dense_objects.items():
            if name not in names:
                raise InvalidParameterError(f"dense_objects names unknown object {name!r}; the objects are {names}")
            if not isinstance(options, DensePoseOptions):
                raise InvalidTypeError(
                    f"dense_objects[{name!r}] must be a DensePoseOptions, got {type(options).__name__}"
                )
        result = {}
        for name, options in dense_objects.items():
            index = names.index(name)
            spec = self._specs[index]
            templates, centers, yaws = object_type_templates(spec.types, self._grid.resolution, options.yaw_bins)
            extents = template_extents(templates)
            too_big = np.any(extents > np.array(self._grid.shape), axis=1)
            if np.any(too_big):
                b = int(np.argmax(too_big))
                raise InvalidGeometryError(
                    f"dense_objects[{name!r}]: type {spec.types[b // yaws.size].name!r} at yaw "
                    f"{float(yaws[b % yaws.size]):.4g} spans {tuple(int(v) for v in extents[b])} cells, more than "
                    f"the grid {self._grid.shape}"
                )
            for array in (templates, centers, yaws):
                array.setflags(write=False)
            result[index] = _DenseTemplates(templates, centers, yaws, options.support_stddevs)
        return result

    @property
    def grid(self) -> VoxelGrid:
        return self._grid

    @property
    def sampling(self) -> SamplingOptions:
        return self._sampling

    def get_sample_sets(self, context: Context) -> tuple[PoseSampleSet | None, ...]:
        """The kept sample set of each object in a context's state (None: none yet, or a dense object)."""
        return cast(_SampleSets, context.get_abstract_state(self._state_index).get_value()).sets

    def _UpdateSampleSets(self, context: Context, state: State) -> None:
        hypotheses = cast(_Hypotheses, self._hypotheses_cache.Eval(context))
        state.get_mutable_abstract_state(self._state_index).set_value(_SampleSets(hypotheses.sets))

    @property
    def contact_stuff_prior(self) -> float | None:
        """The per-cell stuff prior given to ``fuse`` for the contact sets' cells without evidence (None: the
        grid's prior), from ``contact_stuff_density``."""
        return self._contact_stuff_prior

    @property
    def inconsistent_count(self) -> int:
        """How many fusions so far (over every context) found the evidence inconsistent (a diagnostic, not state)."""
        return self._inconsistent_count

    @property
    def dense_objects(self) -> tuple[str, ...]:
        """Names of the objects with a dense pose belief, in object order."""
        return tuple(self._specs[i].name for i in sorted(self._dense))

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
        return cast(FusionResult, self._fusion_cache.Eval(context))

    def EvalPosterior(self, context: Context) -> Posterior:
        """The core :class:`~drake_belief.posterior.Posterior` of the fusion: what every planning query takes.

        ``EvalFusion(context).posterior`` (the same cached object). ``context``
        is this system's context, or the root context of a diagram that holds
        it (a simulator's ``get_context()``), whose subcontext is then taken.

        Raises:
            InvalidParameterError: a context that is neither this system's nor
                the root context of a diagram that holds it.
        """
        try:
            self.ValidateContext(context)
            mine = context
        except RuntimeError:
            try:
                mine = self.GetMyContextFromRoot(context)
            except RuntimeError:
                raise InvalidParameterError(
                    f"context must be BeliefFusion {self.get_name()!r}'s context or the root context of a diagram "
                    "that holds it"
                ) from None
        posterior = self.EvalFusion(mine).posterior
        assert posterior is not None  # the fusion always sets it
        return posterior

    def _CalcObjectPosterior(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self.EvalFusion(context).object_posterior)

    def _CalcOccupancyPosterior(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self.EvalFusion(context).occupancy_posterior)

    def _CalcHypotheses(self, context: Context, value: AbstractValue) -> None:
        belief = (
            read_input(
                "BeliefFusion",
                self._object_belief_port,
                context,
                ObjectBeliefMessage,
                "an ObjectBeliefMessage",
                error=TypeError,
            )
            or self._prior_belief
        )
        where = "BeliefFusion input 'object_belief'"
        if [s.name for s in belief.specs] != [s.name for s in self._specs]:
            raise InvalidParameterError(
                f"{where} describes objects {[s.name for s in belief.specs]}, expected {[s.name for s in self._specs]}"
            )
        for theirs, ours in zip(belief.specs, self._specs):
            if [t.name for t in theirs.types] != [t.name for t in ours.types]:
                raise InvalidParameterError(
                    f"{where}: object {ours.name!r} has types {[t.name for t in theirs.types]}, "
                    f"expected {[t.name for t in ours.types]}"
                )
        occupancy = read_input(
            "BeliefFusion", self._occupancy_port, context, OccupancyMessage, "an OccupancyMessage", error=TypeError
        )
        kept = self.get_sample_sets(context)
        sets: list[PoseSampleSet | None] = [None] * len(self._specs)
        sampled = {}
        for i, spec in enumerate(self._specs):
            if i in self._dense:
                continue
            probabilities, means, covariances = belief.type_probabilities[i], belief.means[i], belief.covariances[i]
            stored = kept[i] if i < len(kept) else None
            grid_now = occupancy.occupancy if occupancy is not None and occupancy.occupancy.grid == self._grid else None
            robot_cells = None
            if grid_now is not None and occupancy is not None and self._robot_cells_exclude_objects:
                robot_cells = occupancy.robot_cells
            kept_sample = None if stored is None else self._kept_sample(i, stored, probabilities, means, covariances)
            if stored is not None and kept_sample is not None:
                if grid_now is None or not self._sampling.unrepresentative(
                    kept_sample, grid_now, robot_cells, self._num_samples
                ):
                    sets[i], sampled[i] = stored, kept_sample
                    continue
            drawn = draw_sample_set(
                spec,
                probabilities,
                means,
                covariances,
                self._grid,
                self._num_samples,
                sample_set_seed(self._seed, i, probabilities, means, covariances),
                occupancy=grid_now,
                robot_cells=robot_cells,
                options=self._sampling,
            )
            sets[i], sampled[i] = drawn, drawn.sampled
        hypotheses = []
        for i, spec in enumerate(self._specs):
            dense = self._dense.get(i)
            if dense is None:
                hypotheses.append(sampled[i])
            else:
                dense_belief = typed_dense_belief(
                    dense.templates,
                    dense.centers,
                    dense.yaws,
                    self._grid,
                    belief.type_probabilities[i],
                    belief.means[i],
                    belief.covariances[i],
                    name=spec.name,
                    support_stddevs=dense.support_stddevs,
                )
                hypotheses.append(DenseHypotheses(dense_belief, dense.centers, dense.yaws, len(spec.types)))
        means = [np.asarray(m, dtype=np.float64) for m in belief.means]
        value.set_value(_Hypotheses(hypotheses, means, tuple(sets)))

    def _kept_sample(self, i: int, stored: PoseSampleSet, probabilities, means, covariances) -> SampledObject | None:
        """The kept set re-weighed for these Gaussians (:func:`~drake_belief.sampling.reweighted`), or None when
        they moved beyond the tolerance (:meth:`~drake_belief.sampling.SamplingOptions.moved`).

        A function of the set and the Gaussians alone, so the last answer per object is kept and given again
        for the same set and equal Gaussians (an occupancy change with an unchanged object belief).
        """
        key = tuple(np.asarray(a, dtype=np.float64).tobytes() for a in (probabilities, means, covariances))
        last = self._kept_samples.get(i)
        if last is not None and last[0] is stored and last[1] == key:
            return last[2]
        kept = None
        if not self._sampling.moved(stored, probabilities, means, covariances):
            kept = reweighted(stored, probabilities, means, covariances)
        self._kept_samples[i] = (stored, key, kept)  # a cache of a pure function, not state
        return kept

    def _CalcFusion(self, context: Context, value: AbstractValue) -> None:
        occupancy = read_input(
            "BeliefFusion", self._occupancy_port, context, OccupancyMessage, "an OccupancyMessage", error=TypeError
        )
        if occupancy is None:
            raise MissingPortError("BeliefFusion input port 'occupancy' is not connected (connect OccupancyGridFilter)")
        if occupancy.occupancy.grid != self._grid:
            raise InvalidParameterError(
                f"BeliefFusion input 'occupancy' has grid {occupancy.occupancy.grid!r}, expected {self._grid!r}"
            )
        hypotheses = cast(_Hypotheses, self._hypotheses_cache.Eval(context))
        robot_cells = np.asarray(occupancy.robot_cells, dtype=bool)
        posterior = fuse(
            [s.belief for s in hypotheses.objects],
            occupancy.occupancy,
            robot_cells=robot_cells if self._robot_cells_exclude_objects else None,
            contact_sets=list(occupancy.contact_sets) or None,
            contact_stuff_prior=self._contact_stuff_prior,
            on_inconsistent="filter",
            rng=np.random.default_rng((self._seed, 1)),
        )
        if not posterior.consistent:
            self._inconsistent_count += 1
        if not posterior.consistent and not self._warned_inconsistent:
            self._warned_inconsistent = True
            _logger.warning(
                "BeliefFusion: inconsistent evidence, reporting the filter-only belief: %s", posterior.message
            )
        value.set_value(posterior_messages(self._specs, hypotheses.objects, hypotheses.means, posterior, robot_cells))


__all__ = [
    "DEFAULT_CONTACT_STUFF_DENSITY",
    "BeliefFusion",
    "DenseHypotheses",
    "DensePoseOptions",
    "FusionResult",
    "SamplingOptions",
    "contact_stuff_prior",
]
