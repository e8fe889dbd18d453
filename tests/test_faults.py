"""Fault suite: a save interrupted at any step, and the whole stack over ten simulated minutes.

1. ``save_belief`` is interrupted at every one of its write steps in turn
   (creating the temporary file, setting its mode, each write numpy's zip
   writer makes, the flush, the fsync, the rename, the directory's fsync):
   once by an exception at that step (the error path runs), and once by a real
   crash (a forked child that ``os._exit``s at that step, so no clean-up code
   runs). Before the rename the old file must be there, unchanged and
   loadable; after it, the new one, complete.
2. The belief stack (camera at 10 Hz, both filters, fusion, the Meshcat
   visualiser publishing every update) runs 600 s of simulated time; its
   resident memory after a warm-up and at the end must not grow by more than
   MEMORY_GROWTH_BOUND_MIB (the figures are printed).
"""

from __future__ import annotations

import gc
import os
import tempfile

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo

from drake_belief import ObjectBelief, OccupancyGrid, VoxelGrid, load_belief, save_belief
from drake_belief.systems import AddBeliefStack, BoxPart, DetectableObject, ObjectSpec, ObjectType
from drake_belief.systems.scenes import MakeTableTopScene, SceneBox, camera_pose_looking_at

# -- 1. interrupted saves -----------------------------------------------------------------------------------------


class SimulatedCrash(BaseException):
    """Raised at the chosen step; a BaseException, as a crash is not an error the code may handle."""


class StepCounter:
    """Counts save_belief's write steps and interrupts the ``fail_at``-th (1-based; None: never)."""

    def __init__(self, fail_at: int | None, crash):
        self.fail_at = fail_at
        self.crash = crash
        self.steps: list[str] = []

    def step(self, what: str) -> None:
        self.steps.append(what)
        if len(self.steps) == self.fail_at:
            self.crash(what)


class CountedStream:
    """A file object whose writes and flushes are steps (everything else is the real file's)."""

    def __init__(self, stream, counter: StepCounter):
        self._stream = stream
        self._counter = counter

    def write(self, data):
        self._counter.step("write")
        return self._stream.write(data)

    def flush(self):
        self._counter.step("flush")
        return self._stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self._stream.close()
        return False

    def __getattr__(self, name):
        return getattr(self._stream, name)


def instrument(monkeypatch, counter: StepCounter) -> None:
    """Every file-system call save_belief makes becomes a counted step."""
    real_mkstemp, real_fdopen = tempfile.mkstemp, os.fdopen
    real_chmod, real_fsync, real_replace = os.chmod, os.fsync, os.replace

    def mkstemp(*args, **kwargs):
        counter.step("mkstemp")
        return real_mkstemp(*args, **kwargs)

    def chmod(*args, **kwargs):
        counter.step("chmod")
        return real_chmod(*args, **kwargs)

    def fsync(descriptor):
        counter.step("fsync")
        return real_fsync(descriptor)

    def replace(*args, **kwargs):
        counter.step("replace")
        return real_replace(*args, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    monkeypatch.setattr(os, "fdopen", lambda *args, **kwargs: CountedStream(real_fdopen(*args, **kwargs), counter))
    monkeypatch.setattr(os, "chmod", chmod)
    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)


def belief_state(seed: int) -> tuple[OccupancyGrid, list[ObjectBelief]]:
    rng = np.random.default_rng(seed)
    occupancy = OccupancyGrid(VoxelGrid((12, 10, 8), 0.05), prior=0.3)
    occupancy.set_probabilities(rng.uniform(0.05, 0.95, occupancy.grid.shape),
                                observed=rng.random(occupancy.grid.shape) < 0.6)
    beliefs = [ObjectBelief([rng.choice(960, size=20, replace=False) for _ in range(30)], rng.random(30) + 0.1,
                            labels=list(range(30)), name=f"object{seed}")]
    return occupancy, beliefs


def assert_same(loaded, occupancy: OccupancyGrid, beliefs: list[ObjectBelief]) -> None:
    np.testing.assert_array_equal(loaded.occupancy.log_odds, occupancy.log_odds)
    np.testing.assert_array_equal(loaded.occupancy.observed, occupancy.observed)
    assert [b.name for b in loaded.beliefs] == [b.name for b in beliefs]
    np.testing.assert_array_equal(loaded.beliefs[0].probabilities, beliefs[0].probabilities)


