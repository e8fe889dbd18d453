"""Simulation stand-ins for a perception pipeline and a collision sensor.

- :class:`SimulatedObjectDetector` reports a noisy pose of an object's visible
  part when a camera actually sees it: the object counts as seen when at least
  ``min_pixels`` pixels of the RgbdSensor's label image carry one of its labels.
  Only then is the plant's body pose read, to make the noisy measurement. Like
  a real detector it may miss a seen object (``detection_probability``), report
  one under another object's name (``wrong_object_probability``) and report
  clutter: objects at random poses where there is none (``clutter_rate``).
- :class:`ContactSensor` reports where the robot's collision geometry touches
  other geometry (``mode="point"``: the points) or only which robot bodies do
  (``mode="link"``: what a joint-torque observer knows).

These two are the only systems of the belief stack that read ground truth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex, RigidBody
from pydrake.systems.framework import AbstractStateIndex, Context, InputPort, LeafSystem, OutputPort, State
from pydrake.systems.sensors import ImageLabel16I

from drake_belief.errors import InvalidParameterError, InvalidSensorDataError, MissingPortError
from drake_belief.objects import Detection, observed_components, observed_mask
from drake_belief.poses import matrix_to_pose, wrap_angle
from drake_belief.systems._checks import check_integer, check_period, check_unit_interval, pose_matrix, read_input
from drake_belief.systems.messages import ContactBodiesMessage
from drake_belief.systems.robot_geometry import robot_geometry_ids


@dataclass(frozen=True)
class DetectableObject:
    """An object the simulated detector can report.

    Every field is checked at construction; ``X_BO`` is stored as a 4x4 array,
    ``labels`` and ``type_likelihoods`` as tuples.

    Attributes:
        name: the object's name (the ObjectSpec name the detections refer to).
        body: the body of its visible part: a RigidBody of the plant or its
            BodyIndex (an int is taken as a BodyIndex). A body's name is not
            accepted: look it up with ``plant.GetBodyByName(name)``.
        X_BO: pose of the object frame O (the frame the filter tracks) in that
            body: a RigidTransform or a 4x4 homogeneous transform.
        labels: render labels that count as the object in the label image; by
            default the body's index, which is the label MultibodyPlant gives
            the visual geometry of a body.
        type_likelihoods: P(detection | type) reported for each of the object's
            types (a detector that cannot tell the types apart reports ones).

    Raises:
        InvalidParameterError: a bad ``name``, ``body``, ``labels`` or
            ``type_likelihoods`` (the message names the field and the value).
        InvalidGeometryError: ``X_BO`` is not a finite rigid 4x4 transform.
    """

    name: str
    body: object
    X_BO: np.ndarray = field(default_factory=lambda: np.eye(4))
    labels: tuple[int, ...] | None = None
    type_likelihoods: tuple[float, ...] = (1.0,)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise InvalidParameterError(f"DetectableObject name must be a non-empty string, got {self.name!r}")
        where = f"DetectableObject {self.name!r}"
        body = self.body
        is_index = isinstance(body, BodyIndex) or (isinstance(body, (int, np.integer)) and not isinstance(body, bool))
        if is_index:
            if int(cast("BodyIndex | int", body)) < 0:
                raise InvalidParameterError(f"{where}: body must be a RigidBody or a BodyIndex, got {body!r}")
        elif not isinstance(body, RigidBody):
            hint = f" (for a body named {body!r} give plant.GetBodyByName({body!r}))" if isinstance(body, str) else ""
            raise InvalidParameterError(
                f"{where}: body must be a RigidBody or a BodyIndex, got {type(body).__name__} {body!r}{hint}"
            )
        X_BO = pose_matrix(self.X_BO, f"{where}: X_BO")
        X_BO.flags.writeable = False  # the dataclass is frozen: so is its pose
        object.__setattr__(self, "X_BO", X_BO)
        if self.labels is not None:
            labels = tuple(self.labels) if isinstance(self.labels, (list, tuple, np.ndarray)) else None
            label_limit = np.iinfo(np.int16).max  # ImageLabel16I
            if not labels or not all(
                isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 0 <= v <= label_limit for v in labels
            ):
                raise InvalidParameterError(
                    f"{where}: labels must be a non-empty sequence of render labels (integers in "
                    f"[0, {label_limit}]), got {self.labels!r}"
                )
            object.__setattr__(self, "labels", tuple(int(v) for v in labels))
        try:
            likelihoods = np.asarray(self.type_likelihoods, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"{where}: type_likelihoods {self.type_likelihoods!r} are not numbers"
            ) from None
        if (
            likelihoods.size == 0
            or not np.all(np.isfinite(likelihoods))
            or np.any(likelihoods < 0)
            or likelihoods.sum() <= 0
        ):
            raise InvalidParameterError(
                f"{where}: bad type_likelihoods {self.type_likelihoods!r} (finite, non-negative, not all zero)"
            )
        object.__setattr__(self, "type_likelihoods", tuple(float(v) for v in likelihoods))


@dataclass
class DetectorState:
    """The detector's state: the step count, the detections of the last step, and its errors so far.

    Attributes:
        step: updates made.
        detections: the last update's detections.
        num_missed: seen objects not reported, over every update.
        num_wrong_object: seen objects reported under another object's name.
        num_clutter: reports of an object at a random pose (nothing there).
    """

    step: int
    detections: list
    num_missed: int = 0
    num_wrong_object: int = 0
    num_clutter: int = 0


def count_labels(label_image: np.ndarray, labels: Sequence[int]) -> int:
    """Pixels of a label image that carry one of ``labels``."""
    return int(np.count_nonzero(np.isin(label_image, np.asarray(labels, dtype=label_image.dtype))))


def noisy_pose(X_WO: np.ndarray, standard_deviations: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(x, y, z, yaw) of X_WO plus Gaussian noise, the yaw wrapped into [-pi, pi)."""
    pose = matrix_to_pose(X_WO) + rng.normal(0.0, 1.0, 4) * standard_deviations
    pose[3] = wrap_angle(pose[3])
    return pose


