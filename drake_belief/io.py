"""Saving and loading an occupancy grid and object beliefs, without loss.

One ``.npz`` file (numpy's zip of arrays, read with ``allow_pickle=False``, so a
file cannot run code) holds the grid's float32 log-odds, observed and swept
masks, every belief's footprints, probabilities, poses and types, and a JSON
header with the grid geometry, the sensor model and the labels. Files are
written to a temporary file beside the target, flushed to disk, and renamed over
it, so a crash mid-write leaves either the old file or the new one, never a
broken one (at worst a stray ``.<name>.*.tmp`` file beside it). A write-protected
file is not replaced unless asked (``overwrite=True``).

:func:`load_belief` checks the zip entries, every array's ``.npy`` header
(shape and dtype) against the file's JSON header and the whole against the
machine's memory before it decompresses any array: a damaged or crafted file
(truncated, bits flipped, a zip bomb, labels nested thousands of levels deep)
raises BeliefFileError, quickly and without allocating more than it truthfully
holds; never MemoryError, zlib.error or RecursionError.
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

from drake_belief._workspace import available_memory_bytes
from drake_belief.belief import ObjectBelief
from drake_belief.errors import BeliefFileError, InvalidParameterError, InvalidTypeError
from drake_belief.grid import OccupancyGrid
from drake_belief.sensor_model import SensorModel
from drake_belief.voxel_grid import VoxelGrid

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MAX_HEADER_BYTES",
    "MAX_LABEL_DEPTH",
    "SavedBelief",
    "load_belief",
    "save_belief",
]

FORMAT_NAME = "drake-belief"
FORMAT_VERSION = 1
MAX_LABEL_DEPTH = 32  # tuples / lists in a label may nest this deep (saved and loaded)
MAX_HEADER_BYTES = 1 << 28  # the JSON header (geometry, sensor model, labels): 256 MiB at most
_MAX_MEMBERS = 1 << 16  # zip entries a file may have (the header and at most five arrays per belief)
_MAX_DEFLATE_RATIO = 1100  # deflate gives at most about 1032 bytes per compressed byte


@dataclass
class SavedBelief:
    """What :func:`load_belief` returns."""

    occupancy: OccupancyGrid | None
    beliefs: list[ObjectBelief]


def _encode_label(label, where: str, depth: int = 0):
    if isinstance(label, np.generic):
        label = label.item()
    if label is None or isinstance(label, (str, bool, int, float)):
        return label
    if isinstance(label, (tuple, list)):
        if depth >= MAX_LABEL_DEPTH:
            raise InvalidParameterError(
                f"label of {where} cannot be saved: it nests tuples / lists more than {MAX_LABEL_DEPTH} levels deep"
            )
        kind = "tuple" if isinstance(label, tuple) else "list"
        return {kind: [_encode_label(v, where, depth + 1) for v in label]}
    raise InvalidTypeError(
        f"label {label!r} of {where} cannot be saved: labels must be str, int, float, bool, None "
        "or tuples / lists of these"
    )


def _decode_label(value: Any, name: str, depth: int) -> Any:
    if value is None or isinstance(value, (str, bool, int, float)):
        return value
    if isinstance(value, dict) and len(value) == 1 and ("tuple" in value or "list" in value):
        items = value.get("tuple", value.get("list"))
        if not isinstance(items, list):
            raise BeliefFileError(f"{name} is damaged: unknown label encoding {str(value)[:80]!r}")
        if depth >= MAX_LABEL_DEPTH:
            raise BeliefFileError(f"{name} is damaged: a label nests more than {MAX_LABEL_DEPTH} levels deep")
        decoded = [_decode_label(v, name, depth + 1) for v in items]
        return tuple(decoded) if "tuple" in value else decoded
    raise BeliefFileError(f"{name} is damaged: unknown label encoding {str(value)[:80]!r}")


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
        InvalidTypeError: a label that cannot be stored, a ``path`` that is not
            a str or path, ``beliefs`` that is not a sequence of ObjectBelief (a
            dense belief: save ``belief.to_object_belief()``); nothing is written.
        FootprintOutOfGridError: with ``occupancy``, a footprint outside its grid
            (nothing is written).
        InvalidParameterError: ``overwrite`` is not None, True or False; an empty
            ``path`` (or one naming no file); labels nested more than
            :data:`MAX_LABEL_DEPTH` levels, or labels and names over
            :data:`MAX_HEADER_BYTES` (nothing is written).
        PermissionError: the target is write-protected and ``overwrite`` is not True.
        FileExistsError: the target exists and ``overwrite`` is False.
        IsADirectoryError: the target is a directory (or another non-file).
    """
    if overwrite is not None and not isinstance(overwrite, bool):
        raise InvalidParameterError(f"overwrite must be None, True or False, got {overwrite!r}")
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidTypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    target = Path(path)
    if not str(path) or not target.name or target.name in (".", ".."):
        raise InvalidParameterError(f"path must name a file, got {str(path)!r}")
    if isinstance(beliefs, ObjectBelief) or not isinstance(beliefs, Sequence):
        raise InvalidTypeError(
            f"beliefs must be a sequence (list or tuple) of ObjectBelief, got {type(beliefs).__name__}"
            + (" (pass [belief])" if isinstance(beliefs, ObjectBelief) else "")
        )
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
            hint = (
                ": a dense belief is saved as explicit hypotheses, belief.to_object_belief()"
                if callable(getattr(belief, "to_object_belief", None))
                else ""
            )
            raise InvalidTypeError(f"beliefs[{i}] must be an ObjectBelief, got {type(belief).__name__}{hint}")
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
    header_bytes = json.dumps(header).encode("utf-8")
    if len(header_bytes) > MAX_HEADER_BYTES:
        raise InvalidParameterError(
            f"the labels and names take {len(header_bytes)} bytes, more than a file's header may hold "
            f"({MAX_HEADER_BYTES}): shorter labels, or fewer hypotheses"
        )
    arrays["header"] = np.frombuffer(header_bytes, dtype=np.uint8)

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
    """Memory a load may use: what the machine can still give (physical memory when that is unknown)."""
    available = available_memory_bytes()
    if available is not None:
        return available
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return 1 << 62


