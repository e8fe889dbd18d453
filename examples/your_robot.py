"""Your robot, your objects, your detector: a mug that might be a tall bottle, settled by the free space above it.

A Drake user's own setup, nothing of the Panda's or the demo scenes':

- a 3-link arm (a column turning about z, two pitching links), each link a
  convex OBJ prism written to a temporary folder at run time and loaded from a
  URDF with ``<drake:declare_convex/>`` (Drake's ``Convex``), held still;
- a table (top at z = 0), given to ``AddBeliefStack`` as ``static_geometry``,
  and on it a mug: truly a cylinder and a handle, believed a ``mug`` or a
  ``tall_bottle`` (a 25 cm cylinder, ``symmetry="continuous"``), 50/50;
- a world-fixed ``RgbdSensor`` of the script's own, and its own detector,
  :class:`CentroidDetector`: the labelled pixels back-projected with their
  depth, their centroid reported as a position-only ``Detection`` (x, y, z)
  with equal type likelihoods: it cannot tell a mug from a bottle;
- ``AddBeliefStack(detections=..., depth_image=..., X_WC=..., camera_info=...)``,
  which adds no camera or detector of its own. The rays above the mug, where a
  bottle would stand, end on the table behind it: that free space rules the
  bottle out;
- the risk (``motion_collision_probability``, stuff counted where the grid saw
  it occupied) of a straight joint-space sweep of the forearm over the mug,
  through the place a bottle would fill, before the look and after it.

Example:
    python examples/your_robot.py            # prints P(mug) and the sweep's risk
    python examples/your_robot.py --json     # the same as one JSON object
    python examples/your_robot.py --meshcat  # watch it in a browser (localhost)
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Cylinder,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    ProximityProperties,
    RenderEngineVtkParams,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageLabel16I, RgbdSensor
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import prism_mesh, write_obj
from drake_belief.systems import (
    AddBeliefStack,
    BoxPart,
    BuildBeliefPlanningModel,
    ConnectKinematicPositions,
    CylinderPart,
    Detection,
    MakeDepthCamera,
    ObjectSpec,
    ObjectType,
    RobotCellQuery,
    VoxelGrid,
    belief_obstacle_mask,
    camera_pose_looking_at,
    motion_collision_probability,
)

# The arm: link lengths (m) and radius; the column stands at the origin on the table.
COLUMN, UPPER, FORE, RADIUS = 0.3, 0.3, 0.3, 0.045
BASE_HEIGHT = 0.005  # the column's foot, just clear of the table (the checker counts touching as collision)
LOOK_POSITIONS = (math.pi, -0.6, 1.2)  # turned away from the mug while the camera looks
# The sweep: the forearm horizontal at 20 cm (its underside 6 cm above the mug's rim), over the mug.
SWEEP_HEIGHT, SWEEP_YAWS = 0.20, (-0.5, 0.5)
# The mug: a cylinder (9.5 cm tall: its top face inside the cells below z = 0.10) and a handle; its frame at the
# cylinder's centre.
MUG_RADIUS, MUG_HEIGHT = 0.04, 0.095
HANDLE_SIZE, HANDLE_OFFSET = (0.03, 0.015, 0.06), 0.055
BOTTLE_HEIGHT = 0.25
MUG_XY, MUG_YAW = (0.45, 0.0), 0.8
TABLE_SIZE, X_WTABLE = (1.1, 1.2, 0.05), RigidTransform([0.45, 0.0, -0.025])  # top at z = 0
CAMERA_INFO = CameraInfo(320, 240, math.pi / 4)
CAMERA_EYE, CAMERA_TARGET = (0.45, -0.7, 0.45), (0.45, 0.0, 0.08)
GRID = VoxelGrid((25, 30, 16), 0.02, (0.2, -0.3, 0.0))  # table top at z = 0: the grid's first layer sits on it
PERIOD, LOOK_UNTIL = 0.1, 0.6


def sweep_positions(height: float) -> np.ndarray:
    """(2, 3) start and end of the sweep: the column turning, the forearm horizontal at ``height`` (m)."""
    shoulder = math.asin((BASE_HEIGHT + COLUMN - height) / UPPER)
    return np.array([(yaw, shoulder, -shoulder) for yaw in SWEEP_YAWS])


def translation(x: float, y: float, z: float) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = (x, y, z)
    return X


def mug_spec() -> ObjectSpec:
    """The belief: a mug (cylinder and handle) or a tall bottle (one cylinder, symmetric about z), both standing."""
    handle = BoxPart(HANDLE_SIZE, translation(HANDLE_OFFSET, 0.0, 0.0))
    mug = ObjectType("mug", (CylinderPart(MUG_RADIUS, MUG_HEIGHT), handle))
    # Same footprint and frame (the centre of its lowest MUG_HEIGHT): only its height tells it apart.
    bottle_part = CylinderPart(MUG_RADIUS, BOTTLE_HEIGHT, translation(0.0, 0.0, 0.5 * (BOTTLE_HEIGHT - MUG_HEIGHT)))
    bottle = ObjectType("tall_bottle", (bottle_part,), symmetry="continuous")
    return ObjectSpec(
        name="mug",
        types=(mug, bottle),
        type_prior=(0.5, 0.5),
        initial_pose=(MUG_XY[0], MUG_XY[1], 0.5 * MUG_HEIGHT, 0.0),
        initial_covariance=np.diag([0.03**2, 0.03**2, 0.01**2, math.pi**2]),
    )


def write_arm_urdf(folder: Path) -> Path:
    """The arm's URDF and its convex OBJ links in ``folder``: column (yaw about z), upper arm and forearm (pitch)."""
    links, joints = [], []
    chain = (("column", COLUMN, "0 0 1", "0 0 0", f"0 0 {0.5 * COLUMN}", "0 0 0"),
             ("upper", UPPER, "0 1 0", f"0 0 {COLUMN}", f"{0.5 * UPPER} 0 0", "0 1.5707963267948966 0"),
             ("fore", FORE, "0 1 0", f"{UPPER} 0 0", f"{0.5 * FORE} 0 0", "0 1.5707963267948966 0"))  # fmt: skip
    parent = "base"
    for name, length, axis, joint_xyz, link_xyz, link_rpy in chain:
        write_obj(folder / f"{name}.obj", *prism_mesh(RADIUS, length))  # a 32-sided convex prism
        geometry = f'<geometry><mesh filename="{name}.obj"><drake:declare_convex/></mesh></geometry>'
        origin = f'<origin xyz="{link_xyz}" rpy="{link_rpy}"/>'
        links.append(
            f'<link name="{name}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
            f'ixz="0" iyz="0"/></inertial><collision>{origin}{geometry}</collision>'
            f"<visual>{origin}{geometry}</visual></link>"
        )
        joints.append(
            f'<joint name="{name}_joint" type="revolute"><parent link="{parent}"/><child link="{name}"/>'
            f'<origin xyz="{joint_xyz}"/><axis xyz="{axis}"/><limit lower="-3.2" upper="3.2"/></joint>'
        )
        parent = name
    urdf = folder / "arm.urdf"
    urdf.write_text(
        '<?xml version="1.0"?><robot name="arm" xmlns:drake="http://drake.mit.edu"><link name="base"/>'
        '<joint name="fix" type="fixed"><parent link="world"/><child link="base"/>'
        f'<origin xyz="0 0 {BASE_HEIGHT}"/></joint>'
        + "".join(links) + "".join(joints) + "</robot>"
    )  # fmt: skip
    return urdf


