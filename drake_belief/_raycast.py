"""Ray-casting kernels of the sensor integration (private; arrays in, cell lists out, no grid object).

Coordinates are in grid units (cell (i, j, k) is [i, i+1) x [j, j+1) x [k, k+1)).
The traversal is Amanatides and Woo's ("A Fast Voxel Traversal Algorithm for
Ray Tracing", Eurographics 1987), the one in OctoMap's ``computeRayKeys``, with
OctoMap's tie-breaking and end test, clipped to the grid.

One scan's marks live in a per-cell byte array ``marks`` and per-chunk dirty
flags (all zero on entry and on return): :func:`mark_scan` marks every cell a
cast ray crosses before its end cell free (1), then the end cells of uncut rays
occupied (2, over free), flagging each marked cell's chunk of 64 consecutive
cells; it then collects the marked cells from the flagged chunks into two
lists (hits, frees), each cell once, and clears what it marked (reading the
marks eight at a time, skipping empty words). So "each cell
once per scan, occupied wins" (OctoMap's free set minus its occupied set)
costs write-only stores in the traversal, and the scan's cost depends on the
cells it touches, not on the size of the grid (but for reading the flags of
the x-slab that the scan's bounding box spans, one byte per 64 cells, eight
at a time).

Every traversal loop is bounded by the grid's size (a ray crosses at most
``nx + ny + nz`` cells of a box), and a ray whose end lies outside the grid is
shortened, exactly (a power-of-two scale of its direction), before casting, so
that no step underflows.

With an OctoMap frame (:func:`octomap_frame`, for ``every_ray=True``), a ray
whose end lies on or within rounding of a cell boundary is cast by
:func:`_cast_ray_octomap` in OctoMap's own arithmetic (there rounding decides
the last free cells); other rays, and the default path, as above.

:func:`mark_scan_threaded` casts one scan's rays in several threads at once
(:func:`plan_scan` splits them into consecutive parts of about equal estimated
work; :func:`cast_part` casts one part, without the GIL): the threads share the
marks and the dirty flags, where the casting only ever stores 1, and the hit
marks and the collection run after every part has finished, so the result does
not depend on the thread count.
"""

from __future__ import annotations

import math

import numpy as np

from drake_belief._jit import njit
from drake_belief._threads import run_shared
from drake_belief.camera import INVALID, NO_RETURN, NO_RETURN_CARVED, RETURN, pixel_point

# A ray whose end is outside the grid and farther than this (grid units, per axis) is scaled down to about it.
_LONG_RAY = 2.0**40


@njit
def to_units(x, y, z, scale, shift, aligned, grid_origin):
    """One point in grid units (:meth:`drake_belief.voxel_grid.VoxelGrid.to_units`)."""
    if aligned:
        return x * scale - shift[0], y * scale - shift[1], z * scale - shift[2]
    return (x - grid_origin[0]) * scale, (y - grid_origin[1]) * scale, (z - grid_origin[2]) * scale


@njit
def length3(dx, dy, dz):
    """Euclidean length, without overflow for huge finite components."""
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    if math.isfinite(length):
        return length
    scale = max(abs(dx), max(abs(dy), abs(dz)))
    dx, dy, dz = dx / scale, dy / scale, dz / scale
    return scale * math.sqrt(dx * dx + dy * dy + dz * dz)


