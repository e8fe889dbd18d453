"""The geometry of the sweep's candidate passes: the hand's extent, the object's frame, the pass lines and heights.

What :func:`~drake_belief.systems.sweep.plan_disambiguating_sweep` computes
before any inverse kinematics or motion-cell query, for any robot and object:

- :func:`class_coverage` and :func:`disagreement_map`: where the values of
  the question's key disagree (the question's mass);

- :func:`hand_extent`: how far the hand body's collision geometry reaches
  below its frame (and along and across a pass), from the plant's scene graph,
  in the orientation the pass holds it;
- :func:`object_yaw`: the object's axis in the horizontal plane, the principal
  axis of its expected occupancy (the posterior's P(cell covered));
- :func:`pass_heights`: hand-frame heights that put the band of cells the hand
  holds wholly inside at quantiles of the height distribution of the
  question's mass (the disagreement map);
- :func:`pass_lines`: straight passes along and across the object's axis, each
  with its waypoints (the pass's end included) and a bound on the question's
  mass the hand's box could hold (``potential``), by which the planner decides
  which candidates it evaluates;
- :func:`cleared_share`: how much of the question a contact-free pass
  settles, and :func:`rank_passes` the rule that takes it into account;
  :func:`no_pass_reason` says why none was taken.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import Frame

from drake_belief._validation import check_object_index
from drake_belief.dense_fusion import DenseObjectPosterior
from drake_belief.errors import InvalidParameterError
from drake_belief.planning import check_posterior, hypothesis_key_classes
from drake_belief.posterior import Posterior
from drake_belief.voxel_grid import VoxelGrid

# Half the diagonal of a unit cell: a cell is wholly inside a shape when its centre is this many cells inside.
SQRT3_2 = 0.5 * math.sqrt(3.0)


def _explicit_object_classes(posterior: Posterior, object: int, key, caller: str):
    """(the object's posterior, each hypothesis's class under ``key``, the number of classes), checked:
    the posterior, the object index, and that the object is explicit (a dense one has no footprint list)."""
    check_posterior(posterior)
    index = check_object_index(len(posterior.objects), object)
    object_posterior = posterior.objects[index]
    if isinstance(object_posterior, DenseObjectPosterior):
        raise InvalidParameterError(f"{caller} needs an explicit object; object {index} is dense")
    classes, count = hypothesis_key_classes(object_posterior.labels, key, f"object {index}")
    return object_posterior, classes, count


def class_coverage(
    posterior: Posterior, object: int, key: Callable[[Hashable], Hashable] | None
) -> tuple[np.ndarray, np.ndarray]:
    """(P(class) (Y,), coverage (Y, cells)): P(cell j in the footprint | class y, z, w) for object ``object``.

    Raises:
        InvalidParameterError: a bad object index, or a dense object (its hypotheses have no footprint list).
        InvalidTypeError: a posterior that is not a ``Posterior``.
    """
    object_posterior, classes, count = _explicit_object_classes(posterior, object, key, "class_coverage")
    belief = object_posterior.belief
    cells = posterior.grid.num_cells
    probabilities = np.asarray(object_posterior.probabilities)
    class_probability = np.bincount(classes, weights=probabilities, minlength=count)
    entry_class = np.repeat(classes, belief.footprint_sizes)
    entry_weight = np.repeat(probabilities, belief.footprint_sizes)
    coverage = np.bincount(
        entry_class * cells + belief.footprint_indices, weights=entry_weight, minlength=count * cells
    ).reshape(count, cells)
    with np.errstate(invalid="ignore", divide="ignore"):
        coverage = np.where(class_probability[:, None] > 0, coverage / class_probability[:, None], 0.0)
    return class_probability, coverage


def disagreement_map(posterior: Posterior, object: int, key: Callable[[Hashable], Hashable] | None) -> np.ndarray:
    """Array of ``grid.shape``: d_j = sum_y P(y) |P(j covered | y) - P(j covered)|.

    Large where a cell is covered under some values of ``key`` and not others
    (weighted by the posterior); 0 where every value agrees.
    """
    class_probability, coverage = class_coverage(posterior, object, key)
    mean = (class_probability[:, None] * coverage).sum(axis=0)
    values = (class_probability[:, None] * np.abs(coverage - mean[None, :])).sum(axis=0)
    return values.reshape(posterior.grid.shape)


@dataclass(frozen=True)
class HandExtent:
    """How far the hand body's collision geometry reaches from the hand frame's origin (m).

    Attributes:
        below: (top, bottom): the geometry spans heights from ``-bottom`` to
            ``-top`` relative to the frame (``bottom`` the depth of its lowest
            point, ``top`` of its highest, negative above the frame).
        along: (back, front): it spans ``-back`` to ``front`` along the pass.
        across: (right, left): it spans ``-right`` to ``left`` across the pass.
    """

    below: tuple[float, float]
    along: tuple[float, float]
    across: tuple[float, float]


def _support(shape, X_FG_rotation: np.ndarray, p_FG: np.ndarray, u_F: np.ndarray) -> float:
    """max over the shape's points p of u_F . p (the support function), the shape posed at (R, p) in F."""
    u_G = X_FG_rotation.T @ u_F
    centre = float(u_F @ p_FG)
    if isinstance(shape, Sphere):
        return centre + shape.radius()
    if isinstance(shape, Capsule):
        return centre + 0.5 * shape.length() * abs(u_G[2]) + shape.radius()
    if isinstance(shape, Cylinder):
        radial = math.sqrt(max(0.0, 1.0 - u_G[2] ** 2))
        return centre + 0.5 * shape.length() * abs(u_G[2]) + shape.radius() * radial
    if isinstance(shape, Box):
        half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        return centre + float(half @ np.abs(u_G))
    if isinstance(shape, Ellipsoid):
        axes = np.array([shape.a(), shape.b(), shape.c()])
        return centre + float(np.linalg.norm(axes * u_G))
    raise InvalidParameterError(
        f"the hand's collision geometry has a {type(shape).__name__}, whose extent the sweep planner does not "
        "compute (it does spheres, capsules, cylinders, boxes and ellipsoids)"
    )