@dataclass(frozen=True)
class _Member:
    """One array of the archive, as its zip entry and its .npy header describe it (nothing decompressed past that)."""

    info: zipfile.ZipInfo
    shape: tuple[int, ...]
    dtype: np.dtype


def _read_npy_header(archive: zipfile.ZipFile, info: zipfile.ZipInfo, name: str) -> _Member:
    """Reads only the .npy header of one member (a few hundred bytes) and checks it against the zip entry."""
    if info.compress_type == zipfile.ZIP_STORED:
        if info.compress_size != info.file_size:
            raise BeliefFileError(
                f"{name} is damaged: member {info.filename!r} is stored with {info.compress_size} bytes "
                f"but claims {info.file_size}"
            )
    elif info.compress_type == zipfile.ZIP_DEFLATED:
        if info.file_size > _MAX_DEFLATE_RATIO * info.compress_size + 1024:
            raise BeliefFileError(
                f"{name} is damaged: member {info.filename!r} claims {info.file_size} bytes from "
                f"{info.compress_size} compressed bytes, more than deflate can give"
            )
    else:
        raise BeliefFileError(
            f"{name} is not a drake-belief file: member {info.filename!r} uses zip compression method "
            f"{info.compress_type} (drake-belief writes deflate or stored members)"
        )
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
    shape = tuple(int(n) for n in shape)
    claimed = math.prod(shape) * dtype.itemsize
    if header_bytes + claimed != info.file_size:
        raise BeliefFileError(
            f"{name} is damaged: array {info.filename!r} of shape {shape} and dtype {dtype} "
            f"needs {claimed} bytes, but the file holds {info.file_size - header_bytes}"
        )
    return _Member(info, shape, dtype)


def _check_member(name: str, member: _Member, shape: tuple[int, ...], kinds: str, what: str) -> None:
    """The member's header must give ``shape`` and a dtype of one of ``kinds`` (numpy kind letters), at most 8 bytes."""
    if member.dtype.kind not in kinds or member.dtype.itemsize > 8 or member.dtype.fields is not None:
        raise BeliefFileError(f"{name} is damaged: array {member.info.filename!r} ({what}) has dtype {member.dtype}")
    if member.shape != shape:
        raise BeliefFileError(
            f"{name} is damaged: array {member.info.filename!r} of shape {member.shape} and dtype {member.dtype}: "
            f"its header's {what} needs shape {shape}"
        )


def _read_member(archive: zipfile.ZipFile, member: _Member) -> np.ndarray:
    """Decompresses one member whose header was checked (into an array of exactly the checked size)."""
    with archive.open(member.info) as stream:
        return np.lib.format.read_array(stream, allow_pickle=False)


def _open_archive(source: Path, name: str) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(source)
    except (FileNotFoundError, PermissionError):
        raise
    except Exception as error:  # BadZipFile, OSError, ValueError, EOFError, NotImplementedError, struct.error, ...
        raise BeliefFileError(f"{name} is not a drake-belief file (not an .npz archive: {error})") from None


