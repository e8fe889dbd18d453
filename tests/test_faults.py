"""Fault suite: a save interrupted at any step, and the whole stack over ten simulated minutes.

1. ``save_belief`` is interrupted at every one of its write steps in turn
   (creating the temporary file, setting its mode, each write numpy's zip
   writer makes, the flush, the fsync, the rename, the directory's fsync):
   once by an exception at that step (the error path runs), and once by a real
   crash (a forked child that ``os._exit``s at that step, so no clean-up code
   runs; see tests/save_faults.py). Before the rename the old file must be there, unchanged and
   loadable; after it, the new one, complete.
2. The belief stack (camera at 10 Hz, both filters, fusion, the Meshcat
   visualiser publishing every update) runs 600 s of simulated time; its
   resident memory after a warm-up and at the end must not grow by more than
   MEMORY_GROWTH_BOUND_MIB (the figures are printed).
"""

from __future__ import annotations

import gc
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo
from save_faults import NEW_SEED, OLD_SEED, StepCounter, belief_state, instrumented

from drake_belief import OccupancyGrid, VoxelGrid, load_belief, save_belief
from drake_belief.systems import AddBeliefStack, BoxPart, DetectableObject, ObjectSpec, ObjectType
from drake_belief.systems.scenes import MakeTableTopScene, SceneBox, camera_pose_looking_at

# -- 1. interrupted saves -----------------------------------------------------------------------------------------


class SimulatedCrash(BaseException):
    """Raised at the chosen step; a BaseException, as a crash is not an error the code may handle."""


def assert_same(loaded, occupancy: OccupancyGrid, beliefs) -> None:
    np.testing.assert_array_equal(loaded.occupancy.log_odds, occupancy.log_odds)
    np.testing.assert_array_equal(loaded.occupancy.observed, occupancy.observed)
    assert [b.name for b in loaded.beliefs] == [b.name for b in beliefs]
    np.testing.assert_array_equal(loaded.beliefs[0].probabilities, beliefs[0].probabilities)


def save_steps(tmp_path: Path) -> list[str]:
    """The steps of one uninterrupted save (of the new state over an old file)."""
    target = tmp_path / "count.npz"
    save_belief(target, *belief_state(OLD_SEED))
    with instrumented(StepCounter()) as counter:
        save_belief(target, *belief_state(NEW_SEED))
    return counter.steps


def test_the_save_has_the_expected_steps(tmp_path):
    steps = save_steps(tmp_path)
    assert steps[:2] == ["mkstemp", "chmod"]
    assert steps.count("write") >= 5  # local headers, compressed data, the central directory
    tail = steps[steps.index("replace") - 2 :]
    assert tail == ["flush", "fsync", "replace", "fsync"]  # file data, rename, then the directory


def prepare(folder: Path, count: int) -> dict[int, bytes]:
    """step<k>/belief.npz holding the old state, for k = 1..count; their bytes."""
    before = {}
    for k in range(1, count + 1):
        (folder / f"step{k}").mkdir()
        before[k] = save_belief(folder / f"step{k}" / "belief.npz", *belief_state(OLD_SEED)).read_bytes()
    return before


def test_a_save_that_fails_at_any_step_leaves_the_old_file(tmp_path):
    steps = save_steps(tmp_path)
    replace_step = steps.index("replace") + 1
    old, new = belief_state(OLD_SEED), belief_state(NEW_SEED)
    before = prepare(tmp_path, len(steps))
    for k in range(1, len(steps) + 1):
        target = tmp_path / f"step{k}" / "belief.npz"

        def crash(what, k=k):
            raise SimulatedCrash(f"step {k}: {what}")

        with pytest.raises(SimulatedCrash), instrumented(StepCounter(k, crash)):
            save_belief(target, *new)
        if k <= replace_step:
            assert target.read_bytes() == before[k], f"step {k} ({steps[k - 1]})"
            assert_same(load_belief(target), *old)
        else:  # the rename happened: the new file is complete
            assert_same(load_belief(target), *new)
        assert [p.name for p in target.parent.iterdir()] == ["belief.npz"], f"step {k}: temporary file left"


