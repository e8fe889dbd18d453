"""drake-belief: object and occupancy beliefs, fused on demand.

The numpy core of drake-belief (never imports pydrake). See Wong, Kaelbling and
Lozano-Perez, "Not Seeing Is Also Believing: Combining Object and Metric Spatial
Information" (ICRA 2014).
"""

from drake_belief.belief import ObjectBelief, entropy
from drake_belief.camera import PinholeIntrinsics, back_project
from drake_belief.errors import (
    BeliefFileError,
    CellOutOfGridError,
    DrakeBeliefError,
    FootprintOutOfGridError,
    GridTooLargeError,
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
    IntegrationStats,
    OccupancyGrid,
    SensorModel,
    VoxelGrid,
    logit,
    probability_from_log_odds,
)
from drake_belief.io import SavedBelief, load_belief, save_belief

__all__ = [
    "BeliefFileError",
    "CellOutOfGridError",
    "DrakeBeliefError",
    "FootprintOutOfGridError",
    "GridTooLargeError",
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
    "back_project",
    "box_footprint",
    "boxes_footprint",
    "cylinder_footprint",
    "entropy",
    "fuse",
    "load_belief",
    "logit",
    "pose_from_xyz_yaw",
    "probability_from_log_odds",
    "save_belief",
    "segment_footprint",
    "sphere_footprint",
    "union_footprint",
]
