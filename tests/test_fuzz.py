"""Fuzz: damaged belief files and malformed arguments to the core's public functions give only named errors.

Seeded and bounded in count (never in time): each case draws a fixed number of
inputs from its own seed, runs them all, collects every call that raised
something other than a :class:`~drake_belief.errors.DrakeBeliefError`
(a zlib.error, a plain TypeError, a RecursionError, ...) and fails listing them
all. A call may also succeed (a flipped bit in a timestamp, a bad value that
happens to be a good one); a grid method that raises must leave the grid as it
was (its ``state_id`` and arrays).
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from drake_belief import (
    BeliefFileError,
    Detection,
    DrakeBeliefError,
    ObjectBelief,
    ObjectFilterState,
    OccupancyGrid,
    SensorModel,
    VoxelGrid,
    cells_to_boxes,
    collision_probability,
    expected_information_gain,
    fuse,
    load_belief,
    save_belief,
)

FILE_CASES = 300  # damaged files per kind of damage
CALLS = 250  # malformed calls per function


class Opaque:
    """An object of no type any function takes."""

    def __repr__(self) -> str:
        return "Opaque()"


def bad_values(rng: np.random.Generator, grid: VoxelGrid) -> list:
    """Values no well-formed call passes (or passes only by accident): wrong types, shapes, kinds and values."""
    n = grid.num_cells
    return [
        None,
        "abc",
        "",
        b"\x00",
        Opaque(),
        {},
        {"a": 1},
        [],
        [[]],
        [None],
        ["a", "b"],
        float("nan"),
        float("inf"),
        -float("inf"),
        -1,
        -0.5,
        0,
        0.0,
        1,
        2,
        1.5,
        2**64,
        10**30,
        1e300,
        True,
        False,
        1 + 2j,
        np.float64("nan"),
        np.int64(-3),
        np.uint64(2**63 + 5),
        np.array([]),
        np.array([np.nan, 1.0]),
        np.array([np.inf]),
        np.array(["a", "b"]),
        np.array([1 + 2j]),
        np.array([None, 1], dtype=object),
        np.zeros((2, 2, 2, 2)),
        np.zeros(grid.shape, dtype=complex),
        np.full(grid.shape, np.nan),
        np.full(grid.shape, 2.0),
        np.ones(grid.shape[:2], bool),
        np.zeros(grid.shape[::-1], bool) if grid.shape[0] != grid.shape[2] else np.zeros((1, 1, 1), bool),
        np.array([-1]),
        np.array([n]),
        np.array([2**62], dtype=np.int64),
        np.array([0.5, 1.5]),
        np.arange(3, dtype=np.uint64) + np.uint64(2**63),
        rng.normal(size=(4, 2)),
        rng.normal(size=(3, 3, 3)),
        np.full((2, 3), np.nan),
    ]


@dataclass
class Failure:
    call: str
    error: BaseException

    def __str__(self) -> str:
        return f"{self.call}: {type(self.error).__name__}: {str(self.error)[:160]}"


def short(value) -> str:
    if isinstance(value, np.ndarray):
        return f"array(shape={value.shape}, dtype={value.dtype})"
    text = repr(value)
    return text if len(text) < 40 else text[:37] + "..."


def attempt(failures: list[Failure], call: str, function: Callable[[], object]) -> bool:
    """Runs ``function``; True if it raised a named error, False if it returned; other exceptions are collected."""
    try:
        function()
    except DrakeBeliefError:
        return True
    except Exception as error:  # noqa: BLE001 - collected and reported
        failures.append(Failure(call, error))
        return True
    return False


def report(failures: list[Failure]) -> None:
    if failures:
        kinds: dict[str, int] = {}
        for failure in failures:
            kinds[type(failure.error).__name__] = kinds.get(type(failure.error).__name__, 0) + 1
        listing = "\n".join(str(f) for f in failures[:40])
        pytest.fail(f"{len(failures)} calls raised unnamed errors {kinds}:\n{listing}", pytrace=False)


# -- the world the calls are made on ---------------------------------------------------------------------------
def world(seed: int = 0):
    rng = np.random.default_rng(seed)
    grid = VoxelGrid((6, 5, 4), 0.05, origin=(0.0, -0.1, 0.0))
    occupancy = OccupancyGrid(grid, prior=0.3)
    occupancy.set_probabilities(rng.uniform(0.05, 0.95, grid.shape), observed=rng.random(grid.shape) < 0.7)
    beliefs = [
        ObjectBelief(
            [np.array([0, 1, 2]), np.array([3, 4]), np.array([30, 31])],
            [0.5, 0.3, 0.2],
            labels=["a", ("b", 1), None],
            name="mug",
            types=[0, 1, 1],
        ),
        ObjectBelief([np.array([2, 3]), np.array([60])], [0.4, 0.6], name="box"),
    ]
    return rng, grid, occupancy, beliefs


# -- 1. damaged and crafted files -----------------------------------------------------------------------------
def saved_file(tmp_path):
    _, _, occupancy, beliefs = world(1)
    path = save_belief(tmp_path / "belief.npz", occupancy, beliefs)
    return path, path.read_bytes()


def members_of(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {info.filename: archive.read(info) for info in archive.infolist()}


def archive_of(members: dict[str, bytes], compression=zipfile.ZIP_DEFLATED) -> bytes:
    stream = io.BytesIO()
    with zipfile.ZipFile(stream, "w", compression) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return stream.getvalue()


def npy_header(shape, dtype) -> bytes:
    stream = io.BytesIO()
    header = {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False, "shape": tuple(shape)}
    np.lib.format.write_array_header_1_0(stream, header)
    return stream.getvalue()


def damaged_files(data: bytes, kind: str, rng: np.random.Generator) -> list[bytes]:
    members = members_of(data)
    out = []
    for _ in range(FILE_CASES):
        if kind == "bit flips":
            damaged = bytearray(data)
            for position in rng.integers(0, len(data), int(rng.integers(1, 4))):
                damaged[position] ^= 1 << int(rng.integers(8))
            out.append(bytes(damaged))
        elif kind == "truncations and overwrites":
            cut = int(rng.integers(0, len(data)))
            if rng.random() < 0.5:
                out.append(data[:cut])
            else:
                damaged = bytearray(data)
                damaged[cut : cut + 16] = rng.integers(0, 256, 16, dtype=np.uint8).tobytes()[: len(damaged) - cut]
                out.append(bytes(damaged))
        elif kind == "crafted array headers":
            name = str(rng.choice(sorted(members)))
            shape = tuple(int(v) for v in rng.choice([0, 1, 3, 7, 10**4, 10**9, 2**40], size=int(rng.integers(0, 4))))
            dtype = str(rng.choice(["<f4", "<f8", "|b1", "<i8", "<u2", "<c16", "<U5", "|S3", "<M8[s]", "|V4"]))
            body = members[name]
            payload = (
                body[int(rng.integers(0, len(body))) :] if rng.random() < 0.5 else b"\0" * int(rng.integers(0, 64))
            )
            crafted = dict(members)
            crafted[name] = npy_header(shape, dtype) + payload
            out.append(archive_of(crafted, zipfile.ZIP_DEFLATED if rng.random() < 0.5 else zipfile.ZIP_STORED))
        elif kind == "crafted json headers":
            header = json.loads(np.load(io.BytesIO(members["header.npy"])).tobytes())
            mutation = int(rng.integers(6))
            value = rng.choice(np.array([None, 0, -1, 10**12, "x", [], {}, [1] * 5, 1.5, True], dtype=object))
            if mutation == 0:
                header["occupancy"]["grid"]["shape"] = [int(v) for v in rng.integers(-2, 10**5, 3)]
            elif mutation == 1:
                header["beliefs"][int(rng.integers(2))]["labels"] = value
            elif mutation == 2:
                key = str(rng.choice(["prior", "swept_occupancy", "sensor_model", "grid"]))
                header["occupancy"][key] = value
            elif mutation == 3:
                header["beliefs"].append({"name": "ghost", "labels": [1], "has_poses": False, "has_types": True})
            elif mutation == 4:
                header[str(rng.choice(["format", "version", "beliefs", "occupancy"]))] = value
            else:
                depth = int(rng.choice([10, 40, 3000, 100000]))
                header["beliefs"][0]["labels"] = ["DEEP"]
            text = json.dumps(header)
            if mutation == 5:
                text = text.replace('"DEEP"', '{"list": [' * depth + "0" + "]}" * depth)
            crafted = dict(members)
            stream = io.BytesIO()
            np.save(stream, np.frombuffer(text.encode(), np.uint8))
            crafted["header.npy"] = stream.getvalue()
            out.append(archive_of(crafted))
    return out


FILE_KINDS = ["bit flips", "truncations and overwrites", "crafted array headers", "crafted json headers"]


@pytest.mark.parametrize("kind", FILE_KINDS)
def test_damaged_files_give_belief_file_errors(tmp_path, kind):
    _, data = saved_file(tmp_path)
    rng = np.random.default_rng([21, FILE_KINDS.index(kind)])
    target = tmp_path / "damaged.npz"
    failures: list[Failure] = []
    loaded = 0
    for number, content in enumerate(damaged_files(data, kind, rng)):
        target.write_bytes(content)
        try:
            load_belief(target)
            loaded += 1
        except BeliefFileError:
            pass
        except Exception as error:  # noqa: BLE001 - collected and reported
            failures.append(Failure(f"{kind} #{number}", error))
    report(failures)
    assert loaded < FILE_CASES  # damage is found (a flip in padding or a timestamp may go unnoticed)


# -- 2. malformed arguments ------------------------------------------------------------------------------------
def fuzz_calls(
    build: Callable[[dict], Callable[[], object]],
    good: dict,
    rng: np.random.Generator,
    values: list,
    *,
    check: Callable[[], object] | None = None,
) -> list[Failure]:
    """CALLS calls of ``build(arguments)``, each with one or two of ``good``'s arguments replaced by bad values.

    ``check`` (when given) is a snapshot function: a call that raised must leave it equal.
    """
    failures: list[Failure] = []
    names = sorted(good)
    for _ in range(CALLS):
        arguments = dict(good)
        for name in rng.choice(names, size=min(len(names), int(rng.integers(1, 3))), replace=False):
            arguments[str(name)] = values[int(rng.integers(len(values)))]
        call = ", ".join(f"{k}={short(v)}" for k, v in arguments.items() if v is not good[k])
        before = check() if check is not None else None
        raised = attempt(failures, call, build(arguments))
        if raised and check is not None and not equal_snapshots(before, check()):
            failures.append(Failure(call, AssertionError("a rejected call changed the state")))
    return failures


def equal_snapshots(a, b) -> bool:
    return all((np.array_equal(x, y, equal_nan=True) if isinstance(x, np.ndarray) else x == y) for x, y in zip(a, b))


def grid_method_case(method: str):
    rng, grid, occupancy, _ = world(2)
    points = rng.uniform(0.0, 0.2, (20, 3))
    good = {
        "integrate_points": {"points_W": points, "sensor_origin_W": np.array([0.1, 0.1, 0.3]), "max_range": 1.0},
        "integrate_hits": {"cells": np.array([1, 5])},
        "integrate_misses": {"cells": np.array([2, 7])},
        "integrate_contacts": {"cells": np.array([3])},
        "set_probabilities": {"probabilities": np.full(grid.shape, 0.4), "observed": np.ones(grid.shape, bool)},
        "set_log_odds": {"log_odds": np.zeros(grid.shape, np.float32), "observed": np.ones(grid.shape, bool)},
        "mark_swept": {"mask": np.zeros(grid.shape, bool)},
        "set_swept": {"mask": np.zeros(grid.shape, bool)},
    }[method]

    def snapshot():
        return (occupancy.state_id, occupancy.log_odds.copy(), occupancy.observed.copy(), occupancy.swept.copy())

    return fuzz_calls(
        lambda a: lambda: getattr(occupancy, method)(**a),
        good,
        rng,
        bad_values(rng, grid),
        check=snapshot,
    )


GRID_METHODS = [
    "integrate_points",
    "integrate_hits",
    "integrate_misses",
    "integrate_contacts",
    "set_probabilities",
    "set_log_odds",
    "mark_swept",
    "set_swept",
]


@pytest.mark.parametrize("method", GRID_METHODS)
def test_occupancy_grid_methods_take_malformed_arguments_with_named_errors(method):
    report(grid_method_case(method))


def test_constructors_take_malformed_arguments_with_named_errors():
    rng, grid, _, _ = world(3)
    values = bad_values(rng, grid)
    failures = fuzz_calls(
        lambda a: lambda: VoxelGrid(**a),
        {"shape": (3, 4, 5), "resolution": 0.1, "origin": (0.0, 0.0, 0.0)},
        rng,
        values,
    )
    failures += fuzz_calls(
        lambda a: lambda: OccupancyGrid(**a),
        {"grid": grid, "prior": 0.3, "sensor_model": SensorModel(), "swept_occupancy": 0.01},
        rng,
        values,
    )
    failures += fuzz_calls(
        lambda a: lambda: SensorModel(**a),
        {"prob_hit": 0.7, "prob_miss": 0.4, "clamping_min": 0.12, "clamping_max": 0.97},
        rng,
        values,
    )
    failures += fuzz_calls(
        lambda a: lambda: ObjectBelief(**a),
        {
            "footprints": [np.array([0, 1]), np.array([2])],
            "probabilities": [0.5, 0.5],
            "labels": ["a", "b"],
            "name": "mug",
            "types": [0, 1],
            "grid": grid,
        },
        rng,
        values,
    )
    report(failures)


def test_fuse_takes_malformed_arguments_with_named_errors():
    rng, grid, occupancy, beliefs = world(4)
    good = {
        "beliefs": beliefs,
        "occupancy": occupancy,
        "robot_cells": None,
        "on_inconsistent": "filter",
        "max_joint_hypotheses": 1000,
        "num_joint_samples": 100,
        "rng": 0,
    }
    report(fuzz_calls(lambda a: lambda: fuse(**a), good, rng, bad_values(rng, grid)))


def test_planning_queries_take_malformed_arguments_with_named_errors():
    rng, grid, occupancy, beliefs = world(5)
    posterior = fuse(beliefs, occupancy)
    values = bad_values(rng, grid)
    failures = fuzz_calls(
        lambda a: lambda: collision_probability(**a),
        {"posterior": posterior, "cells": np.array([0, 4, 9]), "ignore_objects": (), "stuff_cells": None},
        rng,
        values,
    )
    failures += fuzz_calls(
        lambda a: lambda: expected_information_gain(**a),
        {"posterior": posterior, "cells": np.array([0, 4, 9]), "object": 0, "stuff_cells": None},
        rng,
        values,
    )
    failures += fuzz_calls(
        lambda a: lambda: cells_to_boxes(**a), {"grid": grid, "mask": np.zeros(grid.shape, bool)}, rng, values
    )
    failures += fuzz_calls(lambda a: lambda: posterior.overlap(**a), {"i": 0}, rng, values)
    report(failures)


def test_save_and_load_take_malformed_arguments_with_named_errors(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng, grid, occupancy, beliefs = world(6)
    values = [v for v in bad_values(rng, grid) if not isinstance(v, (str, bytes))] + ["", "/"]
    failures = fuzz_calls(
        lambda a: lambda: save_belief(**a),
        {"path": tmp_path / "fuzz.npz", "occupancy": occupancy, "beliefs": beliefs, "overwrite": True},
        rng,
        values,
    )
    failures += fuzz_calls(lambda a: lambda: load_belief(**a), {"path": tmp_path / "fuzz.npz"}, rng, values)
    report(failures)


def test_object_filter_takes_malformed_arguments_with_named_errors():
    from drake_belief.object_filter import predict, update

    rng, grid, _, _ = world(7)
    values = bad_values(rng, grid) + [-np.eye(4), np.zeros((4, 4)), np.full((4, 4), np.nan), -0.5 * np.eye(4)]
    mean, covariance = np.zeros(4), 0.01 * np.eye(4)
    failures = fuzz_calls(
        lambda a: lambda: predict(**a),
        {"mean": mean, "covariance": covariance, "process_noise_covariance": 1e-4 * np.eye(4), "dt": 0.1},
        rng,
        values,
    )
    failures += fuzz_calls(
        lambda a: lambda: update(**a),
        {"mean": mean, "covariance": covariance, "measurement": np.full(4, 0.01), "measurement_covariance": covariance},
        rng,
        values,
    )
    state = ObjectFilterState(
        type_probabilities=np.array([[0.5, 0.5]]),
        means=np.zeros((1, 2, 4)),
        covariances=np.tile(0.01 * np.eye(4), (1, 2, 1, 1)),
        num_detections=np.zeros(1, np.int64),
        last_detection_time=np.full(1, -np.inf),
    )

    def snapshot():
        return (state.type_probabilities.copy(), state.means.copy(), state.covariances.copy())

    failures += fuzz_calls(
        lambda a: lambda: state.predict(**a),
        {"process_noise_covariance": 1e-4 * np.eye(4), "dt": 0.1},
        rng,
        values,
        check=snapshot,
    )
    detection = Detection("mug", np.zeros(4), 0.01 * np.eye(4), np.array([0.6, 0.4]))
    failures += fuzz_calls(
        lambda a: lambda: state.integrate(**a),
        {"object_index": 0, "num_types": 2, "detection": detection, "gate": 13.0},
        rng,
        values,
        check=snapshot,
    )
    report(failures)
