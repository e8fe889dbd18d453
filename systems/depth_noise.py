"""DepthNoise: a structured-light depth camera's errors, between an RgbdSensor and the occupancy filter.

Drake's RgbdSensor renders exact depth. A real depth camera's depth is noisy,
and some pixels have no value at all. :class:`DepthNoise` takes an
ImageDepth32F and gives one with the errors of a structured-light camera
(Kinect v1, RealSense D4xx), as :class:`DepthNoiseOptions` describes them:

- **range-dependent Gaussian noise** along the optical axis, of standard
  deviation sigma(z) = a + b z^2. The quadratic growth is the triangulation
  error of a structured-light (or stereo) camera: z = f B / d, so a disparity
  error sigma_d gives sigma_z = z^2 sigma_d / (f B). The default
  b = 1.425e-3 / m is Khoshelham and Elberink's Kinect v1 figure
  (K. Khoshelham, S. O. Elberink, "Accuracy and Resolution of Kinect Depth
  Data for Indoor Mapping Applications", Sensors 12(2), 2012: the calibrated
  normalised disparity coefficient m / (f b) = 2.85e-3 / m times a disparity
  error of 0.5 pixel; 1.4 mm at 1 m, 3.6 cm at 5 m, as they measured). Nguyen,
  Izadi and Lovell ("Modeling Kinect Sensor Noise for Improved 3D
  Reconstruction and Tracking", 3DIMPVT 2012) fit 1.2 mm + 1.9e-3 (z - 0.4)^2
  m; ``a`` is the floor such a fit has (0 by default). A RealSense D415 at its
  datasheet's "< 2 % at 2 m" is about b = 5e-3 / m.
- **invalid pixels**: each pixel has no value with probability ``dropout``
  (a structured-light camera leaves pixels it cannot match, on dark, shiny or
  steep surfaces); at depth edges, where the projector's pattern is shadowed,
  with probability ``edge_dropout`` instead. Defaults 2 % and 50 %: chosen, not
  measured, as the order of the invalid pixels Kinect v1 images of indoor
  scenes show (some per cent, most along object boundaries).
- **flying pixels** (optional, ``flying_pixel`` probability; 0 by default, as
  they are a time-of-flight camera's artefact more than a structured-light
  one's): an edge pixel takes a depth between its own and its farthest
  neighbour's, uniformly.

An invalid pixel is NaN: the occupancy filter skips NaN pixels (no evidence).
Drake's other two special values keep their meaning and are passed through:
+inf (no return within range: the filter may carve free space along the ray,
which a dropped pixel must not do) and 0 (closer than the minimum depth:
skipped and counted as too close). A NaN in the input stays NaN. An edge
pixel is one whose depth differs from one of its four neighbours' (finite,
positive ones) by more than ``edge_threshold``.

The noise is seeded by (seed, the context's time in nanoseconds): the same
image at the same time gives the same noisy image, so a simulation repeats
exactly and the output caches normally.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort
from pydrake.systems.sensors import ImageDepth32F

from drake_belief._validation import is_real
from drake_belief.errors import InvalidParameterError
from drake_belief.systems._checks import check_integer, read_input

KHOSHELHAM_KINECT_QUADRATIC = 1.425e-3  # 1/m: sigma_z = 1.425e-3 z^2 (Kinect v1, Khoshelham and Elberink 2012)


def _field(name: str, value: object, kind: str) -> float:
    """A DepthNoiseOptions field as a float: a finite real (not a bool), "non-negative", "positive" or a probability."""
    where = f"DepthNoiseOptions.{name}"
    if not (is_real(value) and math.isfinite(value)):
        raise InvalidParameterError(f"{where} must be a finite number, got {value!r}")
    value = float(value)
    if kind == "probability" and not 0.0 <= value <= 1.0:
        raise InvalidParameterError(f"{where} must be a probability in [0, 1], got {value!r}")
    if kind == "non-negative" and value < 0.0:
        raise InvalidParameterError(f"{where} must be non-negative, got {value!r}")
    if kind == "positive" and value <= 0.0:
        raise InvalidParameterError(f"{where} must be positive, got {value!r}")
    return value


@dataclass(frozen=True)
class DepthNoiseOptions:
    """A structured-light depth camera's errors (see :mod:`drake_belief.systems.depth_noise`).

    Attributes:
        sigma_base: a of sigma(z) = a + b z^2, metres (default 0).
        sigma_quadratic: b of sigma(z) = a + b z^2, 1/metre (default 1.425e-3, Kinect v1).
        dropout: probability that a pixel away from edges has no value (NaN; default 0.02).
        edge_dropout: probability that an edge pixel has no value (default 0.5).
        flying_pixel: probability that a valid edge pixel flies to a depth between
            its own and its farthest neighbour's (default 0).
        edge_threshold: a depth jump to a neighbour beyond this (metres) makes
            a pixel an edge pixel (default 0.05).

    Raises:
        InvalidParameterError: a field that is not a finite number of its kind
            (the message names the field and the value).
    """

    sigma_base: float = 0.0
    sigma_quadratic: float = KHOSHELHAM_KINECT_QUADRATIC
    dropout: float = 0.02
    edge_dropout: float = 0.5
    flying_pixel: float = 0.0
    edge_threshold: float = 0.05

    def __post_init__(self):
        kinds = {
            "sigma_base": "non-negative",
            "sigma_quadratic": "non-negative",
            "dropout": "probability",
            "edge_dropout": "probability",
            "flying_pixel": "probability",
            "edge_threshold": "positive",
        }
        for name, kind in kinds.items():
            object.__setattr__(self, name, _field(name, getattr(self, name), kind))

    def sigma(self, z: np.ndarray | float) -> np.ndarray:
        """The noise's standard deviation at depth ``z`` (metres): a + b z^2."""
        z = np.asarray(z, dtype=np.float64)
        return self.sigma_base + self.sigma_quadratic * z * z


