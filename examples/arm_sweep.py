"""Toy train and arm sweep: not seeing the second car, and not touching it either.

A toy train stands on a table in front of a Franka Panda. It is either one car
(the engine) or two (the engine and a second car coupled behind it): the
object filter holds both types, 50/50. A camera looks along the train, so it
sees the engine's front and the free space around it, but the place where the
second car would stand lies in the engine's shadow: the camera cannot tell
the types apart (docs/design.md, "Robot evidence"; Sec. VI-C of Wong,
Kaelbling and Lozano-Perez, ICRA 2014).

Then the arm sweeps its hand through that shadow, beside the engine, and
touches nothing. The sweep is planned on the fused belief after the look
(``plan_disambiguating_sweep``): the cells where the two types disagree, hand
passes through them, the risky ones and those that would touch the engine
rejected, the one with the most expected information about the type per
second chosen. The cells wholly inside the hand during the sweep held no
object; fusion, asked after the sweep, rules out every two-car pose whose
second car covers one of them, and concludes the one-car type.

The arm is kinematic (a joint trajectory through waypoints found by inverse
kinematics; nothing integrates its dynamics). The example prints the plan and
the fused type probabilities before the sweep and at the end.

Example:
    python examples/arm_sweep.py                      # headless, prints the probabilities
    python examples/arm_sweep.py --meshcat            # watch it in a browser (localhost)
    python examples/arm_sweep.py --html sweep.html    # save a standalone HTML replay
    python examples/arm_sweep.py --snapshot-html end.html                 # the scene at the end, still
    python examples/arm_sweep.py --duration 1 --snapshot-html before.html  # ... just before the sweep

``--snapshot-html`` records nothing: it draws the state at ``--duration`` and
writes the Meshcat's current scene as a standalone HTML page with no animation
(about 3 MB, against the replay's 20 MB).
Every view (live or saved) opens with the grid framed from above at three
quarters, the seen free space a translucent yellow layer (the visualiser's
defaults; see the README's colour legend).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from drake_belief.errors import InvalidParameterError
from drake_belief.systems import SweepPlan, align_knots
from drake_belief.systems.scenes.arm_sweep import (
    LOOK_UNTIL,
    TRAIN,
    VIEW_EYE,
    VIEW_TARGET,
    BuildArmSweepScenario,
    look_and_plan_arm_sweep,
)


@dataclass
class ArmSweepResult:
    """What :func:`run` measured.

    Attributes:
        type_names: the train's type names.
        before: fused type probabilities just before the arm moves (at
            ``before_time``), or at the end when the run is shorter.
        after: fused type probabilities at the end (``duration``).
        before_time: when ``before`` was taken.
        swept_cells: cells the robot swept without contact by the end.
        html_out: the written replay, or None.
        snapshot_html_out: the written snapshot, or None.
        plan: the planned sweep with every candidate's figures (None for a run within the look).
    """

    type_names: tuple[str, ...]
    before: np.ndarray
    after: np.ndarray
    before_time: float
    swept_cells: int
    html_out: Path | None
    snapshot_html_out: Path | None = None
    plan: SweepPlan | None = None


def run(
    *,
    duration: float | None = None,
    meshcat: bool = False,
    html_out: str | Path | None = None,
    snapshot_html_out: str | Path | None = None,
    resolution: float = 0.02,
    camera_size: tuple[int, int] = (160, 120),
    period: float = 0.1,
    num_samples: int = 64,
    seed: int = 0,
    verbose: bool = True,
) -> ArmSweepResult:
    """Simulate the train, the camera and the planned sweep; return the type probabilities before and after.

    The look is simulated first (to ``LOOK_UNTIL``) to plan the sweep on its
    fused belief; then the whole run, with the planned trajectory, is
    simulated (the same up to ``LOOK_UNTIL``: the simulation is deterministic).

    Args:
        duration: simulated seconds (default: to the end of the planned sweep;
            a value up to ``LOOK_UNTIL`` makes a smoke test that plans nothing).
        meshcat: draw in a Meshcat on localhost, in real time, for a person to watch.
        html_out: write a standalone HTML replay there (records the run; needs no browser).
        snapshot_html_out: write a standalone HTML page of the scene at ``duration`` there
            (no recording; not together with ``html_out``).
        resolution: the grid's cell edge in metres (cells wholly inside the hand
            are needed, so the sweep rules the second car out at 2 cm and finer).
        camera_size: the depth camera's width and height in pixels.
        period: the update period of the detector and the filters.
        num_samples: pose samples per type in fusion.
        seed: the detector's and fusion's seed.
        verbose: print the probabilities, the plan (and the Meshcat URL).

    Returns:
        An :class:`ArmSweepResult`.
    """
    if duration is not None and not duration > 0:
        raise InvalidParameterError(f"duration must be positive, got {duration!r}")
    if html_out is not None and snapshot_html_out is not None:
        raise InvalidParameterError("give html_out or snapshot_html_out, not both (a replay's page holds every frame)")
    saving = html_out is not None or snapshot_html_out is not None
    options = dict(resolution=resolution, camera_size=camera_size, period=period, num_samples=num_samples, seed=seed)
    plan = None
    trajectory = None
    if duration is None or duration > LOOK_UNTIL:
        _, plan = look_and_plan_arm_sweep(**options)
        # Knots on the filter's updates: the occupancy filter records the cells the plan predicts.
        trajectory = None if plan.trajectory is None else align_knots(plan.trajectory, period)
        best = plan.best
        if trajectory is None or best is None:
            if verbose:
                print(f"no sweep worth taking: {plan.reason}; the arm stays home")
        elif verbose:
            print(
                f"planned sweep: pass {best.direction} the train (yaw {best.yaw:.2f} rad), "
                f"{best.offset:+.3f} m off its centre line, hand height {best.height:.3f} m, "
                f"{best.length:.3f} m long: {best.gain:.3f} bits in {best.duration:.2f} s, clears "
                f"{best.cleared:.0%} of the question, risk {best.risk:.3g} ({len(plan.candidates)} candidates, "
                f"{sum(c.evaluated for c in plan.candidates)} evaluated, "
                f"{sum(c.evaluated and c.rejected is None for c in plan.candidates)} kept)"
            )
    if duration is None:
        duration = trajectory.end_time()
    viewer = None
    if meshcat or saving:
        viewer = Meshcat(MeshcatParams(host="localhost"))
        viewer.SetCameraPose(np.array(VIEW_EYE), np.array(VIEW_TARGET))
    scenario = BuildArmSweepScenario(trajectory, viewer=viewer, saving=saving, **options)
    diagram, stack, illustration = scenario.diagram, scenario.stack, scenario.illustration
    simulator = Simulator(diagram)
    if meshcat and not saving:
        simulator.set_target_realtime_rate(1.0)
    if html_out is not None:
        illustration.StartRecording()
        stack.visualizer.StartRecording()
    if verbose and viewer is not None:
        print(f"Meshcat: {viewer.web_url()}")

    fusion = stack.fusion
    names = tuple(t.name for t in TRAIN.types)

    def type_probabilities() -> np.ndarray:
        fusion_context = fusion.GetMyContextFromRoot(simulator.get_context())
        posterior = fusion.get_object_posterior_output_port().Eval(fusion_context)
        return np.array(posterior.type_probabilities[0], dtype=float)

    before_time = min(LOOK_UNTIL, float(duration))
    simulator.AdvanceTo(before_time)
    before = type_probabilities()
    if verbose:
        print(f"before the sweep (t = {before_time:.2f} s): " + _format(names, before))
    simulator.AdvanceTo(float(duration))
    after = type_probabilities()
    occupancy = stack.occupancy_filter.get_occupancy_output_port().Eval(
        stack.occupancy_filter.GetMyContextFromRoot(simulator.get_context())
    )
    swept_cells = int(np.count_nonzero(occupancy.occupancy.swept))
    if verbose:
        print(
            f"after the sweep  (t = {float(duration):.2f} s): "
            + _format(names, after)
            + f"  ({swept_cells} cells swept without contact)"
        )

    written = snapshot = None
    if snapshot_html_out is not None:
        diagram.ForcedPublish(simulator.get_context())  # draw the state at ``duration`` exactly
        snapshot = Path(snapshot_html_out)
        snapshot.write_text(viewer.StaticHtml())
        if verbose:
            print(f"wrote {snapshot}")
    if html_out is not None:
        illustration.StopRecording()
        illustration.PublishRecording()
        stack.visualizer.StopRecording()
        stack.visualizer.PublishRecording()
        written = Path(html_out)
        written.write_text(viewer.StaticHtml())
        if verbose:
            print(f"wrote {written}")
    return ArmSweepResult(names, before, after, before_time, swept_cells, written, snapshot, plan)


def _format(names: Sequence[str], probabilities: np.ndarray) -> str:
    return ", ".join(f"P({name}) = {p:.3f}" for name, p in zip(names, probabilities))


def main(argv: Sequence[str] | None = None) -> ArmSweepResult:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated seconds (default: to the end of the planned sweep)"
    )
    parser.add_argument("--meshcat", action="store_true", help="draw in Meshcat (localhost) in real time")
    parser.add_argument("--html", type=Path, default=None, metavar="FILE", help="save a standalone HTML replay")
    parser.add_argument(
        "--snapshot-html",
        type=Path,
        default=None,
        metavar="FILE",
        help="save the scene at the end (--duration) as a standalone HTML page, no replay",
    )
    parser.add_argument("--resolution", type=float, default=0.02, help="grid cell edge in metres (default: 0.02)")
    parser.add_argument("--seed", type=int, default=0, help="detector and fusion seed (default: 0)")
    parser.add_argument(
        "--camera-size", type=int, nargs=2, default=(160, 120), metavar=("W", "H"), help="camera pixels"
    )
    parser.add_argument("--num-samples", type=int, default=64, help="pose samples per type in fusion (default: 64)")
    args = parser.parse_args(argv)
    try:
        result = run(
            duration=args.duration,
            meshcat=args.meshcat,
            html_out=args.html,
            snapshot_html_out=args.snapshot_html,
            resolution=args.resolution,
            seed=args.seed,
            camera_size=tuple(args.camera_size),
            num_samples=args.num_samples,
        )
    except InvalidParameterError as error:
        parser.error(str(error))
    if args.meshcat and sys.stdin.isatty():
        input("Press Enter to exit (the Meshcat closes with this process).")
    return result


if __name__ == "__main__":
    main()
