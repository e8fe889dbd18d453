"""Reliability of the public API (belief stacks, sensor poses, saved files) and the systems' public names.

Each test here failed on the code before the fix: two belief stacks in one
builder, a failing AddBeliefStack call that left systems behind, load_belief of
an .npy file or of a file claiming a huge grid, save_belief over a
write-protected file, DetectableObject(body="box"), visualiser options that
only failed at the first publish, and X_PC given as a numpy array.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import pkgutil
import re
import stat
import zipfile

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.sensors import CameraInfo

import drake_belief.systems as systems_package
from drake_belief import (
    BeliefFileError,
    InvalidGeometryError,
    InvalidParameterError,
    InvalidProbabilityError,
    ObjectBelief,
    OccupancyGrid,
    VoxelGrid,
    load_belief,
    save_belief,
)
from drake_belief.errors import MissingPortError
from drake_belief.systems import (
    AddBeliefStack,
    BoxPart,
    DetectableObject,
    MeshcatBeliefVisualizer,
    ObjectSpec,
    ObjectType,
)
from drake_belief.systems.builder import DEFAULT_RENDERER_NAME
from drake_belief.systems.options import OccupancyFilterOptions, SweepOptions, VisualizerOptions
from drake_belief.systems.scenes import BodyPosesFromPositions, MakeTableTopScene, SceneBox, camera_pose_looking_at

BOX_SIZE = (0.07, 0.07, 0.07)
BOX_SPEC = ObjectSpec(
    name="box",
    types=(
        ObjectType("small", (BoxPart(BOX_SIZE),)),
        ObjectType("tall", (BoxPart((0.07, 0.07, 0.19), RigidTransform([0.0, 0.0, 0.06]).GetAsMatrix4()),)),
    ),
    type_prior=(0.5, 0.5),
    initial_pose=(0.5, 0.0, 0.035, 0.0),
)
GRID = VoxelGrid((16, 20, 16), 0.04, (0.2, -0.4, 0.0))
SMALL_CAMERA = CameraInfo(80, 60, np.pi / 4)


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost"))


def make_scene():
    builder = DiagramBuilder()
    scene = MakeTableTopScene(builder, objects=[SceneBox("box", BOX_SIZE, RigidTransform([0.5, 0.0, 0.035]))])
    return builder, scene


def stack_arguments(scene, **overrides):
    arguments = dict(
        objects=[BOX_SPEC],
        detectable_objects=[DetectableObject("box", scene.plant.GetBodyByName("box"), type_likelihoods=(1, 1))],
        grid=GRID,
        robot_model_instances=scene.robot_model_instances,
        X_PC=camera_pose_looking_at((0.5, -0.7, 0.3), (0.5, 0.0, 0.04)),
        camera_info=SMALL_CAMERA,
        body_poses=scene.body_poses_output_port,
        num_samples=16,
    )
    arguments.update(overrides)
    return arguments


def system_names(builder: DiagramBuilder) -> list[str]:
    return [system.get_name() for system in builder.GetSystems()]


# -- Several stacks in one builder; a failing call adds nothing ---------------------------------------------


def test_two_stacks_in_one_builder_build_and_simulate():
    builder, scene = make_scene()
    left = AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene))
    right = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        **stack_arguments(scene, X_PC=camera_pose_looking_at((0.5, 0.7, 0.3), (0.5, 0.0, 0.04))),
    )
    named = AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene), name="overhead")
    assert left.fusion.get_name() == "belief_fusion"
    assert right.fusion.get_name() == "belief_2_fusion"
    assert named.camera.get_name() == "overhead_camera"
    names = system_names(builder)
    assert len(names) == len(set(names))
    diagram = builder.Build()  # raised SystemExit ("NamesAreUniqueAndNonEmpty") before
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.5)
    for stack in (left, right, named):
        context = stack.object_filter.GetMyContextFromRoot(simulator.get_context())
        belief = stack.object_filter.get_object_belief_output_port().Eval(context)
        assert belief.num_detections[0] >= 3, stack.camera.get_name()  # every camera sees the box
        posterior = stack.fusion.get_object_posterior_output_port().Eval(
            stack.fusion.GetMyContextFromRoot(simulator.get_context())
        )
        assert posterior.names == ("box",) and abs(posterior.type_probabilities[0].sum() - 1.0) < 1e-9


def test_a_taken_stack_name_is_refused_before_anything_is_added():
    builder, scene = make_scene()
    AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene), name="arm")
    before = system_names(builder)
    with pytest.raises(InvalidParameterError, match=r"name 'arm'.*arm_camera"):
        AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene), name="arm")
    for bad in ("", 7):
        with pytest.raises(InvalidParameterError, match="name must be a non-empty string"):
            AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene), name=bad)
    assert system_names(builder) == before


def test_two_stacks_with_visualizers_draw_under_their_own_names(meshcat):
    builder, scene = make_scene()
    first = AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene), meshcat=meshcat)
    second = AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene), meshcat=meshcat)
    assert (first.visualizer.prefix, second.visualizer.prefix) == ("/belief", "/belief_2")
    builder.Build()


@pytest.mark.parametrize(
    "overrides, error, match",
    [
        ({"period": 0}, ValueError, "period"),
        ({"period": float("nan")}, ValueError, "period"),
        ({"num_samples": 0}, ValueError, "num_samples"),
        ({"min_pixels": 0}, ValueError, "min_pixels"),
        ({"detector_noise": (0.1, 0.1)}, ValueError, "noise"),
        ({"depth_range": (2.0, 1.0)}, ValueError, "depth_range"),
        ({"camera_info": "160x120"}, ValueError, "camera_info"),
        ({"X_PC": np.ones((4, 4))}, InvalidGeometryError, "X_PC"),
        ({"X_PC": "up there"}, InvalidGeometryError, "X_PC"),
        ({"occupancy_filter_options": {"robot_margin": 0.01}}, InvalidParameterError, "OccupancyFilterOptions"),
        ({"occupancy_filter_options": "robot_margin=0.01"}, InvalidParameterError, "OccupancyFilterOptions"),
        (
            {"grid": OccupancyGrid(GRID, 0.2), "occupancy_filter_options": OccupancyFilterOptions(prior=0.3)},
            ValueError,
            "not both",
        ),
        ({"visualizer_options": {"max_box_opacity": 0.5}}, InvalidParameterError, "VisualizerOptions"),
        ({"robot_model_instances": [12345]}, ValueError, "12345"),
        ({"objects": []}, ValueError, "objects"),
    ],
)
def test_a_failing_call_adds_nothing(meshcat, overrides, error, match):
    builder, scene = make_scene()
    before = system_names(builder)
    arguments = stack_arguments(scene, **overrides)
    if "visualizer_options" in overrides:
        arguments["meshcat"] = meshcat
    with pytest.raises(error, match=match):
        AddBeliefStack(builder, scene.plant, scene.scene_graph, **arguments)
    assert system_names(builder) == before
    assert not scene.scene_graph.HasRenderer(DEFAULT_RENDERER_NAME)
    # ... and the builder still takes a good stack and builds.
    AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene))
    builder.Build()


def test_a_plant_outside_the_builder_needs_body_poses():
    builder, scene = make_scene()  # the kinematic scene's plant is not a system of the builder
    arguments = stack_arguments(scene)
    del arguments["body_poses"]
    with pytest.raises(InvalidParameterError, match="body_poses"):
        AddBeliefStack(builder, scene.plant, scene.scene_graph, **arguments)
    other_builder = DiagramBuilder()
    foreign = other_builder.AddSystem(BodyPosesFromPositions(scene.plant))
    with pytest.raises(InvalidParameterError, match="body_poses must be an output port of a system in builder"):
        AddBeliefStack(
            builder,
            scene.plant,
            scene.scene_graph,
            **stack_arguments(scene, body_poses=foreign.get_body_poses_output_port()),
        )
    assert not scene.scene_graph.HasRenderer(DEFAULT_RENDERER_NAME)


# -- X_PC as an array, DetectableObject, visualiser options ------------------------------------------------


def test_X_PC_may_be_a_4x4_array():
    X_PC = camera_pose_looking_at((0.5, -0.7, 0.3), (0.5, 0.0, 0.04))
    builder, scene = make_scene()
    from_matrix = AddBeliefStack(
        builder, scene.plant, scene.scene_graph, **stack_arguments(scene, X_PC=X_PC.GetAsMatrix4())
    )
    from_list = AddBeliefStack(
        builder, scene.plant, scene.scene_graph, **stack_arguments(scene, X_PC=X_PC.GetAsMatrix4().tolist())
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    for stack in (from_matrix, from_list):
        X_WC = stack.camera.body_pose_in_world_output_port().Eval(stack.camera.GetMyContextFromRoot(context))
        np.testing.assert_allclose(X_WC.GetAsMatrix4(), X_PC.GetAsMatrix4(), atol=1e-12)


@pytest.mark.parametrize(
    "X_PC, match",
    [
        (np.eye(3), r"X_PC must be a RigidTransform or a 4x4 .* shape \(3, 3\)"),
        (np.diag([2.0, 2.0, 2.0, 1.0]), "X_PC must be a rigid transform"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "X_PC must be a rigid transform"),  # a reflection
        (np.full((4, 4), np.nan), "X_PC must be finite"),
    ],
)
def test_a_bad_X_PC_is_named(X_PC, match):
    builder, scene = make_scene()
    with pytest.raises(InvalidGeometryError, match=match):
        AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene, X_PC=X_PC))


def test_detectable_object_body_must_be_a_body_or_an_index():
    with pytest.raises(
        InvalidParameterError,
        match=r"body must be a RigidBody or a BodyIndex, got str 'box'.*"
        r"GetBodyByName\('box'\)",
    ):
        DetectableObject(name="box", body="box")
    for bad in (-1, 1.5, None, True):
        with pytest.raises(InvalidParameterError, match="'box': body must be"):
            DetectableObject("box", bad)


def test_detectable_object_accepts_a_body_an_index_and_a_rigid_transform():
    _, scene = make_scene()
    body = scene.plant.GetBodyByName("box")
    X_BO = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.0, 0.0, 0.01])
    for body_argument in (body, body.index(), int(body.index())):
        detectable = DetectableObject("box", body_argument, X_BO=X_BO, labels=[int(body.index())])
        np.testing.assert_array_equal(detectable.X_BO, X_BO.GetAsMatrix4())
        assert detectable.labels == (int(body.index()),)
    with pytest.raises(ValueError, match="read-only"):
        detectable.X_BO[0, 3] = 1.0


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"X_BO": np.diag([1.0, 1.0, 1.0, 2.0])}, InvalidGeometryError, "'box': X_BO must be a rigid transform"),
        ({"X_BO": np.zeros((3, 4))}, InvalidGeometryError, "'box': X_BO must be"),
        ({"labels": ()}, InvalidParameterError, "labels must be"),
        ({"labels": (70000,)}, InvalidParameterError, "labels must be"),
        ({"labels": ("box",)}, InvalidParameterError, "labels must be"),
        ({"type_likelihoods": ()}, InvalidParameterError, "type_likelihoods"),
        ({"type_likelihoods": (0.0, 0.0)}, InvalidParameterError, "type_likelihoods"),
        ({"type_likelihoods": (-1.0, 2.0)}, InvalidParameterError, "type_likelihoods"),
    ],
)
def test_detectable_object_checks_its_fields_at_construction(kwargs, error, match):
    with pytest.raises(error, match=match):
        DetectableObject("box", 1, **kwargs)


def test_detectable_object_name_is_checked():
    for bad in ("", None, 3):
        with pytest.raises(InvalidParameterError, match="DetectableObject name"):
            DetectableObject(bad, 1)


@pytest.mark.parametrize(
    "option, value",
    [
        ("max_box_opacity", 7),
        ("max_box_opacity", -0.1),
        ("min_box_opacity", float("nan")),
        ("object_threshold", float("nan")),
        ("object_threshold", 1.5),
        ("occupied_threshold", -0.5),
        ("occupied_threshold", "half"),
        ("label_height", 0.0),
        ("label_height", float("inf")),
        ("draw_free", "yes"),
        ("prefix", ""),
        ("prefix", 3),
    ],
)
def test_visualizer_options_are_checked_when_made(option, value):
    with pytest.raises(InvalidParameterError, match=f"VisualizerOptions.{option}"):
        VisualizerOptions(**{option: value})


@pytest.mark.parametrize(
    "option, value",
    [
        ("robot_margin", -1.0),
        ("robot_margin", float("nan")),
        ("contact_radius", 0.0),
        ("max_range", float("inf")),
        ("no_return_is_free", 1),
        ("point_cloud_origin_W", "origin"),
    ],
)
def test_occupancy_filter_options_are_checked_when_made(option, value):
    with pytest.raises(InvalidParameterError, match=f"OccupancyFilterOptions.{option}"):
        OccupancyFilterOptions(**{option: value})


def test_options_take_only_their_fields_and_are_frozen():
    with pytest.raises(TypeError, match="no_such_option"):
        OccupancyFilterOptions(no_such_option=1)
    with pytest.raises(TypeError, match="no_such_option"):
        VisualizerOptions(no_such_option=1)
    options = VisualizerOptions(draw_free=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.draw_free = True
    with pytest.raises(InvalidParameterError, match="VisualizerOptions.label_height"):
        dataclasses.replace(options, label_height=-1.0)  # replace checks again


@pytest.mark.parametrize(
    "option, value",
    [
        ("R_PHand", np.eye(3)),
        ("height_quantiles", ()),
        ("height_quantiles", (0.5, float("nan"))),
        ("hand_depth", (0.08, -0.02)),
        ("hand_depth", (0.0,)),
        ("directions", ("sideways",)),
        ("directions", ()),
        ("max_evaluated", 0),
        ("truncate", 1),
        ("min_pass_length", -0.01),
        ("min_pass_duration", 0.0),
        ("num_offsets", 0),
        ("num_offsets", 2.5),
        ("lateral_spread", float("nan")),
        ("margin", float("inf")),
        ("waypoint_spacing", 0.0),
        ("approach_height", "high"),
        ("hand_speed", -0.2),
        ("move_time", 0.0),
        ("start_time", -1.0),
        ("count_unobserved", "no"),
        ("refine", 0),
    ],
)
def test_sweep_options_are_checked_when_made(option, value):
    with pytest.raises(InvalidParameterError, match=f"SweepOptions.{option}"):
        SweepOptions(**{option: value})


def test_sweep_options_thresholds_are_probabilities_and_sequences_become_tuples():
    for name in ("risk_threshold", "stuff_threshold", "min_cleared", "height_quantiles"):
        with pytest.raises(InvalidProbabilityError, match=f"SweepOptions.{name} must lie in"):
            SweepOptions(**{name: (1.5,) if name == "height_quantiles" else 1.5})
    options = SweepOptions(directions=["along"], height_quantiles=np.array([0.5, 0.9]), num_offsets=np.int64(3))
    assert options.directions == ("along",) and options.height_quantiles == (0.5, 0.9) and options.num_offsets == 3
    assert type(options.num_offsets) is int and hash(options) == hash(dataclasses.replace(options))


def test_every_public_module_declares_its_names():
    import drake_belief

    # drake_belief.systems is installed from systems/: walk it on its own path.
    names = [info.name for info in pkgutil.walk_packages(drake_belief.__path__, "drake_belief.")]
    names += [info.name for info in pkgutil.walk_packages(systems_package.__path__, "drake_belief.systems.")]
    assert "drake_belief.systems.scenes.train" in names and "drake_belief.evaluation.rows" in names
    for name in names:
        if any(part.startswith("_") for part in name.split(".")):
            continue
        module = importlib.import_module(name)
        assert isinstance(getattr(module, "__all__", None), (list, tuple)), name
        missing = [entry for entry in module.__all__ if not hasattr(module, entry)]
        assert not missing, (name, missing)


def test_stack_options_fill_in_the_stack_defaults(meshcat):
    builder, scene = make_scene()
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        **stack_arguments(
            scene,
            occupancy_filter_options=OccupancyFilterOptions(robot_margin=0.03),
            visualizer_options=VisualizerOptions(draw_free=False),
            depth_range=(0.1, 2.5),
            period=0.2,
        ),
        meshcat=meshcat,
        name="filled",
    )
    assert stack.occupancy_filter.options == OccupancyFilterOptions(robot_margin=0.03, max_range=2.5)
    assert stack.visualizer.options == VisualizerOptions(draw_free=False, publish_period=0.2, prefix="filled")
    assert stack.visualizer.prefix == "/filled"
    builder.Build()


def test_visualizer_opacities_must_be_ordered_and_objects_must_be_specs(meshcat):
    with pytest.raises(InvalidParameterError, match="min_box_opacity 0.9 is above max_box_opacity 0.5"):
        VisualizerOptions(min_box_opacity=0.9, max_box_opacity=0.5)
    with pytest.raises(InvalidParameterError, match=r"objects\[1\] must be an ObjectSpec, got str"):
        MeshcatBeliefVisualizer(meshcat, [BOX_SPEC, "box"])
    with pytest.raises(InvalidParameterError, match="'box' appears twice"):
        MeshcatBeliefVisualizer(meshcat, [BOX_SPEC, BOX_SPEC])
    with pytest.raises(InvalidParameterError, match="VisualizerOptions"):
        MeshcatBeliefVisualizer(meshcat, [BOX_SPEC], options={"prefix": "checked"})
    dut = MeshcatBeliefVisualizer(meshcat, [BOX_SPEC], options=VisualizerOptions(prefix="checked"))
    with pytest.raises(InvalidParameterError, match="frames_per_second"):
        dut.StartRecording(frames_per_second=0.0)


# -- load_belief of odd files, save_belief over a protected file ----------------------------------------------


def small_occupancy() -> OccupancyGrid:
    occupancy = OccupancyGrid(VoxelGrid((4, 3, 2), 0.1), prior=0.4)
    occupancy.set_probabilities(np.linspace(0.1, 0.9, 24).reshape(4, 3, 2), observed=np.ones((4, 3, 2), bool))
    return occupancy


def test_loading_an_npy_file_is_a_belief_file_error(tmp_path):
    path = tmp_path / "grid.npy"
    np.save(path, np.zeros((3, 3)))
    with pytest.raises(BeliefFileError, match="grid.npy.*not an .npz archive"):
        load_belief(path)
    text = tmp_path / "notes.npz"
    text.write_text("not a zip")
    with pytest.raises(BeliefFileError, match="notes.npz"):
        load_belief(text)


def rewrite_member(source, target, member: str, data: bytes) -> None:
    with zipfile.ZipFile(source) as archive_in, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive_out:
        for info in archive_in.infolist():
            archive_out.writestr(info.filename, data if info.filename == member else archive_in.read(info))


def test_a_header_claiming_a_huge_grid_is_a_belief_file_error(tmp_path):
    path = save_belief(tmp_path / "belief.npz", small_occupancy())
    with np.load(path) as data:
        header = json.loads(data["header"].tobytes())
    header["occupancy"]["grid"]["shape"] = [4000, 4000, 4000]  # 6.4e10 cells: hundreds of GB of arrays
    crafted = tmp_path / "crafted.npz"
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(crafted, **arrays)
    with pytest.raises(BeliefFileError, match=r"crafted.npz.*grid has shape \(4000, 4000, 4000\)"):
        load_belief(crafted)


def test_an_array_header_claiming_a_huge_array_is_a_belief_file_error(tmp_path):
    path = save_belief(tmp_path / "belief.npz", small_occupancy())
    # A .npy header for a 2000^3 float32 array (29.8 GiB) followed by a few bytes of data.
    header = np.lib.format.header_data_from_array_1_0(np.zeros(1, dtype=np.float32))
    header["shape"] = (2000, 2000, 2000)
    fake = bytearray()

    class Sink:
        def write(self, data):
            fake.extend(data)

    np.lib.format.write_array_header_1_0(Sink(), header)
    crafted = tmp_path / "huge_array.npz"
    rewrite_member(path, crafted, "occupancy_log_odds.npy", bytes(fake) + b"\0" * 64)
    with pytest.raises(
        BeliefFileError,
        match=r"huge_array.npz' is damaged: array 'occupancy_log_odds.npy' of "
        r"shape \(2000, 2000, 2000\)",
    ):
        load_belief(crafted)


def test_an_npz_of_object_arrays_is_refused_without_unpickling(tmp_path):
    crafted = tmp_path / "pickled.npz"
    np.savez(crafted, header=np.array([{"format": "drake-belief"}], dtype=object))
    with pytest.raises(BeliefFileError, match="holds Python objects"):
        load_belief(crafted)


def test_save_refuses_a_write_protected_file(tmp_path):
    target = tmp_path / "belief.npz"
    save_belief(target, small_occupancy())
    os.chmod(target, 0o444)
    before = target.read_bytes()
    other = small_occupancy()
    other.set_probabilities(np.full((4, 3, 2), 0.7))
    with pytest.raises(PermissionError, match="write-protected.*overwrite=True"):
        save_belief(target, other)
    assert target.read_bytes() == before and stat.S_IMODE(target.stat().st_mode) == 0o444
    assert sorted(p.name for p in tmp_path.iterdir()) == ["belief.npz"]
    # Asked to, it replaces the file and keeps it protected.
    save_belief(target, other, overwrite=True)
    np.testing.assert_allclose(load_belief(target).occupancy.probabilities(), 0.7, atol=1e-6)
    assert stat.S_IMODE(target.stat().st_mode) == 0o444


def test_save_replaces_a_writable_file_by_default_and_never_with_overwrite_false(tmp_path):
    target = tmp_path / "belief.npz"
    save_belief(target, small_occupancy())
    os.chmod(target, 0o640)
    second = small_occupancy()
    second.set_probabilities(np.full((4, 3, 2), 0.2))
    save_belief(target, second)  # what existing callers do: save again to the same file
    np.testing.assert_allclose(load_belief(target).occupancy.probabilities(), 0.2, atol=1e-6)
    assert stat.S_IMODE(target.stat().st_mode) == 0o640  # a replaced file keeps its mode
    before = target.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=False"):
        save_belief(target, small_occupancy(), overwrite=False)
    assert target.read_bytes() == before
    assert save_belief(tmp_path / "new.npz", small_occupancy(), overwrite=False).is_file()
    with pytest.raises(InvalidParameterError, match="overwrite must be None, True or False"):
        save_belief(tmp_path / "x.npz", small_occupancy(), overwrite="yes")
    (tmp_path / "folder.npz").mkdir()
    with pytest.raises(IsADirectoryError):
        save_belief(tmp_path / "folder.npz", small_occupancy(), overwrite=True)
    assert not (tmp_path / "x.npz").exists()


def test_beliefs_alone_round_trip_with_the_new_checks(tmp_path):
    belief = ObjectBelief([np.array([1, 2]), np.array([3])], [0.25, 0.75], name="mug")
    loaded = load_belief(save_belief(tmp_path / "mug.npz", beliefs=[belief])).beliefs[0]
    np.testing.assert_array_equal(loaded.probabilities, belief.probabilities)


# -- The public names of drake_belief.systems -------------------------------------------------------


def test_systems_exports_every_type_a_stack_user_needs_and_no_demo_helper():
    needed = {
        "AddBeliefStack",
        "BeliefStack",
        "ObjectSpec",
        "ObjectType",
        "BoxPart",
        "Detection",
        "DetectableObject",
        "VoxelGrid",
        "OccupancyGrid",
        "ObjectBeliefMessage",
        "OccupancyMessage",
        "ObjectPosteriorMessage",
        "OccupancyPosteriorMessage",
        "ObjectFilter",
        "OccupancyGridFilter",
        "BeliefFusion",
        "ContactSensor",
        "SimulatedObjectDetector",
        "MeshcatBeliefVisualizer",
    }
    assert needed <= set(systems_package.__all__)
    assert not {"AddPanda", "MakeTableTopScene", "SceneBox", "panda_urdf_path", "PANDA_HAND_FRAME"} & set(
        systems_package.__all__
    )
    # The generic helpers have one home, exported from drake_belief.systems (the scenes re-export them).
    from drake_belief.systems import helpers, scenes

    for name in ("camera_pose_looking_at", "ConnectKinematicPositions", "BodyPosesFromPositions"):
        assert getattr(systems_package, name) is getattr(helpers, name) is getattr(scenes, name), name
        assert getattr(helpers, name).__module__ == "drake_belief.systems.helpers", name
    assert systems_package.MakeDepthCamera.__module__ == "drake_belief.systems.builder"
    assert systems_package.hand_ik.__module__ == "drake_belief.systems.sweep"
    for name in systems_package.__all__:
        assert getattr(systems_package, name) is not None
    from drake_belief import objects
    from drake_belief.systems import messages, sensors

    assert systems_package.Detection is objects.Detection and systems_package.BoxPart is objects.BoxPart
    # The object model has one home (the core); the messages module does not re-export it.
    assert not {"BoxPart", "Detection", "ObjectSpec", "ObjectType", "pose_to_matrix"} & set(messages.__all__)
    assert systems_package.DetectableObject is sensors.DetectableObject


def test_planning_model_and_sweep_each_have_one_home():
    from drake_belief.systems import planning, sweep, sweep_candidates

    obstacles = {"AddBoxObstacles", "BeliefPlanningModel", "BuildBeliefPlanningModel", "belief_obstacle_mask"}
    sweeping = {"SweepCandidate", "SweepPlan", "hand_ik", "plan_disambiguating_sweep"}
    # Where the question's mass is, and what a pass clears, live with the candidates' geometry.
    geometry = {"class_coverage", "disagreement_map", "cleared_share"}
    assert geometry <= set(sweep_candidates.__all__) and not geometry & set(sweep.__all__)
    for name in geometry:
        assert getattr(systems_package, name) is getattr(sweep_candidates, name), name
        assert getattr(sweep_candidates, name).__module__ == "drake_belief.systems.sweep_candidates", name
    assert obstacles <= set(planning.__all__) and sweeping <= set(sweep.__all__)
    # The sweep moved out of planning.py: the former home neither defines nor re-exports it.
    assert not sweeping & set(planning.__all__) and not any(hasattr(planning, name) for name in sweeping)
    assert not obstacles & set(sweep.__all__)
    for name in obstacles:
        assert getattr(systems_package, name) is getattr(planning, name), name
    for name in sweeping:
        assert getattr(systems_package, name) is getattr(sweep, name), name
        assert getattr(sweep, name).__module__ == "drake_belief.systems.sweep", name


def test_demo_helpers_live_only_in_scenes():
    from drake_belief.systems import scenes
    from drake_belief.systems.scenes import AddPanda, MakeTableTopScene, panda, panda_urdf_path

    assert scenes.AddPanda is panda.AddPanda and scenes.panda_urdf_path is panda.panda_urdf_path
    assert callable(AddPanda) and callable(MakeTableTopScene) and callable(panda_urdf_path)
    for name in ("AddPanda", "MakeTableTopScene", "panda_urdf_path", "SceneBox"):
        assert not hasattr(systems_package, name), name
        with pytest.raises(AttributeError, match=f"no attribute '{name}'"):
            getattr(systems_package, name)


def stack_and_scene_systems(meshcat) -> list[LeafSystem]:
    builder, scene = make_scene()
    stack = AddBeliefStack(builder, scene.plant, scene.scene_graph, **stack_arguments(scene), meshcat=meshcat)
    return [
        stack.detector,
        stack.object_filter,
        stack.contact_sensor,
        stack.occupancy_filter,
        stack.fusion,
        stack.visualizer,
        scene.body_poses,
    ]


def test_every_port_of_every_stack_system_has_an_accessor(meshcat):
    for system in stack_and_scene_systems(meshcat):
        accessors = [
            getattr(system, name) for name in dir(type(system)) if re.fullmatch(r"get_\w+_(input|output)_port", name)
        ]
        ports = [system.get_input_port(i) for i in range(system.num_input_ports())]
        ports += [system.get_output_port(i) for i in range(system.num_output_ports())]
        reached = set()
        for accessor in accessors:
            try:
                port = accessor()
            except MissingPortError:  # a port this configuration does not have (robot_positions without a query)
                continue
            reached.add((type(port).__name__, port.get_index()))
        for port in ports:
            assert (type(port).__name__, port.get_index()) in reached, (type(system).__name__, port.get_name())


def documented_ports(system_type: type) -> dict[str, list[str]]:
    """Port names in the class's ``.. pydrake_system::`` block (a trailing "(optional)" dropped)."""
    block = system_type.__doc__.split(".. pydrake_system::", 1)[1]
    ports: dict[str, list[str]] = {"input_ports": [], "output_ports": []}
    section = None
    for line in block.splitlines()[1:]:
        stripped = line.strip()
        if stripped in ("input_ports:", "output_ports:"):
            section = stripped[:-1]
        elif stripped.startswith("- ") and section:
            ports[section].append(stripped[2:].removesuffix(" (optional)"))
        elif stripped and not stripped.startswith("name:") and section:
            break
    return ports


def test_pydrake_system_blocks_list_the_declared_ports_and_mark_optional_inputs(meshcat):
    systems = {type(s).__name__: s for s in stack_and_scene_systems(meshcat)}
    for name in ("SimulatedObjectDetector", "ContactSensor", "MeshcatBeliefVisualizer", "BodyPosesFromPositions"):
        system = systems[name]
        ports = documented_ports(type(system))
        assert ports["input_ports"] == [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
        assert ports["output_ports"] == [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
    # Inputs that may stay unconnected say so.
    assert "- label_image (optional)" in type(systems["SimulatedObjectDetector"]).__doc__
    assert "- query_object (optional)" in type(systems["ContactSensor"]).__doc__
    assert "- occupancy_posterior (optional)" in type(systems["MeshcatBeliefVisualizer"]).__doc__
    assert "- object_posterior (optional)" in type(systems["MeshcatBeliefVisualizer"]).__doc__
