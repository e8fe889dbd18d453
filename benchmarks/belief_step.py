"""The whole belief step, timed alone: the occupancy filter's work and fusion, beside OctoMap's insertion.

One step of what ``AddBeliefStack``'s filters and fusion do every period
(``OccupancyGridFilter._Update`` then ``BeliefFusion``'s outputs), called
directly, outside a simulator, on two scans of the table-top scene of
``drake_belief.testing`` (:func:`~drake_belief.testing.table_top_scene`, rays
to 2.5 m, no-return pixels carving free space up to it):

- (a) a 320x240 depth image into a 1 cm grid (the scene's 2 m x 2.2 m x 1.6 m grid, 7 M cells);
- (b) a 640x480 depth image into a 2 cm grid (0.9 M cells).

The Franka Panda stands at the far edge of the table, in the camera's view,
and swings its arm over the table (joints 1 and 2 linear in time over 2 s); each
step is one 0.1 s interval of that motion. The parts of a step, each timed:

- **robot cells now**: the SceneGraph's query object at the interval's end,
  :func:`~drake_belief.systems.robot_geometry.geometry_snapshot` and
  :func:`~drake_belief.systems.robot_geometry.cells_inside` (the message's
  ``robot_cells``);
- **robot motion cells**: ``RobotCellQuery(...).motion_cells([q_start, q_end]).inside``,
  the filter's motion evidence (``RobotMotionEvidence.inside_cells``);
- **robot points dropped**: :func:`~drake_belief.camera.back_project` and
  :func:`~drake_belief.systems.robot_geometry.points_within_distance` at the
  filter's default margin (2 cm), those pixels set to NaN;
- **depth integration**: :meth:`~drake_belief.grid.OccupancyGrid.integrate_depth_image`
  (ray selection and casting, on ``--threads`` threads);
- **grid bookkeeping**: the step's copy of the grid (copy-on-write) and ``mark_swept`` of the motion cells;
- **fusion**: ``BeliefFusion`` (the train of ``benchmarks/fusion_query.py``, two
  types, ``--samples`` pose samples per type) given a changed object belief and
  the step's new occupancy message every step: ``EvalFusion`` (the kept pose
  samples re-weighed for the new belief, or drawn and voxelised afresh when
  the belief moved too far or the new grid leaves them unrepresentative;
  fusing; the posterior messages it caches, whose dense per-cell maps are
  computed only when a reader asks for them, so none is here; hypotheses are
  scored from the cells their footprints index, the robot's cells folded in
  there: what is left per grid cell is ``fuse``'s checked copy of the robot's
  cell mask),
  then the per-step unrestricted update a simulator runs, which keeps the
  step's sample sets in the fusion's state (``BeliefFusion.get_sample_sets``),
  as ``AddBeliefStack`` in a simulator does;
- **fusion messages**: its two outputs evaluated (taken from that cache).

Inside the depth integration, the casting of the rays and the collection of
the cells they marked (``_raycast.mark_scan_threaded``) is timed in every
step too; the step without it says how many frames per second the rest of the
step leaves, were the casting free.

Each step's depth image is the scene's with the Panda at the step's end
rendered into it (Drake's VTK engine, its collision shapes as its visuals;
rendered before the clocks start, as a camera would). Beside each step, in the
same loop, OctoMap's ``insertPointCloud`` (the ``pyoctomap`` binding, as in
``benchmarks/integrate_vs_octomap.py``) inserts the same image's cloud (the
Panda's points included) into a fresh tree. The last line is ``whole step vs OctoMap insertion: R.Rx``, the
smaller of the two scans' ratios of median OctoMap time to median step time.

Run::

    .venv/bin/python benchmarks/belief_step.py [--repetitions 5] [--threads T] [--samples 256]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # BLAS serial; the grid's own threads are --threads

import numpy as np  # noqa: E402
from pydrake.geometry import (  # noqa: E402
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RollPitchYaw  # noqa: E402
from pydrake.planning import RobotDiagramBuilder  # noqa: E402
from pydrake.systems.sensors import CameraInfo  # noqa: E402

from drake_belief import BoxPart, ObjectSpec, ObjectType, OccupancyGrid, VoxelGrid, _raycast  # noqa: E402
from drake_belief._ray_selection import EDGE_BIN_FACTOR, EXTREME_DIRECTIONS, select_rays  # noqa: E402
from drake_belief.camera import back_project  # noqa: E402
from drake_belief.poses import pose_to_matrix  # noqa: E402
from drake_belief.scan_rays import depth_image_rays  # noqa: E402
from drake_belief.systems.fusion_system import BeliefFusion  # noqa: E402
from drake_belief.systems.messages import ObjectBeliefMessage, OccupancyMessage  # noqa: E402
from drake_belief.systems.motion import RobotCellQuery  # noqa: E402
from drake_belief.systems.robot_geometry import (  # noqa: E402
    cells_inside,
    geometry_snapshot,
    points_within_distance,
    robot_geometry_ids,
)
from drake_belief.systems.scenes import AddPanda  # noqa: E402
from drake_belief.testing import CAMERA_RANGE, cloud_of, table_top_grid, table_top_scene  # noqa: E402

PERIOD = 0.1  # s, the filter's update period
DURATION = 2.0  # s, the arm's swing
ROBOT_MARGIN = 0.02  # m, OccupancyFilterOptions' default
# The Panda's base at the table's far edge, facing the camera (its x axis along -y).
X_W_BASE = RigidTransform(RollPitchYaw(0.0, 0.0, -np.pi / 2), [0.0, 0.55, 0.745])  # pyright: ignore[reportCallIssue, reportArgumentType]
Q_START = np.array([-0.8, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785, 0.02, 0.02])
Q_END = np.array([0.8, 0.3, 0.0, -2.2, 0.0, 2.0, 0.785, 0.02, 0.02])
CAR = (0.08, 0.05, 0.06)
# The front car's centre over the scene's box at x 0.103..0.283, y 0.097..0.253 (the two cars span its length).
TRAIN_X, TRAIN_Y = 0.243, 0.175
PARTS = ("robot cells now", "robot motion cells", "robot points dropped", "depth integration", "grid bookkeeping")
PARTS += ("fusion", "fusion messages")
GOAL_RATIO = 10.0
GOAL_FPS = 30.0


def train() -> ObjectSpec:
    """The two-type train of benchmarks/fusion_query.py, on the table top (z = 0.745 m), believed where the
    scene has a box of its length (the evidence agrees with the belief)."""
    one = ObjectType("one car", (BoxPart(CAR),))
    two = ObjectType("two cars", (BoxPart(CAR), BoxPart(CAR, pose_to_matrix([-0.10, 0.0, 0.0, 0.0]))))
    return ObjectSpec("train", (one, two), (0.5, 0.5), initial_pose=(TRAIN_X, TRAIN_Y, 0.775, 0.0))


def belief(spec: ObjectSpec, x: float) -> ObjectBeliefMessage:
    covariance = np.diag([0.01, 0.01, 0.002, 0.1]) ** 2
    return ObjectBeliefMessage(
        specs=(spec,),
        type_probabilities=[np.array([0.4, 0.6])],
        means=[np.tile([x, TRAIN_Y, 0.775, 0.02], (2, 1))],
        covariances=[np.tile(covariance, (2, 1, 1))],
        num_detections=np.ones(1, dtype=np.int64),
    )


@dataclass
class BeliefStepScene:
    """Everything a step needs, built once: the scan, the Panda's model and query, the fusion system."""

    grid: VoxelGrid
    depth: np.ndarray  # the table-top scene without the robot
    intrinsics: object
    X_WC: np.ndarray
    origin_W: np.ndarray  # noqa: N815 (monogram: in the world W)
    query: RobotCellQuery
    ids: list
    fusion: BeliefFusion
    threads: int | None
    diagram: object = None
    context: object = None
    fusion_context: object = None
    update_context: object = None  # the fusion's scratch context, whose state receives its per-step update
    camera: object = None
    beliefs: list = field(default_factory=list)
    steps: int = 0
    images: dict = field(default_factory=dict)

    def depth_at(self, j: int) -> np.ndarray:
        """The camera's depth image after j steps: the scene's, with the Panda (rendered by Drake's VTK engine)
        where it is nearer (computed once per configuration, read-only)."""
        j %= 2 * self.steps
        if j not in self.images:
            plant = self.diagram.plant()  # pyright: ignore[reportAttributeAccessIssue]
            scene_graph = self.diagram.scene_graph()  # pyright: ignore[reportAttributeAccessIssue]
            context = self.diagram.CreateDefaultContext()  # pyright: ignore[reportAttributeAccessIssue]
            plant.SetPositions(plant.GetMyMutableContextFromRoot(context), self.configuration(j))
            query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
            image = query_object.RenderDepthImage(self.camera, scene_graph.world_frame_id(), RigidTransform(self.X_WC))
            robot = np.array(image.data, dtype=np.float32).reshape(self.depth.shape)
            nearer = np.isfinite(robot) & (robot > 0) & ~(robot >= self.depth)
            depth = np.where(nearer, robot, self.depth).astype(np.float32)
            depth.setflags(write=False)
            self.images[j] = depth
        return self.images[j]

    def cloud_at(self, j: int) -> np.ndarray:
        """The world points of ``depth_at(j)``'s finite pixels (float32-rounded, as OctoMap gets them)."""
        return cloud_of(self.depth_at(j), self.intrinsics, self.X_WC)[0]  # pyright: ignore[reportArgumentType]

    def configuration(self, j: int) -> np.ndarray:
        """The arm's configuration after j steps: the swing out and back, linear in time."""
        j %= 2 * self.steps
        s = j / self.steps if j <= self.steps else 2.0 - j / self.steps
        return Q_START + (Q_END - Q_START) * s

    def interval(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The configurations at the start and the end of step k (one period)."""
        return self.configuration(k), self.configuration(k + 1)


def make_scene(
    width: int, height: int, resolution: float, *, samples: int = 256, threads: int | None = None, seed: int = 0
) -> BeliefStepScene:
    """The table-top scan at ``width`` x ``height`` into a grid at ``resolution``, the Panda, the train's fusion."""
    depth, intrinsics, X_WC = table_top_scene(width, height)
    _, origin_W = cloud_of(depth, intrinsics, X_WC)
    grid = table_top_grid(resolution)
    robot = RobotDiagramBuilder(0.0)
    plant = robot.plant()
    robot.scene_graph().AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    panda = AddPanda(plant, visuals="collision", weld_to_world=False)  # its collision shapes, seen by the camera
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", panda), X_W_BASE)
    plant.Finalize()
    diagram = robot.Build()
    query = RobotCellQuery(diagram, [panda], grid)
    fusion = BeliefFusion([train()], grid, num_samples=samples, seed=seed)
    spec = train()
    scene = BeliefStepScene(
        grid=grid,
        depth=depth,
        intrinsics=intrinsics,
        X_WC=X_WC,
        origin_W=origin_W,
        query=query,
        ids=robot_geometry_ids(plant, [panda]),
        fusion=fusion,
        threads=threads,
        diagram=diagram,
        context=diagram.CreateDefaultContext(),
        fusion_context=fusion.CreateDefaultContext(),
        update_context=fusion.CreateDefaultContext(),
        camera=DepthRenderCamera(
            RenderCameraCore(
                "vtk",
                CameraInfo(width, height, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy),
                ClippingRange(0.05, 2.0 * CAMERA_RANGE),
                RigidTransform(),
            ),
            DepthRange(0.1, 1.5 * CAMERA_RANGE),
        ),
        beliefs=[belief(spec, TRAIN_X + 0.002 * (k - 3)) for k in range(7)],
        steps=round(DURATION / PERIOD),
    )
    return scene


@contextlib.contextmanager
def timing_the_casting(seconds: list[float]) -> Iterator[None]:
    """Inside the block, each scan's casting and collection of its marks (``_raycast.mark_scan_threaded``, called
    by the grid) appends its seconds to ``seconds``."""
    original = _raycast.mark_scan_threaded

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            seconds.append(time.perf_counter() - start)

    _raycast.mark_scan_threaded = timed
    try:
        yield
    finally:
        _raycast.mark_scan_threaded = original


def step(scene: BeliefStepScene, k: int, previous: OccupancyGrid) -> tuple[OccupancyGrid, dict[str, float], dict]:
    """Step k of the belief stack from the grid ``previous``: (the new grid, seconds per part, what it found)."""
    times: dict[str, float] = {}
    found: dict = {}
    plant = scene.diagram.plant()  # pyright: ignore[reportAttributeAccessIssue]
    scene_graph = scene.diagram.scene_graph()  # pyright: ignore[reportAttributeAccessIssue]
    qa, qb = scene.interval(k)

    start = time.perf_counter()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(scene.context), qb)
    query_object = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(scene.context))
    snapshot = geometry_snapshot(query_object, scene.ids)
    robot_cells = cells_inside(query_object, scene.grid, scene.ids, snapshot=snapshot)
    robot_cells.setflags(write=False)
    times["robot cells now"] = time.perf_counter() - start

    start = time.perf_counter()
    motion = scene.query.motion_cells(np.stack([qa, qb]))
    swept = motion.inside
    times["robot motion cells"] = time.perf_counter() - start
    found["motion samples"] = motion.configurations.shape[0]

    start = time.perf_counter()
    depth = np.array(scene.depth_at(k + 1), dtype=np.float32)  # the filter's one copy of the image
    points = back_project(depth, scene.intrinsics, scene.X_WC)
    on_robot = points_within_distance(query_object, scene.ids, points, ROBOT_MARGIN, snapshot=snapshot)
    depth.reshape(-1)[on_robot] = np.nan
    times["robot points dropped"] = time.perf_counter() - start
    found["points on robot"] = int(np.count_nonzero(on_robot))
    found["depth"] = depth

    start = time.perf_counter()
    occupancy = previous.copy()
    times["grid bookkeeping"] = time.perf_counter() - start

    start = time.perf_counter()
    casting: list[float] = []
    with timing_the_casting(casting):
        found["stats"] = occupancy.integrate_depth_image(
            depth, scene.intrinsics, scene.X_WC, max_range=CAMERA_RANGE, no_return_is_free=True, threads=scene.threads
        )
    times["depth integration"] = time.perf_counter() - start
    found["casting"] = sum(casting)

    start = time.perf_counter()
    if swept.any():
        occupancy.mark_swept(swept)
    times["grid bookkeeping"] += time.perf_counter() - start

    start = time.perf_counter()
    context = scene.fusion_context
    scene.fusion.get_object_belief_input_port().FixValue(context, scene.beliefs[k % len(scene.beliefs)])
    scene.fusion.get_occupancy_input_port().FixValue(context, OccupancyMessage(occupancy, robot_cells))
    scene.fusion.EvalFusion(context)
    times["fusion"] = time.perf_counter() - start

    start = time.perf_counter()
    scene.fusion.get_object_posterior_output_port().Eval(context)
    scene.fusion.get_occupancy_posterior_output_port().Eval(context)
    times["fusion messages"] = time.perf_counter() - start

    # The simulator's per-step unrestricted update: computed from the context as it is (the cache just
    # evaluated) into a separate state, then made the context's, so the step's sample sets become the kept ones,
    # which the next step re-weighs instead of drawing afresh while they stay representative.
    start = time.perf_counter()
    update = scene.update_context.get_mutable_state()
    scene.fusion.CalcForcedUnrestrictedUpdate(context, update)
    for index in range(context.num_abstract_states()):
        context.SetAbstractState(index, update.get_abstract_state().get_value(index).get_value())
    times["fusion"] += time.perf_counter() - start
    found["swept"] = swept
    found["robot cells"] = robot_cells
    return occupancy, times, found


