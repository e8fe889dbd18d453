"""Time a robot with convex mesh links against the same robot with primitive links.

A 3-link arm (revolute joints, links 30 cm long, 4.5 cm in radius) is loaded
from a URDF three ways: cylinder links (``<cylinder>``), convex OBJ links
(``<mesh>`` with ``<drake:declare_convex/>``: Drake's ``Convex``) and plain
OBJ links (``<mesh>``: Drake's ``Mesh``, closed and convex). The OBJ files, a
32-sided prism of each link's cylinder, are written to a temporary folder at
run time. For each arm, on a 2 cm grid over its reach:

1. ``motion_collision_probability`` of random 1 s straight joint-space motions
   (``RobotCellQuery``'s touched and inside cells, then the risk sum);
2. ``cells_inside`` at random configurations;
3. one step of ``OccupancyGridFilter`` (its robot cells, and a 320 x 240
   depth image of a plane through the arm with the robot's pixels dropped).

The arms take turns on every input. Each mesh arm's medians (wall-clock
and the process's CPU time, which the other jobs of a shared machine disturb
less) are printed beside the cylinder arm's, with the ratios and the goal (at
most 2x the primitive links). The cells of each mesh arm are
checked once against Drake's reference path (``method="drake"``) on the first
motion.

Then, when example-robot-data is installed, its UR5: the collision meshes are
binary STL, which Drake does not load, so each is read here and written as an
OBJ declared convex (Drake's ``Convex``: its hull), against the UR5 with, per
link, the cylinder about the mesh's principal axis that holds it (the cells
checked against Drake's at one configuration). Run::

    .venv/bin/python benchmarks/mesh_links.py [--repetitions 5] [--motions 5] [--no-ur5]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.planning import RobotDiagramBuilder
from pydrake.systems.sensors import CameraInfo, ImageDepth32F
from pydrake.trajectories import PiecewisePolynomial

from drake_belief import OccupancyGrid, VoxelGrid, fuse, prism_mesh, write_obj
from drake_belief.systems import OccupancyGridFilter, RobotCellQuery, cells_inside, motion_collision_probability
from drake_belief.systems.robot_geometry import robot_geometry_ids
from drake_belief.systems.scenes import panda_urdf_path

RADIUS = 0.045
LENGTH = 0.3
SEGMENTS = 32
GRID = VoxelGrid((50, 50, 36), 0.02, (-0.5, -0.5, -0.36))
GOAL = 2.0


def write_prism_obj(path: Path) -> str:
    """A closed convex prism along z (SEGMENTS sides) around the link's cylinder, outward triangles."""
    write_obj(path, *prism_mesh(RADIUS, LENGTH, SEGMENTS))
    return str(path)


def arm_urdf(geometry: str) -> str:
    links, joints = [], []
    for n in range(3):
        links.append(
            f"""<link name="link{n}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
              ixy="0" ixz="0" iyz="0"/></inertial><collision><origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
              <geometry>{geometry}</geometry></collision></link>"""
        )
        parent = "base" if n == 0 else f"link{n - 1}"
        offset = "0 0 0" if n == 0 else "0.3 0 0"
        axis = "0 0 1" if n == 0 else "0 1 0"
        joints.append(
            f"""<joint name="joint{n}" type="revolute"><parent link="{parent}"/><child link="link{n}"/>
              <origin xyz="{offset}"/><axis xyz="{axis}"/><limit lower="-3.1" upper="3.1"/></joint>"""
        )
    return f"""<?xml version="1.0"?><robot name="arm" xmlns:drake="http://drake.mit.edu"><link name="base"/>
      <joint name="fix" type="fixed"><parent link="world"/><child link="base"/></joint>
      {"".join(links)}{"".join(joints)}</robot>"""


def build(geometry: str, urdf: Path):
    urdf.write_text(arm_urdf(geometry))
    builder = RobotDiagramBuilder(0.0)
    (instance,) = Parser(builder.plant()).AddModels(str(urdf))
    builder.plant().Finalize()
    return builder.Build(), instance


def workloads(diagram, instance, grid: VoxelGrid = GRID) -> dict:
    """The three measured calls of one arm, each a function of one input (a motion or a configuration)."""
    plant = diagram.plant()
    query = RobotCellQuery(diagram, [instance], grid)
    posterior = fuse([], OccupancyGrid(grid))
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    scene_graph_context = diagram.scene_graph().GetMyContextFromRoot(context)
    ids = robot_geometry_ids(plant, [instance])

    def query_at(q):
        plant.SetPositions(plant_context, q)
        return diagram.scene_graph().get_query_output_port().Eval(scene_graph_context)

    camera = CameraInfo(320, 240, np.pi / 2)
    X_WC = RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [0.0, 0.0, 0.8])
    image = ImageDepth32F(320, 240)
    image.mutable_data[:] = 0.8  # the plane z = 0, through the arm
    dut = OccupancyGridFilter(grid, camera, [instance], 0.1, plant=plant)
    filter_context = dut.CreateDefaultContext()
    dut.GetInputPort("depth_image").FixValue(filter_context, image)
    dut.GetInputPort("X_WC").FixValue(filter_context, X_WC)

    def filter_step(q):
        dut.GetInputPort("query_object").FixValue(filter_context, query_at(q))
        dut.CalcForcedUnrestrictedUpdate(filter_context, filter_context.get_mutable_state())

    return {
        "motion_collision_probability": lambda m: motion_collision_probability(posterior, query, m),
        "cells_inside": lambda q: cells_inside(query_at(q), grid, ids),
        "occupancy filter step": filter_step,
    }


