"""Saving and loading an occupancy grid and object beliefs, without loss.

One ``.npz`` file (numpy's zip of arrays, read with ``allow_pickle=False``, so a
file cannot run code) holds the grid's float32 log-odds, observed and swept
masks, every belief's footprints, probabilities, poses and types, and a JSON
header with the grid geometry, the sensor model and the labels. Files are
written to a temporary file beside the target, flushed to disk, and renamed over
it, so a crash mid-write leaves either the old file or the new one, never a
broken one (at worst a stray ``.<name>.*.tmp`` file beside it). A write-protected
file is not replaced unless asked (``overwrite=True``).

:func:`load_belief` reads every array's size from its header and checks it
against what the file holds, and the whole against the machine's memory, before
anything is allocated: a damaged or crafted file raises BeliefFileError, never
MemoryError.
"""

from __future__ import annotations

import errno
import json
import math
import os
import stat
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_belief.belief import ObjectBelief
from drake_belief.errors import BeliefFileError, InvalidParameterError, InvalidTypeError
from drake_belief.grid import OccupancyGrid
from drake_belief.sensor_model import SensorModel
from drake_belief.voxel_grid import VoxelGrid

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "SavedBelief",
    "load_belief",
    "save_belief",
]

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
    raise InvalidTypeError(
        f"label {label!r} of {where} cannot be saved: labels must be str, int, float, bool, None "
        "or tuples / lists of these"
    )


def _decode_label(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"tuple"}:
            return tuple(_decode_label(v) for v in value["tuple"])
        if set(value) == {"list"}:
            return [_decode_label(v) for v in value["list"]]
        raise BeliefFileError(f"unknown label encoding {value!r}")
    return value


def _write_protected(path: Path, status: os.stat_result) -> bool:
    """True when the caller may not write ``path``, or its mode grants nobody write permission.

    The second test matters for root, whom ``os.access`` lets write anything: a
    file set to mode 444 was protected on purpose.
    """
    return not os.access(path, os.W_OK) or not status.st_mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)


def save_belief(
    path: str | os.PathLike,
    occupancy: OccupancyGrid | None = None,
    beliefs: Sequence[ObjectBelief] = (),
    *,
    overwrite: bool | None = None,
) -> Path:
    """Write an occupancy grid and / or object beliefs to ``path`` atomically.

    An existing file is replaced the way ``open(path, "w")`` would treat it
    (the default, ``overwrite=None``): a file the caller may write is replaced,
    a write-protected one (no write permission for the caller, or a mode with
    no write bit at all, such as 444, even for root) is refused. Saving a
    belief again to its own file keeps working; a file someone protected is
    never silently replaced. ``overwrite=True`` replaces any regular file,
    ``overwrite=False`` none. A replaced file keeps its permission bits; a new
    file gets the mode any new file would (0o666 less the umask).

    Args:
        path: the target file; ``.npz`` is appended when it has another suffix.
        occupancy: the grid to save (optional).
        beliefs: object beliefs to save (optional).
        overwrite: None (replace a writable file only), True (replace any
            file) or False (never replace a file).

    Returns:
        The path written.

    Raises:
        InvalidTypeError: a label that cannot be stored (nothing is written).
        FootprintOutOfGridError: with ``occupancy``, a footprint outside its grid
            (nothing is written).
        InvalidParameterError: ``overwrite`` is not None, True or False.
        PermissionError: the target is write-protected and ``overwrite`` is not True.
        FileExistsError: the target exists and ``overwrite`` is False.
        IsADirectoryError: the target is a directory (or another non-file).
    """
    if overwrite is not None and not isinstance(overwrite, bool):
        raise InvalidParameterError(f"overwrite must be None, True or False, got {overwrite!r}")
    target = Path(path)
    if target.suffix != ".npz":
        target = target.with_name(target.name + ".npz")
    header: dict = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "occupancy": None, "beliefs": []}
    arrays: dict[str, np.ndarray] = {}
    if occupancy is not None:
        if not isinstance(occupancy, OccupancyGrid):
            raise InvalidTypeError(f"occupancy must be an OccupancyGrid, got {type(occupancy).__name__}")
        occupancy = occupancy.copy()  # one state of all three arrays, whatever another thread does to the grid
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
            raise InvalidTypeError(f"beliefs[{i}] must be an ObjectBelief, got {type(belief).__name__}")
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

    mode = _target_mode(target, overwrite)
    target.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(descriptor, "wb") as stream:
            os.chmod(temporary, mode)  # mkstemp makes the file private (0600)
            # numpy's stub lets a keyword array fill allow_pickle; no key here is named so.
            np.savez_compressed(stream, **arrays)  # pyright: ignore[reportArgumentType]
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    _sync_directory(target.parent)
    return target


