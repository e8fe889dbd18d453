"""The toy train with honest sensors: depth noise, detector misses and clutter, from the library and the script.

One quick run with every error on; the matrix of seeds (default and 1-5, both truths, board and sweep) is
marked ``slow``. FAST is the small camera and fast board of tests/test_train_demo.py.
"""

from __future__ import annotations

import pytest
from script_module import load_script as load_script_module

from drake_belief.errors import InvalidParameterError
from drake_belief.systems import DepthNoiseOptions
from drake_belief.systems.scenes import train_run

FAST = {"camera_size": (96, 72), "board_speed": 0.3, "verbose": False}
ERRORS_ON = {
    "depth_noise": train_run.DEFAULT_DEPTH_NOISE,
    "miss_rate": train_run.DEFAULT_MISS_RATE,
    "clutter_rate": train_run.DEFAULT_CLUTTER_RATE,
}


def load_script():
    return load_script_module("examples/train_demo.py", "train_demo_script")


def settled(result, cars: int) -> bool:
    return result.consistent and (result.p_one_car_final >= 0.95 if cars == 1 else result.p_one_car_final <= 0.05)


def test_stated_defaults():
    assert train_run.DEFAULT_DEPTH_NOISE == DepthNoiseOptions()
    assert DepthNoiseOptions().sigma_quadratic == 1.425e-3
    assert (train_run.DEFAULT_MISS_RATE, train_run.DEFAULT_CLUTTER_RATE) == (0.2, 0.1)


@pytest.mark.parametrize(
    "arguments, match",
    [
        ({"miss_rate": 1.5}, r"miss_rate must be a number in \[0, 1\], got 1.5"),
        ({"clutter_rate": -0.1}, "clutter_rate must be a non-negative number .* got -0.1"),
        ({"depth_noise": {"dropout": 0.1}}, "depth_noise must be a DepthNoiseOptions or None"),
    ],
)
def test_bad_sensor_arguments_raise_before_the_simulation(arguments, match, monkeypatch):
    monkeypatch.setattr(train_run, "build_train_scenario", lambda **kwargs: pytest.fail("the simulation was built"))
    with pytest.raises(InvalidParameterError, match=match):
        train_run.run_train_scenario(**{**FAST, **arguments})


def test_flags_alone_take_the_stated_defaults_and_omitted_ones_are_off(monkeypatch):
    script = load_script()
    calls = []
    monkeypatch.setattr(script, "run", lambda **kwargs: calls.append(kwargs))
    script.main(["--depth-noise", "--miss-rate", "--clutter-rate"])
    script.main(["--miss-rate", "0.3", "--clutter-rate", "0.5"])
    script.main([])
    on, values, off = calls
    assert (on["depth_noise"], on["miss_rate"], on["clutter_rate"]) == (True, 0.2, 0.1)
    assert (values["depth_noise"], values["miss_rate"], values["clutter_rate"]) == (False, 0.3, 0.5)
    assert (off["depth_noise"], off["miss_rate"], off["clutter_rate"]) == (False, 0.0, 0.0)


def test_two_cars_settle_by_the_board_with_every_sensor_error_on():
    result = train_run.run_train_scenario(cars=2, strategy="board", **FAST, **ERRORS_ON)
    assert settled(result, 2), result.report()
    sensors = result.report()["sensors"]
    assert sensors["depth_noise"]["sigma_quadratic"] == 1.425e-3 and sensors["miss_rate"] == 0.2
    assert sensors["detector_missed"] > 0 and sensors["detector_clutter"] > 0
    # Every clutter report the filter has read is refused (the last update's reports are read one step later).
    assert sensors["detector_clutter"] - 1 <= sensors["rejected_detections"] <= sensors["detector_clutter"]


def seed_cases():
    for strategy in ("board", "sweep"):
        for cars in (1, 2):
            for seed in (0, 1, 2, 3, 4, 5):
                yield pytest.param(strategy, cars, seed, id=f"{strategy}-{cars}car-seed{seed}")


@pytest.mark.slow
@pytest.mark.parametrize("strategy, cars, seed", list(seed_cases()))
def test_every_seed_settles_with_every_sensor_error_on(strategy, cars, seed):
    result = train_run.run_train_scenario(cars=cars, strategy=strategy, seed=seed, **FAST, **ERRORS_ON)
    assert settled(result, cars), result.report()
