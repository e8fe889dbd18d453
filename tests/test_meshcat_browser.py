"""The visualiser's Meshcat page, rendered by a real browser (headless Chromium, software WebGL).

Skipped where Chromium is not installed (``.ci/run`` installs Debian's
``chromium`` package when it can). The page is Meshcat's standalone HTML, so
no server is involved; the browser gets a fresh profile and no network.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from PIL import Image
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatParams

from drake_belief.systems.messages import OccupancyPosteriorMessage
from drake_belief.systems.visualizer import MeshcatBeliefVisualizer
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
    }


def screenshot(page, tmp_path, name: str):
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
    return colour_masks(shot)


def test_voxel_mesh_draws_its_colours_in_a_browser(tmp_path):
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    meshcat.SetCameraPose(np.array([0.45, -0.9, 0.6]), np.array([0.45, 0.15, 0.1]))
    empty = tmp_path / "empty.html"
    empty.write_text(meshcat.StaticHtml())
    dut = MeshcatBeliefVisualizer(meshcat)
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
    columns = {name: np.nonzero(mask)[1].mean() for name, mask in after.items()}
    assert columns["yellow"] < columns["blue"] < columns["red"], columns