@njit
def points_to_rays(points, origin, max_range, scale, shift, aligned, grid_origin, free_only):
    """Finite points as ray ends in grid units, cut at max range (OctoMap's ``computeUpdate``).

    Rows with a NaN or +-inf coordinate are dropped; a point flagged in
    ``free_only`` ((N,) bool) is a ray cut where it ends (counted as cut).
    Returns (ends, cut, number cut).
    """
    n = points.shape[0]
    ends = np.empty((n, 3), dtype=np.float64)
    cut = np.zeros(n, dtype=np.bool_)
    ox, oy, oz = origin[0], origin[1], origin[2]
    count = 0
    num_cut = 0
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        # The ray-end rule (written out here and in pixels_to_rays: as a called function, numba compiled it
        # much slower).
        is_cut = False
        if max_range > 0.0:
            dx, dy, dz = x - ox, y - oy, z - oz
            length = length3(dx, dy, dz)
            if length > max_range:  # OctoMap keeps (p - origin).norm() <= maxrange
                x = ox + dx / length * max_range
                y = oy + dy / length * max_range
                z = oz + dz / length * max_range
                is_cut = True
        if free_only[i]:
            is_cut = True
        ux, uy, uz = to_units(x, y, z, scale, shift, aligned, grid_origin)
        if not (math.isfinite(ux) and math.isfinite(uy) and math.isfinite(uz)):
            continue  # finite, but beyond 1e308 grid cells: as good as infinite
        ends[count, 0], ends[count, 1], ends[count, 2] = ux, uy, uz
        cut[count] = is_cut
        num_cut += is_cut
        count += 1
    return ends[:count], cut[:count], num_cut


@njit
def pixels_to_rays(
    depth, x_scale, y_scale, R_WC, p_WC, no_return_range, max_range, scale, shift, aligned, grid_origin, free_only
):
    """A depth image's pixels as ray ends in grid units (:func:`drake_belief.camera.pixel_point`, then as points).

    A no-return pixel carved to ``no_return_range`` is a ray cut where it ends;
    so is a return pixel flagged in ``free_only`` ((height, width) bool, counted as cut).
    Returns (ends, cut, counts) with counts = (too close, invalid, no return,
    cut at max range, no return carved); a finite depth beyond 1e308 cells
    counts as invalid.
    """
    height, width = depth.shape
    n = height * width
    ends = np.empty((n, 3), dtype=np.float64)
    cut = np.zeros(n, dtype=np.bool_)
    counts = np.zeros(5, dtype=np.int64)
    ox, oy, oz = p_WC[0], p_WC[1], p_WC[2]
    count = 0
    for row in range(height):
        for column in range(width):
            kind, x, y, z = pixel_point(
                np.float64(depth[row, column]), x_scale[column], y_scale[row], R_WC, ox, oy, oz, no_return_range
            )
            if kind != RETURN and kind != NO_RETURN_CARVED:
                counts[kind] += 1
                continue
            carved = kind == NO_RETURN_CARVED
            if carved:
                counts[NO_RETURN] += 1
            # The ray-end rule of points_to_rays; a carved ray is cut where it ends.
            is_cut = False
            if max_range > 0.0 and not carved:
                dx, dy, dz = x - ox, y - oy, z - oz
                length = length3(dx, dy, dz)
                if length > max_range:
                    x = ox + dx / length * max_range
                    y = oy + dy / length * max_range
                    z = oz + dz / length * max_range
                    is_cut = True
            if free_only[row, column] and not carved:
                is_cut = True
            ux, uy, uz = to_units(x, y, z, scale, shift, aligned, grid_origin)
            if not (math.isfinite(ux) and math.isfinite(uy) and math.isfinite(uz)):
                if not carved:
                    counts[INVALID] += 1  # a finite depth beyond 1e308 grid cells: as good as invalid
                continue
            ends[count, 0], ends[count, 1], ends[count, 2] = ux, uy, uz
            cut[count] = is_cut or carved
            if carved:
                counts[4] += 1
            elif is_cut:
                counts[3] += 1
            count += 1
    return ends[:count], cut[:count], counts


@njit(inline="always")
def _axis_start(k, o, d):
    """Amanatides-Woo set-up along one axis: step, t of the first boundary, t per cell (1e300: never)."""
    if d > 0.0:
        return 1, (k + 1.0 - o) / d, 1.0 / d
    if d < 0.0:
        return -1, (k - o) / d, -1.0 / d
    return 0, 1e300, 1e300