def hand_extent(plant, scene_graph, hand_frame: Frame, R_PHand: RotationMatrix) -> HandExtent:  # noqa: N803
    """The extent of the collision geometry of ``hand_frame``'s body about the frame (other bodies, the fingers or
    the wrist, are not the hand's: the planner's motion cells count them).

    ``R_PHand`` orients the hand in the pass frame P (x along the pass, z up);
    the extents are along P's axes.

    Raises:
        InvalidParameterError: the hand's body has no collision geometry, or
            a shape whose extent is not computed (the message names it).
    """
    inspector = scene_graph.model_inspector()
    body = hand_frame.body()
    X_BF = hand_frame.GetFixedPoseInBodyFrame()
    X_FB = X_BF.inverse()
    shapes = []
    for geometry in plant.GetCollisionGeometriesForBody(body):
        X_FG = X_FB.multiply(inspector.GetPoseInFrame(geometry))
        shapes.append((inspector.GetShape(geometry), X_FG.rotation().matrix(), X_FG.translation()))
    if not shapes:
        raise InvalidParameterError(
            f"the hand frame {hand_frame.name()!r}'s body {body.name()!r} has no collision geometry "
            "(the sweep planner reads the hand's extent from it)"
        )
    R_HP = R_PHand.inverse().matrix()

    def reach(direction) -> float:
        u_F = R_HP @ np.asarray(direction, dtype=float)
        return max(_support(shape, R, p, u_F) for shape, R, p in shapes)

    return HandExtent(
        below=(-reach((0, 0, 1)), reach((0, 0, -1))),
        along=(reach((-1, 0, 0)), reach((1, 0, 0))),
        across=(reach((0, -1, 0)), reach((0, 1, 0))),
    )