def cell_visits(scene: BeliefStepScene, depth: np.ndarray) -> tuple[int, int, int, float]:
    """(rays cast by the default path, cell visits of those rays, rays in the scan, seconds the ray selection
    takes alone), on ``depth`` with the robot's pixels dropped.

    A ray's visits are the cells its 3-D walk crosses, inside the grid or not: 1 + the sum over axes of the cell
    boundaries it crosses (an upper bound on the walk's work, which stops at the grid's faces).
    """
    rays = depth_image_rays(scene.grid, depth, scene.intrinsics, scene.X_WC, CAMERA_RANGE, True, scene.threads)
    arguments = (rays.origin_units, rays.ends, rays.cut, True, EXTREME_DIRECTIONS, EDGE_BIN_FACTOR, rays.threads)
    select_rays(*arguments)  # compile / load
    start = time.perf_counter()
    chosen = select_rays(*arguments)
    seconds = time.perf_counter() - start
    ends = np.floor(rays.ends[chosen])
    visits = np.abs(ends - np.floor(rays.origin_units)).sum(axis=1) + 1
    return int(chosen.shape[0]), int(visits.sum()), int(rays.ends.shape[0]), seconds


def run(*, repetitions: int = 5, threads: int | None = None, samples: int = 256, scans=None) -> list[dict]:
    """Time the step and OctoMap's insertion on each scan, interleaved; print and return one row per scan."""
    import pyoctomap

    scans = scans or ((320, 240, 0.01), (640, 480, 0.02))
    rows = []
    print(
        f"{repetitions} repetitions, medians; grid threads {threads if threads is not None else 'default'}; "
        f"{samples} pose samples per type; load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}"
    )
    for width, height, resolution in scans:
        scene = make_scene(width, height, resolution, samples=samples, threads=threads)
        occupancy = OccupancyGrid(scene.grid, prior=0.5)
        occupancy, _, _ = step(scene, 0, occupancy)  # compile / load every kernel
        pyoctomap.OcTree(resolution).insertPointCloud(scene.cloud_at(1)[:100], scene.origin_W)
        parts = {name: [] for name in PARTS}
        wholes, octomap, found, casts = [], [], {}, []
        points = []
        for k in range(1, repetitions + 1):
            cloud = scene.cloud_at(k + 1)  # the step's image (rendered before the clocks start)
            points.append(cloud.shape[0])
            tree = pyoctomap.OcTree(resolution)
            start = time.perf_counter()
            tree.insertPointCloud(cloud, scene.origin_W)
            octomap.append(time.perf_counter() - start)
            del tree
            start = time.perf_counter()
            occupancy, times, found = step(scene, k, occupancy)
            wholes.append(time.perf_counter() - start)
            casts.append(found["casting"])
            for name in PARTS:
                parts[name].append(times[name])
        cast, visits, total_rays, selection = cell_visits(scene, found["depth"])
        whole = float(np.median(wholes))
        row = {
            "scan": f"{width}x{height} at {resolution * 100:g} cm",
            "cells": scene.grid.num_cells,
            "points": int(np.median(points)),
            "parts_ms": {name: 1e3 * float(np.median(values)) for name, values in parts.items()},
            "whole_ms": 1e3 * whole,
            "whole_range_ms": (1e3 * min(wholes), 1e3 * max(wholes)),
            "casting_ms": 1e3 * float(np.median(casts)),
            "rest_ms": 1e3 * float(np.median(np.subtract(wholes, casts))),
            "octomap_ms": 1e3 * float(np.median(octomap)),
            "ratio": float(np.median(octomap)) / whole,
            "fps": 1.0 / whole,
            "rays": total_rays,
            "rays_cast": cast,
            "visits": visits,
            "selection_ms": 1e3 * selection,
            "motion_samples": found["motion samples"],
            "geometries": len(scene.ids),
            "points_on_robot": found["points on robot"],
            "hypotheses": 2 * samples,
        }
        rows.append(row)
        _print_row(row)
    _print_verdicts(rows)
    return rows