# A scan flags the chunks of 2**CHUNK_BITS consecutive flat cells that it marks, so that collecting the marks
# reads the flagged chunks only (and the flags, 1/512 byte per cell, 8 at a time).
CHUNK_BITS = 6
# A scan whose x-slab has at most this many times as many cells as its rays may cross reads the slab directly.
_DENSE_SLAB = 4.0


@njit(inline="always")
def _cast_ray(ox, oy, oz, ex, ey, ez, nx, ny, nz, marks, dirty, flag_chunks):
    """Mark the free cells of one ray (OctoMap's ``computeRayKeys``, clipped to the grid).

    The cells from the origin's up to, not including, the end point's get
    ``marks[flat] = 1`` and their chunk's dirty flag (plain stores, no loads:
    the hot loop's memory traffic is write-only).
    """
    dx = ex - ox
    dy = ey - oy
    dz = ez - oz
    if 0.0 <= ex < nx and 0.0 <= ey < ny and 0.0 <= ez < nz:
        kex = int(math.floor(ex))
        key = int(math.floor(ey))
        kez = int(math.floor(ez))
    else:
        # End cell: a sentinel outside the grid when the end is outside (the ray then stops where it leaves
        # the grid). A long ray leaving the grid: the same ray, shorter by a power of two (exact), so that
        # the t steps stay normal numbers.
        kex = -2
        key = -2
        kez = -2
        longest = max(abs(dx), max(abs(dy), abs(dz)))
        if longest > _LONG_RAY:
            exponent = math.frexp(longest / _LONG_RAY)[1]
            dx = math.ldexp(dx, -exponent)
            dy = math.ldexp(dy, -exponent)
            dz = math.ldexp(dz, -exponent)
    origin_inside = 0.0 <= ox < nx and 0.0 <= oy < ny and 0.0 <= oz < nz
    if origin_inside:
        kx = int(math.floor(ox))
        ky = int(math.floor(oy))
        kz = int(math.floor(oz))
        if kx == kex and ky == key and kz == kez:
            return
    else:
        # Clip the segment to the grid box [0, n]^3 (slab method) and start in the entry cell.
        t_enter = 0.0
        t_exit = 1.0
        for axis in range(3):
            if axis == 0:
                o, d, n = ox, dx, nx
            elif axis == 1:
                o, d, n = oy, dy, ny
            else:
                o, d, n = oz, dz, nz
            if d == 0.0:
                if o < 0.0 or o >= n:
                    return
            else:
                ta = (0.0 - o) / d
                tb = (n - o) / d
                if ta > tb:
                    ta, tb = tb, ta
                t_enter = max(t_enter, ta)
                t_exit = min(t_exit, tb)
        if not t_enter < t_exit:  # also NaN
            return
        kx = min(max(int(math.floor(ox + t_enter * dx)), 0), nx - 1)
        ky = min(max(int(math.floor(oy + t_enter * dy)), 0), ny - 1)
        kz = min(max(int(math.floor(oz + t_enter * dz)), 0), nz - 1)
        if kx == kex and ky == key and kz == kez:
            return
    # Initialisation (parameter t along the segment, 0 at the origin, 1 at the end).
    sx, tmx, tdx = _axis_start(kx, ox, dx)
    sy, tmy, tdy = _axis_start(ky, oy, dy)
    sz, tmz, tdz = _axis_start(kz, oz, dz)
    stride_x = ny * nz
    flat = (kx * ny + ky) * nz + kz
    marks[flat] = 1
    if flag_chunks:
        dirty[flat >> CHUNK_BITS] = 1
    # Incremental phase: OctoMap's loop, with its tie-breaking, plus the grid border; a ray crosses at most
    # nx + ny + nz cells of the grid, so the loop is bounded whatever the arithmetic.
    for _ in range(nx + ny + nz):
        if tmx < tmy:
            if tmx < tmz:
                kx += sx
                if kx < 0 or kx >= nx:
                    return
                tmx += tdx
                flat += sx * stride_x
            else:
                kz += sz
                if kz < 0 or kz >= nz:
                    return
                tmz += tdz
                flat += sz
        else:
            if tmy < tmz:
                ky += sy
                if ky < 0 or ky >= ny:
                    return
                tmy += tdy
                flat += sy * nz
            else:
                kz += sz
                if kz < 0 or kz >= nz:
                    return
                tmz += tdz
                flat += sz
        if kx == kex and ky == key and kz == kez:
            return
        # The ray ends inside the current cell (OctoMap: dist_from_origin > length).
        if min(tmx, min(tmy, tmz)) > 1.0:
            return
        marks[flat] = 1
        if flag_chunks:
            dirty[flat >> CHUNK_BITS] = 1