def object_yaw(centres_xy: np.ndarray, weights: np.ndarray) -> float:
    """The direction (radians, in [0, pi)) of the principal axis of weighted points in the plane.

    The eigenvector of the weighted covariance's largest eigenvalue; 0 for no weight.
    """
    total = float(weights.sum())
    if total <= 0.0:
        return 0.0
    mean = (weights[:, None] * centres_xy).sum(axis=0) / total
    offsets = centres_xy - mean
    covariance = (weights[:, None, None] * offsets[:, :, None] * offsets[:, None, :]).sum(axis=0) / total
    values, vectors = np.linalg.eigh(covariance)
    major = vectors[:, int(np.argmax(values))]
    return float(math.atan2(major[1], major[0]) % math.pi)


def weighted_quantiles(values: np.ndarray, weights: np.ndarray, quantiles) -> np.ndarray:
    """The smallest value v with (weight of values <= v) >= q * total, for each q (the inverse weighted CDF)."""
    order = np.argsort(values, kind="stable")
    cumulative = np.cumsum(weights[order])
    targets = np.asarray(quantiles, dtype=float) * cumulative[-1]
    positions = np.minimum(np.searchsorted(cumulative, targets - 1e-12 * cumulative[-1]), len(values) - 1)
    return values[order][positions]


def pass_heights(grid: VoxelGrid, mass: np.ndarray, extent: HandExtent, quantiles) -> list[float]:
    """Hand-frame heights whose inside band's lowest cell centres lie at the given quantiles of the mass's heights.

    The cells wholly inside the hand have centres from ``top + s`` to
    ``bottom - s`` below the frame (s = sqrt(3)/2 resolution); the frame at
    ``z_q + bottom - s`` puts the band's bottom at the quantile z_q of the
    height distribution of ``mass`` (the disagreement map), so the band holds
    the mass above it. Heights closer than half a cell are merged.
    """
    ijk = np.argwhere(mass > 0)
    z = grid.cell_center(ijk)[:, 2]
    levels = weighted_quantiles(z, mass[tuple(ijk.T)], quantiles)
    depth = extent.below[1] - SQRT3_2 * grid.resolution
    heights: list[float] = []
    for level in sorted(float(v) for v in levels):
        height = level + depth
        if not heights or height - heights[-1] >= 0.5 * grid.resolution:
            heights.append(height)
    return heights


@dataclass
class PassLine:
    """One straight pass before inverse kinematics.

    Attributes:
        direction: ``"along"`` or ``"across"`` the object's axis.
        yaw: the pass's direction in the world (radians from the world's x axis, towards y).
        offset: its signed distance from the region's centre line across the pass (m).
        height: the hand frame's height (m).
        waypoints: (K, 3) hand positions, equally spaced, the first at the pass's start and the last at its end.
        potential: the question's mass within the hand's box along the whole pass (an upper bound of sorts,
            used only to order the candidates).
    """

    direction: str
    yaw: float
    offset: float
    height: float
    waypoints: np.ndarray
    potential: float


def pass_waypoints(start: np.ndarray, end: np.ndarray, spacing: float) -> np.ndarray:
    """(K, 3) equally spaced points from ``start`` to ``end``, both included, at most ``spacing`` apart (K >= 2)."""
    length = float(np.linalg.norm(end - start))
    count = max(2, int(math.ceil(length / spacing - 1e-9)) + 1)
    return np.linspace(start, end, count)


def _line_potential(
    start: float,
    end: float,
    offset: float,
    height: float,
    extent: HandExtent,
    shrink: float,
    mass_stz: np.ndarray,
    mass_values: np.ndarray,
    obstacle_stz: np.ndarray,
) -> float:
    """The question's mass the hand's box holds moving from ``start`` to ``end`` along the travel direction,
    stopped before its box would reach an obstacle cell (0 when it starts in one). Coordinates (s, t, z):
    along the travel, across it, height."""
    top, bottom = extent.below
    (back, front), (right, left) = extent.along, extent.across
    stop = end
    if obstacle_stz.shape[0]:
        s, t, z = obstacle_stz.T
        near = (t >= offset - right - shrink) & (t <= offset + left + shrink)
        near &= (z >= height - bottom - shrink) & (z <= height - top + shrink)
        s = s[near & (s + shrink >= start - back)]
        if s.size:
            if float(s.min()) - shrink <= start + front:
                return 0.0
            stop = min(end, float(s.min()) - shrink - front)
    s, t, z = mass_stz.T
    held = (z >= height - bottom + shrink) & (z <= height - top - shrink)
    held &= (t >= offset - right + shrink) & (t <= offset + left - shrink)
    held &= (s >= start - back + shrink) & (s <= stop + front - shrink)
    return float(mass_values[held].sum())


