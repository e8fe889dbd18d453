"""DepthNoise: the noise's statistics against its model, dropout, edges, determinism, special pixels, bad options."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.sensors import ImageDepth32F

from drake_belief.errors import InvalidParameterError
from drake_belief.systems import DepthNoise, DepthNoiseOptions
from drake_belief.systems.depth_noise import KHOSHELHAM_KINECT_QUADRATIC, apply_depth_noise, depth_edges

QUIET = {"dropout": 0.0, "edge_dropout": 0.0}  # noise only


def image_of(depth: np.ndarray) -> ImageDepth32F:
    image = ImageDepth32F(depth.shape[1], depth.shape[0])
    image.mutable_data[:, :, 0] = depth
    return image


def noisy_output(system: DepthNoise, depth: np.ndarray, time: float) -> np.ndarray:
    context = system.CreateDefaultContext()
    context.SetTime(time)
    system.get_depth_image_input_port().FixValue(context, image_of(depth))
    image = system.get_depth_image_output_port().Eval(context)
    return np.array(image.data, dtype=np.float32).reshape(image.height(), image.width())


def test_defaults_are_kinect_v1s_quadratic_error():
    options = DepthNoiseOptions()
    assert options.sigma_quadratic == KHOSHELHAM_KINECT_QUADRATIC == 1.425e-3
    np.testing.assert_allclose(options.sigma([1.0, 5.0]), [1.425e-3, 0.035625])  # 1.4 mm at 1 m, 3.6 cm at 5 m
    assert DepthNoiseOptions(sigma_base=0.0012, sigma_quadratic=0.0019).sigma(2.0) == pytest.approx(0.0012 + 0.0076)


@pytest.mark.parametrize("z, options", [(0.8, {}), (2.5, {}), (1.5, {"sigma_base": 0.002, "sigma_quadratic": 0.004})])
def test_noise_is_unbiased_with_the_models_standard_deviation(z, options):
    model = DepthNoiseOptions(**{**QUIET, **options})
    depth = np.full((200, 250), z, dtype=np.float32)  # 50,000 pixels, no edges
    noisy = apply_depth_noise(depth, model, np.random.default_rng(7)).astype(np.float64)
    sigma = float(model.sigma(z))
    errors = noisy - z
    n = errors.size
    # The sample mean within 5 standard errors, the sample std within 2 % (its standard error is ~0.3 %).
    assert abs(errors.mean()) < 5 * sigma / np.sqrt(n)
    assert errors.std() == pytest.approx(sigma, rel=0.02)
    # Gaussian: about 68.3 % within one sigma.
    assert np.mean(np.abs(errors) < sigma) == pytest.approx(0.6827, abs=0.01)


def test_dropout_fraction_and_edge_dropout():
    depth = np.full((200, 300), 1.0, dtype=np.float32)
    noisy = apply_depth_noise(depth, DepthNoiseOptions(dropout=0.1), np.random.default_rng(1))
    assert np.isnan(noisy).mean() == pytest.approx(0.1, abs=0.006)  # 60,000 pixels: std 0.0012
    # A step of 1 m between two halves: the two columns beside it are edges; those drop out at edge_dropout.
    depth[:, 150:] = 2.0
    edge, other = depth_edges(depth, 0.05)
    assert edge.sum() == 2 * 200 and edge[:, 149].all() and edge[:, 150].all()
    assert np.all(other[:, 149] == 2.0) and np.all(other[:, 150] == 1.0)
    noisy = apply_depth_noise(depth, DepthNoiseOptions(dropout=0.0, edge_dropout=0.5), np.random.default_rng(2))
    assert np.isnan(noisy[edge]).mean() == pytest.approx(0.5, abs=0.08)
    assert not np.isnan(noisy[~edge]).any()


def test_flying_pixels_lie_between_the_two_sides_of_an_edge():
    depth = np.full((100, 100), 1.0, dtype=np.float32)
    depth[:, 50:] = 3.0
    options = DepthNoiseOptions(sigma_quadratic=0.0, dropout=0.0, edge_dropout=0.0, flying_pixel=1.0)
    noisy = apply_depth_noise(depth, options, np.random.default_rng(3))
    edge = np.zeros(depth.shape, dtype=bool)
    edge[:, 49:51] = True
    assert np.all((noisy[edge] >= 1.0) & (noisy[edge] <= 3.0)) and np.ptp(noisy[edge]) > 1.0
    np.testing.assert_array_equal(noisy[~edge], depth[~edge])  # no noise, no flying pixels off the edge


def test_special_pixels_keep_their_meaning():
    depth = np.full((40, 40), 1.0, dtype=np.float32)
    depth[0, :10] = np.nan  # no value
    depth[1, :10] = np.inf  # no return
    depth[2, :10] = 0.0  # too close
    noisy = apply_depth_noise(depth, DepthNoiseOptions(**QUIET), np.random.default_rng(4))
    assert np.isnan(noisy[0, :10]).all()
    assert np.isposinf(noisy[1, :10]).all()
    assert np.all(noisy[2, :10] == 0.0)
    assert np.all(np.isfinite(noisy[3:])) and not np.array_equal(noisy[3:], depth[3:])
    # Dropout turns any pixel into NaN (never +inf, which would carve free space), NaN stays NaN.
    dropped = apply_depth_noise(depth, DepthNoiseOptions(dropout=1.0, edge_dropout=1.0), np.random.default_rng(5))
    assert np.isnan(dropped).all()


def test_system_is_deterministic_per_seed_and_time():
    depth = np.full((30, 40), 1.2, dtype=np.float32)
    first = noisy_output(DepthNoise(seed=5), depth, 0.3)
    again = noisy_output(DepthNoise(seed=5), depth, 0.3)
    np.testing.assert_array_equal(first, again)  # same seed, same time: the same image
    assert not np.array_equal(np.nan_to_num(first), np.nan_to_num(noisy_output(DepthNoise(seed=5), depth, 0.4)))
    assert not np.array_equal(np.nan_to_num(first), np.nan_to_num(noisy_output(DepthNoise(seed=6), depth, 0.3)))
    # The system's image is apply_depth_noise's with the generator seeded by (seed, time in ns).
    expected = apply_depth_noise(depth, DepthNoiseOptions(), np.random.default_rng([5, 300_000_000]))
    np.testing.assert_array_equal(first, expected)
    assert first.dtype == np.float32 and first.shape == depth.shape


def test_system_ports_and_unconnected_input():
    dut = DepthNoise(DepthNoiseOptions(dropout=0.0))
    assert dut.get_depth_image_input_port().get_name() == "depth_image"
    assert dut.get_depth_image_output_port().get_name() == "depth_image"
    assert dut.options.dropout == 0.0 and dut.seed == 0
    image = dut.get_depth_image_output_port().Eval(dut.CreateDefaultContext())
    assert image.width() == 0 and image.height() == 0


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("sigma_base", -0.001, "DepthNoiseOptions.sigma_base must be non-negative, got -0.001"),
        ("sigma_quadratic", float("nan"), "DepthNoiseOptions.sigma_quadratic must be a finite number, got nan"),
        ("dropout", 1.5, r"DepthNoiseOptions.dropout must be a probability in \[0, 1\], got 1.5"),
        ("edge_dropout", True, "DepthNoiseOptions.edge_dropout must be a finite number, got True"),
        ("flying_pixel", "often", "DepthNoiseOptions.flying_pixel must be a finite number, got 'often'"),
        ("edge_threshold", 0.0, "DepthNoiseOptions.edge_threshold must be positive, got 0.0"),
    ],
)
def test_bad_options_are_named(field, value, match):
    with pytest.raises(InvalidParameterError, match=match):
        DepthNoiseOptions(**{field: value})


def test_bad_system_arguments_are_named():
    with pytest.raises(InvalidParameterError, match="DepthNoise options must be a DepthNoiseOptions"):
        DepthNoise({"dropout": 0.1})  # pyright: ignore[reportArgumentType]
    with pytest.raises(InvalidParameterError, match="DepthNoise seed must be a non-negative integer, got -1"):
        DepthNoise(seed=-1)
