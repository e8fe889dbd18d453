"""Belief-side pieces of the toy-train demo: the fused posterior, expected information gain, the sweep.

Everything here reads the belief and never the true scene:

- :func:`core_posterior` rebuilds, from the filters' outputs, the core
  :class:`~drake_belief.fusion.Posterior` (with its hypotheses' footprints) that
  BeliefFusion computes, the input of the planning queries below;
- :func:`expected_gain` is the expected information gain of a binary outcome
  over a cell set (contact / no contact, seen / not seen), in bits;
- :func:`disagreement` gives the cells covered under one type and not the
  other (where the question is answered);
- :func:`scripted_sweep` plans the Panda's sweep through those cells: the
  interim stand-in for the library's planned sweep (``plan_disambiguating_sweep``),
  with the same contract: the posterior in, a joint trajectory of the Panda out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve
from pydrake.trajectories import PiecewisePolynomial

from drake_belief.errors import CellOutOfGridError, InvalidParameterError
from drake_belief.fusion import Posterior, fuse
from drake_belief.grid import VoxelGrid
from drake_belief.systems import AddPanda
from drake_belief.systems.fusion_system import sampled_object_beliefs, with_robot_cells_excluded
from drake_belief.systems.messages import ObjectBeliefMessage, OccupancyMessage
from drake_belief.systems.scenes import PANDA_HOME_POSITIONS


def core_posterior(belief: ObjectBeliefMessage, occupancy: OccupancyMessage, grid: VoxelGrid, *,
                   num_samples: int, seed: int, robot_cells_exclude_objects: bool = True) -> Posterior:
    """The core Posterior that BeliefFusion computes from these inputs (same samples, same weights).

    BeliefFusion's ``fuse_beliefs`` draws the pose samples from a generator seeded
    with ``seed`` and fuses them with the same generator; this repeats those
    steps (``sampled_object_beliefs``, then :func:`drake_belief.fuse`) so that
    the queries get the hypotheses' footprints, which the output message does
    not carry. A test checks the type probabilities against the system's.

    Raises:
        InconsistentEvidenceError: the evidence rules out every hypothesis (the
            system reports ``consistent=False`` instead).
    """
    rng = np.random.default_rng(seed)
    beliefs = sampled_object_beliefs(belief, grid, num_samples, rng)
    evidence = occupancy.occupancy
    if robot_cells_exclude_objects:
        evidence = with_robot_cells_excluded(occupancy.occupancy, occupancy.robot_cells)
    return fuse(beliefs, evidence, rng=rng)


def type_key(label) -> int:
    """The type of a BeliefFusion hypothesis label (type, sample)."""
    return int(label[0])


def _cell_mask(grid: VoxelGrid, cells) -> np.ndarray:
    """Flat bool mask of a bool array of ``grid.shape`` or an int array of flat indices."""
    array = np.asarray(cells)
    if array.dtype == bool:
        if array.shape != grid.shape and array.shape != (grid.num_cells,):
            raise InvalidParameterError(f"cells mask has shape {array.shape}, expected {grid.shape}")
        return array.reshape(-1)
    if not np.issubdtype(array.dtype, np.integer):
        raise InvalidParameterError(f"cells must be a bool mask or int flat indices, got dtype {array.dtype}")
    flat = array.reshape(-1)
    if flat.size and (flat.min() < 0 or flat.max() >= grid.num_cells):
        bad = flat[(flat < 0) | (flat >= grid.num_cells)][0]
        raise CellOutOfGridError(f"cell index {int(bad)} is outside the grid of {grid.num_cells} cells")
    mask = np.zeros(grid.num_cells, dtype=bool)
    mask[flat] = True
    return mask


def _entropy_bits(probabilities: np.ndarray) -> float:
    values = probabilities[probabilities > 0]
    return float(-(values * np.log2(values)).sum()) if values.size else 0.0


def hypotheses_meeting(posterior: Posterior, cells, object: int = 0) -> np.ndarray:
    """Bool (H,): does hypothesis h's footprint meet ``cells``."""
    belief = posterior.objects[object].belief
    mask = _cell_mask(posterior.grid, cells)
    entries = mask[belief.footprint_indices]
    meets = np.zeros(belief.num_hypotheses, dtype=bool)
    if entries.size:
        np.logical_or.at(meets, belief.hypothesis_of_entry(), entries)
    return meets


