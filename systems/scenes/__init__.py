"""Demo scenes for the belief stack: a Panda at a table, and the toy-train scenario of the paper's Fig. 6.

Demo helpers, kept out of ``drake_belief.systems`` (whose names are the belief
stack itself). The Panda comes from the ``example-robot-data`` package, which
the ``panda`` extra installs (``pip install "drake-belief[panda]"``).

- :mod:`~drake_belief.systems.scenes.panda`: :func:`AddPanda`, :func:`panda_urdf_path`;
- :mod:`~drake_belief.systems.scenes.table_top`: :func:`MakeTableTopScene`, the
  table (:func:`AddTableCollision`, :func:`BuildPandaTablePlanningModel`);
- :mod:`~drake_belief.systems.scenes.train`: the toy train's scene and its driver
  (:func:`AddTrainScene`, :class:`TrainSceneDriver`);
- :mod:`~drake_belief.systems.scenes.train_sweep`: its planned sweep;
- :mod:`~drake_belief.systems.scenes.train_actions`: its actions' expected gains;
- :mod:`~drake_belief.systems.scenes.train_run`: the scenario's run
  (:func:`run_train_scenario`; ``examples/train_demo.py`` is its command line);
- :mod:`~drake_belief.systems.scenes.train_result`: what a run measured (:class:`TrainScenarioResult`).

Every public name of those modules but the train's constants is importable from here, and so are the
generic helpers of :mod:`drake_belief.systems.helpers` (:func:`camera_pose_looking_at`,
:func:`ConnectKinematicPositions`, :class:`BodyPosesFromPositions`), whose home is ``drake_belief.systems``.
"""

# The generic helpers' home is drake_belief.systems.helpers (exported from drake_belief.systems); the scenes
# re-export them so that code written against the scenes keeps working.
from drake_belief.systems.helpers import BodyPosesFromPositions, ConnectKinematicPositions, camera_pose_looking_at
from drake_belief.systems.scenes.panda import (
    PANDA_HAND_CAPSULE_OFFSET,
    PANDA_HAND_FINGERTIP_DEPTH,
    PANDA_HAND_FRAME,
    PANDA_HAND_HALF_LENGTH,
    PANDA_HAND_HALF_SEGMENT,
    PANDA_HAND_RADIUS,
    AddPanda,
    panda_urdf_path,
    panda_urdf_text,
)
from drake_belief.systems.scenes.table_top import (
    PANDA_HOME_POSITIONS,
    TABLE_CENTER_XY,
    TABLE_SIZE,
    AddTableCollision,
    AddWeldedBox,
    BuildPandaTablePlanningModel,
    MakeTableTopScene,
    SceneBox,
    TableTopScene,
    table_scene_box,
)
from drake_belief.systems.scenes.train import (
    AddTrainScene,
    DriverState,
    MotionPlan,
    TrainScene,
    TrainSceneDriver,
    train_grid,
    train_pose,
    train_spec,
)
from drake_belief.systems.scenes.train_actions import choose_train_action, revealed_cells
from drake_belief.systems.scenes.train_result import TrainScenarioResult
from drake_belief.systems.scenes.train_run import TrainScenario, build_train_scenario, run_train_scenario
from drake_belief.systems.scenes.train_sweep import TrainSweep, plan_sweep

__all__ = [
    "PANDA_HAND_CAPSULE_OFFSET",
    "PANDA_HAND_FINGERTIP_DEPTH",
    "PANDA_HAND_FRAME",
    "PANDA_HAND_HALF_LENGTH",
    "PANDA_HAND_HALF_SEGMENT",
    "PANDA_HAND_RADIUS",
    "PANDA_HOME_POSITIONS",
    "TABLE_CENTER_XY",
    "TABLE_SIZE",
    "AddPanda",
    "AddTableCollision",
    "AddTrainScene",
    "AddWeldedBox",
    "BodyPosesFromPositions",
    "BuildPandaTablePlanningModel",
    "ConnectKinematicPositions",
    "DriverState",
    "MakeTableTopScene",
    "MotionPlan",
    "SceneBox",
    "TableTopScene",
    "TrainScenario",
    "TrainScenarioResult",
    "TrainScene",
    "TrainSceneDriver",
    "TrainSweep",
    "build_train_scenario",
    "camera_pose_looking_at",
    "choose_train_action",
    "panda_urdf_path",
    "panda_urdf_text",
    "plan_sweep",
    "revealed_cells",
    "run_train_scenario",
    "table_scene_box",
    "train_grid",
    "train_pose",
    "train_spec",
]
