"""Checks of the ports of your own detector and camera that ``AddBeliefStack`` takes, before it adds anything.

``AddBeliefStack(..., detections=...)`` and ``(..., depth_image=..., X_WC=..., camera_info=...)`` wire these
ports into systems the call adds (whose inputs are free); a port of a system not in the builder, a
vector-valued port, a value of another type or a missing companion argument raises a named error here, so
Drake's own connection checks (some of which end the process) are never reached. A depth image in
millimetres (ImageDepth16U) is converted to metres by :class:`DepthImageTo32F`.
"""

from __future__ import annotations

from typing import cast

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, DiagramBuilder, InputPort, LeafSystem, OutputPort, PortDataType, System
from pydrake.systems.sensors import CameraInfo, ConvertDepth16UTo32F, ImageDepth16U, ImageDepth32F

from drake_belief.errors import InvalidParameterError, InvalidTypeError

__all__ = ["DepthImageTo32F", "check_output_port", "check_own_sensors", "in_builder"]


def in_builder(builder: DiagramBuilder, system: object) -> bool:
    """``system`` is one of ``builder``'s systems (the same object)."""
    return any(candidate is system for candidate in builder.GetSystems())


def check_output_port(builder: DiagramBuilder, port: object, name: str, expected: tuple[type, ...], what: str) -> None:
    """``port`` is an abstract-valued output port of a system in ``builder`` whose value is one of ``expected``.

    Raises:
        InvalidTypeError: not an OutputPort, a vector-valued port, or a value of another type (named).
        InvalidParameterError: its system is not in ``builder``.
    """
    if not isinstance(port, OutputPort):
        raise InvalidTypeError(f"{name} must be an OutputPort ({what}), got {type(port).__name__} {port!r}")
    system = cast(System, port.get_system())
    if not in_builder(builder, system):
        raise InvalidParameterError(
            f"{name}: port {port.get_name()!r} of system {system.get_name()!r} is not of a system in builder "
            "(add the system to the builder first)"
        )
    if port.get_data_type() != PortDataType.kAbstractValued:
        raise InvalidTypeError(
            f"{name} must be an abstract-valued port ({what}); port {port.get_name()!r} of "
            f"{system.get_name()!r} is vector-valued (size {port.size()})"
        )
    value = port.Allocate().get_value()
    if not isinstance(value, expected):
        kind = next(
            (
                label
                for label, image in (("ImageDepth16U", ImageDepth16U), ("ImageDepth32F", ImageDepth32F))
                if isinstance(value, image)
            ),
            type(value).__name__,
        )
        raise InvalidTypeError(
            f"{name} must carry {what}; port {port.get_name()!r} of {system.get_name()!r} carries {kind}"
        )


def check_own_sensors(
    builder: DiagramBuilder,
    *,
    detections: object,
    detectable_objects: object,
    depth_image: object,
    X_WC: object,
    camera_info: object,
    X_PC: object,
    camera_parent_frame: object,
) -> bool:
    """The user's detector and camera ports (``AddBeliefStack``'s Raises), before anything is added.

    Returns:
        Whether ``depth_image`` carries an ImageDepth16U (millimetres), to be converted (:class:`DepthImageTo32F`).
    """
    if detections is not None and detectable_objects is not None:
        raise InvalidParameterError(
            "give detections (your detector's port) or detectable_objects (the simulated detector's objects), not both"
        )
    if detections is None and detectable_objects is None:
        raise InvalidParameterError(
            "give detectable_objects (the simulated detector reports them) or detections (your detector's "
            "output port, a list of Detection)"
        )
    if detections is not None:
        check_output_port(builder, detections, "detections", (list, tuple), "a list of drake_belief Detection")
    if (depth_image is None) != (X_WC is None):
        given, missing = ("depth_image", "X_WC") if X_WC is None else ("X_WC", "depth_image")
        raise InvalidParameterError(
            f"{given} was given without {missing}: your camera needs both ports (the depth image and its pose)"
        )
    if depth_image is None:
        if X_PC is None:
            raise InvalidParameterError("X_PC (the stack's camera pose) is needed unless you give depth_image and X_WC")
        return False
    depth_types = (ImageDepth32F, ImageDepth16U)
    check_output_port(builder, depth_image, "depth_image", depth_types, "an ImageDepth32F (metres) or ImageDepth16U")
    check_output_port(builder, X_WC, "X_WC", (RigidTransform,), "a RigidTransform (the optical frame in world)")
    if camera_info is None:
        raise InvalidParameterError("depth_image needs camera_info: your camera's intrinsics (a CameraInfo)")
    if X_PC is not None or camera_parent_frame is not None:
        raise InvalidParameterError(
            "X_PC and camera_parent_frame place the stack's own camera; with your depth_image and X_WC leave them None"
        )
    if detectable_objects is not None:
        raise InvalidParameterError(
            "the simulated detector (detectable_objects) reads the stack's own camera's label image: with your "
            "depth_image and X_WC give your detector's detections too"
        )
    image = depth_image.Allocate().get_value()  # pyright: ignore[reportAttributeAccessIssue]
    size = (image.width(), image.height())
    expected = (camera_info.width(), camera_info.height()) if isinstance(camera_info, CameraInfo) else size
    if size != (0, 0) and size != expected:
        raise InvalidParameterError(
            f"depth_image is {size[0]}x{size[1]} pixels, but camera_info says {expected[0]}x{expected[1]}"
        )
    return isinstance(image, ImageDepth16U)


class DepthImageTo32F(LeafSystem):
    """A depth image in millimetres (ImageDepth16U) as metres (ImageDepth32F), by Drake's ``ConvertDepth16UTo32F``.

    0 (too close) stays 0 and 65535 (too far) becomes +inf: the occupancy
    filter's convention. ``AddBeliefStack`` puts one between a camera of yours
    with an ImageDepth16U port and the filter.

    .. pydrake_system::

        name: DepthImageTo32F
        input_ports:
        - depth_image_16u
        output_ports:
        - depth_image

    Args:
        width, height: the image size (the camera's intrinsics').
    """

    def __init__(self, width: int, height: int):
        super().__init__()
        self._input = self.DeclareAbstractInputPort("depth_image_16u", AbstractValue.Make(ImageDepth16U(width, height)))
        self._output = self.DeclareAbstractOutputPort(
            "depth_image",
            lambda: AbstractValue.Make(ImageDepth32F(width, height)),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._Convert,  # pyright: ignore[reportArgumentType]
        )

    def get_depth_image_input_port(self) -> InputPort:
        return self._input

    def get_depth_image_output_port(self) -> OutputPort:
        return self._output

    def _Convert(self, context: Context, output: AbstractValue) -> None:
        # pydrake's stubs name the image types apart from their aliases, so no cast matches them.
        ConvertDepth16UTo32F(self._input.Eval(context), output.get_mutable_value())  # pyright: ignore[reportArgumentType]