def add_scene(plant: MultibodyPlant, urdf: Path):
    """The arm, the table (top at z = 0) and the true mug (a cylinder and a handle), welded; returns the instances."""
    (arm,) = Parser(plant).AddModels(str(urdf))
    world = plant.world_body()
    table = plant.AddModelInstance("table")
    top = plant.AddRigidBody("table", table)
    plant.RegisterCollisionGeometry(top, RigidTransform(), Box(*TABLE_SIZE), "table", CoulombFriction(0.5, 0.5))
    plant.RegisterVisualGeometry(top, RigidTransform(), Box(*TABLE_SIZE), "table", np.array([0.6, 0.45, 0.3, 1]))
    plant.WeldFrames(world.body_frame(), top.body_frame(), X_WTABLE)
    mug = plant.AddRigidBody("mug", plant.AddModelInstance("mug"))
    for name, shape, X in (
        ("cup", Cylinder(MUG_RADIUS, MUG_HEIGHT), RigidTransform()),
        ("handle", Box(*HANDLE_SIZE), RigidTransform([HANDLE_OFFSET, 0.0, 0.0])),
    ):
        plant.RegisterCollisionGeometry(mug, X, shape, name, CoulombFriction(0.5, 0.5))
        # A visual geometry has the perception role too: the label image shows the mug's body index.
        plant.RegisterVisualGeometry(mug, X, shape, name, np.array([0.9, 0.9, 0.85, 1.0]))
    X_WMug = RigidTransform(RollPitchYaw(0.0, 0.0, MUG_YAW), [MUG_XY[0], MUG_XY[1], 0.5 * MUG_HEIGHT])
    plant.WeldFrames(world.body_frame(), mug.body_frame(), X_WMug)
    return arm, table, int(mug.index())


