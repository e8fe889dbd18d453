"""What one toy-train scenario run measured: :class:`TrainScenarioResult` (its JSON report) and :class:`Stage`.

A :class:`Stage` is one snapshot for the pictures (a moment's name, time, P(one car) and occupancy posterior).

:func:`~drake_belief.systems.scenes.train_run.run_train_scenario` fills them;
``examples/train_demo.py`` draws the stages and writes the report.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass
class Stage:
    """A picture's moment: name, time, P(one car) and the occupancy posterior then."""

    name: str
    time: float
    p_one_car: float
    occupancy_posterior: object


@dataclass
class TrainScenarioResult:
    """What a run of :func:`~drake_belief.systems.scenes.train_run.run_train_scenario` measured.

    :meth:`report` is its JSON report. ``realtime_factor`` is simulated
    seconds per wall-clock second of the simulation itself; the simulation waits while the robot plans (the sweep,
    ``auto``'s gains), and that time is ``planning_seconds``, apart
    (``wall_seconds`` holds both). ``snapshots`` (each stage with its
    occupancy posterior, for pictures), ``marks`` (the timeline's moments),
    ``action_time`` (simulated seconds from the first look's end to the end of
    the action and its withdrawal, what an evaluation counts as the action's
    time) and the replay's counts are not part of the report.
    """

    truth_cars: int
    strategy: str
    seed: int
    times: list[float]
    p_one_car: list[float]
    p_one_car_initial: float
    p_one_car_final: float
    contact: bool
    chosen_action: str | None
    realtime_factor: float
    consistent: bool
    robot_evidence: bool
    train_pose: tuple[float, float, float]
    stages: list[dict] = field(default_factory=list)
    choice: dict | None = None
    sweep: dict | None = None
    contact_time: float | None = None
    simulated_seconds: float = 0.0
    wall_seconds: float = 0.0
    planning_seconds: float = 0.0
    action_time: float | None = None
    snapshots: list[Stage] = field(default_factory=list)
    marks: dict[str, float] = field(default_factory=dict)
    replay_frames: int = 0
    replay_meshes: int = 0
    written: list[str] = field(default_factory=list)
    sensors: dict | None = None

    def report(self) -> dict:
        """The JSON report: every measured field but the snapshots, marks and replay counts."""
        return {
            "truth_cars": self.truth_cars,
            "strategy": self.strategy,
            "seed": self.seed,
            "times": self.times,
            "p_one_car": self.p_one_car,
            "p_one_car_initial": self.p_one_car_initial,
            "p_one_car_final": self.p_one_car_final,
            "contact": self.contact,
            "contact_time": self.contact_time,
            "chosen_action": self.chosen_action,
            "realtime_factor": self.realtime_factor,
            "simulated_seconds": self.simulated_seconds,
            "wall_seconds": self.wall_seconds,
            "planning_seconds": self.planning_seconds,
            "consistent": self.consistent,
            "robot_evidence": self.robot_evidence,
            "train_pose": list(self.train_pose),
            "stages": self.stages,
            "choice": self.choice,
            "sweep": self.sweep,
            "sensors": self.sensors,
        }


def sensor_report(detector_state, filter_state, depth_noise, miss_rate: float, clutter_rate: float) -> dict:
    """A report's ``sensors``: the errors asked for, and what the detector and the object filter's gate counted.

    ``detector_state`` is a :class:`~drake_belief.systems.sensors.DetectorState`, ``filter_state`` an
    :class:`~drake_belief.object_filter.ObjectFilterState`, ``depth_noise`` a
    :class:`~drake_belief.systems.DepthNoiseOptions` or None.
    """
    return {
        "depth_noise": None if depth_noise is None else asdict(depth_noise),
        "miss_rate": float(miss_rate),
        "clutter_rate": float(clutter_rate),
        "detector_missed": int(detector_state.num_missed),
        "detector_clutter": int(detector_state.num_clutter),
        "detections_integrated": int(np.sum(filter_state.num_detections)),
        "rejected_detections": int(np.sum(np.asarray(filter_state.num_rejected))),
    }


__all__ = [
    "Stage",
    "TrainScenarioResult",
    "sensor_report",
]
