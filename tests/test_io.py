"""Saving and loading beliefs: lossless, atomic, and strict about damaged files."""

import numpy as np
import pytest

from drake_belief import (
    BeliefFileError,
    FootprintOutOfGridError,
    ObjectBelief,
    OccupancyGrid,
    SensorModel,
    VoxelGrid,
    fuse,
    load_belief,
    save_belief,
)
from drake_belief import io as belief_io


def example(rng):
    grid = VoxelGrid((6, 5, 4), 0.02, origin=(0.1, -0.3, 0.7))
    occupancy = OccupancyGrid(grid, prior=0.3, sensor_model=SensorModel(prob_hit=0.8), swept_occupancy=0.01)
    p = rng.random(grid.shape)
    p[0, 0, 0] = 0.0
    p[1, 0, 0] = 1.0
    occupancy.set_probabilities(p, observed=rng.random(grid.shape) < 0.5)
    occupancy.mark_swept(rng.random(grid.shape) < 0.1)
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, 0, 3] = [0.1, 0.2, 1 / 3]
    beliefs = [
        ObjectBelief(
            [np.array([3, 1, 2]), np.array([], dtype=np.int64), np.array([119])],
            [0.2, 0.3, 0.5],
            labels=[("L=3", 4), None, ["nested", (1, 2.5)]],
            name="train",
            poses=poses,
            types=[0, 1, 1],
        ),
        ObjectBelief([np.array([5])], [1.0]),
    ]
    return occupancy, beliefs


def test_round_trip_is_lossless(tmp_path):
    occupancy, beliefs = example(np.random.default_rng(0))
    path = save_belief(tmp_path / "belief.npz", occupancy, beliefs)
    loaded = load_belief(path)
    assert loaded.occupancy.grid == occupancy.grid
    assert loaded.occupancy.prior == occupancy.prior
    assert loaded.occupancy.sensor_model == occupancy.sensor_model
    assert loaded.occupancy.swept_occupancy == occupancy.swept_occupancy
    np.testing.assert_array_equal(loaded.occupancy.log_odds, occupancy.log_odds)
    np.testing.assert_array_equal(loaded.occupancy.observed, occupancy.observed)
    np.testing.assert_array_equal(loaded.occupancy.swept, occupancy.swept)
    assert len(loaded.beliefs) == 2
    for a, b in zip(loaded.beliefs, beliefs):
        assert a.equals(b)
    assert loaded.beliefs[0].labels[0] == ("L=3", 4)
    assert loaded.beliefs[0].labels[2] == ["nested", (1, 2.5)]
    np.testing.assert_array_equal(fuse(loaded.beliefs, loaded.occupancy).occupancy, fuse(beliefs, occupancy).occupancy)


def test_suffix_is_added_and_beliefs_alone_can_be_saved(tmp_path):
    _, beliefs = example(np.random.default_rng(1))
    path = save_belief(tmp_path / "only_objects", beliefs=beliefs)
    assert path.name == "only_objects.npz"
    loaded = load_belief(path)
    assert loaded.occupancy is None and loaded.beliefs[1].equals(beliefs[1])


def test_unsaveable_label_writes_nothing(tmp_path):
    occupancy, _ = example(np.random.default_rng(2))
    target = tmp_path / "belief.npz"
    save_belief(target, occupancy)
    before = target.read_bytes()
    with pytest.raises(TypeError, match=r"\{'a': 1\}.*'mug'"):
        save_belief(target, occupancy, [ObjectBelief([np.array([1])], [1.0], labels=[{"a": 1}], name="mug")])
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["belief.npz"]


def test_crash_mid_write_keeps_the_old_file(tmp_path, monkeypatch):
    occupancy, beliefs = example(np.random.default_rng(3))
    target = tmp_path / "belief.npz"
    save_belief(target, occupancy, beliefs)
    before = target.read_bytes()

    def crash(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(belief_io.np, "savez_compressed", crash)
    with pytest.raises(OSError, match="disk full"):
        save_belief(target, occupancy, beliefs[:1])
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["belief.npz"]


def test_damaged_files_raise_belief_file_error(tmp_path):
    occupancy, beliefs = example(np.random.default_rng(4))
    path = save_belief(tmp_path / "belief.npz", occupancy, beliefs)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(BeliefFileError, match="truncated.npz"):
        load_belief(truncated)
    other = tmp_path / "other.npz"
    np.savez(other, header=np.frombuffer(b'{"format": "something-else"}', dtype=np.uint8))
    with pytest.raises(BeliefFileError, match="something-else"):
        load_belief(other)
    with pytest.raises(FileNotFoundError):
        load_belief(tmp_path / "missing.npz")


def test_belief_outside_the_grid_is_not_saved(tmp_path):
    occupancy, _ = example(np.random.default_rng(5))
    target = tmp_path / "belief.npz"
    outside = ObjectBelief([np.array([occupancy.grid.num_cells])], [1.0], name="far")
    with pytest.raises(FootprintOutOfGridError, match="'far'"):
        save_belief(target, occupancy, [outside])
    assert list(tmp_path.iterdir()) == []


def test_file_with_nan_log_odds_or_a_bad_header_is_rejected(tmp_path):
    occupancy, beliefs = example(np.random.default_rng(6))
    path = save_belief(tmp_path / "belief.npz", occupancy, beliefs)
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["occupancy_log_odds"] = arrays["occupancy_log_odds"].copy()
    arrays["occupancy_log_odds"][0, 0, 0] = np.nan
    np.savez(tmp_path / "nan.npz", **arrays)
    with pytest.raises(BeliefFileError, match="NaN"):
        load_belief(tmp_path / "nan.npz")
    np.savez(tmp_path / "list.npz", header=np.frombuffer(b"[1, 2]", dtype=np.uint8))
    with pytest.raises(BeliefFileError, match="not an object"):
        load_belief(tmp_path / "list.npz")


def test_saved_file_has_the_usual_mode(tmp_path):
    import os

    occupancy, _ = example(np.random.default_rng(7))
    umask = os.umask(0)
    os.umask(umask)
    path = save_belief(tmp_path / "belief.npz", occupancy)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
