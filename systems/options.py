"""The typed options of the systems and the sweep planner: frozen dataclasses, checked when they are made.

- :class:`OccupancyFilterOptions`: the :class:`~drake_belief.systems.OccupancyGridFilter`'s
  sensor model, robot margin, contact radius, range ... (``AddBeliefStack(...,
  occupancy_filter_options=...)``).
- :class:`VisualizerOptions`: what and how the
  :class:`~drake_belief.systems.MeshcatBeliefVisualizer` draws
  (``AddBeliefStack(..., visualizer_options=...)``).
- :class:`SweepOptions`: the tuning knobs of
  :func:`~drake_belief.systems.plan_disambiguating_sweep` (candidate passes,
  timing, thresholds).

Each field is checked in ``__post_init__``: a bad value raises an
:class:`~drake_belief.errors.InvalidParameterError` (a probability an
:class:`~drake_belief.errors.InvalidProbabilityError`; both ``ValueError``)
whose message names the class, the field and the value. Sequences are stored
as tuples of floats or ints, so an options object is immutable and can be
shared. Change a field with :func:`dataclasses.replace`, which checks again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from pydrake.math import RotationMatrix

from drake_belief._validation import is_real
from drake_belief.errors import InvalidParameterError, InvalidProbabilityError
from drake_belief.grid import SensorModel

# The visualiser's publish period when it is used on its own: Drake's default, exactly representable in binary.
DEFAULT_PUBLISH_PERIOD = 1.0 / 32
# The visualiser's Meshcat path when it is used on its own (AddBeliefStack uses the stack's name).
DEFAULT_PREFIX = "belief"
# How the visualiser can draw observed free cells (VisualizerOptions.free_style).
FREE_STYLES = ("translucent", "outline", "solid")


def _number(owner: str, name: str, value: object, sign: str | None = None) -> float:
    """``value`` as a float: a finite real number (not a bool); ``sign`` "positive" or "non-negative" when given."""
    if not (is_real(value) and math.isfinite(value)):
        raise InvalidParameterError(f"{owner}.{name} must be a finite number, got {value!r}")
    if (sign == "positive" and not value > 0) or (sign == "non-negative" and not value >= 0):
        raise InvalidParameterError(f"{owner}.{name} must be {sign} and finite, got {value!r}")
    return float(value)


def _integer(owner: str, name: str, value: object, minimum: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InvalidParameterError(f"{owner}.{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _boolean(owner: str, name: str, value: object) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidParameterError(f"{owner}.{name} must be a bool, got {value!r}")
    return bool(value)


def _probability(owner: str, name: str, value: object, *, open_interval: bool) -> float:
    """A real number in [0, 1] (or, with ``open_interval``, strictly between 0 and 1); NaN is not."""
    if not (is_real(value) and (0.0 < value < 1.0 if open_interval else 0.0 <= value <= 1.0)):
        interval = "(0, 1)" if open_interval else "[0, 1]"
        raise InvalidProbabilityError(f"{owner}.{name} must lie in {interval}, got {value!r}")
    return float(value)


def _numbers(owner: str, name: str, value: object, count: int | None = None) -> tuple[float, ...]:
    """A tuple of finite floats (``count`` of them when given, else at least one)."""
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError:
        items = None
    if items is None or not items or not all(is_real(v) and math.isfinite(v) for v in items):
        what = f"{count} finite numbers" if count else "a non-empty sequence of finite numbers"
        raise InvalidParameterError(f"{owner}.{name} must be {what}, got {value!r}")
    if count is not None and len(items) != count:
        raise InvalidParameterError(f"{owner}.{name} must be {count} finite numbers, got {value!r}")
    return tuple(float(v) for v in items)


def _set(options: object, name: str, value: object) -> None:
    object.__setattr__(options, name, value)  # a frozen dataclass stores its checked, normalised fields


@dataclass(frozen=True)
class OccupancyFilterOptions:
    """Options of :class:`~drake_belief.systems.OccupancyGridFilter` (and of ``AddBeliefStack``'s filter).

    Attributes:
        prior: psi of a new OccupancyGrid, in (0, 1); None: 0.5. Leave None
            when the filter is given an OccupancyGrid (it has its own).
        sensor_model: the inverse sensor model of a new OccupancyGrid; None:
            OctoMap's (:class:`~drake_belief.SensorModel`). Leave None with an OccupancyGrid.
        swept_occupancy: the occupancy fusion uses for swept cells of a new
            OccupancyGrid, in (0, 1); None: 0.001. Leave None with an OccupancyGrid.
        robot_margin: depth points within this distance of the robot's
            geometry are dropped (metres, >= 0); default 0.02.
        contact_radius: cells within this distance of a contact point get
            occupied evidence (metres, > 0); None: the grid's resolution.
        max_range: the depth sensor's range in metres (> 0; rays longer are
            cut); None: no cut for the filter on its own, the camera's
            ``depth_range`` maximum in ``AddBeliefStack``.
        no_return_is_free: depth pixels with no return carve free space up to
            ``max_range``; default True.
        point_cloud_origin_W: sensor origin (x, y, z) of ``point_cloud_W`` in
            the world when ``X_WC`` is not connected; None: none (then a point
            cloud needs ``X_WC``).
        motion_substeps: with a robot cell query, how many robot
            configurations the filter records per period (an integer >= 1):
            the motion between two records is taken as linear in joint space,
            so a motion that is not linear between updates is followed more
            closely with more; default 1 (the update instants only).
        link_contact_padding: a link contact's set (the ``contact_bodies``
            input) holds the cells whose centre lies within
            (sqrt(3)/2)·resolution + this padding of the body's collision
            geometry at the update (metres, >= 0): the robot model's error and
            the arm's travel between the touch and the update; None: half the
            grid's resolution.
        contact_free_threshold: cells whose fusion probability (swept cells at
            ``swept_occupancy``) is below this are known free and left out of
            a link contact's set, in [0, 1); default 0.01, below OctoMap's
            clamp (0.12), so only swept cells are left out, never cells the
            camera saw free (0: none are).
        static_margin: with ``static_geometry`` (the filter's and
            ``AddBeliefStack``'s), depth points within this distance of that
            known geometry are returns on it, not obstacle evidence (metres,
            >= 0; :mod:`~drake_belief.systems.static_geometry`); default 0.01.

    Raises:
        InvalidParameterError: a margin, radius or range that is not a finite
            number of the right sign, a non-bool ``no_return_is_free``, an
            origin that is not three finite numbers, a ``sensor_model`` that is
            not a SensorModel, a ``motion_substeps`` that is not a positive
            integer, a negative or non-finite ``link_contact_padding``.
        InvalidProbabilityError: a ``prior`` or ``swept_occupancy`` outside (0, 1), a
            ``contact_free_threshold`` outside [0, 1).
    """

    prior: float | None = None
    sensor_model: SensorModel | None = None
    swept_occupancy: float | None = None
    robot_margin: float = 0.02
    contact_radius: float | None = None
    max_range: float | None = None
    no_return_is_free: bool = True
    point_cloud_origin_W: tuple[float, float, float] | None = None  # noqa: N815 (monogram: in the world W)
    motion_substeps: int = 1
    link_contact_padding: float | None = None
    contact_free_threshold: float = 0.01
    static_margin: float = 0.01

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if self.link_contact_padding is not None:
            _set(
                self,
                "link_contact_padding",
                _number(owner, "link_contact_padding", self.link_contact_padding, "non-negative"),
            )
        threshold = _probability(owner, "contact_free_threshold", self.contact_free_threshold, open_interval=False)
        if threshold >= 1.0:
            raise InvalidProbabilityError(f"{owner}.contact_free_threshold must lie in [0, 1), got {threshold!r}")
        _set(self, "contact_free_threshold", threshold)
        substeps = self.motion_substeps
        if isinstance(substeps, (bool, np.bool_)) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise InvalidParameterError(f"{owner}.motion_substeps must be a positive integer, got {substeps!r}")
        _set(self, "motion_substeps", int(substeps))
        for name in ("prior", "swept_occupancy"):
            if getattr(self, name) is not None:
                _set(self, name, _probability(owner, name, getattr(self, name), open_interval=True))
        if self.sensor_model is not None and not isinstance(self.sensor_model, SensorModel):
            raise InvalidParameterError(
                f"{owner}.sensor_model must be a SensorModel or None, got {type(self.sensor_model).__name__}"
            )
        _set(self, "robot_margin", _number(owner, "robot_margin", self.robot_margin, "non-negative"))
        _set(self, "static_margin", _number(owner, "static_margin", self.static_margin, "non-negative"))
        for name in ("contact_radius", "max_range"):
            if getattr(self, name) is not None:
                _set(self, name, _number(owner, name, getattr(self, name), "positive"))
        _set(self, "no_return_is_free", _boolean(owner, "no_return_is_free", self.no_return_is_free))
        if self.point_cloud_origin_W is not None:
            _set(self, "point_cloud_origin_W", _numbers(owner, "point_cloud_origin_W", self.point_cloud_origin_W, 3))


@dataclass(frozen=True)
class VisualizerOptions:
    """Options of :class:`~drake_belief.systems.MeshcatBeliefVisualizer` (and of ``AddBeliefStack``'s visualiser).

    Attributes:
        publish_period: seconds between periodic publishes (> 0); None: 1/32
            for the visualiser on its own, the stack's ``period`` in ``AddBeliefStack``.
        prefix: the Meshcat path under which everything is drawn (a non-empty
            path); None: ``"belief"`` on its own, ``"/<stack name>"`` in ``AddBeliefStack``.
        object_threshold: P(m_j = object i) at or above which a cell is drawn
            as that object's, in [0, 1]; default 0.5.
        occupied_threshold: the grid's p_j at or above which an observed cell
            is drawn as occupied (below it: free), in [0, 1]; default 0.5.
        draw_free: draw observed free cells at all; default True (False: not
            drawn, whatever ``free_style``).
        free_style: how observed free cells are drawn, so that they do not hide
            what lies inside them: ``"translucent"`` (the default: the free
            region's surface in yellow at ``free_opacity``; the object, occupied
            and robot cells inside it are seen through it), ``"outline"``
            (yellow lines along the free region's edges: the borders of its
            flat faces) or ``"solid"`` (opaque yellow cells, as in a top-down
            picture; they hide what they enclose).
        free_opacity: the ``"translucent"`` surface's opacity, in (0, 1]; default 0.2.
        camera_direction: frame the grid: on the first publish with a grid
            (and in a replay) the Meshcat camera is placed outside the grid's
            bounding box along this direction from its centre, looking at the
            centre, far enough for the whole grid to fit in view
            (:func:`~drake_belief.systems.visualizer.framing_camera_pose`); three
            finite numbers, not all zero; default (1, -1, 1): from above at three
            quarters. None: leave Meshcat's camera alone (a camera set with
            ``meshcat.SetCameraPose`` stays).
        min_box_opacity, max_box_opacity: a hypothesis box's opacity at type
            probability 0 and 1, each in [0, 1], the first at most the second;
            defaults 0.08 and 0.6.
        label_height: height of a probability label's digits in metres (> 0); default 0.03.

    Raises:
        InvalidParameterError: the message names the field: a non-positive or
            non-finite ``publish_period`` or ``label_height``, an empty or
            non-string ``prefix``, a threshold or opacity outside [0, 1] (NaN
            included), ``min_box_opacity`` above ``max_box_opacity``, a
            non-bool ``draw_free``, an unknown ``free_style``, a ``free_opacity``
            outside (0, 1], a ``camera_direction`` that is not three finite
            numbers or is zero.
    """

    publish_period: float | None = None
    prefix: str | None = None
    object_threshold: float = 0.5
    occupied_threshold: float = 0.5
    draw_free: bool = True
    min_box_opacity: float = 0.08
    max_box_opacity: float = 0.6
    label_height: float = 0.03
    free_style: str = "translucent"
    free_opacity: float = 0.2
    camera_direction: tuple[float, float, float] | None = (1.0, -1.0, 1.0)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if self.publish_period is not None:
            _set(self, "publish_period", _number(owner, "publish_period", self.publish_period, "positive"))
        if self.prefix is not None and (not isinstance(self.prefix, str) or not self.prefix.strip("/")):
            raise InvalidParameterError(f"{owner}.prefix must be a non-empty Meshcat path or None, got {self.prefix!r}")
        for name in ("object_threshold", "occupied_threshold", "min_box_opacity", "max_box_opacity"):
            value = getattr(self, name)
            if not (is_real(value) and 0.0 <= value <= 1.0):
                raise InvalidParameterError(f"{owner}.{name} must be a number in [0, 1], got {value!r}")
            _set(self, name, float(value))
        if self.min_box_opacity > self.max_box_opacity:
            raise InvalidParameterError(
                f"{owner}.min_box_opacity {self.min_box_opacity!r} is above max_box_opacity {self.max_box_opacity!r}"
            )
        _set(self, "draw_free", _boolean(owner, "draw_free", self.draw_free))
        _set(self, "label_height", _number(owner, "label_height", self.label_height, "positive"))
        if not isinstance(self.free_style, str) or self.free_style not in FREE_STYLES:
            raise InvalidParameterError(f"{owner}.free_style must be one of {FREE_STYLES}, got {self.free_style!r}")
        if not (is_real(self.free_opacity) and 0.0 < self.free_opacity <= 1.0):
            raise InvalidParameterError(f"{owner}.free_opacity must be a number in (0, 1], got {self.free_opacity!r}")
        _set(self, "free_opacity", float(self.free_opacity))
        if self.camera_direction is not None:
            direction = _numbers(owner, "camera_direction", self.camera_direction, 3)
            if not any(direction):
                raise InvalidParameterError(f"{owner}.camera_direction must not be zero, got {self.camera_direction!r}")
            _set(self, "camera_direction", direction)


@dataclass(frozen=True)
class SweepOptions:
    """Tuning knobs of :func:`~drake_belief.systems.plan_disambiguating_sweep` (see it for the algorithm).

    Nothing here is a robot's or a scene's: the hand frame is the caller's,
    and the heights come from the hand's own collision geometry and from
    where the question's mass is.

    Attributes:
        R_PHand: the hand's orientation in the pass frame P (x along the pass,
            z up); each pass turns it about the vertical to its direction.
            None: pointing down (the hand frame's z along -z), its y axis
            across the pass (:func:`~drake_belief.systems.hand.hand_rotation`).
        directions: pass directions in the object's own frame, each
            ``"along"`` or ``"across"`` its axis (the principal axis of its
            expected occupancy); default both.
        height_quantiles: quantiles (each in [0, 1]) of the height
            distribution of the question's mass (the disagreement map) at
            which the lowest cells the hand holds wholly inside are put, one
            pass height each; default (0.5, 0.75, 0.9).
        hand_depth: (top, bottom): how far below the hand frame its geometry
            reaches, its highest and its lowest point (metres; top negative
            above the frame), to override what the collision geometry of the
            hand frame's body says (its extent along and across the pass still
            comes from that geometry). None (default): from the geometry.
        num_offsets: pass lines across each direction (>= 1); default 5.
        lateral_spread: how far the lines reach beyond the question's region
            on both sides across the pass (metres; negative: they stay inside
            it). None (default): the hand's half-width across the pass less
            half a cell (a hand is wide: the pass that reaches into the region
            may have its axis outside it).
        margin: how far a pass starts before and ends after the region
            (metres; negative: inside it). None (default): the hand's reach
            ahead of its frame along the pass, so that the hand enters the
            region from outside it.
        waypoint_spacing: largest distance of a pass's waypoints (metres, > 0);
            the pass's end is always one; default 0.05.
        max_evaluated: how many candidates (those whose hand box holds the
            most of the question's mass) get inverse kinematics and motion
            cells (>= 1); default 8.
        min_potential: a candidate whose hand box holds no more than this
            share of what the best candidate's holds is not evaluated (in
            [0, 1]; 0: every candidate whose box holds any); default 0.05.
        truncate: end a pass before the first segment whose touched cells
            (the whole robot's) meet a cell seen occupied (observed with p_j
            >= ``stuff_threshold``) or one the object covers under every value
            of the key, instead of rejecting it; default True.
        min_pass_length: shortest pass (after truncation) that is kept
            (metres, >= 0). None (default): one grid cell.
        min_pass_duration: the pass takes at least this long (seconds, > 0),
            slower than ``hand_speed`` if it is short, so that the occupancy
            filter's updates see it; default 1.0.
        min_cleared: the share of the question's mass a pass should clear (in
            [0, 1]): a pass clearing less is chosen only when none clears
            more; default 0.9.
        approach_height: the hand's height above the first and last waypoint
            (metres); default 0.3.
        hand_speed: hand speed along the pass (m/s, > 0); default 0.2.
        move_time: seconds of the moves from and back to the start (> 0); default 1.0.
        start_time: seconds the start configuration is held before moving (>= 0); default 0.
        risk_threshold: largest collision probability a pass may have with
            anything but the object, and with the object where its hypotheses
            agree, in [0, 1]; default 0.05.
        stuff_threshold: stuff counts only in cells observed with p_j at or
            above it, in [0, 1]; default 0.5.
        count_unobserved: also count unobserved cells as stuff; default False.
        refine: with a ``screen_query``, how many of the best screened passes
            are evaluated again with the fine query (>= 1); default 2.

    Raises:
        InvalidParameterError: the message names the field and the value.
        InvalidProbabilityError: a threshold or quantile outside [0, 1].
    """

    R_PHand: RotationMatrix | None = None  # noqa: N815 (monogram pose name)
    directions: Sequence[str] = ("along", "across")
    height_quantiles: Sequence[float] = (0.5, 0.75, 0.9)
    hand_depth: Sequence[float] | None = None
    num_offsets: int = 5
    lateral_spread: float | None = None
    margin: float | None = None
    waypoint_spacing: float = 0.05
    max_evaluated: int = 8
    min_potential: float = 0.05
    truncate: bool = True
    min_pass_length: float | None = None
    min_pass_duration: float = 1.0
    min_cleared: float = 0.9
    approach_height: float = 0.3
    hand_speed: float = 0.2
    move_time: float = 1.0
    start_time: float = 0.0
    risk_threshold: float = 0.05
    stuff_threshold: float = 0.5
    count_unobserved: bool = False
    refine: int = 2

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if self.R_PHand is not None and not isinstance(self.R_PHand, RotationMatrix):
            raise InvalidParameterError(
                f"{owner}.R_PHand must be a pydrake RotationMatrix or None, got {type(self.R_PHand).__name__}"
            )
        try:
            directions = tuple(self.directions)
        except TypeError:
            directions = ()
        if not directions or any(d not in ("along", "across") for d in directions):
            raise InvalidParameterError(
                f"{owner}.directions must be a non-empty sequence of 'along' and 'across', got {self.directions!r}"
            )
        _set(self, "directions", tuple(dict.fromkeys(directions)))
        quantiles = _numbers(owner, "height_quantiles", self.height_quantiles)
        for value in quantiles:
            _probability(owner, "height_quantiles", value, open_interval=False)
        _set(self, "height_quantiles", quantiles)
        if self.hand_depth is not None:
            depth = _numbers(owner, "hand_depth", self.hand_depth, 2)
            if not depth[0] < depth[1]:
                raise InvalidParameterError(
                    f"{owner}.hand_depth must be (top, bottom) with top < bottom, got {depth!r}"
                )
            _set(self, "hand_depth", depth)
        _set(self, "num_offsets", _integer(owner, "num_offsets", self.num_offsets, 1))
        _set(self, "max_evaluated", _integer(owner, "max_evaluated", self.max_evaluated, 1))
        for name, sign in (("lateral_spread", None), ("margin", None), ("min_pass_length", "non-negative")):
            if getattr(self, name) is not None:
                _set(self, name, _number(owner, name, getattr(self, name), sign))
        for name, sign in (
            ("waypoint_spacing", "positive"),
            ("min_pass_duration", "positive"),
            ("approach_height", None),
            ("hand_speed", "positive"),
            ("move_time", "positive"),
            ("start_time", "non-negative"),
        ):
            _set(self, name, _number(owner, name, getattr(self, name), sign))
        for name in ("risk_threshold", "stuff_threshold", "min_cleared", "min_potential"):
            _set(self, name, _probability(owner, name, getattr(self, name), open_interval=False))
        for name in ("count_unobserved", "truncate"):
            _set(self, name, _boolean(owner, name, getattr(self, name)))
        _set(self, "refine", _integer(owner, "refine", self.refine, 1))


OptionsT = TypeVar("OptionsT")


def check_options(value: object, expected: type[OptionsT], name: str) -> OptionsT:
    """``value`` if it is an ``expected`` options object, ``expected()`` for None.

    Raises:
        InvalidParameterError: anything else (a dict of keyword arguments
            included), naming ``name`` and the class to use.
    """
    if value is None:
        return expected()
    if isinstance(value, expected):
        return value
    hint = f" (make one: {expected.__name__}(**{{...}}))" if isinstance(value, dict) else ""
    raise InvalidParameterError(
        f"{name} must be a drake_belief.systems.{expected.__name__} or None, got {type(value).__name__}{hint}"
    )


__all__ = [
    "DEFAULT_PREFIX",
    "DEFAULT_PUBLISH_PERIOD",
    "FREE_STYLES",
    "OccupancyFilterOptions",
    "SweepOptions",
    "VisualizerOptions",
    "check_options",
]