def _members(archive: zipfile.ZipFile, name: str) -> dict[str, _Member]:
    """Every member's .npy header, checked against its zip entry; their sizes together against the memory."""
    infos = archive.infolist()
    if len(infos) > _MAX_MEMBERS:
        raise BeliefFileError(f"{name} is not a drake-belief file ({len(infos)} members)")
    members: dict[str, _Member] = {}
    for info in infos:
        if not info.filename.endswith(".npy"):
            raise BeliefFileError(f"{name} is not a drake-belief file (member {info.filename!r})")
        key = info.filename[: -len(".npy")]
        if key in members:
            raise BeliefFileError(f"{name} is damaged: member {info.filename!r} appears twice")
        members[key] = _read_npy_header(archive, info, name)
    total = sum(math.prod(m.shape) * m.dtype.itemsize for m in members.values())
    memory = _memory_bytes()
    if total > memory:
        raise BeliefFileError(
            f"{name} claims {total} bytes of arrays, more than this machine's memory ({memory} bytes)"
        )
    return members


def _read_header(archive: zipfile.ZipFile, members: dict[str, _Member], name: str) -> dict:
    header_member = members.get("header")
    if header_member is None:
        raise BeliefFileError(f"{name} is not a drake-belief file (no header)")
    if header_member.dtype != np.uint8 or len(header_member.shape) != 1:
        raise BeliefFileError(f"{name} is not a drake-belief file (its header has dtype {header_member.dtype})")
    if header_member.shape[0] > MAX_HEADER_BYTES:
        raise BeliefFileError(
            f"{name} is damaged: its header claims {header_member.shape[0]} bytes (at most {MAX_HEADER_BYTES})"
        )
    text = _read_member(archive, header_member).tobytes()
    try:
        header = json.loads(text.decode("utf-8"))
    except RecursionError:
        raise BeliefFileError(f"{name} is damaged: its header is nested too deeply") from None
    except (UnicodeDecodeError, ValueError) as error:
        raise BeliefFileError(f"{name} is damaged: its header is not JSON ({error})") from None
    if not isinstance(header, dict):
        raise BeliefFileError(f"{name} is not a drake-belief file (its header is not an object)")
    if header.get("format") != FORMAT_NAME:
        raise BeliefFileError(f"{name} is not a drake-belief file (format {header.get('format')!r})")
    if header.get("version") != FORMAT_VERSION:
        raise BeliefFileError(f"{name} has unsupported format version {header.get('version')!r}")
    occupancy, beliefs = header.get("occupancy"), header.get("beliefs")
    if not (occupancy is None or isinstance(occupancy, dict)) or not isinstance(beliefs, list):
        raise BeliefFileError(f"{name} is damaged: its header's occupancy or beliefs are malformed")
    for i, description in enumerate(beliefs):
        if (
            not isinstance(description, dict)
            or not isinstance(description.get("labels"), list)
            or not isinstance(description.get("has_poses"), bool)
            or not isinstance(description.get("has_types"), bool)
            or not (description.get("name") is None or isinstance(description.get("name"), str))
        ):
            raise BeliefFileError(f"{name} is damaged: its header's belief {i} is malformed")
    return header


def _expected_members(header: dict, grid: VoxelGrid | None, name: str) -> dict[str, tuple[tuple[int, ...], str, str]]:
    """What the header says the archive holds: member -> (shape, dtype kinds, what); footprint indices excepted."""
    expected: dict[str, tuple[tuple[int, ...], str, str]] = {}
    if grid is not None:
        shape = tuple(grid.shape)
        expected["occupancy_log_odds"] = (shape, "f", "grid")
        expected["occupancy_observed"] = (shape, "b", "grid")
        expected["occupancy_swept"] = (shape, "b", "grid")
    for i, description in enumerate(header["beliefs"]):
        count = len(description["labels"])
        expected[f"belief{i}_offsets"] = ((count + 1,), "iu", f"belief {i}'s {count} hypotheses")
        expected[f"belief{i}_probabilities"] = ((count,), "f", f"belief {i}'s {count} hypotheses")
        if description["has_poses"]:
            expected[f"belief{i}_poses"] = ((count, 4, 4), "f", f"belief {i}'s {count} hypotheses")
        if description["has_types"]:
            expected[f"belief{i}_types"] = ((count,), "iu", f"belief {i}'s {count} hypotheses")
    return expected