def _print_row(row: dict) -> None:
    print(
        f"\n{row['scan']}: {row['cells']:,} cells, {row['points']:,} points ({row['points_on_robot']} on the robot), "
        f"{row['rays']:,} rays, {row['rays_cast']:,} cast by the default path, {row['visits'] / 1e6:.1f} M cell visits"
    )
    parts = row["parts_ms"]
    for name, ms in parts.items():
        print(f"  {name:<22s} {ms:8.2f} ms")
    print(f"  {'(sum of the parts)':<22s} {sum(parts.values()):8.2f} ms")
    print(
        f"  whole step             {row['whole_ms']:8.2f} ms (min {row['whole_range_ms'][0]:.1f}, max "
        f"{row['whole_range_ms'][1]:.1f}): {row['fps']:.1f} frames per second"
    )
    print(f"  (of depth integration: ray selection alone, timed apart once: {row['selection_ms']:.2f} ms)")
    print(
        f"  (of depth integration: the casting and collecting of the marks, timed in the steps: "
        f"{row['casting_ms']:.2f} ms; the step without them: {row['rest_ms']:.2f} ms, at most "
        f"{1e3 / row['rest_ms']:.1f} frames per second were the casting free)"
    )
    print(f"  OctoMap insertPointCloud {row['octomap_ms']:6.1f} ms: ratio {row['ratio']:.1f}x")
    samples = row["motion_samples"] * row["geometries"]
    print(
        f"  per unit: integration {1e6 * parts['depth integration'] / row['visits']:.2f} ns per cell visit; "
        f"motion cells {1e3 * parts['robot motion cells'] / samples:.1f} us per robot geometry sample "
        f"({row['motion_samples']} samples x {row['geometries']} geometries); "
        f"fusion {1e3 * parts['fusion'] / row['hypotheses']:.0f} us per hypothesis ({row['hypotheses']}), "
        f"{1e6 * parts['fusion'] / row['cells']:.0f} ns per grid cell; "
        f"points dropped {1e6 * parts['robot points dropped'] / max(1, row['points']):.0f} ns per point"
    )


def _verdict(value: float, goal: float, unit: str) -> str:
    return "met" if value >= goal else f"missed by {goal - value:.1f}{unit} ({goal / value:.1f}x short)"


def _print_verdicts(rows: list[dict]) -> None:
    print()
    first = rows[0]
    print(f"R >= {GOAL_RATIO:g}: {_verdict(min(r['ratio'] for r in rows), GOAL_RATIO, 'x')}")
    print(f">= {GOAL_FPS:g} fps for ({first['scan']}): {_verdict(first['fps'], GOAL_FPS, ' fps')}")
    print(f"whole step vs OctoMap insertion: {min(r['ratio'] for r in rows):.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repetitions", type=int, default=5, help="timed steps of each scan (default 5)")
    parser.add_argument("--threads", type=int, default=None, help="grid threads per scan (default: the grid's)")
    parser.add_argument("--samples", type=int, default=256, help="pose samples per object type (default 256)")
    args = parser.parse_args()
    run(repetitions=args.repetitions, threads=args.threads, samples=args.samples)


if __name__ == "__main__":
    main()
