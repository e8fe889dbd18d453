"""From the object filter's Gaussians to weighted hypotheses with footprints (the paper's Sec. V).

For object i and type t with filter probability P(t) and pose Gaussian
N(mu_t, P_t), N poses (x, y, z, yaw) are drawn and each is voxelised into a
footprint (the cells whose centres lie in one of the type's parts); each sample
is one hypothesis of weight P(t) / N. The types of one object share their
standard-normal draws (common random numbers), so their fused weights differ
by the types' shapes, not by which type happened to get luckier samples.

These are plain draws of the filter's Gaussian. :mod:`drake_belief.sampling`
builds on them: stratified draws, a proposal adapted to the grid's evidence
(with exact importance weights) and sets kept across small moves of the
Gaussian, which is what BeliefFusion uses.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drake_belief._validation import validate_type_gaussians
from drake_belief.belief import ObjectBelief
from drake_belief.errors import InvalidHypothesesError
from drake_belief.objects import ObjectSpec, is_positive_definite
from drake_belief.part_cells import voxelise_parts
from drake_belief.parts import ObjectPart
from drake_belief.poses import pose_to_matrix, wrap_angle
from drake_belief.voxel_grid import VoxelGrid

ArrayLike = np.typing.ArrayLike


def sample_poses(
    mean: ArrayLike,
    covariance: ArrayLike,
    count: int,
    rng: np.random.Generator | None = None,
    standard_normal: ArrayLike | None = None,
) -> np.ndarray:
    """(count, 4) samples of (x, y, z, yaw) from a Gaussian, the yaw wrapped into [-pi, pi).

    With ``standard_normal`` ((count, 4) draws of N(0, I)) the samples are
    ``mean + L z`` for the Cholesky factor L of the covariance, and ``rng`` is not used.

    Raises:
        InvalidHypothesesError: a covariance that is not positive definite.
    """
    mean_array = np.asarray(mean, dtype=np.float64)
    if standard_normal is None:
        standard_normal = np.random.default_rng(rng).standard_normal((count, mean_array.shape[0]))
    try:
        factor = np.linalg.cholesky(np.asarray(covariance, dtype=np.float64))
    except np.linalg.LinAlgError:
        raise InvalidHypothesesError(
            f"pose covariance must be positive definite, got {np.asarray(covariance).tolist()!r}"
        ) from None
    draws = np.asarray(standard_normal, dtype=np.float64)[:count]
    # mean + draws @ L^T, written out column by column: no BLAS product on this hot path.
    samples = np.repeat(mean_array[None], draws.shape[0], axis=0)
    for column in range(factor.shape[1]):
        samples += draws[:, column, None] * factor[:, column]
    samples[:, 3] = wrap_angle(samples[:, 3])
    return samples


def voxelise_boxes(
    grid: VoxelGrid, parts: Sequence[ObjectPart], X_WOs: np.ndarray, _cache: dict | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Footprints of an object made of parts at N poses: :func:`drake_belief.part_cells.voxelise_parts`.

    The name is the historical one: the parts may be of any shape
    (:class:`BoxPart`, :class:`CylinderPart`, ...); for boxes alone the cells of
    :func:`drake_belief.footprints.boxes_footprint` at each pose.

    Returns:
        ``(indices, offsets)``: int64 flat cell indices, sorted and
        duplicate-free per pose; pose n owns ``indices[offsets[n]:offsets[n + 1]]``.

    Raises:
        InvalidGeometryError: poses that are not a finite (N, 4, 4) array.
    """
    return voxelise_parts(grid, parts, X_WOs, _cache)


@dataclass(frozen=True)
class SampledObject:
    """The hypotheses of one object drawn from its Gaussians.

    Attributes:
        belief: the ObjectBelief: hypothesis (type t, sample k) has weight
            P(t) / N, label ``(t, k)``, type ``t`` and pose X_WO.
        poses: (H, 4) the hypotheses' poses (x, y, z, yaw).
    """

    belief: ObjectBelief
    poses: np.ndarray