def save_steps(tmp_path, monkeypatch) -> list[str]:
    """The steps of one uninterrupted save (of the new state over an old file)."""
    target = tmp_path / "count.npz"
    save_belief(target, *belief_state(1))
    counter = StepCounter(None, None)
    with monkeypatch.context() as patch:
        instrument(patch, counter)
        save_belief(target, *belief_state(2))
    return counter.steps


def test_the_save_has_the_expected_steps(tmp_path, monkeypatch):
    steps = save_steps(tmp_path, monkeypatch)
    assert steps[:2] == ["mkstemp", "chmod"]
    assert steps.count("write") >= 5  # local headers, compressed data, the central directory
    tail = steps[steps.index("replace") - 2:]
    assert tail == ["flush", "fsync", "replace", "fsync"]  # file data, rename, then the directory


def test_a_save_that_fails_at_any_step_leaves_the_old_file(tmp_path, monkeypatch):
    steps = save_steps(tmp_path, monkeypatch)
    replace_step = steps.index("replace") + 1
    old, new = belief_state(1), belief_state(2)
    for k in range(1, len(steps) + 1):
        folder = tmp_path / f"step{k}"
        folder.mkdir()
        target = save_belief(folder / "belief.npz", *old)
        before = target.read_bytes()

        def crash(what, k=k):
            raise SimulatedCrash(f"step {k}: {what}")

        with monkeypatch.context() as patch:
            instrument(patch, StepCounter(k, crash))
            with pytest.raises(SimulatedCrash):
                save_belief(target, *new)
        if k <= replace_step:
            assert target.read_bytes() == before, f"step {k} ({steps[k - 1]})"
            assert_same(load_belief(target), *old)
        else:  # the rename happened: the new file is complete
            assert_same(load_belief(target), *new)
        assert sorted(p.name for p in folder.iterdir()) == ["belief.npz"], f"step {k}: temporary file left"


def test_a_save_killed_at_any_step_leaves_the_old_file(tmp_path, monkeypatch):
    steps = save_steps(tmp_path, monkeypatch)
    replace_step = steps.index("replace") + 1
    old, new = belief_state(1), belief_state(2)
    for k in range(1, len(steps) + 1):
        folder = tmp_path / f"step{k}"
        folder.mkdir()
        target = save_belief(folder / "belief.npz", *old)
        before = target.read_bytes()
        pid = os.fork()
        if pid == 0:  # the child dies at step k: no exception handler, no clean-up, no buffered data written
            try:
                with monkeypatch.context() as patch:
                    instrument(patch, StepCounter(k, lambda what: os._exit(17)))
                    save_belief(target, *new)
            finally:
                os._exit(0)
        _, status = os.waitpid(pid, 0)
        assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 17, f"step {k}: child did not stop there"
        if k <= replace_step:
            assert target.read_bytes() == before, f"step {k} ({steps[k - 1]})"
            assert_same(load_belief(target), *old)
        else:
            assert_same(load_belief(target), *new)
        # A crash may leave the temporary file (hidden, beside the target); the next save still works.
        assert all(p.name == "belief.npz" or (p.name.startswith(".belief.npz.") and p.name.endswith(".tmp"))
                   for p in folder.iterdir())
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
        types=(ObjectType("small", (BoxPart((0.07, 0.07, 0.07)),)),
               ObjectType("tall", (BoxPart((0.07, 0.07, 0.19), RigidTransform([0, 0, 0.06]).GetAsMatrix4()),))),
        type_prior=(0.5, 0.5),
        initial_pose=(0.5, 0.0, 0.035, 0.0),
    )
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    stack = AddBeliefStack(
        builder, scene.plant, scene.scene_graph,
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
        print(f"\nRSS over {SIMULATED_SECONDS:.0f} s simulated ({frames} camera frames): "
              + ", ".join(f"t={t:.0f}s {rss:.1f} MiB" for t, rss in samples)
              + f"; growth after warm-up {end - start:+.1f} MiB (bound {MEMORY_GROWTH_BOUND_MIB} MiB); "
              f"gc-tracked Python objects {objects_at_start} -> {objects_at_end}")
    assert end - start < MEMORY_GROWTH_BOUND_MIB, samples