def grid_probabilities(posterior: Posterior) -> np.ndarray:
    """The grid's own p_j (swept cells at their swept value), flat, from the posterior's public cell arrays.

    P(occupied) = s_j + p_j (1 - s_j) (Eqns 6 and 10), so p_j = (P(occupied) - s_j) / (1 - s_j);
    where s_j = 1 every hypothesis covers the cell and p_j does not matter (0 is returned).
    """
    s = np.asarray(posterior.object_cell_probability(), dtype=np.float64).reshape(-1)
    occupied = np.asarray(posterior.occupancy, dtype=np.float64).reshape(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(s < 1.0 - 1e-12, (occupied - s) / (1.0 - s), 0.0)
    return np.clip(p, 0.0, 1.0)


def expected_gain(posterior: Posterior, cells, key: Callable | None = type_key, *, object: int = 0,
                  include_stuff: bool = True) -> float:
    """Expected information gain, in bits, of learning whether something occupies ``cells``.

    The action (a sweep through ``cells``, or a look at them) reports one bit:
    *contact* (some cell of ``cells`` holds the object or other stuff) or none.
    With P(x) the object's fused posterior and q = prod_{j in cells} (1 - p_j)
    the probability that the grid's stuff leaves them all empty::

        P(no contact | x) = [footprint of x misses cells] · q
        gain = H(K) - P(no contact) H(K | no contact) - P(contact) H(K | contact)

    with K = key(label of x) (the type, by default; ``key=None``: the hypothesis
    itself). This is the contract of the library's ``expected_information_gain``
    (issue "Plan with the belief"), for an object that is alone in its fused
    group; ``include_stuff=False`` sets q = 1 (the outcome is whether the
    *object* is there, for a sensor that tells the object from other stuff, such
    as a camera that sees every cell).

    Args:
        posterior: a core Posterior (:func:`core_posterior`).
        cells: bool mask of the grid's shape, or int flat indices.
        key: label -> key (hashable), or None for the hypotheses themselves.
        object: the object's index in the posterior.
        include_stuff: count contact with the grid's stuff (see above).

    Raises:
        InvalidParameterError: a bad cell mask, an object index out of range, a
            key that fails on a label, an object fused jointly with others.
        CellOutOfGridError: a flat cell index outside the grid.
    """
    if isinstance(object, bool) or not isinstance(object, (int, np.integer)) \
            or not 0 <= object < len(posterior.objects):
        raise InvalidParameterError(f"object {object!r} is out of range for {len(posterior.objects)} objects")
    group = next(g for g in posterior.groups if object in g)
    if len(group) > 1:
        raise InvalidParameterError(f"object {object} is fused jointly with {group}: give the library's version")
    mask = _cell_mask(posterior.grid, cells)
    fused = posterior.objects[object]
    probabilities = np.asarray(fused.probabilities, dtype=np.float64)
    labels = fused.labels
    try:
        keys = [label if key is None else key(label) for label in labels]
    except Exception as error:  # noqa: BLE001 - any failure of the user's key is reported with the label
        raise InvalidParameterError(f"key failed on a label of object {object}: {error!r}") from error
    index_of: dict = {}
    key_index = np.array([index_of.setdefault(k, len(index_of)) for k in keys], dtype=np.int64)
    num_keys = len(index_of)
    meets = hypotheses_meeting(posterior, mask, object)
    q = 1.0
    if include_stuff:
        p = grid_probabilities(posterior)[mask]
        q = float(np.exp(np.sum(np.log1p(-np.minimum(p, 1.0 - 1e-300))))) if p.size else 1.0
    no_contact_given_h = np.where(meets, 0.0, q)
    p_no_contact = float(probabilities @ no_contact_given_h)
    prior = np.bincount(key_index, weights=probabilities, minlength=num_keys)
    gain = _entropy_bits(prior)
    if p_no_contact > 0:
        after = np.bincount(key_index, weights=probabilities * no_contact_given_h, minlength=num_keys) / p_no_contact
        gain -= p_no_contact * _entropy_bits(after)
    p_contact = 1.0 - p_no_contact
    if p_contact > 1e-15:
        after = np.bincount(key_index, weights=probabilities * (1.0 - no_contact_given_h), minlength=num_keys)
        gain -= p_contact * _entropy_bits(after / after.sum())
    return max(gain, 0.0)


def disagreement(posterior: Posterior, *, object: int = 0, num_types: int = 2) -> np.ndarray:
    """(num_types, num_cells): P(cell covered | type t), from the fused hypotheses of each type.

    The cells where the types disagree (covered under one, not the other) are
    where an observation answers the question.
    """
    fused = posterior.objects[object]
    belief = fused.belief
    types = np.asarray(belief.types)
    coverage = np.zeros((num_types, posterior.grid.num_cells))
    for t in range(num_types):
        weights = np.where(types == t, fused.probabilities, 0.0)
        total = weights.sum()
        if total <= 0:
            continue
        per_entry = np.repeat(weights / total, belief.footprint_sizes)
        coverage[t] = np.bincount(belief.footprint_indices, weights=per_entry, minlength=posterior.grid.num_cells)
    return np.minimum(coverage, 1.0)


# -- the sweep --------------------------------------------------------------------------------------
# The hand (panda_collision.urdf): a capsule along its y axis, 3 cm below the
# hand frame's origin (towards the fingers), radius 5 cm, 25 cm end to end; the
# fingertips are 11.8 cm below the origin.
HAND_CAPSULE_OFFSET = 0.03
HAND_RADIUS = 0.05
HAND_HALF_LENGTH = 0.125
HAND_HALF_SEGMENT = 0.075
SWEEP_HEIGHT = 0.118  # hand frame height: the fingertips 1 cm above the table
CLEARANCE = 0.012  # between the hand's end and the nearest cell the types share
APPROACH_HEIGHT = 0.30


@dataclass
class SweepPlan:
    """A planned sweep: the Panda's trajectory and what the planner computed.

    Attributes:
        trajectory: the Panda's 9 positions over absolute time.
        swept_cells: flat indices of the cells the hand is predicted to sweep wholly.
        figures: numbers the planner computed (for the report).
    """

    trajectory: PiecewisePolynomial
    swept_cells: np.ndarray
    figures: dict = field(default_factory=dict)


def hand_rotation(yaw: float) -> RotationMatrix:
    """R_WHand of the sweeping hand: pointing down, its finger-to-finger (y) axis along a train of yaw ``yaw``."""
    down = RotationMatrix(np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]))
    return RotationMatrix.MakeZRotation(yaw).multiply(down)


