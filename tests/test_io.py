"""Saving and loading beliefs: lossless, atomic, and strict about damaged files."""

import io
import json
import zipfile

import numpy as np
import pytest

from drake_belief import (
    BeliefFileError,
    DensePoseBelief,
    FootprintOutOfGridError,
    InvalidParameterError,
    InvalidTypeError,
    ObjectBelief,
    OccupancyGrid,
    SensorModel,
    VoxelGrid,
    fuse,
    load_belief,
    save_belief,
    uniform_pose_prior,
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


# -- damaged and hostile files: every one is a BeliefFileError, found before anything large is read --


def rewrite_archive(source, target, replace=None, extra=None, compression=zipfile.ZIP_DEFLATED):
    """Copies the .npz ``source`` to ``target`` with some members' bytes replaced (or added)."""
    replace = replace or {}
    with zipfile.ZipFile(source) as archive_in, zipfile.ZipFile(target, "w", compression) as archive_out:
        for info in archive_in.infolist():
            archive_out.writestr(info.filename, replace.get(info.filename, archive_in.read(info)))
        for member, data in (extra or {}).items():
            archive_out.writestr(member, data)


def npy_bytes(array) -> bytes:
    stream = io.BytesIO()
    np.save(stream, array)
    return stream.getvalue()


def saved_header(path) -> dict:
    with np.load(path) as data:
        return json.loads(data["header"].tobytes())


def test_a_flipped_compression_method_or_a_corrupt_deflate_stream_is_a_belief_file_error(tmp_path):
    occupancy, beliefs = example(np.random.default_rng(8))
    data = bytearray(save_belief(tmp_path / "belief.npz", occupancy, beliefs).read_bytes())
    assert data[:4] == b"PK\x03\x04"
    # The compression method in the central directory, where zipfile reads it: deflate (8) -> 99, which zipfile
    # does not implement (NotImplementedError on today's main).
    central = bytearray(data)
    at = central.index(b"PK\x01\x02")
    central[at + 10] = 99
    (tmp_path / "central.npz").write_bytes(bytes(central))
    # A deflate stream with garbage in it (zlib.error on today's main).
    name_length = int.from_bytes(data[26:28], "little") + int.from_bytes(data[28:30], "little")
    corrupt = bytearray(data)
    corrupt[30 + name_length : 30 + name_length + 8] = b"\xff" * 8
    (tmp_path / "deflate.npz").write_bytes(bytes(corrupt))
    for name in ("central.npz", "deflate.npz"):
        with pytest.raises(BeliefFileError, match=name):
            load_belief(tmp_path / name)


def test_every_bit_flip_of_a_sample_and_every_truncation_is_a_belief_file_error_or_loads(tmp_path):
    occupancy, beliefs = example(np.random.default_rng(9))
    data = save_belief(tmp_path / "belief.npz", occupancy, beliefs).read_bytes()
    target = tmp_path / "damaged.npz"
    rng = np.random.default_rng(21)
    damaged = [bytes(data[:n]) for n in range(0, len(data), 7)]
    for position in rng.integers(0, len(data), 400):
        flipped = bytearray(data)
        flipped[position] ^= 1 << int(rng.integers(8))
        damaged.append(bytes(flipped))
    others = []
    for content in damaged:
        target.write_bytes(content)
        try:
            load_belief(target)  # a flip in a name's padding or a timestamp may leave the file readable
        except BeliefFileError:
            pass
        except Exception as error:  # noqa: BLE001 - collected, reported below
            others.append(f"{type(error).__name__}: {error}")
    assert others == []


def test_a_label_nested_thousands_of_levels_deep_is_a_belief_file_error(tmp_path):
    path = save_belief(tmp_path / "belief.npz", beliefs=[ObjectBelief([np.array([1])], [1.0])])
    header = saved_header(path)
    for depth, message in ((5000, "nested too deeply"), (200, "nests more than 32 levels")):
        header["beliefs"][0]["labels"] = ["LABEL"]
        label = '{"tuple": [' * depth + "1" + "]}" * depth  # json.dumps itself cannot write it
        text = json.dumps(header).replace('"LABEL"', label)
        crafted = tmp_path / f"deep{depth}.npz"
        rewrite_archive(path, crafted, {"header.npy": npy_bytes(np.frombuffer(text.encode(), np.uint8))})
        with pytest.raises(BeliefFileError, match=message):
            load_belief(crafted)
    # Labels that deep are refused when saved, so no file a user saved is refused when loaded.
    label = 1
    for _ in range(40):
        label = (label,)
    with pytest.raises(InvalidParameterError, match="more than 32 levels"):
        save_belief(tmp_path / "deep.npz", beliefs=[ObjectBelief([np.array([1])], [1.0], labels=[label])])
    selfish: list = []
    selfish.append(selfish)
    with pytest.raises(InvalidParameterError, match="more than 32 levels"):
        save_belief(tmp_path / "loop.npz", beliefs=[ObjectBelief([np.array([1])], [1.0], labels=[selfish])])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["belief.npz", "deep200.npz", "deep5000.npz"]
    # 32 levels is allowed both ways.
    label = 1
    for _ in range(32):
        label = (label,)
    saved = save_belief(tmp_path / "ok.npz", beliefs=[ObjectBelief([np.array([1])], [1.0], labels=[label])])
    assert load_belief(saved).beliefs[0].labels == (label,)


class CountingReads:
    """Counts the bytes read out of zip members (decompressed), by wrapping ZipExtFile.read."""

    def __init__(self, monkeypatch):
        self.bytes = 0
        original = zipfile.ZipExtFile.read

        def read(member, n=-1):
            data = original(member, n)
            self.bytes += len(data)
            return data

        monkeypatch.setattr(zipfile.ZipExtFile, "read", read)


def test_a_small_file_that_decompresses_to_a_wrong_sized_array_is_refused_before_decompressing(tmp_path, monkeypatch):
    occupancy, beliefs = example(np.random.default_rng(10))
    path = save_belief(tmp_path / "belief.npz", occupancy, beliefs)
    # 48 MB of zeros as log-odds (a few tens of kB compressed) for a grid whose header says 6 x 5 x 4.
    bomb = np.zeros((300, 200, 200), np.float32)
    crafted = tmp_path / "bomb.npz"
    rewrite_archive(path, crafted, {"occupancy_log_odds.npy": npy_bytes(bomb)})
    assert crafted.stat().st_size < bomb.nbytes / 100
    reads = CountingReads(monkeypatch)
    with pytest.raises(BeliefFileError, match=r"bomb.npz.*grid has shape \(6, 5, 4\).*\(300, 200, 200\)"):
        load_belief(crafted)
    assert reads.bytes < 1 << 20  # today's main decompresses all 48 MB first
    # The same for a belief's arrays: probabilities for 10^7 hypotheses where the header lists 3.
    crafted = tmp_path / "probabilities.npz"
    rewrite_archive(path, crafted, {"belief0_probabilities.npy": npy_bytes(np.zeros(10**7))})
    reads = CountingReads(monkeypatch)
    with pytest.raises(BeliefFileError, match=r"belief0_probabilities.npy' of shape \(10000000,\).*needs shape \(3,\)"):
        load_belief(crafted)
    assert reads.bytes < 1 << 20
    # Footprint indices that do not end where the offsets say.
    crafted = tmp_path / "indices.npz"
    rewrite_archive(path, crafted, {"belief0_indices.npy": npy_bytes(np.zeros(10**7, np.int64))})
    reads = CountingReads(monkeypatch)
    with pytest.raises(BeliefFileError, match="offsets end at 4, its indices array holds 10000000"):
        load_belief(crafted)
    assert reads.bytes < 1 << 20


def test_a_zip_entry_claiming_more_than_its_data_can_give_is_refused_unread(tmp_path, monkeypatch):
    occupancy, beliefs = example(np.random.default_rng(11))
    data = bytearray(save_belief(tmp_path / "belief.npz", occupancy, beliefs).read_bytes())
    at = data.index(b"PK\x01\x02")  # the first central-directory entry: its uncompressed size at offset 24
    data[at + 24 : at + 28] = (3_000_000_000).to_bytes(4, "little")
    crafted = tmp_path / "claims.npz"
    crafted.write_bytes(bytes(data))
    reads = CountingReads(monkeypatch)
    with pytest.raises(BeliefFileError, match="claims.npz.*more than deflate can give"):
        load_belief(crafted)
    assert reads.bytes == 0


def test_unexpected_missing_or_mistyped_arrays_are_belief_file_errors(tmp_path):
    occupancy, beliefs = example(np.random.default_rng(12))
    path = save_belief(tmp_path / "belief.npz", occupancy, beliefs)
    cases = {
        "extra.npz": ({}, {"surprise.npy": npy_bytes(np.zeros(3))}, "unexpected arrays \\['surprise'\\]"),
        "observed.npz": (
            {"occupancy_observed.npy": npy_bytes(np.zeros((6, 5, 4), np.complex64))},
            {},
            "occupancy_observed.npy' \\(grid\\) has dtype complex64",
        ),
        "text.npz": ({"belief1_probabilities.npy": npy_bytes(np.array(["a"]))}, {}, "has dtype <U1"),
        "header.npz": ({"header.npy": npy_bytes(np.zeros(3, np.float64))}, {}, "its header has dtype float64"),
    }
    for name, (replace, extra, message) in cases.items():
        rewrite_archive(path, tmp_path / name, replace, extra)
        with pytest.raises(BeliefFileError, match=message):
            load_belief(tmp_path / name)
    header = saved_header(path)
    del header["beliefs"][1]
    rewrite_archive(
        path, tmp_path / "fewer.npz", {"header.npy": npy_bytes(np.frombuffer(json.dumps(header).encode(), np.uint8))}
    )
    with pytest.raises(BeliefFileError, match="unexpected arrays"):
        load_belief(tmp_path / "fewer.npz")
    header = saved_header(path)
    header["beliefs"][0]["labels"] = {"not": "a list"}
    rewrite_archive(
        path, tmp_path / "labels.npz", {"header.npy": npy_bytes(np.frombuffer(json.dumps(header).encode(), np.uint8))}
    )
    with pytest.raises(BeliefFileError, match="belief 0 is malformed"):
        load_belief(tmp_path / "labels.npz")
    # The old checks' messages hold.
    with pytest.raises(InvalidTypeError, match="path must be a str"):
        load_belief(3)


def test_save_names_an_empty_path_a_dense_belief_and_a_lone_belief(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    occupancy, beliefs = example(np.random.default_rng(13))
    for path in ("", "/"):
        with pytest.raises(InvalidParameterError, match="path must name a file"):
            save_belief(path, occupancy)
    with pytest.raises(InvalidTypeError, match="path must be a str"):
        save_belief(None, occupancy)  # type: ignore[arg-type]
    templates = np.ones((1, 2, 2, 1), bool)
    dense = DensePoseBelief(templates, uniform_pose_prior(templates, occupancy.grid.shape), name="box")
    with pytest.raises(
        InvalidTypeError, match=r"beliefs\[0\] must be an ObjectBelief, got DensePoseBelief.*to_object_belief"
    ):
        save_belief(tmp_path / "dense.npz", occupancy, [dense])
    with pytest.raises(InvalidTypeError, match=r"sequence.*got ObjectBelief \(pass \[belief\]\)"):
        save_belief(tmp_path / "lone.npz", occupancy, beliefs[0])  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []
    # What the message says works.
    loaded = load_belief(save_belief(tmp_path / "dense.npz", occupancy, [dense.to_object_belief()]))
    assert loaded.beliefs[0].equals(dense.to_object_belief())