def pass_lines(
    grid: VoxelGrid,
    mass: np.ndarray,
    region: np.ndarray,
    obstacles: np.ndarray,
    *,
    axis_yaw: float,
    directions,
    heights,
    extent: HandExtent,
    num_offsets: int,
    lateral_spread: float | None,
    margin: float | None,
    spacing: float,
) -> list[PassLine]:
    """Straight passes through ``region`` along and across the object's axis at each height.

    For each direction, the pass yaw is ``axis_yaw`` (``"along"``) or
    ``axis_yaw + pi/2`` (``"across"``); ``num_offsets`` lines across it, evenly
    from the region's extent across the pass widened by ``lateral_spread``
    (None: the hand's half-width across the pass, less half a cell) on both
    sides, each spanning the region's extent along the pass plus ``margin``
    (None: the hand's reach ahead of its frame, so that the hand enters the
    region from outside it). Of the two senses of travel, the one whose
    ``potential`` is larger is taken (the hand's yaw turns with it):
    the question's mass that the box bounding the hand (its collision geometry,
    shrunk by half a cell's diagonal) holds along the pass, stopped where the box
    would first meet an ``obstacles`` cell, as the planner truncates a pass.

    Args:
        grid: the grid.
        mass: the disagreement map (``grid.shape``).
        region: bool ``grid.shape``: the cells the passes run through.
        obstacles: bool ``grid.shape``: the cells a pass must not touch (seen occupied, or the object's for sure).
    """
    centres = grid.cell_center(np.argwhere(region))
    all_ijk = np.argwhere(mass > 0)
    mass_centres = grid.cell_center(all_ijk)
    mass_values = mass[tuple(all_ijk.T)]
    obstacle_centres = grid.cell_center(np.argwhere(obstacles))
    shrink = SQRT3_2 * grid.resolution
    lines: list[PassLine] = []
    for direction in directions:
        yaw = axis_yaw if direction == "along" else axis_yaw + 0.5 * math.pi
        e = np.array([math.cos(yaw), math.sin(yaw)])
        n = np.array([-math.sin(yaw), math.cos(yaw)])
        s, t = centres[:, :2] @ e, centres[:, :2] @ n
        middle = 0.5 * (float(t.min()) + float(t.max()))
        spread = lateral_spread
        if spread is None:
            spread = max(0.0, 0.5 * (extent.across[0] + extent.across[1]) - 0.5 * grid.resolution)
        lead = extent.along[1] if margin is None else margin
        s0, s1 = float(s.min()) - lead, float(s.max()) + lead
        frames = []
        for sense in (1.0, -1.0):  # travel along +e (from s0 to s1) or along -e (from s1 to s0)
            u, v = sense * e, sense * n
            frames.append(
                (
                    np.column_stack([mass_centres[:, :2] @ u, mass_centres[:, :2] @ v, mass_centres[:, 2]]),
                    np.column_stack([obstacle_centres[:, :2] @ u, obstacle_centres[:, :2] @ v, obstacle_centres[:, 2]]),
                )
            )
        for offset in np.linspace(float(t.min()) - spread, float(t.max()) + spread, num_offsets):
            offset = float(offset)
            ends = (s0 * e + offset * n, s1 * e + offset * n)
            for height in heights:
                forward = _line_potential(
                    s0, s1, offset, height, extent, shrink, frames[0][0], mass_values, frames[0][1]
                )
                backward = _line_potential(
                    -s1, -s0, -offset, height, extent, shrink, frames[1][0], mass_values, frames[1][1]
                )
                a, b = (np.array([*p, height]) for p in ends)
                pass_yaw, potential = yaw, forward
                if backward > forward:
                    a, b, pass_yaw, potential = b, a, yaw + math.pi, backward
                lines.append(
                    PassLine(
                        direction,
                        float(math.remainder(pass_yaw, 2 * math.pi)),
                        offset - middle,
                        height,
                        pass_waypoints(a, b, spacing),
                        potential,
                    )
                )
    return lines