class SimulatedObjectDetector(LeafSystem):
    """Noisy detections of the objects a camera sees (simulation only).

    .. pydrake_system::

        name: SimulatedObjectDetector
        input_ports:
        - label_image (optional)
        - body_poses
        output_ports:
        - detections

    ``label_image`` is an RgbdSensor's ImageLabel16I; ``body_poses`` the
    plant's ``body_poses`` output (ground truth, read only for objects that are
    seen). Every ``period`` seconds the detector decides which objects are seen
    (at least ``min_pixels`` pixels with one of their labels) and stores one
    :class:`~drake_belief.objects.Detection` per seen object in its
    state: the object frame's (x, y, z, yaw) plus Gaussian noise of standard
    deviations ``noise``, with covariance diag(noise**2) and the measurement
    time. With ``observed`` a subset of ("x", "y", "z", "yaw") (for example
    ``("x", "y", "z")``: a centroid detector, which has no yaw) the detections
    carry that ``observed``, NaN in the pose components not observed and the
    covariance of the observed ones only (m x m); the noise is drawn for all
    four either way, so the observed components are those of a full detector
    with the same seed. The noise comes from a generator seeded by (seed,
    step number), so a simulation is reproducible and the output (the state)
    caches normally.
    ``detections`` is that list (empty before the first update). With
    ``label_image`` unconnected nothing is seen (no detections); ``body_poses``
    must be connected once something is seen.

    Detector errors (off by default; their draws come from a second generator
    seeded by (seed, step number, 1), so turning them on leaves the pose noise of
    the detections it reports as it was):

    - each seen object is reported with probability ``detection_probability``
      (missed otherwise);
    - a reported object carries another object's name (chosen uniformly among
      the others, with that object's type likelihoods) with probability
      ``wrong_object_probability`` (never with one object);
    - every update adds Poisson(``clutter_rate``) clutter reports: an object
      chosen uniformly, at (x, y, z) uniform in ``clutter_region`` and yaw
      uniform in [-pi, pi), with the same covariance as a true report.

    With clutter, the update's reports are put in a random (seeded) order: a
    detector's list says nothing of which report is true.
    ``detector_state(context)`` counts the misses, wrong names and clutter.

    Args:
        plant: the MultibodyPlant whose bodies the objects are.
        objects: the objects to detect.
        period: detection period in seconds.
        seed: the noise seed.
        noise: standard deviations of (x, y, z) in metres and yaw in radians.
        min_pixels: pixels an object needs in the label image to count as seen.
        detection_probability: probability that a seen object is reported (1: never missed).
        wrong_object_probability: probability that a report carries another object's name.
        clutter_rate: mean clutter reports per update (Poisson; 0: none).
        clutter_region: (lower, upper) world corners (metres) of the box clutter is
            drawn in; needed when ``clutter_rate`` > 0 (e.g. the grid's bounds,
            the space the camera looks at).
        observed: the pose components the detections report (names from
            ("x", "y", "z", "yaw") or a bool mask of length 4; default all four).

    Raises:
        InvalidParameterError: an object body the plant does not have, repeated names, bad parameters
            (a probability outside [0, 1], a negative or non-finite clutter rate, a
            clutter rate without a clutter region, a region that is not two finite
            corners with lower < upper, an ``observed`` that is not a non-empty
            set of pose components).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        objects: Sequence[DetectableObject],
        period: float,
        *,
        seed: int = 0,
        noise: Sequence[float] = (0.005, 0.005, 0.005, 0.05),
        min_pixels: int = 20,
        detection_probability: float = 1.0,
        wrong_object_probability: float = 0.0,
        clutter_rate: float = 0.0,
        clutter_region: tuple[Sequence[float] | np.ndarray, Sequence[float] | np.ndarray] | None = None,
        observed: Sequence[str] | Sequence[bool] = ("x", "y", "z", "yaw"),
    ):
        super().__init__()
        try:
            self._observed = observed_components(observed, "SimulatedObjectDetector observed")
        except InvalidSensorDataError as error:  # a constructor argument, not sensor data
            raise InvalidParameterError(str(error)) from None
        self._observed_mask = observed_mask(self._observed)
        self._period = check_period("SimulatedObjectDetector", period)
        self._detection_probability = check_unit_interval(detection_probability, "detection_probability")
        self._wrong_object_probability = check_unit_interval(wrong_object_probability, "wrong_object_probability")
        self._clutter_rate = check_clutter_rate(clutter_rate)
        self._clutter_region = None if clutter_region is None else check_clutter_region(clutter_region)
        if self._clutter_rate > 0 and self._clutter_region is None:
            raise InvalidParameterError(
                f"clutter_rate {clutter_rate!r} needs a clutter_region (lower, upper) to draw the clutter in"
            )
        standard_deviations = np.asarray(noise, dtype=np.float64).reshape(-1)
        if (
            standard_deviations.shape != (4,)
            or not np.all(np.isfinite(standard_deviations))
            or np.any(standard_deviations <= 0)
        ):
            raise InvalidParameterError(f"noise must be 4 positive standard deviations, got {noise!r}")
        self._min_pixels = check_integer(min_pixels, "min_pixels", 1)
        self._seed = check_integer(seed, "seed", 0)
        self._noise = standard_deviations
        mask = self._observed_mask
        self._covariance = np.diag(standard_deviations**2)[np.ix_(mask, mask)]  # of the observed components
        self._objects = []  # (name, body index, X_BO, labels, likelihoods): constants, not state
        names = set()
        for k, obj in enumerate(objects):
            if not isinstance(obj, DetectableObject):
                raise InvalidParameterError(f"objects[{k}] must be a DetectableObject, got {type(obj).__name__}")
            if obj.name in names:
                raise InvalidParameterError(f"object name {obj.name!r} appears twice")
            names.add(obj.name)
            # DetectableObject checked its fields; what is left is whether the body is the plant's.
            body_index = int(obj.body.index() if isinstance(obj.body, RigidBody) else cast("BodyIndex | int", obj.body))
            if not 0 <= body_index < plant.num_bodies():
                raise InvalidParameterError(
                    f"object {obj.name!r}: body {obj.body!r} is not a body of the plant ({plant.num_bodies()} bodies)"
                )
            X_BO = np.array(obj.X_BO, dtype=np.float64)
            labels = obj.labels if obj.labels is not None else (body_index,)
            likelihoods = np.array(obj.type_likelihoods, dtype=np.float64)
            self._objects.append((obj.name, int(body_index), X_BO, labels, likelihoods))

        self._label_port = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        self._body_poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        # An int, as pydrake's stubs of get_abstract_state take it (the ticket below takes an AbstractStateIndex).
        self._state_index = int(self.DeclareAbstractState(AbstractValue.Make(DetectorState(0, []))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._Update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._Update)
        self._detections_port = self.DeclareAbstractOutputPort(
            "detections",
            lambda: AbstractValue.Make([]),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._CalcDetections,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={self.abstract_state_ticket(AbstractStateIndex(self._state_index))},
        )

    def get_label_image_input_port(self) -> InputPort:
        return self._label_port

    def get_body_poses_input_port(self) -> InputPort:
        return self._body_poses_port

    def get_detections_output_port(self) -> OutputPort:
        return self._detections_port

    @property
    def detection_probability(self) -> float:
        return self._detection_probability

    @property
    def wrong_object_probability(self) -> float:
        return self._wrong_object_probability

    @property
    def clutter_rate(self) -> float:
        return self._clutter_rate

    @property
    def observed(self) -> tuple[str, ...]:
        """The pose components the detections report, in pose order."""
        return self._observed

    def detector_state(self, context: Context) -> DetectorState:
        """The state in a context (do not modify it): the last detections and the error counts."""
        return cast(DetectorState, context.get_abstract_state(self._state_index).get_value())

    def _report(self, k: int, pose: np.ndarray, time: float) -> Detection:
        _, _, _, _, likelihoods = self._objects[k]
        return Detection(
            object_name=self._objects[k][0],
            pose=np.where(self._observed_mask, pose, np.nan),
            covariance=self._covariance.copy(),
            type_likelihoods=likelihoods.copy(),
            time=time,
            observed=self._observed,
        )

    def _Update(self, context: Context, state: State) -> None:
        previous = self.detector_state(context)
        step = previous.step
        time = float(context.get_time())
        errors = np.random.default_rng([self._seed, step, 1])  # misses, names, clutter: apart from the pose noise
        detections = []
        missed = wrong = 0
        image = read_input("SimulatedObjectDetector", self._label_port, context, ImageLabel16I, "an ImageLabel16I")
        if image is not None:
            labels = np.asarray(image.data).reshape(image.height(), image.width())
            seen = [k for k, obj in enumerate(self._objects) if count_labels(labels, obj[3]) >= self._min_pixels]
            if seen:
                if not self._body_poses_port.HasValue(context):
                    # A diagram wired wrong, not a bad value: a RuntimeError, as Drake raises for unconnected ports.
                    raise MissingPortError("SimulatedObjectDetector input 'body_poses' is not connected")
                body_poses = cast("Sequence[RigidTransform]", self._body_poses_port.Eval(context))
                rng = np.random.default_rng([self._seed, step])
                for k in seen:
                    _, body_index, X_BO, _, _ = self._objects[k]
                    X_WO = body_poses[body_index].GetAsMatrix4() @ X_BO
                    pose = noisy_pose(X_WO, self._noise, rng)  # drawn for every seen object, reported or not
                    if errors.random() >= self._detection_probability:
                        missed += 1
                        continue
                    name_draw, other = errors.random(), int(errors.integers(0, max(len(self._objects) - 1, 1)))
                    if len(self._objects) > 1 and name_draw < self._wrong_object_probability:
                        wrong += 1
                        k = other if other < k else other + 1  # uniform among the other objects
                    detections.append(self._report(k, pose, time))
        clutter = 0
        if self._clutter_rate > 0:
            assert self._clutter_region is not None  # checked in the constructor
            lower, upper = self._clutter_region
            clutter = int(errors.poisson(self._clutter_rate))
            for _ in range(clutter):
                k = int(errors.integers(0, len(self._objects)))
                xyz = errors.uniform(lower, upper)
                yaw = wrap_angle(float(errors.uniform(-np.pi, np.pi)))
                detections.append(self._report(k, np.array([*xyz, yaw]), time))
            if clutter:
                detections = [detections[j] for j in errors.permutation(len(detections))]
        state.get_mutable_abstract_state(self._state_index).set_value(
            DetectorState(
                step + 1,
                detections,
                previous.num_missed + missed,
                previous.num_wrong_object + wrong,
                previous.num_clutter + clutter,
            )
        )

    def _CalcDetections(self, context: Context, output: AbstractValue) -> None:
        state = cast(DetectorState, context.get_abstract_state(self._state_index).get_value())
        output.set_value(list(state.detections))


def check_clutter_rate(rate: object) -> float:
    """``rate`` as a float: clutter reports per update, a non-negative finite number (not a bool).

    Raises:
        InvalidParameterError: names the value.
    """
    if isinstance(rate, (bool, np.bool_)) or not isinstance(rate, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(f"clutter_rate must be a non-negative number of reports per update, got {rate!r}")
    if not (math.isfinite(rate) and rate >= 0):
        raise InvalidParameterError(f"clutter_rate must be a non-negative number of reports per update, got {rate!r}")
    return float(rate)


def check_clutter_region(region: object) -> tuple[np.ndarray, np.ndarray]:
    """``region`` as (lower, upper) float64 3-vectors: two finite world corners with lower < upper.

    Raises:
        InvalidParameterError: names the value.
    """
    try:
        lower, upper = (np.asarray(corner, dtype=np.float64).reshape(3) for corner in region)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f"clutter_region must be (lower, upper), two (x, y, z) corners in metres, got {region!r}"
        ) from None
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
        raise InvalidParameterError(f"clutter_region must have finite corners with lower < upper, got {region!r}")
    return lower, upper


def robot_contact_points(query_object: QueryObject, robot_ids: frozenset) -> np.ndarray:
    """(N, 3) midpoints of the penetrating pairs between a robot geometry and a non-robot one."""
    points = []
    for pair in query_object.ComputePointPairPenetration():
        if (pair.id_A in robot_ids) != (pair.id_B in robot_ids):
            # pydrake's stubs type the points as ndarray[float64, ...] (the dtype where the shape goes).
            points.append(0.5 * (pair.p_WCa + pair.p_WCb))  # pyright: ignore[reportOperatorIssue]
    return np.array(points, dtype=np.float64).reshape(-1, 3)


def robot_contact_bodies(query_object: QueryObject, body_of_geometry: dict) -> list[int]:
    """Sorted BodyIndex ints of the robot bodies in a penetrating pair with a non-robot geometry.

    ``body_of_geometry`` maps each robot collision GeometryId to its body's index.
    """
    bodies = set()
    for pair in query_object.ComputePointPairPenetration():
        a, b = body_of_geometry.get(pair.id_A), body_of_geometry.get(pair.id_B)
        if (a is None) != (b is None):
            bodies.add(a if a is not None else b)
    return sorted(cast("set[int]", bodies))


CONTACT_MODES = ("point", "link")


class ContactSensor(LeafSystem):
    """Where, or on which link, the robot touches something (simulation's collision sensor).

    .. pydrake_system::

        name: ContactSensor
        input_ports:
        - query_object (optional)
        output_ports:
        - contacts_W
        - contact_bodies

    Contacts are the penetrating pairs of a robot geometry and a non-robot
    geometry (``QueryObject.ComputePointPairPenetration``); pairs within the
    robot are ignored. An unconnected ``query_object`` gives no contacts.

    - ``contacts_W``: an (N, 3) numpy array. With ``mode="point"`` (the
      default) the midpoint of each pair's two witness points; with
      ``mode="link"`` always empty (0, 3): the sensor does not know where.
    - ``contact_bodies``: a :class:`~drake_belief.systems.messages.ContactBodiesMessage`,
      the robot bodies (BodyIndex and name, ascending) in contact, in both modes.
      In ``mode="link"`` it is the sensor's one report: what a joint-torque
      observer or a per-link external-force estimate knows (the link, not the
      point on it).

    Args:
        plant: the MultibodyPlant (registered with the SceneGraph).
        robot_model_instances: the model instances that make up the robot.
        mode: "point" or "link".

    Raises:
        InvalidParameterError: a robot model instance the plant does not have, a mode not in CONTACT_MODES.
    """

    def __init__(
        self, plant: MultibodyPlant, robot_model_instances: Sequence[ModelInstanceIndex], *, mode: str = "point"
    ):
        super().__init__()
        if not isinstance(mode, str) or mode not in CONTACT_MODES:
            raise InvalidParameterError(f"ContactSensor mode must be one of {CONTACT_MODES}, got {mode!r}")
        self._mode = mode
        instances = list(robot_model_instances)
        self._robot_ids = frozenset(robot_geometry_ids(plant, instances))
        self._body_of_geometry = {}
        self._body_names = {}
        for instance in instances:
            for body_index in plant.GetBodyIndices(instance):
                body = plant.get_body(body_index)
                self._body_names[int(body_index)] = body.name()
                for geometry_id in plant.GetCollisionGeometriesForBody(body):
                    self._body_of_geometry[geometry_id] = int(body_index)
        self._query_port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self._contacts_port = self.DeclareAbstractOutputPort(
            "contacts_W",
            lambda: AbstractValue.Make(np.zeros((0, 3))),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._CalcContacts,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={self.input_port_ticket(self._query_port.get_index())},
        )
        self._bodies_port = self.DeclareAbstractOutputPort(
            "contact_bodies",
            lambda: AbstractValue.Make(ContactBodiesMessage()),
            self._CalcContactBodies,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={self.input_port_ticket(self._query_port.get_index())},
        )

    @property
    def mode(self) -> str:
        return self._mode

    def get_query_object_input_port(self) -> InputPort:
        return self._query_port

    def get_contacts_output_port(self) -> OutputPort:
        return self._contacts_port

    def get_contact_bodies_output_port(self) -> OutputPort:
        return self._bodies_port

    def _CalcContacts(self, context: Context, output: AbstractValue) -> None:
        query_object = read_input("ContactSensor", self._query_port, context, QueryObject, "a QueryObject")
        if query_object is None or not self._robot_ids or self._mode == "link":
            output.set_value(np.zeros((0, 3)))
            return
        output.set_value(robot_contact_points(query_object, self._robot_ids))

    def _CalcContactBodies(self, context: Context, output: AbstractValue) -> None:
        query_object = read_input("ContactSensor", self._query_port, context, QueryObject, "a QueryObject")
        if query_object is None or not self._robot_ids:
            output.set_value(ContactBodiesMessage())
            return
        bodies = robot_contact_bodies(query_object, self._body_of_geometry)
        output.set_value(ContactBodiesMessage(tuple(bodies), tuple(self._body_names[b] for b in bodies)))


__all__ = [
    "CONTACT_MODES",
    "ContactSensor",
    "DetectableObject",
    "DetectorState",
    "SimulatedObjectDetector",
    "count_labels",
    "noisy_pose",
    "check_clutter_rate",
    "check_clutter_region",
    "robot_contact_bodies",
    "robot_contact_points",
]