class CentroidDetector(LeafSystem):
    """Your detector: the centroid of one label's pixels, back-projected with their depth, as a position-only Detection.

    Inputs ``label_image`` (ImageLabel16I), ``depth_image`` (ImageDepth32F, m)
    and ``X_WC`` (the optical frame's pose); output ``detections`` (a list of
    Detection, empty when fewer than ``min_pixels`` pixels with a depth show
    the label). The covariance is ``sigma``^2 per axis; the type likelihoods
    are equal (a centroid says nothing of the type).
    """

    def __init__(self, info: CameraInfo, label: int, object_name: str, num_types: int, sigma=0.02, min_pixels=20):
        super().__init__()
        self._info, self._label, self._name = info, label, object_name
        self._num_types, self._sigma, self._min_pixels = num_types, sigma, min_pixels
        w, h = info.width(), info.height()
        self._label_port = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I(w, h)))
        self._depth_port = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F(w, h)))
        self._pose_port = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self.DeclareAbstractOutputPort("detections", lambda: AbstractValue.Make([]), self._calc)

    def _calc(self, context, output) -> None:
        labels = np.asarray(self._label_port.Eval(context).data)[:, :, 0]
        depth = np.asarray(self._depth_port.Eval(context).data)[:, :, 0]
        v, u = np.nonzero((labels == self._label) & np.isfinite(depth) & (depth > 0.0))
        if v.size < self._min_pixels:
            output.set_value([])
            return
        d = depth[v, u].astype(np.float64)
        info = self._info
        p_C = np.stack([(u - info.center_x()) / info.focal_x() * d, (v - info.center_y()) / info.focal_y() * d, d])
        p_W = self._pose_port.Eval(context).multiply(p_C).mean(axis=1)
        pose = np.array([p_W[0], p_W[1], p_W[2], np.nan])  # no yaw
        covariance = self._sigma**2 * np.eye(3)
        likelihoods = np.ones(self._num_types)
        detection = Detection(self._name, pose, covariance, likelihoods, context.get_time(), ("x", "y", "z"))
        output.set_value([detection])


def run(
    *,
    sweep_height: float = SWEEP_HEIGHT,
    num_samples: int = 64,
    seed: int = 0,
    meshcat: Meshcat | None = None,
    verbose: bool = True,
) -> dict:
    """Look at the mug with your camera and detector, fuse, and score the sweep over it before and after."""
    with tempfile.TemporaryDirectory() as folder:  # the arm's URDF and OBJ links, for the run's length
        return _run(write_arm_urdf(Path(folder)), sweep_height, num_samples, seed, meshcat, verbose)


