"""Values that travel on the belief stack's abstract ports.

All of them hold plain numpy arrays (and core objects), so the systems layer
converts Drake types only at its edges, and cloning a Context stays cheap.
Poses of objects resting on a surface are (x, y, z, yaw); ``pose_to_matrix``
turns one (or an (N, 4) array of them) into a 4x4 X_WO.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drake_belief.footprints import pose_from_xyz_yaw
from drake_belief.grid import OccupancyGrid, VoxelGrid


def pose_to_matrix(pose_xyzyaw: np.ndarray) -> np.ndarray:
    """4x4 X_WO of a pose (x, y, z, yaw), rotation about world z by yaw; (N, 4, 4) of an (N, 4) array."""
    poses = np.asarray(pose_xyzyaw, dtype=np.float64)
    if poses.ndim == 1:
        return pose_from_xyz_yaw(*(float(v) for v in poses))
    # Many at once: the same entries as pose_from_xyz_yaw, without a Python loop.
    c, s = np.cos(poses[:, 3]), np.sin(poses[:, 3])
    X = np.zeros((poses.shape[0], 4, 4))
    X[:, 0, 0], X[:, 0, 1], X[:, 1, 0], X[:, 1, 1] = c, -s, s, c
    X[:, 2, 2] = X[:, 3, 3] = 1.0
    X[:, :3, 3] = poses[:, :3]
    return X


def matrix_to_pose(X_WO: np.ndarray) -> np.ndarray:
    """(x, y, z, yaw) of a 4x4 pose (yaw from the rotation's x axis projected on the xy plane)."""
    X = np.asarray(X_WO, dtype=np.float64)
    return np.array([X[0, 3], X[1, 3], X[2, 3], np.arctan2(X[1, 0], X[0, 0])])


def wrap_angle(angle):
    """Angle(s) wrapped into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def circular_mean_pose(poses_xyzyaw: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted mean of (N, 4) poses (x, y, z, yaw) with normalised weights; the yaw as a circular mean."""
    poses = np.asarray(poses_xyzyaw, dtype=np.float64).reshape(-1, 4)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    mean = np.empty(4)
    mean[:3] = w @ poses[:, :3]
    mean[3] = wrap_angle(np.arctan2(w @ np.sin(poses[:, 3]), w @ np.cos(poses[:, 3])))
    return mean


def type_mean_poses(poses_xyzyaw: np.ndarray, types: np.ndarray, weights: np.ndarray,
                    fallback: np.ndarray) -> np.ndarray:
    """(T, 4) weighted circular mean pose of each type's samples (``fallback[t]`` for a type without samples).

    A type whose samples all have weight 0 (all ruled out) gets their unweighted mean.
    """
    means = np.array(fallback, dtype=np.float64).reshape(-1, 4)
    poses = np.asarray(poses_xyzyaw, dtype=np.float64).reshape(-1, 4)
    types = np.asarray(types).reshape(-1)
    weights = np.asarray(weights, dtype=np.float64).reshape(-1)
    for t in range(means.shape[0]):
        mask = types == t
        if not np.any(mask):
            continue
        total = float(weights[mask].sum())
        w = weights[mask] / total if total > 0.0 else np.full(int(mask.sum()), 1.0 / mask.sum())
        means[t] = circular_mean_pose(poses[mask], w)
    return means


@dataclass(frozen=True)
class BoxPart:
    """One box of an object type: full edge lengths ``size`` at pose ``X_OB`` in the object frame."""

    size: tuple[float, float, float]
    X_OB: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class ObjectType:
    """A candidate type (shape) of an object: a name and one or more boxes.

    The object frame O is at the part a detector sees (for a toy train, the
    engine), so every type of one object shares the detected pose.
    """

    name: str
    parts: tuple[BoxPart, ...]


@dataclass(frozen=True)
class ObjectSpec:
    """What the ObjectFilter knows of one object before any detection.

    Attributes:
        name: unique object name (detections refer to it).
        types: candidate types.
        type_prior: prior over types (normalised).
        initial_pose: (x, y, z, yaw) mean before the first detection.
        initial_covariance: 4x4 covariance before the first detection.
    """

    name: str
    types: tuple[ObjectType, ...]
    type_prior: tuple[float, ...]
    initial_pose: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    initial_covariance: np.ndarray = field(default_factory=lambda: np.diag([1.0, 1.0, 1.0, 10.0]))


@dataclass(frozen=True)
class Detection:
    """One detection of an object by a perception pipeline.

    Attributes:
        object_name: which object (an ObjectSpec name).
        pose: measured (x, y, z, yaw) of the object frame in W.
        covariance: 4x4 positive-definite covariance of that measurement.
        type_likelihoods: P(detection | type t) for each of the object's types.
        time: when the measurement was taken (seconds), or None. A filter that
            sees the same timed detection on several steps (a detector slower
            than the filter) integrates it once.
    """

    object_name: str
    pose: np.ndarray
    covariance: np.ndarray
    type_likelihoods: np.ndarray
    time: float | None = None


@dataclass
class ObjectBeliefMessage:
    """Output ``object_belief`` of ObjectFilter: per object, type probabilities and
    a Gaussian over (x, y, z, yaw) per type.

    Attributes:
        specs: the ObjectSpecs, in order.
        type_probabilities: list of (T_i,) arrays.
        means: list of (T_i, 4) arrays.
        covariances: list of (T_i, 4, 4) arrays.
        num_detections: (num_objects,) detections integrated so far.
    """

    specs: tuple[ObjectSpec, ...]
    type_probabilities: list[np.ndarray]
    means: list[np.ndarray]
    covariances: list[np.ndarray]
    num_detections: np.ndarray


@dataclass
class OccupancyMessage:
    """Output ``occupancy`` of OccupancyGridFilter.

    Attributes:
        occupancy: the metric filter. OccupancyGridFilter shares it with its
            state (no update changes a stored state): read it, copy it before
            changing it.
        robot_cells: bool array of grid.shape (read-only): cells wholly inside the robot now.
    """

    occupancy: OccupancyGrid
    robot_cells: np.ndarray


@dataclass
class ObjectPosteriorMessage:
    """Output ``object_posterior`` of BeliefFusion: one entry per object.

    Attributes:
        names: object names.
        type_probabilities: list of (T_i,) fused type probabilities.
        sample_poses: list of (N_i, 4) pose samples (x, y, z, yaw).
        sample_types: list of (N_i,) type index of each sample.
        sample_weights: list of (N_i,) normalised weights (the fused posterior).
        mean_poses: list of (4,) weighted mean pose (yaw as a circular mean).
        consistent: False when the evidence was inconsistent; the entries then
            carry the filter-only belief.
        message: why it is inconsistent ('' when consistent).
        type_mean_poses: list of (T_i, 4) weighted mean pose of each type's
            samples (circular mean yaw; the filter's mean for a type without
            samples), or None when the producer does not give them.
    """

    names: tuple[str, ...]
    type_probabilities: list[np.ndarray]
    sample_poses: list[np.ndarray]
    sample_types: list[np.ndarray]
    sample_weights: list[np.ndarray]
    mean_poses: list[np.ndarray]
    consistent: bool = True
    message: str = ""
    type_mean_poses: list[np.ndarray] | None = None


@dataclass
class OccupancyPosteriorMessage:
    """Output ``occupancy_posterior`` of BeliefFusion.

    Attributes:
        grid: the VoxelGrid the arrays are of (None only in a port's empty model value).
        occupied: float array of grid.shape: P(m_j occupied | z, w).
        object_cells: (num_objects, *grid.shape) float32: P(m_j = object i).
        object_type_cells: list per object of (T_i, *grid.shape) float32:
            P(m_j = object i with type t).
        robot_cells: bool array of grid.shape.
        observed: bool array of grid.shape (cells the grid has evidence for).
        grid_probabilities: float array of grid.shape: the grid's own p_j.
        consistent, message: as in ObjectPosteriorMessage.
        swept: bool array of grid.shape: cells the robot swept without contact
            (None when the producer does not know them).
    """

    grid: VoxelGrid | None
    occupied: np.ndarray
    object_cells: np.ndarray
    object_type_cells: list[np.ndarray]
    robot_cells: np.ndarray
    observed: np.ndarray
    grid_probabilities: np.ndarray
    consistent: bool = True
    message: str = ""
    swept: np.ndarray | None = None
