"""The toy train: one car or two? Settled by moving the board, by sweeping the arm, or by the robot's choice.

The paper's robot demonstration (Sec. VI-C and Fig. 6 of Wong, Kaelbling and
Lozano-Perez, "Not Seeing Is Also Believing", ICRA 2014) as a Drake simulation.
A toy train stands on a table; a camera across the table sees the engine's
front, and a board hides where a second car would stand. The object filter
holds both types (one car, two cars) at equal prior, and the occupancy grid
(1 m x 0.4 m x 0.2 m at 2 cm, 10^4 cells) what the camera and the arm found.
Fusion, asked at every step, gives P(one car):

- at the first look the question is open (the board hides the answer);
- ``--strategy board``: the board slides away; the camera sees free space
  where the second car would be (one car), or sees the car (two cars);
- ``--strategy sweep``: the Panda sweeps its hand through the board's shadow,
  where the types disagree. The cells wholly inside the hand held nothing
  (no contact): that rules the second car out. If the car is there the hand
  touches it: the contact is occupied evidence, the arm stops and withdraws;
- ``--strategy none``: look on;
- ``--strategy auto``: choose among looking, the board and the sweep by
  expected information gain per second of action (it prints the gains).

The simulation is the library's (:func:`drake_belief.systems.scenes.run_train_scenario`:
the scene, the belief stack, the planned sweep and the choice of action);
this script is its command line, with the pictures, the replay and the report.

Example:
    python examples/train_demo.py                                 # one car, auto
    python examples/train_demo.py --cars 2 --strategy sweep       # the contact path
    python examples/train_demo.py --strategy board --seed 3 --out pictures --report report.json
    python examples/train_demo.py --strategy sweep --html replay.html   # a standalone Meshcat replay
    python examples/train_demo.py --meshcat                       # watch live (localhost), in real time
    python examples/train_demo.py --depth-noise --miss-rate --clutter-rate   # sensors with a real one's errors
    python examples/train_demo.py --cars 2 --strategy sweep --contact link   # the arm knows the link, not the point

Sensor errors (each off unless its flag is given; a flag alone takes the stated default):
``--depth-noise`` gives the depth camera a structured-light camera's errors
(Kinect v1: Gaussian noise of sigma(z) = 1.425e-3 z^2 m, after Khoshelham and
Elberink 2012, 2 % of the pixels invalid, 50 % at depth edges; see
:mod:`drake_belief.systems.depth_noise`); ``--miss-rate [P]`` makes the
detector miss a seen train with probability P (default 0.2); ``--clutter-rate
[R]`` adds R clutter reports per frame on average (default 0.1: a train at a
random pose over the table), which the object filter's gate should reject.

The pictures (``--out``) are the paper's Fig. 6(e)-(i): the grid seen from
above, its vertical axis collapsed; yellow: seen free (or swept by the arm);
black: seen occupied; blue: inferred from one car; green: inferred from two
cars; red: the robot; darker where more likely. The robot stands below each
picture, the camera and the board above it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

from drake_belief.errors import InvalidParameterError
from drake_belief.evaluation import quiet_library_logging
from drake_belief.systems.scenes.train_result import Stage, TrainScenarioResult
from drake_belief.systems.scenes.train_run import (
    BOARD_SPEED,
    CONTACT_MODES,
    DEFAULT_CLUTTER_RATE,
    DEFAULT_DEPTH_NOISE,
    DEFAULT_MISS_RATE,
    STRATEGIES,
    check_scenario_arguments,
    run_train_scenario,
)
from drake_belief.systems.visualizer import FREE_COLOR, OCCUPIED_COLOR, ROBOT_COLOR, type_color

FIGURE_DPI = 110


# -- bad input ---------------------------------------------------------------------------------------
def check_writable_file(path: Path | None, argument: str) -> None:
    """Fails now (before the simulation) when ``path`` could not be written.

    Raises:
        InvalidParameterError: the parent is not a writable directory, or the path is a directory.
    """
    if path is None:
        return
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InvalidParameterError(f"{argument} {str(path)!r} is a directory, not a file")
    if not parent.is_dir():
        raise InvalidParameterError(f"{argument} {str(path)!r}: the directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise InvalidParameterError(f"{argument} {str(path)!r} is not writable")


def prepare_out_dir(path: Path | None) -> None:
    """Creates ``--out`` (with its parents) and checks that files can be written there.

    Raises:
        InvalidParameterError: it cannot be created or written to.
    """
    if path is None:
        return
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InvalidParameterError(f"--out {str(path)!r} cannot be created: {error.strerror}") from None
    if not os.access(path, os.W_OK):
        raise InvalidParameterError(f"--out {str(path)!r} is not writable")


# -- pictures -------------------------------------------------------------------------------------------------
FREE_RGB = np.array([1.0, 0.85, 0.1])
OCCUPIED_RGB = np.array([0.05, 0.05, 0.05])
ROBOT_RGB = np.array([0.85, 0.1, 0.1])
TYPE_RGB = (np.array([0.1, 0.3, 0.95]), np.array([0.1, 0.7, 0.2]))


def top_down_rgb(posterior_message, *, min_probability: float = 0.02, surface_layers: int = 1) -> np.ndarray:
    """(nx, ny, 3) picture of the grid from above (Fig. 6(e)-(i)): the vertical axis collapsed.

    Per column: red if a cell is inside the robot, else black if one is seen
    occupied (the grid's p_j >= 0.5) above the table's ``surface_layers``, else the colour of the likelier type
    covering it (blue one car, green two cars) shaded by P(a cell of the column
    is that type's), darker where more likely, else yellow if one is seen free
    or swept, else white (unknown).
    """
    observed = np.asarray(posterior_message.observed, dtype=bool)
    p = np.asarray(posterior_message.grid_probabilities)
    swept = np.asarray(posterior_message.swept, dtype=bool) if posterior_message.swept is not None else False
    free = ((observed & (p < 0.5)) | swept).any(axis=2)
    # The first layer holds the table's own surface (see drake_belief.systems.scenes.train.train_spec): not drawn black.
    occupied = (observed & (p >= 0.5) & ~swept)[:, :, surface_layers:].any(axis=2)
    robot = np.asarray(posterior_message.robot_cells, dtype=bool).any(axis=2)
    type_cells = np.asarray(posterior_message.object_type_cells[0], dtype=np.float64).max(axis=3)  # (T, nx, ny)
    image = np.ones(free.shape + (3,))
    image[free] = FREE_COLOR
    best = np.argmax(type_cells, axis=0)
    value = np.take_along_axis(type_cells, best[None], axis=0)[0]
    inferred = value >= min_probability
    for t in range(type_cells.shape[0]):
        rgb = np.array(type_color(t))
        mask = inferred & (best == t)
        shade = 0.25 + 0.75 * value[mask]
        image[mask] = (1.0 - shade[:, None]) * 1.0 + shade[:, None] * rgb * (1.15 - 0.5 * value[mask][:, None])
    image[occupied] = OCCUPIED_COLOR
    image[robot] = ROBOT_COLOR
    return np.clip(image, 0.0, 1.0)


def write_pictures(out: Path, stages: Sequence[Stage], times, p_one, marks: dict[str, float], title: str) -> list[Path]:
    """The Fig. 6-style pictures of each stage, all stages side by side, and the P(one car) plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    grid = stages[0].occupancy_posterior.grid
    lower, upper = grid.origin, grid.upper
    extent = (lower[1], upper[1], lower[0], upper[0])  # y across, x up: the robot below
    figure, axes = plt.subplots(1, len(stages), figsize=(3.3 * len(stages), 2.2), squeeze=False)
    for k, (stage, axis) in enumerate(zip(stages, axes[0])):
        picture = top_down_rgb(stage.occupancy_posterior)
        axis.imshow(picture, origin="lower", extent=extent, interpolation="nearest")
        letter = chr(ord("a") + k)
        axis.set_title(
            f"({letter}) {stage.name}, t = {stage.time:.1f} s\nP(one car) = {stage.p_one_car:.2f}", fontsize=8
        )
        axis.set_xlabel("y (m)", fontsize=7)
        axis.set_ylabel("x (m)", fontsize=7)
        axis.tick_params(labelsize=6)
        single, single_axis = plt.subplots(figsize=(4.4, 2.3))
        single_axis.imshow(picture, origin="lower", extent=extent, interpolation="nearest")
        single_axis.set_title(f"{stage.name}, t = {stage.time:.1f} s: P(one car) = {stage.p_one_car:.2f}", fontsize=8)
        single_axis.set_xlabel("y (m)", fontsize=7)
        single_axis.set_ylabel("x (m)", fontsize=7)
        single_axis.tick_params(labelsize=6)
        single.tight_layout()
        path = out / f"train_stage_{k}_{stage.name.replace(' ', '_')}.png"
        single.savefig(path, dpi=FIGURE_DPI)
        plt.close(single)
        written.append(path)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    path = out / "train_stages.png"
    figure.savefig(path, dpi=FIGURE_DPI)
    plt.close(figure)
    written.append(path)

    figure, axis = plt.subplots(figsize=(5.0, 2.6))
    axis.plot(times, p_one, color="tab:blue", lw=1.5)
    axis.axhline(0.5, color="0.6", lw=0.8, ls=":")
    moments: dict[float, list[str]] = {}
    for name, moment in marks.items():
        moments.setdefault(round(float(moment), 3), []).append(name)
    for k, (moment, names) in enumerate(sorted(moments.items())):
        axis.axvline(moment, color="0.3", lw=0.8, ls="--")
        axis.text(moment, 1.02 + 0.06 * (k % 2), " / ".join(names), fontsize=7, ha="center", va="bottom")
    axis.set_ylim(-0.02, 1.2)
    axis.set_xlabel("simulated time (s)", fontsize=8)
    axis.set_ylabel("P(one car)", fontsize=8)
    axis.set_title(title, fontsize=8, pad=14)
    axis.tick_params(labelsize=7)
    figure.tight_layout()
    path = out / "train_p_one_car.png"
    figure.savefig(path, dpi=FIGURE_DPI)
    plt.close(figure)
    written.append(path)
    return written


# -- the run -----------------------------------------------------------------------------------------------
def run(
    *,
    cars: int = 1,
    strategy: str = "auto",
    seed: int = 0,
    board_speed: float = BOARD_SPEED,
    robot_evidence: bool = True,
    meshcat: bool = False,
    html_out: str | Path | None = None,
    out: str | Path | None = None,
    report_out: str | Path | None = None,
    camera_size: tuple[int, int] = (160, 120),
    num_samples: int = 64,
    verbose: bool = True,
    library_logging: bool = False,
    depth_noise: bool = False,
    miss_rate: float = 0.0,
    clutter_rate: float = 0.0,
    contact: str = "point",
) -> TrainScenarioResult:
    """Runs the scenario (the library's ``run_train_scenario``), then writes the replay, the pictures and the report.

    Args:
        meshcat: draw live in a Meshcat (localhost), in real time.
        html_out: write a standalone Meshcat replay there.
        out: write the pictures into this directory (created).
        report_out: write the JSON report there.
        library_logging: let the libraries' logging through as it comes (pydrake's INFO lines, drake-belief's
            warnings); by default it is quiet, and the warnings are counted per kind in the report's
            ``warnings`` and one line at the end.
        depth_noise: give the depth camera a structured-light camera's errors (``DEFAULT_DEPTH_NOISE``).
        The others: as :func:`~drake_belief.systems.scenes.train_run.run_train_scenario`.

    Raises:
        InvalidParameterError: a bad output path (checked before anything is simulated), or a bad argument.
    """
    check_scenario_arguments(
        cars=cars,
        strategy=strategy,
        seed=seed,
        board_speed=board_speed,
        camera_size=camera_size,
        num_samples=num_samples,
        miss_rate=miss_rate,
        clutter_rate=clutter_rate,
        contact=contact,
    )
    out = None if out is None else Path(out)
    html_out = None if html_out is None else Path(html_out)
    report_out = None if report_out is None else Path(report_out)
    prepare_out_dir(out)
    check_writable_file(html_out, "--html")
    check_writable_file(report_out, "--report")
    say = print if verbose else (lambda *args, **kwargs: None)
    with quiet_library_logging(library_logging) as warnings:
        viewer = Meshcat(MeshcatParams(host="localhost")) if meshcat or html_out is not None else None
        result = run_train_scenario(
            cars=cars,
            strategy=strategy,
            seed=seed,
            board_speed=board_speed,
            robot_evidence=robot_evidence,
            camera_size=camera_size,
            num_samples=num_samples,
            meshcat=viewer,
            record=html_out is not None,
            verbose=verbose,
            depth_noise=DEFAULT_DEPTH_NOISE if depth_noise else None,
            miss_rate=miss_rate,
            clutter_rate=clutter_rate,
            contact=contact,
        )
    if warnings:
        say(
            "library warnings: "
            + "; ".join(f"{count} x {kind}" for kind, count in sorted(warnings.items(), key=lambda kv: -kv[1]))
            + " (--verbose shows them)"
        )
    if html_out is not None:
        html_out.write_text(viewer.StaticHtml())
        result.written.append(str(html_out))
        say(
            f"wrote {html_out} ({html_out.stat().st_size / 1e6:.1f} MB: {result.replay_frames} belief frames "
            f"in {result.replay_meshes} meshes)"
        )
    if out is not None:
        action = result.chosen_action or strategy
        title = (
            f"{cars} car{'s' if cars == 2 else ''}, strategy {strategy}"
            + (f" (chose {action})" if strategy == "auto" else "")
            + f", seed {seed}"
        )
        for path in write_pictures(out, result.snapshots, result.times, result.p_one_car, result.marks, title):
            result.written.append(str(path))
            say(f"wrote {path}")
    if report_out is not None:
        report_out.write_text(json.dumps({**result.report(), "warnings": dict(warnings)}, indent=1))
        result.written.append(str(report_out))
        say(f"wrote {report_out}")
    return result


def main(argv: Sequence[str] | None = None) -> TrainScenarioResult:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cars", type=int, choices=(1, 2), default=1, help="the true train's cars (default: 1)")
    parser.add_argument("--strategy", choices=STRATEGIES, default="auto", help="how to settle it (default: auto)")
    parser.add_argument("--seed", type=int, default=0, help="0: the default scene; N: a random train pose")
    parser.add_argument("--board-speed", type=float, default=BOARD_SPEED, help="m/s (default: %(default)s)")
    parser.add_argument("--meshcat", action="store_true", help="draw in Meshcat (localhost) in real time")
    parser.add_argument("--html", type=Path, default=None, metavar="FILE", help="save a standalone HTML replay")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="write the pictures there")
    parser.add_argument("--report", type=Path, default=None, metavar="FILE", help="write a JSON report there")
    parser.add_argument("--no-robot-evidence", action="store_true", help="ablation: ignore the arm's cells")
    parser.add_argument(
        "--camera-size",
        type=int,
        nargs=2,
        default=(160, 120),
        metavar=("W", "H"),
        help="camera pixels (default: 160 120)",
    )
    parser.add_argument(
        "--depth-noise",
        action="store_true",
        help="a structured-light camera's depth errors: sigma(z) = 1.425e-3 z^2 m (Kinect v1), 2%% invalid "
        "pixels, 50%% at depth edges",
    )
    parser.add_argument(
        "--miss-rate",
        type=float,
        nargs="?",
        const=DEFAULT_MISS_RATE,
        default=0.0,
        metavar="P",
        help=f"the detector misses a seen train with probability P (flag alone: {DEFAULT_MISS_RATE}; default 0)",
    )
    parser.add_argument(
        "--clutter-rate",
        type=float,
        nargs="?",
        const=DEFAULT_CLUTTER_RATE,
        default=0.0,
        metavar="R",
        help=f"clutter reports per frame, a train at a random pose (flag alone: {DEFAULT_CLUTTER_RATE}; default 0)",
    )
    parser.add_argument(
        "--contact",
        choices=CONTACT_MODES,
        default="point",
        help="how the arm senses a contact: point (where; occupied cells there) or link (which link only, as a "
        "joint-torque observer: a contact set of the link's cells) (default: point)",
    )
    parser.add_argument(
        "--verbose",
        action="store_true",
        help="show the libraries' logging (pydrake's INFO lines, drake-belief's warnings) as it comes; by "
        "default they are quiet and the warnings are counted per kind at the end (and in --report)",
    )
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"argument --seed: must be >= 0, got {args.seed}")
    try:
        result = run(
            cars=args.cars,
            strategy=args.strategy,
            seed=args.seed,
            board_speed=args.board_speed,
            robot_evidence=not args.no_robot_evidence,
            meshcat=args.meshcat,
            html_out=args.html,
            out=args.out,
            report_out=args.report,
            camera_size=tuple(args.camera_size),
            library_logging=args.verbose,
            depth_noise=args.depth_noise,
            miss_rate=args.miss_rate,
            clutter_rate=args.clutter_rate,
            contact=args.contact,
        )
    except InvalidParameterError as error:
        parser.error(str(error))
    if args.meshcat and sys.stdin.isatty():
        input("Press Enter to exit (the Meshcat closes with this process).")
    return result


if __name__ == "__main__":
    main()