def _run(urdf: Path, sweep_height: float, num_samples: int, seed: int, meshcat: Meshcat | None, verbose: bool) -> dict:
    spec = mug_spec()
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    plant = MultibodyPlant(0.0)  # kinematic: nothing integrates it
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    arm, table, mug_label = add_scene(plant, urdf)
    plant.Finalize()
    positions = builder.AddSystem(ConstantVectorSource(np.array(LOOK_POSITIONS)))
    ConnectKinematicPositions(builder, plant, scene_graph, positions.get_output_port())

    # For planning: the arm and the table in a planning plant (RobotDiagram and collision checker), no belief yet.
    def add_arm(planning_plant: MultibodyPlant):
        return Parser(planning_plant).AddModels(str(urdf))

    def add_table(planning_plant: MultibodyPlant) -> None:
        world_body = planning_plant.world_body()
        planning_plant.RegisterCollisionGeometry(world_body, X_WTABLE, Box(*TABLE_SIZE), "table", ProximityProperties())

    bare = BuildBeliefPlanningModel(add_arm, boxes=np.zeros((0, 2, 3)), add_environment=add_table)

    # Your camera, fixed in the world, with a renderer of your own.
    scene_graph.AddRenderer("my_renderer", MakeRenderEngineVtk(RenderEngineVtkParams()))
    X_WC = camera_pose_looking_at(CAMERA_EYE, CAMERA_TARGET)
    camera = builder.AddSystem(
        RgbdSensor(scene_graph.world_frame_id(), X_WC, MakeDepthCamera(CAMERA_INFO, renderer_name="my_renderer"))
    )
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    detector = builder.AddSystem(CentroidDetector(CAMERA_INFO, mug_label, spec.name, len(spec.types)))
    builder.Connect(camera.label_image_output_port(), detector.GetInputPort("label_image"))
    builder.Connect(camera.depth_image_32F_output_port(), detector.GetInputPort("depth_image"))
    builder.Connect(camera.body_pose_in_world_output_port(), detector.GetInputPort("X_WC"))

    stack = AddBeliefStack(
        builder,
        plant,
        scene_graph,
        objects=[spec],
        grid=GRID,
        robot_model_instances=[arm],
        detections=detector.GetOutputPort("detections"),
        depth_image=camera.depth_image_32F_output_port(),
        X_WC=camera.body_pose_in_world_output_port(),
        camera_info=CAMERA_INFO,
        static_geometry=[table],
        period=PERIOD,
        num_samples=num_samples,
        seed=seed,
        meshcat=meshcat,
    )
    assert stack.camera is None and stack.detector is None  # yours, not the stack's
    if meshcat is not None:  # the scene itself, beside the stack's drawing of the belief
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    simulator = Simulator(builder.Build())
    query = RobotCellQuery(bare.diagram, bare.robot_model_instances, GRID)
    sweep = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], sweep_positions(sweep_height).T)

    def report(when: str) -> dict:
        posterior = stack.fusion.EvalPosterior(simulator.get_context())
        p_types = posterior.objects[0].type_probabilities(len(spec.types))
        seen_occupied = posterior.observed & (posterior.grid_probabilities() >= 0.5)
        risk = motion_collision_probability(posterior, query, sweep, stuff_cells=seen_occupied)
        result = {"P(mug)": float(p_types[0]), "P(tall_bottle)": float(p_types[1]), "sweep_risk": float(risk)}
        result["observed_cells"] = int(posterior.observed.sum())
        result["seen_occupied_cells"] = int(seen_occupied.sum())
        hypotheses = posterior.objects[0]  # the pose samples of both types, weighted by fusion
        weights = hypotheses.probabilities / hypotheses.probabilities.sum()
        result["fused_position"] = (weights @ hypotheses.belief.poses[:, :3, 3]).tolist()
        if verbose:
            print(
                f"{when}: P(mug) = {p_types[0]:.3f}, P(tall_bottle) = {p_types[1]:.3f}; {result['observed_cells']} "
                f"cells seen, {result['seen_occupied_cells']} of them occupied; collision probability of the "
                f"sweep over the mug: {risk:.3f}"
            )
        return result

    simulator.Initialize()
    before = report("before the look")
    simulator.AdvanceTo(LOOK_UNTIL)
    after = report(f"after the look ({LOOK_UNTIL:g} s)")
    belief = stack.object_filter.get_object_belief_output_port().Eval(
        stack.object_filter.GetMyContextFromRoot(simulator.get_context())
    )
    after["detections"] = int(belief.num_detections[0])
    # The checker's view: the table and boxes over the cells the belief calls occupied (p >= 0.6), padded so that
    # "free in the checker" means "no such cell touched" by the risk's count.
    mask = belief_obstacle_mask(stack.fusion.EvalPosterior(simulator.get_context()), 0.6)
    model = BuildBeliefPlanningModel(add_arm, grid=GRID, mask=mask, add_environment=add_table)
    after["belief_boxes"] = int(model.boxes.shape[0])
    after["checker_free"] = bool(model.checker.CheckEdgeCollisionFree(*sweep_positions(sweep_height)))
    after["filtered_position"] = belief.means[0][0][:3].tolist()  # the mug type's mean (no yaw observed)
    if verbose:
        show = lambda p: "({:.3f}, {:.3f}, {:.3f})".format(*p)  # noqa: E731
        print(
            f"detections fused: {after['detections']} (position only, from your detector); the mug's position "
            f"filtered {show(after['filtered_position'])}, fused {show(after['fused_position'])}, "
            f"truly {show((*MUG_XY, 0.5 * MUG_HEIGHT))} m"
        )
        print(
            f"the planning model's checker (the table, {after['belief_boxes']} belief boxes): the sweep is "
            + ("collision-free" if after["checker_free"] else "IN COLLISION")
        )
    return {"before": before, "after": after}


def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="fusion's seed (default: 0)")
    parser.add_argument("--num-samples", type=int, default=64, help="pose samples per type in fusion (default: 64)")
    parser.add_argument(
        "--sweep-height", type=float, default=SWEEP_HEIGHT, help="the forearm's height over the mug (default: 0.2 m)"
    )
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object instead")
    parser.add_argument("--meshcat", action="store_true", help="draw the belief in a Meshcat on localhost")
    args = parser.parse_args(argv)
    meshcat = None
    if args.meshcat:
        params = MeshcatParams()
        params.host = "localhost"
        meshcat = Meshcat(params)
        print(f"Meshcat: {meshcat.web_url()}")
    results = run(
        sweep_height=args.sweep_height, num_samples=args.num_samples, seed=args.seed, meshcat=meshcat,
        verbose=not args.json,
    )  # fmt: skip
    if args.json:
        print(json.dumps(results))
    if meshcat is not None:
        try:
            input("press Enter to quit")
        except EOFError:  # no terminal
            pass
    return results


if __name__ == "__main__":
    main()