# An OctoMap frame (see :func:`octomap_frame`): a ray whose end lies within this many cells (plus
# _NEAR_BOUNDARY_PER_CELL per cell of its length) of a cell boundary is cast in OctoMap's own arithmetic.
_NEAR_BOUNDARY = 1e-4
_NEAR_BOUNDARY_PER_CELL = 1e-5
# ... when it is at most this many times nx + ny + nz cells long (it is cast from the sensor, in the grid or not).
_OCTOMAP_CAST_LENGTH = 4.0
_DOUBLE_MAX = 1.7976931348623157e308
NO_FRAME = np.zeros(0)


def octomap_frame(scale: float, shift: np.ndarray, aligned: bool, resolution: float) -> np.ndarray:
    """The grid's OctoMap frame for the casting kernels: (1 / resolution, origin key (3), resolution).

    Empty (:data:`NO_FRAME`) when the grid's origin is not a multiple of its
    resolution: its cells are then not OctoMap's voxels.
    """
    if not aligned:
        return NO_FRAME
    return np.array([scale, shift[0], shift[1], shift[2], resolution], dtype=np.float64)


@njit(inline="always")
def _near_boundary(x, length):
    fraction = x - math.floor(x)
    return min(fraction, 1.0 - fraction) <= _NEAR_BOUNDARY + _NEAR_BOUNDARY_PER_CELL * length


@njit
def _cast_ray_octomap(ox, oy, oz, ex, ey, ez, nx, ny, nz, marks, dirty, flag_chunks, frame):  # pragma: no cover
    """OctoMap's ``computeRayKeys`` in its own arithmetic, marking the cells in the grid; False if not cast.

    A ray that ends on (or within rounding of) a cell boundary, a face, an
    edge or a corner, has its last cells decided by rounding: OctoMap's
    float32 points, direction and length, its float32 half cell, and its
    double steps. This repeats them operation for operation (from the
    points back in world coordinates, float32 as OctoMap stores them), so
    such a ray frees exactly OctoMap's cells. It is cast from the sensor's
    cell whether or not that is in the grid, so only rays up to
    ``_OCTOMAP_CAST_LENGTH * (nx + ny + nz)`` cells long are cast here (and a
    zero-length direction is left to :func:`_cast_ray`).
    """
    scale, resolution = frame[0], frame[4]
    kx, ky, kz = int(math.floor(ox)), int(math.floor(oy)), int(math.floor(oz))
    kex, key, kez = int(math.floor(ex)), int(math.floor(ey)), int(math.floor(ez))
    if kx == kex and ky == key and kz == kez:
        return True
    # World coordinates as OctoMap's point3d holds them (float32), from grid units: x = (u + shift) / scale.
    wox = np.float32((ox + frame[1]) / scale)
    woy = np.float32((oy + frame[2]) / scale)
    woz = np.float32((oz + frame[3]) / scale)
    dx = np.float32((ex + frame[1]) / scale) - wox
    dy = np.float32((ey + frame[2]) / scale) - woy
    dz = np.float32((ez + frame[3]) / scale) - woz
    length = np.float32(math.sqrt(np.float64(dx * dx + dy * dy + dz * dz)))
    if not (length > 0.0 and math.isfinite(length)):
        return False
    dx, dy, dz = dx / length, dy / length, dz / length
    half = np.float64(np.float32(resolution * 0.5))
    sx, tmx, tdx = _octomap_axis(kx + int(frame[1]), np.float64(wox), np.float64(dx), resolution, half)
    sy, tmy, tdy = _octomap_axis(ky + int(frame[2]), np.float64(woy), np.float64(dy), resolution, half)
    sz, tmz, tdz = _octomap_axis(kz + int(frame[3]), np.float64(woz), np.float64(dz), resolution, half)
    if 0 <= kx < nx and 0 <= ky < ny and 0 <= kz < nz:
        flat = (kx * ny + ky) * nz + kz
        marks[flat] = 1
        if flag_chunks:
            dirty[flat >> CHUNK_BITS] = 1
    for _ in range(abs(kex - kx) + abs(key - ky) + abs(kez - kz) + 3):
        if tmx < tmy:
            if tmx < tmz:
                kx += sx
                tmx += tdx
            else:
                kz += sz
                tmz += tdz
        elif tmy < tmz:
            ky += sy
            tmy += tdy
        else:
            kz += sz
            tmz += tdz
        if kx == kex and ky == key and kz == kez:
            break
        if min(tmx, min(tmy, tmz)) > length:
            break
        if 0 <= kx < nx and 0 <= ky < ny and 0 <= kz < nz:
            flat = (kx * ny + ky) * nz + kz
            marks[flat] = 1
            if flag_chunks:
                dirty[flat >> CHUNK_BITS] = 1
    return True