def interleaved_medians(arms: dict, inputs: dict, repetitions: int) -> dict:
    """Median (wall, CPU) ms of each arm's calls, the arms taking turns on every input of every repetition."""
    times: dict = {(arm, what): [] for arm in arms for what in inputs}
    for calls in arms.values():  # warm (compilation, caches)
        for what, values in inputs.items():
            calls[what](values[0])
    for _ in range(repetitions):
        for what, values in inputs.items():
            for value in values:
                for arm, calls in arms.items():
                    wall, cpu = time.perf_counter(), time.process_time()
                    calls[what](value)
                    times[arm, what].append((time.perf_counter() - wall, time.process_time() - cpu))
    return {key: 1e3 * np.median(np.array(value), axis=0) for key, value in times.items()}


def read_binary_stl(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), triangles (T, 3)) of a binary STL, equal corners welded into one vertex."""
    data = path.read_bytes()
    count = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
    corners = np.frombuffer(data, dtype=record, count=count, offset=84)["corners"].reshape(-1, 3)
    vertices, index = np.unique(corners.astype(np.float64), axis=0, return_inverse=True)
    return vertices, index.reshape(-1, 3)


def ur5_urdfs(folder: Path) -> tuple[Path, Path] | None:
    """The UR5 of example-robot-data with (convex OBJ, bounding-cylinder) collision links.

    Its collision meshes are binary STL, which Drake does not load: each is read
    here and written as OBJ (declared convex), and, for the primitive arm, replaced
    by the cylinder about its vertices' principal axis that holds them all.
    """
    import xml.etree.ElementTree as ElementTree

    try:
        robots = panda_urdf_path().parents[2]  # example-robot-data's robots folder
    except FileNotFoundError:
        return None
    urdf = robots / "ur_description/urdf/ur5_robot.urdf"
    if not urdf.is_file():
        return None
    outputs = []
    for variant in ("convex", "cylinder"):
        tree = ElementTree.parse(urdf)
        root = tree.getroot()
        for link in root.findall("link"):
            for visual in link.findall("visual"):
                link.remove(visual)
            for collision in link.findall("collision"):
                geometry = collision.find("geometry")
                mesh = None if geometry is None else geometry.find("mesh")
                if geometry is None or mesh is None:
                    continue
                stl = robots / mesh.get("filename", "").split("/robots/", 1)[1]
                vertices, triangles = read_binary_stl(stl)
                if variant == "convex":
                    obj = folder / (stl.stem + ".obj")
                    write_obj(obj, vertices, triangles)
                    mesh.set("filename", str(obj))
                    ElementTree.SubElement(mesh, "drake:declare_convex")
                    continue
                spread = vertices - vertices.mean(axis=0)
                _, axes = np.linalg.eigh(spread.T @ spread)
                if np.linalg.det(axes) < 0.0:
                    axes[:, 0] = -axes[:, 0]
                local = vertices @ axes
                centre = 0.5 * (local.min(axis=0) + local.max(axis=0))
                local -= centre
                origin = collision.find("origin")
                X_LG = (
                    RigidTransform()
                    if origin is None
                    else RigidTransform(
                        RollPitchYaw(*map(float, origin.get("rpy", "0 0 0").split())),
                        np.array(list(map(float, origin.get("xyz", "0 0 0").split()))),
                    )
                )
                X_LC = X_LG.multiply(RigidTransform(RotationMatrix(axes), axes @ centre))
                if origin is None:
                    origin = ElementTree.SubElement(collision, "origin")
                origin.set("xyz", " ".join(f"{v:.17g}" for v in X_LC.translation()))
                origin.set("rpy", " ".join(f"{v:.17g}" for v in RollPitchYaw(X_LC.rotation()).vector()))
                geometry.remove(mesh)
                radius = float(np.hypot(local[:, 0], local[:, 1]).max())
                length = float(2.0 * np.abs(local[:, 2]).max())
                ElementTree.SubElement(geometry, "cylinder", radius=f"{radius:.17g}", length=f"{length:.17g}")
        root.set("xmlns:drake", "http://drake.mit.edu")
        path = folder / f"ur5_{variant}.urdf"
        tree.write(path)
        outputs.append(path)
    return outputs[0], outputs[1]


def same_cells_as_drake(diagram, instance, motion) -> bool:
    fast = RobotCellQuery(diagram, [instance], GRID).motion_cells(motion)
    slow = RobotCellQuery(diagram, [instance], GRID, method="drake").motion_cells(motion)
    return bool(np.array_equal(fast.touched, slow.touched) and np.array_equal(fast.inside, slow.inside))


def report(title: str, medians: dict, inputs: dict, base: str, others: list[str]) -> None:
    print(title)
    for name in others:
        for what in inputs:
            parts = []
            for clock, column in (("wall", 0), ("CPU", 1)):
                value, primitive = medians[name, what][column], medians[base, what][column]
                ratio = value / primitive
                verdict = "met" if ratio <= GOAL else f"missed by {ratio - GOAL:.2f}x"
                parts.append(
                    f"{clock} {value:.2f} vs {primitive:.2f} ms, ratio {ratio:.2f} (goal <= {GOAL:g}x: {verdict})"
                )
            print(f"{what}, {name} vs {base}: " + "; ".join(parts))


def ur5(folder: Path, rng, count: int, repetitions: int) -> None:
    """The UR5 with convex OBJ links against the UR5 with bounding cylinders (if example-robot-data is there)."""
    urdfs = ur5_urdfs(folder)
    if urdfs is None:
        print("UR5: example-robot-data not found, skipped")
        return
    grid = VoxelGrid((90, 90, 60), 0.02, (-0.9, -0.9, -0.3))
    arms = {}
    for name, path in zip(("UR5 convex OBJ links", "UR5 cylinder links"), urdfs):
        builder = RobotDiagramBuilder(0.0)
        (instance,) = Parser(builder.plant()).AddModels(str(path))
        builder.plant().Finalize()
        diagram = builder.Build()
        arms[name] = workloads(diagram, instance, grid)
        if name == "UR5 convex OBJ links":
            q = rng.uniform(-1.5, 1.5, 6)
            fast = RobotCellQuery(diagram, [instance], grid).cells_at(q)
            slow = RobotCellQuery(diagram, [instance], grid, method="drake").cells_at(q)
            same = all(np.array_equal(a, b) for a, b in zip(fast, slow))
            print(f"{name}: cells at a random configuration equal Drake's reference path: {same}")
    inputs = {
        "motion_collision_probability": [
            PiecewisePolynomial.FirstOrderHold([0.0, 1.0], rng.uniform(-1.5, 1.5, (6, 2))) for _ in range(count)
        ],
        "cells_inside": [rng.uniform(-1.5, 1.5, 6) for _ in range(count)],
        "occupancy filter step": [rng.uniform(-1.5, 1.5, 6) for _ in range(count)],
    }
    medians = interleaved_medians(arms, inputs, repetitions)
    report(
        f"UR5 (example-robot-data, STL collision meshes as OBJ), grid {grid.shape} at 2 cm, medians over "
        f"{repetitions} x {count} inputs, the arms interleaved",
        medians,
        inputs,
        "UR5 cylinder links",
        ["UR5 convex OBJ links"],
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=5)
    parser.add_argument("--motions", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-ur5", action="store_true", help="skip the UR5")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    motions = [
        PiecewisePolynomial.FirstOrderHold([0.0, 1.0], rng.uniform(-1.5, 1.5, (3, 2))) for _ in range(args.motions)
    ]
    configurations = [rng.uniform(-1.5, 1.5, 3) for _ in range(args.motions)]
    with tempfile.TemporaryDirectory() as folder:
        write_prism_obj(Path(folder) / "link.obj")
        obj = "link.obj"  # beside the URDF
        geometries = {
            "cylinder links": f'<cylinder radius="{RADIUS}" length="{LENGTH}"/>',
            "convex OBJ links": f'<mesh filename="{obj}"><drake:declare_convex/></mesh>',
            "mesh OBJ links": f'<mesh filename="{obj}"/>',
        }
        arms = {}
        for name, geometry in geometries.items():
            diagram, instance = build(geometry, Path(folder) / f"{name.split()[0]}_arm.urdf")
            arms[name] = workloads(diagram, instance)
            if name != "cylinder links":
                same = same_cells_as_drake(diagram, instance, motions[0])
                print(f"{name}: cells equal Drake's reference path (method='drake'): {same}")
        inputs = {
            "motion_collision_probability": motions,
            "cells_inside": configurations,
            "occupancy filter step": configurations,
        }
        medians = interleaved_medians(arms, inputs, args.repetitions)
        report(
            f"3-link arm, grid {GRID.shape} at {GRID.resolution * 100:g} cm, medians over {args.repetitions} x "
            f"{args.motions} inputs, the arms interleaved",
            medians,
            inputs,
            "cylinder links",
            ["convex OBJ links", "mesh OBJ links"],
        )
        if not args.no_ur5:
            ur5(Path(folder), rng, args.motions, args.repetitions)


if __name__ == "__main__":
    main()
