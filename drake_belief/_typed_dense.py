"""Dense pose beliefs of multi-part object types from the object filter's Gaussians (private to the package).

What :class:`drake_belief.systems.BeliefFusion` needs for its ``dense_objects``:
one voxel template per (type, yaw) bin (:func:`object_type_templates`), a
prior from each type's Gaussian and probability (:func:`typed_dense_belief`,
with :func:`wrapped_normal_weights` over the yaw bins), and the per-type cell
maps of the fused posterior (:func:`bin_group_overlaps`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from drake_belief._dense_kernels import convolve_templates
from drake_belief._validation import validate_resolution_and_yaws, validate_type_gaussians
from drake_belief.dense import DensePoseBelief, gaussian_pose_prior
from drake_belief.dense_fusion import DenseObjectPosterior
from drake_belief.errors import InvalidGeometryError, InvalidHypothesesError, InvalidParameterError
from drake_belief.part_cells import part_bounding_points, voxelise_parts
from drake_belief.poses import pose_to_matrix
from drake_belief.voxel_grid import VoxelGrid

ArrayLike = np.typing.ArrayLike

# Where the object frame's origin sits inside its anchor-side cell while voxelising a type (in cells, per axis):
# a quarter cell off the centre, so that no axis-aligned face of a box centred on the origin lies on a cell
# centre (a box of n cells along an axis then covers exactly n cells, as box_templates arranges by parity).
_OBJECT_ORIGIN_PHASE = 0.75


def object_type_templates(
    types: Sequence, resolution: float, yaws: int | ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voxel templates of several object types (each a union of parts) at K yaws, one bin per (type, yaw).

    Each type's parts (boxes, cylinders, spheres, capsules, meshes) are voxelised
    together, at the object pose (0, 0, 0, yaw), by
    :func:`drake_belief.part_cells.voxelise_parts` (a cell is covered when its
    centre lies in some part) on a local grid
    whose cells are those of the world grid shifted so that the object frame's
    origin lies a quarter cell off a cell centre; each template is the union
    of the type's parts' cells, shifted so that its lowest covered cell on
    each axis is 0, and all are padded to one common shape. Bin ``b = t * K + k``
    is type t at ``yaws[k]``.

    Args:
        types: the :class:`~drake_belief.ObjectType` s (each with one or more parts).
        resolution: the grid's cell edge in metres.
        yaws: the yaw of each bin in radians, or a bin count K for yaws ``2 pi k / K``.

    Returns:
        ``(templates, centers, yaw_values)``: bool (T * K, tx, ty, tz); (T * K, 3)
        the object frame's origin relative to the centre of the anchor cell, in
        metres (in hypothesis (b, a) the object is at
        ``(grid.cell_center(a) + centers[b], yaw_values[b % K])``, and covers the
        cells of ``templates[b]`` at ``a``); (K,) the yaws.

    Raises:
        InvalidGeometryError: no types, a type without parts, a bad resolution,
            no yaws or a non-finite yaw, a type that covers no cell centre.
    """
    type_list = tuple(types)
    if not type_list:
        raise InvalidGeometryError("types is empty: a dense object needs at least one type")
    res, yaw_array = validate_resolution_and_yaws(resolution, yaws)
    cell_sets, lows = [], []
    for object_type in type_list:
        parts = tuple(object_type.parts)
        if not parts:
            raise InvalidGeometryError(f"object type {object_type.name!r} has no parts")
        # Every part's farthest bounding point from the object origin bounds the type at any yaw (about z).
        reach = np.zeros(3)
        for part in parts:
            points = part_bounding_points(part)
            reach[:2] = np.maximum(reach[:2], np.hypot(points[:, 0], points[:, 1]).max())
            reach[2] = max(reach[2], float(np.abs(points[:, 2]).max()))
        margin = np.ceil(reach / res).astype(np.int64) + 2
        local = VoxelGrid(tuple(int(v) for v in 2 * margin + 1), res, (0.0, 0.0, 0.0))
        origin = (margin + _OBJECT_ORIGIN_PHASE) * res  # the object origin in the local grid
        X_WOs = pose_to_matrix(np.column_stack([np.tile(origin, (yaw_array.size, 1)), yaw_array]))
        indices, offsets = voxelise_parts(local, parts, X_WOs.reshape(-1, 4, 4))
        for k in range(yaw_array.size):
            flat = indices[offsets[k] : offsets[k + 1]]
            if flat.size == 0:
                raise InvalidGeometryError(
                    f"object type {object_type.name!r} covers no cell centre at yaw {float(yaw_array[k])!r} "
                    f"and resolution {res}"
                )
            cells = np.stack(np.unravel_index(flat, local.shape), axis=1).astype(np.int64)
            low = cells.min(axis=0)
            cell_sets.append(cells - low)
            # The object origin relative to the anchor cell's centre (the anchor is local cell ``low``).
            lows.append(origin - (low + 0.5) * res)
    shape = np.max([cells.max(axis=0) + 1 for cells in cell_sets], axis=0)
    templates = np.zeros((len(cell_sets), *shape), dtype=bool)
    for b, cells in enumerate(cell_sets):
        templates[b, cells[:, 0], cells[:, 1], cells[:, 2]] = True
    return templates, np.array(lows), yaw_array