def ik_plant() -> MultibodyPlant:
    """A bare finalised plant holding only the Panda (no geometry): enough to solve the sweep's IK on."""
    plant = MultibodyPlant(0.0)
    AddPanda(plant, visuals="none")
    plant.Finalize()
    return plant


def hand_ik(plant: MultibodyPlant, position: Sequence[float], R_WHand, q_guess: np.ndarray) -> np.ndarray:
    """Panda positions with the hand frame at ``position`` and orientation ``R_WHand``, near ``q_guess``.

    Raises:
        RuntimeError: no solution (the message names the position).
    """
    context = plant.CreateDefaultContext()
    hand = plant.GetFrameByName("panda_hand")
    ik = InverseKinematics(plant, context)
    target = np.asarray(position, dtype=float)
    ik.AddPositionConstraint(hand, np.zeros(3), plant.world_frame(), target - 1e-3, target + 1e-3)
    ik.AddOrientationConstraint(hand, RotationMatrix(), plant.world_frame(), R_WHand, 0.01)
    program = ik.get_mutable_prog()
    program.AddQuadraticErrorCost(np.eye(plant.num_positions()), q_guess, ik.q())
    program.SetInitialGuess(ik.q(), q_guess)
    result = Solve(program)
    if not result.is_success():
        raise RuntimeError(f"inverse kinematics found no Panda configuration with the hand at {tuple(target)}")
    return result.GetSolution(ik.q())


