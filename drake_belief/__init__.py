"""drake-belief: object and occupancy beliefs, fused on demand.

The numpy core of drake-belief (never imports pydrake). See Wong, Kaelbling and
Lozano-Perez, "Not Seeing Is Also Believing: Combining Object and Metric Spatial
Information" (ICRA 2014).
"""

from drake_belief.belief import ObjectBelief, entropy
from drake_belief.camera import PinholeIntrinsics, back_project
from drake_belief.dense import DensePoseBelief, box_templates, gaussian_pose_prior, uniform_pose_prior
from drake_belief.dense_fusion import DenseObjectPosterior, fuse_dense
from drake_belief.errors import (
    BeliefFileError,
    CellOutOfGridError,
    ContactSetsTooLargeError,
    DrakeBeliefError,
    FootprintOutOfGridError,
    GridTooLargeError,
    InconsistentEvidenceError,
    InvalidGeometryError,
    InvalidGridError,
    InvalidHypothesesError,
    InvalidMeshError,
    InvalidParameterError,
    InvalidProbabilityError,
    InvalidSensorDataError,
    InvalidTypeError,
    MissingDependencyError,
    MissingPortError,
    NoSolutionError,
    UnsupportedShapeError,
)
from drake_belief.footprints import (
    box_footprint,
    boxes_footprint,
    cylinder_footprint,
    segment_footprint,
    sphere_footprint,
    union_footprint,
)
from drake_belief.fusion import fuse
from drake_belief.grid import OccupancyGrid
from drake_belief.hypotheses import SampledObject, sample_object, sample_objects, sample_poses, voxelise_boxes
from drake_belief.io import SavedBelief, load_belief, save_belief
from drake_belief.object_filter import ObjectFilterState
from drake_belief.objects import BoxPart, Detection, ObjectSpec, ObjectType
from drake_belief.part_cells import voxelise_parts
from drake_belief.parts import CapsulePart, CylinderPart, MeshPart, SpherePart, prism_mesh, read_obj, write_obj
from drake_belief.planning import cells_to_boxes, collision_probability, expected_information_gain
from drake_belief.poses import circular_mean_pose, matrix_to_pose, pose_from_xyz_yaw, pose_to_matrix, wrap_angle
from drake_belief.posterior import GroupDistribution, ObjectPosterior, Posterior
from drake_belief.scan_rays import IntegrationStats
from drake_belief.sensor_model import SensorModel, logit, probability_from_log_odds
from drake_belief.voxel_grid import VoxelGrid

__all__ = [
    "BeliefFileError",
    "BoxPart",
    "CapsulePart",
    "CylinderPart",
    "CellOutOfGridError",
    "ContactSetsTooLargeError",
    "DenseObjectPosterior",
    "DensePoseBelief",
    "Detection",
    "DrakeBeliefError",
    "FootprintOutOfGridError",
    "GridTooLargeError",
    "InconsistentEvidenceError",
    "IntegrationStats",
    "InvalidGeometryError",
    "InvalidTypeError",
    "InvalidGridError",
    "InvalidHypothesesError",
    "InvalidMeshError",
    "InvalidParameterError",
    "InvalidProbabilityError",
    "InvalidSensorDataError",
    "MissingPortError",
    "NoSolutionError",
    "MissingDependencyError",
    "MeshPart",
    "ObjectBelief",
    "ObjectFilterState",
    "GroupDistribution",
    "ObjectPosterior",
    "ObjectSpec",
    "ObjectType",
    "OccupancyGrid",
    "PinholeIntrinsics",
    "Posterior",
    "SampledObject",
    "SavedBelief",
    "SensorModel",
    "SpherePart",
    "UnsupportedShapeError",
    "VoxelGrid",
    "back_project",
    "box_footprint",
    "box_templates",
    "boxes_footprint",
    "cells_to_boxes",
    "circular_mean_pose",
    "collision_probability",
    "cylinder_footprint",
    "entropy",
    "expected_information_gain",
    "fuse",
    "fuse_dense",
    "gaussian_pose_prior",
    "load_belief",
    "logit",
    "matrix_to_pose",
    "pose_from_xyz_yaw",
    "pose_to_matrix",
    "probability_from_log_odds",
    "prism_mesh",
    "read_obj",
    "write_obj",
    "sample_object",
    "sample_objects",
    "sample_poses",
    "save_belief",
    "segment_footprint",
    "sphere_footprint",
    "uniform_pose_prior",
    "union_footprint",
    "voxelise_boxes",
    "voxelise_parts",
    "wrap_angle",
]