def cleared_share(
    posterior: Posterior,
    object: int,
    key: Callable[[Hashable], Hashable] | None,
    cells: np.ndarray,
    region: np.ndarray,
) -> float:
    """The share of the question's mass that a contact-free pass holding ``cells`` wholly inside clears.

    For each value y of ``key``: the posterior mass, given y, of the
    hypotheses whose footprint meets ``cells`` within ``region`` (the cells
    where the values disagree: the planner's is the disagreement map's cells at
    >= 1/4 of its maximum), which a contact-free pass rules out; the largest
    over the values. 1: the pass, if it meets nothing, rules a whole value
    out. Cells outside the region are not counted: a cell that every value
    covers as often rules hypotheses of every value out and tells nothing.
    """
    object_posterior, classes, count = _explicit_object_classes(posterior, object, key, "cleared_share")
    belief = object_posterior.belief
    probabilities = np.asarray(object_posterior.probabilities)
    hits = (np.asarray(cells, dtype=bool) & np.asarray(region, dtype=bool)).reshape(-1)[belief.footprint_indices]
    owner = np.repeat(np.arange(probabilities.shape[0]), belief.footprint_sizes)
    refuted = np.bincount(owner, weights=hits.astype(float), minlength=probabilities.shape[0]) > 0
    class_probability = np.bincount(classes, weights=probabilities, minlength=count)
    cleared = np.bincount(classes, weights=probabilities * refuted, minlength=count)
    shares = np.divide(cleared, class_probability, out=np.zeros(count), where=class_probability > 0)
    return float(shares.max()) if count else 0.0


def rank_passes(cleared, gain_per_second, min_cleared: float) -> list[int]:
    """Indices of accepted passes in the order the planner takes them: the rule for a pass that clears too little.

    Those clearing at least min(``min_cleared``, the most any clears) of the
    question's mass, by decreasing gain per second (the others are left out:
    a pass that clears less than ``min_cleared`` is taken only when none
    clears more).
    """
    if len(cleared) == 0:
        return []
    bar = min(min_cleared, max(cleared)) - 1e-12
    eligible = [n for n, share in enumerate(cleared) if share >= bar]
    return sorted(eligible, key=lambda n: -gain_per_second[n])


def no_pass_reason(candidates) -> str:
    """Why no candidate was chosen: the evaluated candidates' rejections counted by kind, with an example each."""
    evaluated = [c for c in candidates if c.evaluated]
    if not evaluated:
        return f"none of the {len(candidates)} candidate passes would hold any of the question's cells in the hand"
    kinds: dict[str, list] = {}
    for c in evaluated:
        kinds.setdefault(c.rejection or "unknown", []).append(c)
    parts = [
        f"{len(group)} {kind} ({group[0].rejected})"
        for kind, group in sorted(kinds.items(), key=lambda kv: -len(kv[1]))
    ]
    skipped = len(candidates) - len(evaluated)
    tail = f" ({skipped} less promising passes not evaluated)" if skipped else ""
    return f"all {len(evaluated)} evaluated passes rejected: " + "; ".join(parts) + tail


__all__ = [
    "no_pass_reason",
    "rank_passes",
    "class_coverage",
    "disagreement_map",
    "cleared_share",
    "SQRT3_2",
    "HandExtent",
    "PassLine",
    "hand_extent",
    "object_yaw",
    "pass_heights",
    "pass_lines",
    "pass_waypoints",
    "weighted_quantiles",
]