def _load(source: Path, name: str) -> SavedBelief:
    with _open_archive(source, name) as archive:
        members = _members(archive, name)
        header = _read_header(archive, members, name)
        grid = None
        if header["occupancy"] is not None:
            grid = VoxelGrid.from_dict(header["occupancy"]["grid"])
        # Every array's shape and dtype against the header, before any array is decompressed.
        expected = _expected_members(header, grid, name)
        index_keys = {f"belief{i}_indices" for i in range(len(header["beliefs"]))}
        unknown = sorted(set(members) - set(expected) - index_keys - {"header"})
        missing = sorted((set(expected) | index_keys) - set(members))
        if unknown or missing:
            raise BeliefFileError(
                f"{name} is damaged: " + (f"unexpected arrays {unknown}" if unknown else f"missing arrays {missing}")
            )
        if grid is not None:
            log_odds = members["occupancy_log_odds"]
            if log_odds.dtype != np.float32:
                raise BeliefFileError(f"{name}: log-odds array has dtype {log_odds.dtype}, expected float32")
            for key in ("occupancy_log_odds", "occupancy_observed", "occupancy_swept"):
                if members[key].shape != tuple(grid.shape):
                    raise BeliefFileError(
                        f"{name} is damaged: its header's grid has shape {tuple(grid.shape)}, its "
                        f"array {key!r} {members[key].shape}"
                    )
        for key, (shape, kinds, what) in expected.items():
            _check_member(name, members[key], shape, kinds, what)
        for key in index_keys:
            if len(members[key].shape) != 1 or members[key].dtype.kind not in "iu" or members[key].dtype.itemsize > 8:
                raise BeliefFileError(
                    f"{name} is damaged: array {key + '.npy'!r} has shape {members[key].shape} and dtype "
                    f"{members[key].dtype}"
                )

        occupancy = None
        if grid is not None:
            settings = header["occupancy"]
            assert isinstance(settings, dict), "_read_header checked it"
            log_odds = _read_member(archive, members["occupancy_log_odds"])
            observed = _read_member(archive, members["occupancy_observed"])
            swept = _read_member(archive, members["occupancy_swept"])
            occupancy = OccupancyGrid(
                grid,
                prior=settings["prior"],
                sensor_model=SensorModel(**settings["sensor_model"]),
                swept_occupancy=settings["swept_occupancy"],
            )
            occupancy.set_log_odds(log_odds, observed=observed)  # rejects NaN and bad shapes
            occupancy.set_swept(swept)
        beliefs = []
        for i, description in enumerate(header["beliefs"]):
            offsets = _read_member(archive, members[f"belief{i}_offsets"])
            count = members[f"belief{i}_indices"].shape[0]
            if offsets.shape[0] == 0 or int(offsets[-1]) != count:
                raise BeliefFileError(
                    f"{name} is damaged: belief {i}'s footprint offsets end at "
                    f"{int(offsets[-1]) if offsets.shape[0] else None}, its indices array holds {count}"
                )
            labels = [_decode_label(v, name, 0) for v in description["labels"]]
            beliefs.append(
                ObjectBelief.from_flat(
                    _read_member(archive, members[f"belief{i}_indices"]),
                    offsets,
                    _read_member(archive, members[f"belief{i}_probabilities"]),
                    labels=labels,
                    name=description["name"],
                    poses=_read_member(archive, members[f"belief{i}_poses"]) if description["has_poses"] else None,
                    types=_read_member(archive, members[f"belief{i}_types"]) if description["has_types"] else None,
                    grid=grid,
                )
            )
    return SavedBelief(occupancy=occupancy, beliefs=beliefs)


def load_belief(path: str | os.PathLike) -> SavedBelief:
    """Read a file written by :func:`save_belief`.

    The file is checked before anything large is decompressed: the zip entries'
    sizes (against what their compression can give), every array's ``.npy``
    header (shape and dtype) against the file's JSON header (the grid's shape,
    each belief's hypothesis count) and the whole against the memory the machine
    can still give; labels may nest at most :data:`MAX_LABEL_DEPTH` levels. So a
    damaged or hostile file is refused quickly, allocating no more than what it
    truthfully holds.

    Raises:
        InvalidTypeError: ``path`` is not a str or path.
        FileNotFoundError: no such file.
        PermissionError: the file cannot be read.
        BeliefFileError: anything else: the file is not a drake-belief file (an
            ``.npy`` file, another archive), is damaged (truncated, bits flipped,
            crafted headers), or claims arrays or a grid larger than it holds or
            than the machine's memory.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidTypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    source = Path(path)
    name = repr(str(source))
    try:
        return _load(source, name)
    except (BeliefFileError, FileNotFoundError, PermissionError):
        raise
    except RecursionError:
        raise BeliefFileError(f"{name} is damaged: it is nested too deeply") from None
    except Exception as error:  # zlib.error, NotImplementedError, BadZipFile, EOFError, a rejected value, ...
        raise BeliefFileError(f"{name} is damaged: {type(error).__name__}: {error}") from None