def wrapped_normal_weights(yaws: ArrayLike, mean: float, variance: float) -> np.ndarray:
    """(K,) the wrapped normal density of a yaw Gaussian at each of ``yaws``, scaled so the largest is 1.

    Summed over the wraps ``yaw + 2 pi n`` within 8 standard deviations and
    computed in the log domain, so that a narrow Gaussian far from every bin
    still gives its nearest bin weight 1.

    Raises:
        InvalidParameterError: a non-finite mean or a variance that is not positive and finite.
    """
    values = np.asarray(yaws, dtype=np.float64).reshape(-1)
    mu, var = float(mean), float(variance)
    if not math.isfinite(mu):
        raise InvalidParameterError(f"yaw mean must be finite, got {mean!r}")
    if not (math.isfinite(var) and var > 0):
        raise InvalidParameterError(f"yaw variance must be positive and finite, got {variance!r}")
    sigma = math.sqrt(var)
    wraps = int(math.ceil(8.0 * sigma / (2.0 * math.pi))) + 1
    shifts = 2.0 * np.pi * np.arange(-wraps, wraps + 1)
    centred = np.angle(np.exp(1j * (values - mu)))  # in (-pi, pi]
    logs = -0.5 * ((centred[:, None] + shifts[None, :]) / sigma) ** 2
    peak = logs.max()
    weights = np.exp(logs - peak).sum(axis=1)
    return weights / weights.max()