def _target_mode(target: Path, overwrite: bool | None) -> int:
    """The permission bits the saved file gets; raises when ``target`` must not be replaced."""
    try:
        status = os.stat(target)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask
    if not stat.S_ISREG(status.st_mode):
        raise IsADirectoryError(errno.EISDIR, "save_belief target is not a regular file", str(target))
    if overwrite is False:
        raise FileExistsError(errno.EEXIST, "save_belief target exists (overwrite=False)", str(target))
    if overwrite is None and _write_protected(target, status):
        raise PermissionError(
            errno.EACCES,
            f"save_belief target is write-protected (mode {stat.S_IMODE(status.st_mode):o}); "
            "pass overwrite=True to replace it",
            str(target),
        )
    return stat.S_IMODE(status.st_mode)


def _sync_directory(directory: Path) -> None:
    """Flush the rename to disk (POSIX); a no-op where directories cannot be opened (Windows)."""
    try:
        descriptor = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)


def _memory_bytes() -> int:
    """The machine's physical memory in bytes (no file that needs more can be loaded); huge when unknown."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return 1 << 62


def _check_archive(source: Path) -> None:
    """Check the file's structure before numpy allocates: an .npz of plain .npy arrays whose sizes add up.

    Each member's .npy header gives its shape and dtype; the bytes that claims
    must be what the member holds, and all of them together must fit in the
    machine's memory.

    Raises:
        FileNotFoundError: no such file.
        BeliefFileError: anything else.
    """
    name = repr(str(source))
    try:
        archive = zipfile.ZipFile(source)
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as error:
        raise BeliefFileError(f"{name} is not a drake-belief file (not an .npz archive: {error})") from None
    total = 0
    with archive:
        try:
            for info in archive.infolist():
                if not info.filename.endswith(".npy"):
                    raise BeliefFileError(f"{name} is not a drake-belief file (member {info.filename!r})")
                with archive.open(info) as member:
                    version = np.lib.format.read_magic(member)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(member)
                    elif version == (2, 0):
                        shape, _, dtype = np.lib.format.read_array_header_2_0(member)
                    else:
                        raise BeliefFileError(f"{name}: array {info.filename!r} has .npy format version {version}")
                    header_bytes = member.tell()
                if dtype.hasobject:
                    raise BeliefFileError(f"{name}: array {info.filename!r} holds Python objects")
                claimed = math.prod(int(n) for n in shape) * dtype.itemsize
                if header_bytes + claimed != info.file_size:
                    raise BeliefFileError(
                        f"{name} is damaged: array {info.filename!r} of shape {tuple(shape)} and dtype {dtype} "
                        f"needs {claimed} bytes, but the file holds {info.file_size - header_bytes}"
                    )
                total += claimed
        except BeliefFileError:
            raise
        except (zipfile.BadZipFile, OSError, ValueError, EOFError, TypeError, KeyError) as error:
            raise BeliefFileError(f"{name} is damaged: {type(error).__name__}: {error}") from None
    if total > _memory_bytes():
        raise BeliefFileError(
            f"{name} claims {total} bytes of arrays, more than this machine's memory ({_memory_bytes()} bytes)"
        )


def load_belief(path: str | os.PathLike) -> SavedBelief:
    """Read a file written by :func:`save_belief`.

    Raises:
        FileNotFoundError: no such file.
        BeliefFileError: the file is not a drake-belief file (an ``.npy`` file,
            another archive), is damaged, or claims arrays or a grid larger than
            it holds or than the machine's memory; nothing is allocated for
            such a file.
    """
    source = Path(path)
    _check_archive(source)
    try:
        with np.load(source, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, TypeError, AttributeError, MemoryError) as error:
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
            log_odds = arrays["occupancy_log_odds"]
            observed = arrays["occupancy_observed"]
            swept = arrays["occupancy_swept"]
            if log_odds.dtype != np.float32:
                raise BeliefFileError(f"{str(source)!r}: log-odds array has dtype {log_odds.dtype}, expected float32")
            # Before the grid allocates its own arrays: the header's grid is the size of the arrays the file holds.
            for array_name, array in (("log-odds", log_odds), ("observed", observed), ("swept", swept)):
                if tuple(array.shape) != tuple(grid.shape):
                    raise BeliefFileError(
                        f"{str(source)!r} is damaged: its header's grid has shape {tuple(grid.shape)}, its "
                        f"{array_name} array {tuple(array.shape)}"
                    )
            occupancy = OccupancyGrid(
                grid,
                prior=description["prior"],
                sensor_model=SensorModel(**description["sensor_model"]),
                swept_occupancy=description["swept_occupancy"],
            )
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
    except (
        KeyError,
        TypeError,
        ValueError,
        AttributeError,
        UnicodeDecodeError,
        IndexError,
        OverflowError,
        MemoryError,
    ) as error:
        raise BeliefFileError(f"{str(source)!r} is damaged: {type(error).__name__}: {error}") from None
    return SavedBelief(occupancy=occupancy, beliefs=beliefs)