def checked_gaussians(spec: ObjectSpec, type_probabilities, means, covariances):
    """An object's type probabilities (normalised), means and covariances, checked (see :func:`sample_object`)."""
    probabilities, mean_array, covariance_array = validate_type_gaussians(
        spec.name, len(spec.types), type_probabilities, means, covariances
    )
    count = len(spec.types)
    if not np.all(np.isfinite(mean_array)):
        raise InvalidHypothesesError(f"pose means of object {spec.name!r} must be finite: {mean_array.tolist()}")
    for t in range(count):
        if probabilities[t] > 0 and not is_positive_definite(covariance_array[t]):
            raise InvalidHypothesesError(
                f"pose covariance of type {spec.types[t].name!r} of object {spec.name!r} must be symmetric "
                f"positive definite, got {covariance_array[t].tolist()}"
            )
    return probabilities / probabilities.sum(), mean_array, covariance_array


def sample_object(
    spec: ObjectSpec,
    type_probabilities: ArrayLike,
    means: ArrayLike,
    covariances: ArrayLike,
    grid: VoxelGrid,
    num_samples: int,
    rng: np.random.Generator,
) -> SampledObject:
    """``num_samples`` voxelised pose samples per type of non-zero probability of one object.

    Args:
        spec: the object (validated, see :func:`drake_belief.objects.validate_object_specs`).
        type_probabilities: (T,) P(type t) (normalised here).
        means: (T, 4) pose means; covariances: (T, 4, 4) pose covariances.
        grid: the voxel grid the footprints index.
        num_samples: samples per type.
        rng: the generator; one (num_samples, 4) block of standard normals is
            drawn from it per object, shared by its types.

    Raises:
        InvalidHypothesesError: probabilities that are negative, not finite or
            all zero, shapes that do not fit the object's types, non-finite
            means, or a covariance that is not positive definite (each names
            the object and, where it applies, the type).
    """
    probabilities, mean_array, covariance_array = checked_gaussians(spec, type_probabilities, means, covariances)
    shared_draws = rng.standard_normal((num_samples, 4))
    index_chunks, size_chunks, type_chunks, pose_chunks, matrix_chunks, sampled_types = [], [], [], [], [], []
    weight_chunks = []
    # Types with the same Gaussian (the filter gives every type the same Kalman steps) share their
    # samples and, box by box, their voxelisation.
    shared: dict[bytes, tuple[np.ndarray, np.ndarray, dict]] = {}
    for t, object_type in enumerate(spec.types):
        probability = float(probabilities[t])
        if probability <= 0.0:
            continue
        key = mean_array[t].tobytes() + covariance_array[t].tobytes()
        if key not in shared:
            poses = sample_poses(mean_array[t], covariance_array[t], num_samples, standard_normal=shared_draws)
            shared[key] = (poses, pose_to_matrix(poses), {})
        poses, X_WOs, footprint_cache = shared[key]
        indices, offsets = voxelise_boxes(grid, object_type.parts, X_WOs, footprint_cache)
        index_chunks.append(indices)
        size_chunks.append(np.diff(offsets))
        weight_chunks.append(np.full(num_samples, probability / num_samples))
        type_chunks.append(np.full(num_samples, t, dtype=np.int64))
        pose_chunks.append(poses)
        matrix_chunks.append(X_WOs)
        sampled_types.append(t)
    offsets = np.zeros(sum(c.shape[0] for c in size_chunks) + 1, dtype=np.int64)
    np.cumsum(np.concatenate(size_chunks), out=offsets[1:])

    def make_labels(types=tuple(sampled_types), count=num_samples):  # (t, k), built when first read
        return itertools.chain.from_iterable(zip(itertools.repeat(t, count), range(count)) for t in types)

    belief = ObjectBelief.from_trusted_flat(
        np.concatenate(index_chunks),
        offsets,
        np.concatenate(weight_chunks),
        make_labels,
        spec.name,
        np.concatenate(matrix_chunks),
        np.concatenate(type_chunks),
        grid,
    )
    return SampledObject(belief, np.concatenate(pose_chunks))


def sample_objects(
    specs: Sequence[ObjectSpec],
    type_probabilities: Sequence[ArrayLike],
    means: Sequence[ArrayLike],
    covariances: Sequence[ArrayLike],
    grid: VoxelGrid,
    num_samples: int,
    rng: np.random.Generator | int | None = None,
) -> list[SampledObject]:
    """:func:`sample_object` for every object, in order, from one generator (or seed)."""
    generator = np.random.default_rng(rng)
    return [
        sample_object(spec, type_probabilities[i], means[i], covariances[i], grid, num_samples, generator)
        for i, spec in enumerate(specs)
    ]


__all__ = ["SampledObject", "checked_gaussians", "sample_object", "sample_objects", "sample_poses", "voxelise_boxes"]
