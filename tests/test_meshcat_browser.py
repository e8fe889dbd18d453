"""The visualiser's Meshcat page, rendered by a real browser (headless Chromium, software WebGL).

Skipped where Chromium is not installed (``.ci/run`` installs Debian's
``chromium`` package when it can). The page is Meshcat's standalone HTML, so
no server is involved; the browser gets a fresh profile and no network.

What is checked is what a viewer sees: the pixels of a screenshot, counted by
colour (thresholds that hold whatever the lighting does to a face).
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from meshcat_html import hue_fractions
from PIL import Image
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatParams

from drake_belief.systems.messages import OccupancyPosteriorMessage
from drake_belief.systems.options import VisualizerOptions
from drake_belief.systems.replay import BeliefReplayRecorder
from drake_belief.systems.visualizer import FREE_COLOR, MeshcatBeliefVisualizer, type_color
from drake_belief.voxel_grid import VoxelGrid

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install chromium)")

GRID = VoxelGrid((9, 3, 2), 0.1, (0.0, 0.0, 0.0))


def three_blocks() -> OccupancyPosteriorMessage:
    """Free cells (yellow) at x < 0.3, an object (blue) in the middle, the robot (red) at x >= 0.6."""
    shape = GRID.shape
    observed = np.zeros(shape, dtype=bool)
    observed[0:3] = True
    grid_probabilities = np.full(shape, 0.5)
    grid_probabilities[0:3] = 0.2
    object_type_cells = np.zeros((1, *shape), dtype=np.float32)
    object_type_cells[0, 3:6] = 0.95
    robot_cells = np.zeros(shape, dtype=bool)
    robot_cells[6:9] = True
    return OccupancyPosteriorMessage(
        grid=GRID,
        occupied=np.maximum(grid_probabilities, object_type_cells[0]),
        object_cells=object_type_cells.copy(),
        object_type_cells=[object_type_cells],
        robot_cells=robot_cells,
        observed=observed,
        grid_probabilities=grid_probabilities,
    )


def colour_masks(path) -> dict[str, np.ndarray]:
    pixels = np.asarray(Image.open(path).convert("RGB"), dtype=np.int32)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    return {
        "yellow": (r > 150) & (g > 130) & (b < g - 40) & (np.abs(r - g) < 60),
        "blue": (b > 120) & (b > r + 50) & (b > g + 20),
        "red": (r > 120) & (r > g + 50) & (r > b + 50),
        "green": (g > 100) & (g > r + 50) & (g > b + 30),
    }


def enclosed_object(type_index: int) -> OccupancyPosteriorMessage:
    """A table (an occupied bottom layer) under seen-free space that encloses an object of type ``type_index``.

    Every cell is observed free but the table's layer and the object's 4 x 4 x 4
    cells (unobserved, P = 0.95 of the object's type): drawn as solid cells,
    the free space would hide the object from any camera outside the grid.
    """
    shape = ENCLOSING.shape
    observed = np.ones(shape, dtype=bool)
    grid_probabilities = np.full(shape, 0.1)
    grid_probabilities[:, :, 0] = 0.9
    inside = (slice(8, 12), slice(4, 8), slice(1, 5))
    observed[inside] = False
    grid_probabilities[inside] = 0.5
    object_type_cells = np.zeros((2, *shape), dtype=np.float32)
    object_type_cells[(type_index, *inside)] = 0.95
    object_cells = object_type_cells.max(axis=0)[None]
    return OccupancyPosteriorMessage(
        grid=ENCLOSING,
        occupied=np.maximum(grid_probabilities, object_cells[0]),
        object_cells=object_cells,
        object_type_cells=[object_type_cells],
        robot_cells=np.zeros(shape, dtype=bool),
        observed=observed,
        grid_probabilities=grid_probabilities,
    )


ENCLOSING = VoxelGrid((20, 12, 8), 0.05, (0.0, 0.0, 0.0))

# Shows the replay at ``time`` (the animation paused there) once its commands are in: Meshcat's animator
# clamps the time to each clip's length, so a large time is the last frame.
SEEK = """<script>
(function seek() {{
  if (typeof viewer === "undefined" || viewer.animator.actions.length === 0) {{ setTimeout(seek, 50); return; }}
  viewer.animator.play(); viewer.animator.pause(); viewer.animator.seek({time});
}})();
</script>
</body>"""


def replay_page(html: str, time: float, path):
    """``html`` (a Meshcat static page with a recording) with the replay shown at ``time``."""
    assert html.count("</body>") == 1
    path.write_text(html.replace("</body>", SEEK.format(time=float(time))))
    return path


def screenshot(page, tmp_path, name: str):
    return colour_masks(take_screenshot(page, tmp_path, name))


def take_screenshot(page, tmp_path, name: str):
    """The path of a PNG of ``page`` (800 x 600) as headless Chromium renders it."""
    shot = tmp_path / f"{name}.png"
    subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-quic",
            "--no-first-run",
            f"--user-data-dir={tmp_path / (name + '_profile')}",
            "--window-size=800,600",
            "--virtual-time-budget=5000",
            f"--screenshot={shot}",
            page.as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    return shot


def test_voxel_mesh_draws_its_colours_in_a_browser(tmp_path):
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    meshcat.SetCameraPose(np.array([0.45, -0.9, 0.6]), np.array([0.45, 0.15, 0.1]))
    empty = tmp_path / "empty.html"
    empty.write_text(meshcat.StaticHtml())
    # Solid free cells and the test's own camera: the palette's colours as they are.
    dut = MeshcatBeliefVisualizer(meshcat, options=VisualizerOptions(free_style="solid", camera_direction=None))
    context = dut.CreateDefaultContext()
    dut.get_occupancy_posterior_input_port().FixValue(context, AbstractValue.Make(three_blocks()))
    dut.ForcedPublish(context)
    page = tmp_path / "belief.html"
    page.write_text(meshcat.StaticHtml())

    before = screenshot(empty, tmp_path, "empty")
    after = screenshot(page, tmp_path, "belief")
    fractions = {name: float(mask.mean()) for name, mask in after.items()}
    print("fractions of the screenshot:", fractions)
    for name in ("yellow", "blue", "red"):
        assert before[name].mean() < 0.001, name  # the bare page has none of these colours
        assert fractions[name] > 0.01, fractions  # each block fills a few percent of the picture
    # Left to right along x, as the cells lie: free, object, robot.
    columns = {name: np.nonzero(after[name])[1].mean() for name in ("yellow", "blue", "red")}
    assert columns["yellow"] < columns["blue"] < columns["red"], columns


OBJECT_COLORS = {"blue": type_color(0), "green": type_color(1)}


def test_default_view_shows_an_object_inside_seen_free_space(tmp_path):
    # The defaults: free space translucent, the camera framing the grid from above at three quarters.
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    dut = MeshcatBeliefVisualizer(meshcat)
    context = dut.CreateDefaultContext()
    dut.get_occupancy_posterior_input_port().FixValue(context, AbstractValue.Make(enclosed_object(0)))
    dut.ForcedPublish(context)
    page = tmp_path / "enclosed.html"
    page.write_text(meshcat.StaticHtml())
    fractions = hue_fractions(take_screenshot(page, tmp_path, "enclosed"), OBJECT_COLORS)
    print("fractions of the screenshot:", fractions)
    assert fractions["blue"] > 0.008, fractions  # the object (1.6 % here), seen through the free space around it

    # The same belief with solid free cells: the object is hidden (what the default avoids).
    meshcat.Delete()
    solid = MeshcatBeliefVisualizer(meshcat, options=VisualizerOptions(free_style="solid"))
    context = solid.CreateDefaultContext()
    solid.get_occupancy_posterior_input_port().FixValue(context, AbstractValue.Make(enclosed_object(0)))
    solid.ForcedPublish(context)
    page.write_text(meshcat.StaticHtml())
    hidden = hue_fractions(take_screenshot(page, tmp_path, "enclosed_solid"), {**OBJECT_COLORS, "free": FREE_COLOR})
    print("with solid free cells:", hidden)
    assert hidden["blue"] < 0.001 and hidden["free"] > 0.05, hidden


def test_replay_shows_the_object_on_its_first_and_last_frames(tmp_path):
    # A BeliefReplayRecorder replay with the defaults: the object is of type 0 (blue) for its first
    # second, then of type 1 (green); the camera is the recorder's own.
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    meshcat.StartRecording(frames_per_second=8.0)
    recorder = BeliefReplayRecorder(meshcat, ENCLOSING, 2)
    for time, type_index in ((0.0, 0), (0.5, 0), (1.0, 1), (1.5, 1)):
        recorder.add(time, enclosed_object(type_index))
    recorder.send()
    meshcat.StopRecording()
    recording = meshcat.get_mutable_recording()
    recording.set_autoplay(False)
    recording.set_loop_mode(recording.LoopMode.kLoopOnce)
    meshcat.PublishRecording()
    html = meshcat.StaticHtml()

    fractions = {
        frame: hue_fractions(
            take_screenshot(replay_page(html, time, tmp_path / f"{frame}.html"), tmp_path, frame), OBJECT_COLORS
        )
        for frame, time in (("first", 0.0), ("last", 1e9))
    }
    print("fractions of the screenshots:", fractions)
    assert fractions["first"]["blue"] > 0.008 and fractions["first"]["green"] < 0.001, fractions
    assert fractions["last"]["green"] > 0.008 and fractions["last"]["blue"] < 0.001, fractions