@njit(inline="always")
def _octomap_axis(k, w, d, resolution, half):
    """OctoMap's set-up along one axis: step, tMax from the voxel border, tDelta (DBL_MAX: never)."""
    if d > 0.0 or d < 0.0:
        step = 1 if d > 0.0 else -1
        border = (np.float64(k) + 0.5) * resolution + step * half  # keyToCoord, plus the float32 half cell
        return step, (border - w) / d, resolution / abs(d)
    return 0, _DOUBLE_MAX, _DOUBLE_MAX


@njit(nogil=True)
def _cast_rays(origin, ends, rays, nx, ny, nz, marks, dirty, flag_chunks):
    """:func:`_cast_ray` for each listed ray (a function of its own: numba compiles the loop better so)."""
    ox, oy, oz = origin[0], origin[1], origin[2]
    for position in range(rays.shape[0]):
        r = rays[position]
        _cast_ray(ox, oy, oz, ends[r, 0], ends[r, 1], ends[r, 2], nx, ny, nz, marks, dirty, flag_chunks)


@njit(nogil=True)
def _cast_rays_octomap(origin, ends, rays, nx, ny, nz, marks, dirty, flag_chunks, frame):
    """:func:`_cast_rays`, but a ray ending near a cell boundary is cast by :func:`_cast_ray_octomap`.

    A loop of its own, so that :func:`_cast_rays` (the default path) compiles as it would without it.
    """
    ox, oy, oz = origin[0], origin[1], origin[2]
    longest = _OCTOMAP_CAST_LENGTH * (nx + ny + nz)
    for position in range(rays.shape[0]):
        r = rays[position]
        ex, ey, ez = ends[r, 0], ends[r, 1], ends[r, 2]
        cells = abs(ex - ox) + abs(ey - oy) + abs(ez - oz)
        if (
            cells <= longest
            and (_near_boundary(ex, cells) or _near_boundary(ey, cells) or _near_boundary(ez, cells))
            and _cast_ray_octomap(ox, oy, oz, ex, ey, ez, nx, ny, nz, marks, dirty, flag_chunks, frame)
        ):
            continue
        _cast_ray(ox, oy, oz, ex, ey, ez, nx, ny, nz, marks, dirty, flag_chunks)