def capsule_swept_cells(grid: VoxelGrid, centres: np.ndarray, axis: np.ndarray, *,
                        touched: bool = False) -> np.ndarray:
    """Flat indices of cells wholly inside (or, with ``touched``, touched by) the hand's capsule at some centre.

    A cell is wholly inside when its centre lies within radius - (sqrt(3)/2)·resolution
    of the capsule's segment (the test the occupancy filter uses, on the hand alone),
    and may be touched when it lies within radius + (sqrt(3)/2)·resolution.
    """
    centres_cells = grid.cell_centers().reshape(-1, 3)
    half_diagonal = 0.5 * math.sqrt(3.0) * grid.resolution
    inner = HAND_RADIUS + half_diagonal if touched else HAND_RADIUS - half_diagonal
    inside = np.zeros(grid.num_cells, dtype=bool)
    for centre in centres:
        rel = centres_cells - centre
        along = np.clip(rel @ axis, -HAND_HALF_SEGMENT, HAND_HALF_SEGMENT)
        distance = np.linalg.norm(rel - along[:, None] * axis[None, :], axis=1)
        inside |= distance <= inner
    return np.flatnonzero(inside)


def scripted_sweep(posterior: Posterior, *, plant: MultibodyPlant, start_time: float,
                   q_start: np.ndarray | None = None, threshold: float = 0.3,
                   timing: tuple[float, float, float, float, float] = (1.0, 0.5, 2.0, 0.5, 1.0)) -> SweepPlan:
    """A sweep of the hand through the cells where the train's types disagree (interim planner).

    From the posterior: the disagreement region R (cells covered under two cars
    with probability at least ``threshold`` more than under one car) and the
    train's axis (the principal axis of the cells both types cover, i.e. the
    engine, through the mean of R). The hand points down at ``SWEEP_HEIGHT``,
    its long axis along the train, placed along the axis so that its end stays
    ``CLEARANCE`` off the farthest cell both types share plus one diagonal cell
    (where the engine's face may be). It sweeps across the train, from the
    robot's side of R to R's middle, or to the last waypoint before its capsule
    would touch a cell the grid holds occupied (p_j > 0.6: the board, the
    engine's seen face): the cells wholly inside it then cover part of every
    two-car hypothesis' second car.

    Args:
        posterior: the fused posterior (core).
        plant: a Panda-only plant for IK (:func:`ik_plant`).
        start_time: when the motion starts (absolute simulation time).
        q_start: the Panda's positions at the start (default: home).
        threshold: minimum coverage difference for a cell of R.
        timing: seconds to approach (above the start), lower, sweep, lift, return.

    Returns:
        A :class:`SweepPlan`.

    Raises:
        InvalidParameterError: the types do not disagree anywhere (nothing to sweep).
    """
    grid = posterior.grid
    coverage = disagreement(posterior)
    region = np.flatnonzero(coverage[1] - coverage[0] >= threshold)
    shared = np.flatnonzero(np.minimum(coverage[0], coverage[1]) >= 0.5)
    if region.size == 0 or shared.size == 0:
        raise InvalidParameterError("the train's types disagree on no cell: there is nothing to sweep")
    region_xy = grid.flat_cell_center(region)[:, :2]
    shared_xy = grid.flat_cell_center(shared)[:, :2]
    # The train's axis: from the shared cells' centre towards the region's.
    origin = shared_xy.mean(axis=0)
    direction = region_xy.mean(axis=0) - origin
    direction /= np.linalg.norm(direction)
    across = np.array([direction[1], -direction[0]])
    if across[0] < 0:  # sweep away from the robot (its base is at the origin)
        across = -across
    shared_end = float(np.max((shared_xy - origin) @ direction)) + math.sqrt(2.0) * grid.resolution
    s_hand = shared_end + HAND_HALF_LENGTH + CLEARANCE
    region_across = (region_xy - origin) @ across
    start_across = float(region_across.min()) - HAND_RADIUS - 0.02
    end_across = float(region_across.mean())
    yaw = math.atan2(-direction[0], direction[1])  # hand y axis along the train
    base = origin + s_hand * direction
    approach, lower, sweep, lift, back = timing
    home = PANDA_HOME_POSITIONS.copy() if q_start is None else np.asarray(q_start, dtype=float)
    times, knots = [start_time], [home]
    steps = max(2, int(math.ceil((end_across - start_across) / 0.025)) + 1)
    positions = [np.array([*(base + a * across), SWEEP_HEIGHT]) for a in np.linspace(start_across, end_across, steps)]
    # Stop short of anything seen occupied (the board, the engine's seen face): the sweep
    # ends at the last waypoint whose capsule touches no cell with the grid's p_j > 0.6.
    axis = np.array([direction[0], direction[1], 0.0])
    seen_occupied = grid_probabilities(posterior) > 0.6
    reached = len(positions)
    for k, position in enumerate(positions):
        centre = position - np.array([0.0, 0.0, HAND_CAPSULE_OFFSET])
        if seen_occupied[capsule_swept_cells(grid, centre[None], axis, touched=True)].any():
            reached = max(k, 2)
            break
    positions = positions[:reached]
    # The hand is symmetric under a half turn about its axis: take the turn the arm reaches.
    for turn in (0.0, math.pi, -math.pi):
        R_WHand = hand_rotation(yaw + turn)
        try:
            q = hand_ik(plant, (*positions[0][:2], APPROACH_HEIGHT), R_WHand, home)
            break
        except RuntimeError:
            if turn == -math.pi:
                raise
    times.append(start_time + approach)
    knots.append(q)
    for t, position in zip(np.linspace(lower, lower + sweep, steps), positions):
        q = hand_ik(plant, position, R_WHand, q)
        times.append(start_time + approach + float(t))
        knots.append(q)
    q = hand_ik(plant, (*positions[-1][:2], APPROACH_HEIGHT), R_WHand, q)
    times.append(start_time + approach + lower + sweep + lift)
    knots.append(q)
    times.append(start_time + approach + lower + sweep + lift + back)
    knots.append(home)
    trajectory = PiecewisePolynomial.FirstOrderHold(times, np.column_stack(knots))
    capsule_centres = np.array([[p[0], p[1], p[2] - HAND_CAPSULE_OFFSET] for p in positions])
    # Densify the sweep's capsule centres to 1 cm steps for the prediction.
    dense = np.concatenate([np.linspace(a, b, 4, endpoint=False) for a, b in zip(capsule_centres[:-1],
                                                                                 capsule_centres[1:])]
                           + [capsule_centres[-1:]])
    swept = capsule_swept_cells(grid, dense, axis)
    figures = {
        "region_cells": int(region.size),
        "hand_yaw": yaw,
        "hand_along_train": s_hand,
        "sweep_from": [float(v) for v in positions[0]],
        "sweep_to": [float(v) for v in positions[-1]],
        "predicted_swept_cells": int(swept.size),
        "predicted_region_cells_swept": int(np.intersect1d(swept, region).size),
        "waypoints_kept": f"{reached} of {steps}",
        "duration": float(times[-1] - start_time),
    }
    return SweepPlan(trajectory, swept, figures)


__all__ = [
    "SweepPlan",
    "capsule_swept_cells",
    "core_posterior",
    "disagreement",
    "expected_gain",
    "grid_probabilities",
    "hand_ik",
    "hand_rotation",
    "hypotheses_meeting",
    "ik_plant",
    "scripted_sweep",
    "type_key",
]