def typed_dense_belief(
    templates: np.ndarray,
    centers: np.ndarray,
    yaw_values: np.ndarray,
    grid: VoxelGrid,
    type_probabilities: ArrayLike,
    means: ArrayLike,
    covariances: ArrayLike,
    name: str | None = None,
    support_stddevs: float | None = None,
) -> DensePoseBelief:
    """A :class:`DensePoseBelief` over (type, yaw) bins from the filter's Gaussian per type.

    The templates and centres come from :func:`object_type_templates` (bin
    ``t * K + k``: type t at ``yaw_values[k]``). The prior of type t's bins is
    ``P(t)`` times :func:`gaussian_pose_prior` of its templates (normalised over
    them) with the mean ``means[t][:3]``, the per-axis standard deviations
    ``sqrt(diag(covariances[t])[:3])`` and ``orientation_weights`` from
    :func:`wrapped_normal_weights` of the yaw's mean and variance: the
    Gaussian's cross-covariances (between axes, and between position and yaw)
    are dropped. Zero where the shape would leave the grid. Labels are
    ``(t, yaw)``.

    With ``support_stddevs`` = r, the prior is also zero where the object's
    centre lies farther than r from the mean in the per-axis standardised
    distance (``sum_a ((c_a - m_a) / sigma_a)^2 > r^2``), so that the belief's
    support, and with it the cells it can cover, is bounded: fusion then
    groups the object only with objects that can reach those cells. For r = 5
    the mass left out is under 2e-5 of the Gaussian's.

    Raises:
        InvalidHypothesesError: arrays of the wrong shapes, type probabilities
            negative, non-finite or all zero.
        InvalidParameterError: a non-finite mean, a non-positive variance.
    """
    count = yaw_values.shape[0]
    num_types = templates.shape[0] // count
    if templates.shape[0] != num_types * count:
        raise InvalidHypothesesError(
            f"object {name!r}: {templates.shape[0]} templates are not a whole number of types x {count} yaws"
        )
    probabilities, mean_array, covariance_array = validate_type_gaussians(
        name, num_types, np.ravel(type_probabilities), means, covariances
    )
    prior = np.zeros((templates.shape[0], *grid.shape))
    for t in range(num_types):
        if probabilities[t] == 0.0:
            continue
        bins = slice(t * count, (t + 1) * count)
        variances = np.diag(covariance_array[t])
        weights = wrapped_normal_weights(yaw_values, mean_array[t, 3], variances[3])
        if not np.all(np.isfinite(variances[:3])) or np.any(variances[:3] <= 0):
            raise InvalidParameterError(
                f"object {name!r}: position variances of type {t} must be positive and finite, got "
                f"{variances[:3].tolist()}"
            )
        sigma = np.sqrt(variances[:3])
        values = gaussian_pose_prior(
            templates[bins], grid, mean_array[t, :3], sigma, centers=centers[bins], orientation_weights=weights
        )
        if support_stddevs is not None:
            axes = [grid.origin[a] + (np.arange(n) + 0.5) * grid.resolution for a, n in enumerate(grid.shape)]
            for k, b in enumerate(range(t * count, (t + 1) * count)):
                terms = [((axes[a] + centers[b, a] - mean_array[t, a]) / sigma[a]) ** 2 for a in range(3)]
                far = (
                    terms[0][:, None, None] + terms[1][None, :, None] + terms[2][None, None, :]
                    > float(support_stddevs) ** 2
                )
                values[k][far] = 0.0
            total = float(values.sum())
            if not total > 0.0:
                raise InvalidParameterError(
                    f"object {name!r}: type {t}'s Gaussian puts no anchor where the shape fits within "
                    f"{support_stddevs!r} standard deviations of its mean {mean_array[t, :3].tolist()}"
                )
            values /= total
        prior[bins] = probabilities[t] * values
    labels = [(t, float(yaw)) for t in range(num_types) for yaw in yaw_values]
    return DensePoseBelief(templates, prior, name=name, labels=labels)


def bin_group_overlaps(posterior: DenseObjectPosterior, groups: Sequence[Sequence[int]]) -> np.ndarray:
    """P(object covers cell j and its bin is in ``groups[g]`` | z, w) for each group, (G,) + grid shape.

    For bins = (type, yaw) pairs grouped by type these are the per-type cell
    maps (Eqn 10 per type): the convolution, by FFT, of the group's bins' pose
    posterior with their templates (the other bins set to 0); clipped to [0, 1].
    """
    out = np.zeros((len(groups), *posterior.belief.grid_shape))
    for g, bins in enumerate(groups):
        members = np.asarray(list(bins), dtype=np.int64)
        if members.size == 0:
            continue
        masked = np.zeros_like(posterior.probabilities)
        masked[members] = posterior.probabilities[members]
        if np.any(masked):
            out[g] = convolve_templates(posterior.belief.template_spectra, masked, posterior.workers)
    return out


__all__ = ["bin_group_overlaps", "object_type_templates", "typed_dense_belief", "wrapped_normal_weights"]
