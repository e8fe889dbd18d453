"""drake-belief: object and occupancy beliefs, fused on demand.

The numpy core of drake-belief (never imports pydrake). See Wong, Kaelbling and
Lozano-Perez, "Not Seeing Is Also Believing: Combining Object and Metric Spatial
Information" (ICRA 2014).
"""

from drake_belief.belief import ObjectBelief, entropy
from drake_belief.dense import (
    DenseObjectPosterior,
    DensePoseBelief,
    box_templates,
    fuse_dense,
    gaussian_pose_prior,
    uniform_pose_prior,
)
from drake_belief.errors import (
    BeliefFileError,
    CellOutOfGridError,
    DrakeBeliefError,
    FootprintOutOfGridError,
    InconsistentEvidenceError,
    InvalidGeometryError,
    InvalidGridError,
    InvalidHypothesesError,
    InvalidParameterError,
    InvalidProbabilityError,
    InvalidSensorDataError,
)
from drake_belief.footprints import (
    box_footprint,
    boxes_footprint,
    cylinder_footprint,
    pose_from_xyz_yaw,
    segment_footprint,
    sphere_footprint,
    union_footprint,
)
from drake_belief.fusion import ObjectPosterior, Posterior, fuse
from drake_belief.grid import (
    OccupancyGrid,
    SensorModel,
    VoxelGrid,
    logit,
    probability_from_log_odds,
)
from drake_belief.integration import IntegrationStats, PinholeIntrinsics
from drake_belief.io import SavedBelief, load_belief, save_belief

__all__ = [
    "BeliefFileError",
    "CellOutOfGridError",
    "DenseObjectPosterior",
    "DensePoseBelief",
    "DrakeBeliefError",
    "FootprintOutOfGridError",
    "InconsistentEvidenceError",
    "IntegrationStats",
    "InvalidGeometryError",
    "InvalidGridError",
    "InvalidHypothesesError",
    "InvalidParameterError",
    "InvalidProbabilityError",
    "InvalidSensorDataError",
    "ObjectBelief",
    "ObjectPosterior",
    "OccupancyGrid",
    "PinholeIntrinsics",
    "Posterior",
    "SavedBelief",
    "SensorModel",
    "VoxelGrid",
    "box_footprint",
    "box_templates",
    "boxes_footprint",
    "cylinder_footprint",
    "entropy",
    "fuse",
    "fuse_dense",
    "gaussian_pose_prior",
    "load_belief",
    "logit",
    "pose_from_xyz_yaw",
    "probability_from_log_odds",
    "save_belief",
    "segment_footprint",
    "sphere_footprint",
    "uniform_pose_prior",
    "union_footprint",
]