def dirty_flags(num_cells: int) -> np.ndarray:
    """A zeroed dirty-flag array for :func:`mark_scan` (one byte per chunk, a whole number of 8-byte words)."""
    chunks = (num_cells + (1 << CHUNK_BITS) - 1) >> CHUNK_BITS
    return np.zeros((chunks + 7) // 8 * 8, dtype=np.uint8)


@njit(nogil=True)
def plan_scan(origin, ends, rays, shape, parts):
    """Where one scan's marks lie, how to collect them, and its rays in ``parts`` parts of about equal work.

    Returns (begin, end, flag_chunks, bounds, total visits): every marked cell lies in the
    x-slab ``[begin, end)`` of flat indices that the scan's bounding box spans;
    ``flag_chunks`` says whether the casting flags the chunks it marks (a
    sparse scan) or the slab is read directly (a dense one: the slab within
    ``_DENSE_SLAB`` times the cells the rays may cross); part ``p`` casts
    ``rays[bounds[p]:bounds[p + 1]]``, the parts consecutive and of about
    equal estimated cell visits.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    ox, oy, oz = origin[0], origin[1], origin[2]
    low_x = high_x = ox
    for r in range(ends.shape[0]):
        low_x, high_x = min(low_x, ends[r, 0]), max(high_x, ends[r, 0])
    begin = 0
    end = nx * ny * nz
    if math.isfinite(low_x) and math.isfinite(high_x):  # (a NaN origin, which validation refuses: all cells)
        begin = int(min(max(math.floor(low_x) - 1.0, 0.0), nx - 1.0)) * ny * nz
        end = (int(min(max(math.floor(high_x) + 1.0, 0.0), nx - 1.0)) + 1) * ny * nz
    cumulative = np.empty(rays.shape[0] + 1, dtype=np.float64)
    cumulative[0] = 0.0
    limit = float(nx + ny + nz)
    for position in range(rays.shape[0]):
        r = rays[position]
        visits = abs(ends[r, 0] - ox) + abs(ends[r, 1] - oy) + abs(ends[r, 2] - oz) + 1.0
        cumulative[position + 1] = cumulative[position] + (visits if visits < limit else limit)  # (NaN: the limit)
    total = cumulative[rays.shape[0]]
    flag_chunks = not (end - begin <= _DENSE_SLAB * (total + ends.shape[0]))
    bounds = np.empty(parts + 1, dtype=np.int64)
    bounds[0] = 0
    position = 0
    for p in range(1, parts):
        while position < rays.shape[0] and cumulative[position] < total * p / parts:
            position += 1
        bounds[p] = position
    bounds[parts] = rays.shape[0]
    return begin, end, flag_chunks, bounds, total


@njit(nogil=True)
def cast_part(origin, ends, rays, shape, marks, dirty, flag_chunks, first, last, frame):
    """Cast ``rays[first:last]`` (one part of :func:`plan_scan`): free marks (1), and chunk flags if asked.

    Parts may run at once in several threads on the same ``marks`` and
    ``dirty``: the casting only ever stores the value 1 there (no loads), so
    the result is the same, whatever the parts and their order.
    """
    if frame.shape[0] > 0:
        _cast_rays_octomap(
            origin, ends, rays[first:last], shape[0], shape[1], shape[2], marks, dirty, flag_chunks, frame
        )
    else:
        _cast_rays(origin, ends, rays[first:last], shape[0], shape[1], shape[2], marks, dirty, flag_chunks)


@njit(nogil=True)
def finish_scan(ends, cut, shape, marks, dirty, begin, end, flag_chunks):
    """After the casting: mark the end cells of uncut rays (2, over free), collect (hits, frees), clear."""
    nx, ny, nz = shape[0], shape[1], shape[2]
    for r in range(ends.shape[0]):
        x, y, z = ends[r, 0], ends[r, 1], ends[r, 2]
        if not cut[r] and 0.0 <= x < nx and 0.0 <= y < ny and 0.0 <= z < nz:
            flat = (int(math.floor(x)) * ny + int(math.floor(y))) * nz + int(math.floor(z))
            marks[flat] = 2
            if flag_chunks:
                dirty[flat >> CHUNK_BITS] = 1
    if not flag_chunks:
        return _collect(marks, begin, end, ends.shape[0], end - begin)
    words = dirty.view(np.uint64)
    first_word = begin >> (CHUNK_BITS + 3)
    last_word = min(((end - 1) >> (CHUNK_BITS + 3)) + 1, words.shape[0])
    num_dirty = 0
    for w in range(first_word, last_word):
        if words[w] != 0:
            for c in range(8 * w, 8 * w + 8):
                num_dirty += dirty[c]
    num_cells = nx * ny * nz
    hits = np.empty(ends.shape[0] + WORD_SLACK, dtype=np.int64)
    frees = np.empty((num_dirty << CHUNK_BITS) + WORD_SLACK, dtype=np.int64)
    num_hits = 0
    num_frees = 0
    for w in range(first_word, last_word):
        if words[w] == 0:
            continue
        for c in range(8 * w, 8 * w + 8):
            if dirty[c] == 0:
                continue
            dirty[c] = 0
            num_hits, num_frees = _collect_into(
                marks, c << CHUNK_BITS, min((c + 1) << CHUNK_BITS, num_cells), hits, num_hits, frees, num_frees
            )
    return hits[:num_hits], frees[:num_frees]


@njit(nogil=True)
def mark_scan(origin, ends, cut, rays, shape, marks, dirty, frame=NO_FRAME):
    """The cells one scan updates: (hit cells, free cells), flat indices, each once, occupied over free.

    Casts the rays (free marks, 1), then marks the end cells of uncut rays in
    the grid (hit marks, 2, over any free mark), then collects the marked
    cells and clears the marks: a dense scan (one whose x-slab of the grid
    holds at most ``_DENSE_SLAB`` times the cells its rays may cross) from the
    slab, a sparse one from the chunks it flagged as it marked them. One
    thread; :func:`mark_scan_threaded` is the same in several.

    Args:
        origin: (3,) sensor origin in grid units.
        ends: (N, 3) ray ends in grid units.
        cut: (N,) bool, rays cut at max range (their end cell is not a hit).
        rays: indices of the rays to cast (:func:`drake_belief._ray_selection.select_rays`).
        shape: (3,) int64 grid shape.
        marks: (num_cells,) uint8 work array, all zero; all zero again on return.
        dirty: :func:`dirty_flags` of the grid, all zero; all zero again on return.
        frame: the grid's :func:`octomap_frame` (rays ending on a cell boundary cast
            in OctoMap's arithmetic), or :data:`NO_FRAME`.
    """
    begin, end, flag_chunks, _, _ = plan_scan(origin, ends, rays, shape, 1)
    cast_part(origin, ends, rays, shape, marks, dirty, flag_chunks, 0, rays.shape[0], frame)
    return finish_scan(ends, cut, shape, marks, dirty, begin, end, flag_chunks)


# Below this many estimated cell visits a scan is cast in one thread (a thread's start costs more than it saves).
MIN_VISITS_PER_THREAD = 100_000
# A threaded scan's rays are cut into this many parts per thread, which the threads share out as they go.
PARTS_PER_THREAD = 8


def mark_scan_threaded(origin, ends, cut, rays, shape, marks, dirty, threads, frame=NO_FRAME):
    """:func:`mark_scan` with the casting shared among ``threads`` threads, run at once.

    The rays are cut into ``PARTS_PER_THREAD`` parts per thread of about
    equal estimated work (:func:`plan_scan`), which the threads share out as
    they go (:func:`drake_belief._threads.run_shared`). The result is the same for every thread
    count and every sharing (the casting's stores are all the same value;
    hits and the collection run in the calling thread, after every part has
    finished). Scans of fewer than ``MIN_VISITS_PER_THREAD`` estimated cell
    visits per thread use one thread.
    """
    if threads <= 1 or rays.shape[0] < 2:
        return mark_scan(origin, ends, cut, rays, shape, marks, dirty, frame)
    begin, end, flag_chunks, bounds, total = plan_scan(origin, ends, rays, shape, threads * PARTS_PER_THREAD)
    if total < 2 * MIN_VISITS_PER_THREAD:
        cast_part(origin, ends, rays, shape, marks, dirty, flag_chunks, 0, rays.shape[0], frame)
        return finish_scan(ends, cut, shape, marks, dirty, begin, end, flag_chunks)

    def cast(p: int) -> None:
        cast_part(origin, ends, rays, shape, marks, dirty, flag_chunks, bounds[p], bounds[p + 1], frame)

    run_shared(threads * PARTS_PER_THREAD, threads, cast)
    return finish_scan(ends, cut, shape, marks, dirty, begin, end, flag_chunks)


@njit(inline="always")
def _collect_bytes(marks, begin, end, hits, num_hits, frees, num_frees):
    """Move the marked cells of ``marks[begin:end]`` into the lists (2: hit, 1: free) and clear them, byte by byte."""
    for flat in range(begin, end):
        m = marks[flat]
        if m == 0:
            continue
        marks[flat] = 0
        if m == 2:
            hits[num_hits] = flat
            num_hits += 1
        else:
            frees[num_frees] = flat
            num_frees += 1
    return num_hits, num_frees


@njit(inline="always")
def _collect_into(marks, begin, end, hits, num_hits, frees, num_frees):
    """:func:`_collect_bytes`, but reading eight bytes at a time: the same cells, in the same order.

    A scan marks a small share of its slab, in runs along the grid's last
    axis, so most 8-byte words are empty and are skipped; a word with a mark
    is taken without a branch per byte (each byte's cell is written at the end of
    both lists, and a list grows by one where the byte is its mark), so
    ``hits`` and ``frees`` need room for ``WORD_SLACK`` more cells than they receive.
    """
    first_word = (begin + 7) >> 3
    last_word = end >> 3
    if last_word <= first_word:
        return _collect_bytes(marks, begin, end, hits, num_hits, frees, num_frees)
    num_hits, num_frees = _collect_bytes(marks, begin, first_word << 3, hits, num_hits, frees, num_frees)
    words = marks[: marks.shape[0] >> 3 << 3].view(np.uint64)
    for w in range(first_word, last_word):
        if words[w] == 0:
            continue
        base = w << 3
        for flat in range(base, base + 8):
            m = marks[flat]
            hits[num_hits] = flat
            num_hits += m == 2
            frees[num_frees] = flat
            num_frees += m == 1
        words[w] = 0
    return _collect_bytes(marks, last_word << 3, end, hits, num_hits, frees, num_frees)


# Room at the end of the collected lists for :func:`_collect_into`'s writes past the last cell.
WORD_SLACK = 8


@njit(nogil=True)
def _collect(marks, begin, end, max_hits, max_cells):
    """The marked cells of ``marks[begin:end]`` as (hits, frees), cleared; the lists sized by the words marked.

    Sizing the free list by the marked words, not by the slab, keeps it small
    enough to come from reused memory instead of fresh pages.
    """
    words = marks[: marks.shape[0] >> 3 << 3].view(np.uint64)
    marked_words = 0
    for w in range((begin + 7) >> 3, end >> 3):
        marked_words += words[w] != 0
    capacity = min(max_cells, 8 * marked_words + 16) + WORD_SLACK  # (+16: the bytes before and after the words)
    hits = np.empty(max_hits + WORD_SLACK, dtype=np.int64)
    frees = np.empty(capacity, dtype=np.int64)
    num_hits, num_frees = _collect_into(marks, begin, end, hits, 0, frees, 0)
    return hits[:num_hits], frees[:num_frees]