@pytest.mark.skipif(not hasattr(os, "fork") or not os.path.exists("/proc/self/status"), reason="needs POSIX fork")
def test_a_save_killed_at_any_step_leaves_the_old_file(tmp_path):
    steps = save_steps(tmp_path)
    replace_step = steps.index("replace") + 1
    old, new = belief_state(OLD_SEED), belief_state(NEW_SEED)
    before = prepare(tmp_path, len(steps))
    # One BLAS thread and no pydrake: the driver forks from a single-threaded process.
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    driver = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("save_faults.py")), str(tmp_path), str(len(steps))],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert driver.returncode == 0, driver.stdout + driver.stderr
    for k in range(1, len(steps) + 1):
        target = tmp_path / f"step{k}" / "belief.npz"
        if k <= replace_step:
            assert target.read_bytes() == before[k], f"step {k} ({steps[k - 1]})"
            assert_same(load_belief(target), *old)
        else:
            assert_same(load_belief(target), *new)
        # A crash may leave the temporary file (hidden, beside the target); the next save still works.
        assert all(
            p.name == "belief.npz" or (p.name.startswith(".belief.npz.") and p.name.endswith(".tmp"))
            for p in target.parent.iterdir()
        )
        save_belief(target, *new)
        assert_same(load_belief(target), *new)


# -- 2. ten simulated minutes of the whole stack -----------------------------------------------------------------

SIMULATED_SECONDS = 600.0
WARM_UP_SECONDS = 30.0
CAMERA_PERIOD = 0.1  # 10 Hz
MEMORY_GROWTH_BOUND_MIB = 16.0


def resident_mib() -> float:
    """This process's resident set size (VmRSS of /proc/self/status), in MiB."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux's /proc to read the RSS")
def test_the_stack_runs_ten_minutes_without_its_memory_growing(capsys):
    builder = DiagramBuilder()
    scene = MakeTableTopScene(builder, objects=[SceneBox("box", (0.07, 0.07, 0.07), RigidTransform([0.5, 0.0, 0.035]))])
    spec = ObjectSpec(
        name="box",
        types=(
            ObjectType("small", (BoxPart((0.07, 0.07, 0.07)),)),
            ObjectType("tall", (BoxPart((0.07, 0.07, 0.19), RigidTransform([0, 0, 0.06]).GetAsMatrix4()),)),
        ),
        type_prior=(0.5, 0.5),
        initial_pose=(0.5, 0.0, 0.035, 0.0),
    )
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    stack = AddBeliefStack(
        builder,
        scene.plant,
        scene.scene_graph,
        objects=[spec],
        detectable_objects=[DetectableObject("box", scene.plant.GetBodyByName("box"), type_likelihoods=(1, 1))],
        grid=VoxelGrid((10, 12, 8), 0.05, (0.25, -0.3, 0.0)),
        robot_model_instances=scene.robot_model_instances,
        X_PC=camera_pose_looking_at((0.5, -0.7, 0.3), (0.5, 0.0, 0.04)),
        camera_info=CameraInfo(80, 60, np.pi / 4),
        body_poses=scene.body_poses_output_port,
        period=CAMERA_PERIOD,
        num_samples=16,
        meshcat=meshcat,
    )
    simulator = Simulator(builder.Build())
    context = simulator.get_context()
    simulator.AdvanceTo(WARM_UP_SECONDS)
    gc.collect()
    start = resident_mib()
    samples = [(WARM_UP_SECONDS, start)]
    objects_at_start = len(gc.get_objects())
    for t in range(60, int(SIMULATED_SECONDS) + 1, 60):
        simulator.AdvanceTo(float(t))
        gc.collect()
        samples.append((float(t), resident_mib()))
    end = samples[-1][1]
    objects_at_end = len(gc.get_objects())

    belief = stack.object_filter.get_object_belief_output_port().Eval(stack.object_filter.GetMyContextFromRoot(context))
    frames = int(round(SIMULATED_SECONDS / CAMERA_PERIOD))
    assert belief.num_detections[0] >= 0.9 * frames  # the camera saw the box in (almost) every frame
    posterior = stack.fusion.get_object_posterior_output_port().Eval(stack.fusion.GetMyContextFromRoot(context))
    assert posterior.consistent and posterior.type_probabilities[0][0] > 0.9
    with capsys.disabled():
        print(
            f"\nRSS over {SIMULATED_SECONDS:.0f} s simulated ({frames} camera frames): "
            + ", ".join(f"t={t:.0f}s {rss:.1f} MiB" for t, rss in samples)
            + f"; growth after warm-up {end - start:+.1f} MiB (bound {MEMORY_GROWTH_BOUND_MIB} MiB); "
            f"gc-tracked Python objects {objects_at_start} -> {objects_at_end}"
        )
    assert end - start < MEMORY_GROWTH_BOUND_MIB, samples
