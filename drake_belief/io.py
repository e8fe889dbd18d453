"""Saving and loading an occupancy grid and object beliefs, without loss.

One ``.npz`` file (numpy's zip of arrays, read with ``allow_pickle=False``, so a
file cannot run code) holds the grid's float32 log-odds, observed and swept
masks, every belief's footprints, probabilities, poses and types, and a JSON
header with the grid geometry, the sensor model and the labels. Files are
written to a temporary file beside the target and renamed over it, so a crash
mid-write leaves either the old file or the new one, never a broken one.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_belief.belief import ObjectBelief
from drake_belief.errors import BeliefFileError
from drake_belief.grid import OccupancyGrid, SensorModel, VoxelGrid

FORMAT_NAME = "drake-belief"
FORMAT_VERSION = 1


@dataclass
class SavedBelief:
    """What :func:`load_belief` returns."""

    occupancy: OccupancyGrid | None
    beliefs: list[ObjectBelief]


def _encode_label(label, where: str):
    if isinstance(label, np.generic):
        label = label.item()
    if label is None or isinstance(label, (str, bool, int, float)):
        return label
    if isinstance(label, tuple):
        return {"tuple": [_encode_label(v, where) for v in label]}
    if isinstance(label, list):
        return {"list": [_encode_label(v, where) for v in label]}
    raise TypeError(
        f"label {label!r} of {where} cannot be saved: labels must be str, int, float, bool, None "
        "or tuples / lists of these"
    )


def _decode_label(value):
    if isinstance(value, dict):
        if set(value) == {"tuple"}:
            return tuple(_decode_label(v) for v in value["tuple"])
        if set(value) == {"list"}:
            return [_decode_label(v) for v in value["list"]]
        raise BeliefFileError(f"unknown label encoding {value!r}")
    return value


def save_belief(
    path: str | os.PathLike,
    occupancy: OccupancyGrid | None = None,
    beliefs: Sequence[ObjectBelief] = (),
) -> Path:
    """Write an occupancy grid and / or object beliefs to ``path`` atomically.

    Args:
        path: the target file; ``.npz`` is appended when it has another suffix.
        occupancy: the grid to save (optional).
        beliefs: object beliefs to save (optional).

    Returns:
        The path written.

    Raises:
        TypeError: a label that cannot be stored (nothing is written).
        FootprintOutOfGridError: with ``occupancy``, a footprint outside its grid
            (nothing is written).
    """
    target = Path(path)
    if target.suffix != ".npz":
        target = target.with_name(target.name + ".npz")
    header: dict = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "occupancy": None, "beliefs": []}
    arrays: dict[str, np.ndarray] = {}
    if occupancy is not None:
        if not isinstance(occupancy, OccupancyGrid):
            raise TypeError(f"occupancy must be an OccupancyGrid, got {type(occupancy).__name__}")
        model = occupancy.sensor_model
        header["occupancy"] = {
            "grid": occupancy.grid.to_dict(),
            "prior": occupancy.prior,
            "swept_occupancy": occupancy.swept_occupancy,
            "sensor_model": {
                "prob_hit": model.prob_hit,
                "prob_miss": model.prob_miss,
                "clamping_min": model.clamping_min,
                "clamping_max": model.clamping_max,
            },
        }
        arrays["occupancy_log_odds"] = np.ascontiguousarray(occupancy.log_odds)
        arrays["occupancy_observed"] = np.ascontiguousarray(occupancy.observed)
        arrays["occupancy_swept"] = np.ascontiguousarray(occupancy.swept)
    for i, belief in enumerate(beliefs):
        if not isinstance(belief, ObjectBelief):
            raise TypeError(f"beliefs[{i}] must be an ObjectBelief, got {type(belief).__name__}")
        if occupancy is not None:
            belief.check_grid(occupancy.grid)  # a file load_belief would refuse is never written
        where = f"object {belief.display_name(i)!r}"
        header["beliefs"].append(
            {
                "name": belief.name,
                "labels": [_encode_label(label, f"hypothesis {h} of {where}") for h, label in enumerate(belief.labels)],
                "has_poses": belief.poses is not None,
                "has_types": belief.types is not None,
            }
        )
        arrays[f"belief{i}_indices"] = belief.footprint_indices
        arrays[f"belief{i}_offsets"] = belief.footprint_offsets
        arrays[f"belief{i}_probabilities"] = belief.probabilities
        if belief.poses is not None:
            arrays[f"belief{i}_poses"] = belief.poses
        if belief.types is not None:
            arrays[f"belief{i}_types"] = belief.types
    arrays["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)

    target.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(descriptor, "wb") as stream:
            # mkstemp makes the file private (0600); give it the mode any new file would get.
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(temporary, 0o666 & ~umask)
            np.savez_compressed(stream, **arrays)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return target


def load_belief(path: str | os.PathLike) -> SavedBelief:
    """Read a file written by :func:`save_belief`.

    Raises:
        FileNotFoundError: no such file.
        BeliefFileError: the file is not a drake-belief file, or is damaged.
    """
    source = Path(path)
    try:
        with np.load(source, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise BeliefFileError(f"{str(source)!r} is not a readable drake-belief file: {error}") from None
    try:
        header = json.loads(arrays["header"].tobytes().decode("utf-8"))
        if not isinstance(header, dict):
            raise BeliefFileError(f"{str(source)!r} is not a drake-belief file (its header is not an object)")
        if header.get("format") != FORMAT_NAME:
            raise BeliefFileError(f"{str(source)!r} is not a drake-belief file (format {header.get('format')!r})")
        if header.get("version") != FORMAT_VERSION:
            raise BeliefFileError(f"{str(source)!r} has unsupported format version {header.get('version')!r}")
        occupancy = None
        if header["occupancy"] is not None:
            description = header["occupancy"]
            grid = VoxelGrid.from_dict(description["grid"])
            occupancy = OccupancyGrid(
                grid,
                prior=description["prior"],
                sensor_model=SensorModel(**description["sensor_model"]),
                swept_occupancy=description["swept_occupancy"],
            )
            log_odds = arrays["occupancy_log_odds"]
            observed = arrays["occupancy_observed"]
            swept = arrays["occupancy_swept"]
            if log_odds.dtype != np.float32:
                raise BeliefFileError(f"{str(source)!r}: log-odds array has dtype {log_odds.dtype}, expected float32")
            occupancy.set_log_odds(log_odds, observed=observed)  # rejects NaN and bad shapes
            occupancy.set_swept(swept)
        beliefs = []
        for i, description in enumerate(header["beliefs"]):
            beliefs.append(
                ObjectBelief.from_flat(
                    arrays[f"belief{i}_indices"],
                    arrays[f"belief{i}_offsets"],
                    arrays[f"belief{i}_probabilities"],
                    labels=[_decode_label(v) for v in description["labels"]],
                    name=description["name"],
                    poses=arrays[f"belief{i}_poses"] if description["has_poses"] else None,
                    types=arrays[f"belief{i}_types"] if description["has_types"] else None,
                    grid=occupancy.grid if occupancy is not None else None,
                )
            )
    except BeliefFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, UnicodeDecodeError) as error:
        raise BeliefFileError(f"{str(source)!r} is damaged: {type(error).__name__}: {error}") from None
    return SavedBelief(occupancy=occupancy, beliefs=beliefs)