def depth_edges(depth: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Edge pixels of a (H, W) depth image and, per pixel, its farthest-jump neighbour's depth.

    A pixel is an edge when it is valid (finite, positive) and one of its four
    neighbours is valid with a depth that differs by more than ``threshold``.

    Returns:
        ``(edge, other)``: a bool (H, W) mask and a float64 (H, W) array, the
        depth of the neighbour with the largest jump (the pixel's own depth where
        it is no edge).
    """
    z = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(z) & (z > 0)
    padded = np.pad(np.where(valid, z, np.nan), 1, constant_values=np.nan)  # invalid neighbours: NaN
    height, width = z.shape
    best_jump = np.zeros(z.shape)
    other = np.where(valid, z, 0.0)
    with np.errstate(invalid="ignore"):
        for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            neighbour = padded[1 + dy : 1 + dy + height, 1 + dx : 1 + dx + width]
            jump = np.abs(neighbour - padded[1:-1, 1:-1])  # NaN where either is invalid
            larger = jump > best_jump  # False for NaN
            best_jump[larger] = jump[larger]
            other[larger] = neighbour[larger]
    return best_jump > threshold, other


def apply_depth_noise(depth: np.ndarray, options: DepthNoiseOptions, rng: np.random.Generator) -> np.ndarray:
    """A noisy float32 copy of a (H, W) depth image (metres along the optical axis).

    Flying pixels (from the clean image's edges), then Gaussian noise of
    ``options.sigma(z)`` on every finite positive pixel, then dropout to NaN of
    every pixel that is not NaN already (``edge_dropout`` at edges, ``dropout``
    elsewhere). A pixel whose noisy depth is not positive becomes NaN. +inf and
    0 pixels keep their value unless dropped; NaN pixels stay NaN.
    """
    z = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(z) & (z > 0)
    edge, other = depth_edges(z, options.edge_threshold)
    shape = z.shape
    # Draw every random array whatever the options, so each one's stream does not depend on the others.
    fly_draw = rng.random(shape)
    fly_fraction = rng.random(shape)
    gaussian = rng.standard_normal(shape)
    drop_draw = rng.random(shape)
    noisy = z.copy()
    flying = edge & (fly_draw < options.flying_pixel)
    noisy[flying] = z[flying] + fly_fraction[flying] * (other[flying] - z[flying])
    noisy[valid] += options.sigma(z[valid]) * gaussian[valid]
    dropped = np.where(edge, drop_draw < options.edge_dropout, drop_draw < options.dropout)
    noisy[(valid & ~(noisy > 0)) | (dropped & ~np.isnan(z))] = np.nan
    return noisy.astype(np.float32)


class DepthNoise(LeafSystem):
    """A depth camera's noise and invalid pixels, applied to a rendered depth image.

    .. pydrake_system::

        name: DepthNoise
        input_ports:
        - depth_image
        output_ports:
        - depth_image

    Both ports are ImageDepth32F (metres, Drake's conventions: +inf no return,
    0 too close; NaN: no value). The output is
    :func:`apply_depth_noise` of the input with a generator seeded by
    (``seed``, the context's time in nanoseconds), so it depends on the input
    and the time only. An unconnected input gives an empty image.

    Args:
        options: the :class:`DepthNoiseOptions` (None: the Kinect v1 defaults).
        seed: the noise seed (a non-negative integer).

    Raises:
        InvalidParameterError: ``options`` that are not a DepthNoiseOptions, a bad seed.
    """

    def __init__(self, options: DepthNoiseOptions | None = None, *, seed: int = 0):
        super().__init__()
        if options is None:
            options = DepthNoiseOptions()
        if not isinstance(options, DepthNoiseOptions):
            raise InvalidParameterError(f"DepthNoise options must be a DepthNoiseOptions, got {options!r}")
        self._options = options
        self._seed = check_integer(seed, "DepthNoise seed", 0)
        self._input = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        self._output = self.DeclareAbstractOutputPort(
            "depth_image",
            lambda: AbstractValue.Make(ImageDepth32F()),
            # pydrake's stubs type calc as (object, object) -> None, which no typed callback matches.
            self._Calc,  # pyright: ignore[reportArgumentType]
            prerequisites_of_calc={self.input_port_ticket(self._input.get_index()), self.time_ticket()},
        )

    @property
    def options(self) -> DepthNoiseOptions:
        return self._options

    @property
    def seed(self) -> int:
        return self._seed

    def get_depth_image_input_port(self) -> InputPort:
        return self._input

    def get_depth_image_output_port(self) -> OutputPort:
        return self._output

    def _Calc(self, context: Context, output: AbstractValue) -> None:
        image = read_input("DepthNoise", self._input, context, ImageDepth32F, "an ImageDepth32F")
        if image is None:
            output.set_value(ImageDepth32F())
            return
        image = cast(ImageDepth32F, image)
        depth = np.asarray(image.data, dtype=np.float32).reshape(image.height(), image.width())
        nanoseconds = int(round(float(context.get_time()) * 1e9))
        rng = np.random.default_rng([self._seed, max(nanoseconds, 0)])
        noisy = ImageDepth32F(image.width(), image.height())
        pixels = cast(np.ndarray, noisy.mutable_data)  # pydrake's stubs type it as object
        pixels[:, :, 0] = apply_depth_noise(depth, self._options, rng)
        output.set_value(noisy)


__all__ = [
    "KHOSHELHAM_KINECT_QUADRATIC",
    "DepthNoise",
    "DepthNoiseOptions",
    "apply_depth_noise",
    "depth_edges",
]
