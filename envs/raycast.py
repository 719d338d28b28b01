"""Ray casting through the map's 2.5-D height grid, compiled with numba.

The map is a grid of columns: each cell is solid from below up to
``top[iy, ix]`` (the ground, or the top of the obstacle standing on it).
Every ray is a 2-D DDA walk over the cells it crosses; within a cell the ray's
height varies linearly, so "does the ray pass below the column's top" is exact.

Perception rays (depth image, lidar) walk a pyramid of max-pooled grids:
0.5 m cells near the agent, coarser cells further out (``*_LOD_DISTANCES``), as
height-field "voxel space" renderers do. A coarse cell holds the tallest of
the cells it covers, so far occluders are conservative (never see-through).
Each depth-image column is resolved in one walk: rows are filled bottom-up as
the walk passes the heights they look at.

Shots and lines of sight always use the exact 0.5 m grid.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Beyond each distance (metres) the perception walk moves to the next, twice
# as coarse, level of the pyramid. The lidar ring has many more rays than the
# image has columns and only needs to tell what is near, so it coarsens sooner.
DEPTH_LOD_DISTANCES = (12.0, 24.0, 48.0, 1.0e9)
LIDAR_LOD_DISTANCES = (4.0, 8.0, 16.0, 1.0e9)
LOD_LEVELS = len(DEPTH_LOD_DISTANCES)
_FAR = 1.0e30


def build_pyramid(top: np.ndarray, kind: np.ndarray):
    """Max-pooled copies of ``top`` (and the kind of the tallest cell) per level.

    Level k has cells of ``2**k`` base cells. The levels are packed into flat
    arrays (one array type, cheap to index in the hot loops): returns
    ``(tops, kinds, levels)`` where level k occupies
    ``tops[levels[k, 0]:][: levels[k, 1] * levels[k, 2]]`` row-major with
    ``levels[k, 1:3] = (ny, nx)``. Odd edges are padded with a very low height
    so that padding never occludes.
    """
    t_levels, k_levels = [np.asarray(top, np.float32)], [np.asarray(kind, np.int8)]
    for _ in range(1, LOD_LEVELS):
        t, k = t_levels[-1], k_levels[-1]
        py, px = t.shape[0] % 2, t.shape[1] % 2
        t = np.pad(t, ((0, py), (0, px)), constant_values=-1.0e6)
        k = np.pad(k, ((0, py), (0, px)))
        ny, nx = t.shape[0] // 2, t.shape[1] // 2
        blocks_t = t.reshape(ny, 2, nx, 2).transpose(0, 2, 1, 3).reshape(ny, nx, 4)
        blocks_k = k.reshape(ny, 2, nx, 2).transpose(0, 2, 1, 3).reshape(ny, nx, 4)
        tallest = blocks_t.argmax(axis=2)[..., None]
        t_levels.append(np.take_along_axis(blocks_t, tallest, 2)[..., 0])
        k_levels.append(np.take_along_axis(blocks_k, tallest, 2)[..., 0])
    levels = np.zeros((LOD_LEVELS, 3), np.int64)
    offset = 0
    for i, t in enumerate(t_levels):
        levels[i] = offset, t.shape[0], t.shape[1]
        offset += t.size
    tops = np.concatenate([t.ravel() for t in t_levels]).astype(np.float32)
    kinds = np.concatenate([k.ravel() for k in k_levels]).astype(np.int8)
    return tops, kinds, levels


@njit(cache=True, inline="always")
def _dda_start(x, y, dx, dy, cs):
    """Cell and per-axis crossing distances of a 2-D walk starting at (x, y)."""
    ix = int(math.floor(x / cs))
    iy = int(math.floor(y / cs))
    if dx > 0.0:
        step_x, t_max_x, t_dx = 1, ((ix + 1) * cs - x) / dx, cs / dx
    elif dx < 0.0:
        step_x, t_max_x, t_dx = -1, (ix * cs - x) / dx, -cs / dx
    else:
        step_x, t_max_x, t_dx = 0, _FAR, _FAR
    if dy > 0.0:
        step_y, t_max_y, t_dy = 1, ((iy + 1) * cs - y) / dy, cs / dy
    elif dy < 0.0:
        step_y, t_max_y, t_dy = -1, (iy * cs - y) / dy, -cs / dy
    else:
        step_y, t_max_y, t_dy = 0, _FAR, _FAR
    return ix, iy, step_x, step_y, t_max_x, t_max_y, t_dx, t_dy


@njit(cache=True, inline="always")
def _level_start(levels, level, cs0, x, y, dx, dy, t):
    """A walk of pyramid level ``level`` resumed at distance t along the ray:
    the level's offset and size, then the DDA state with distances from the ray's origin."""
    base, ny, nx = levels[level, 0], levels[level, 1], levels[level, 2]
    ix, iy, step_x, step_y, t_max_x, t_max_y, t_dx, t_dy = _dda_start(
        x + dx * t, y + dy * t, dx, dy, cs0 * (1 << level))
    return base, ny, nx, ix, iy, step_x, step_y, t_max_x + t, t_max_y + t, t_dx, t_dy


@njit(cache=True)
def segment_hit(top, cs, x0, y0, z0, x1, y1, z1):
    """Fraction in [0, 1] of the segment p0 -> p1 at which it first enters a
    solid column, or 2.0 when the segment is clear."""
    ny, nx = top.shape
    ddx, ddy = x1 - x0, y1 - y0
    length = math.sqrt(ddx * ddx + ddy * ddy)
    if length < 1e-9:
        ix, iy = int(x0 / cs), int(y0 / cs)
        if 0 <= ix < nx and 0 <= iy < ny and top[iy, ix] > min(z0, z1):
            return 0.0
        return 2.0
    dx, dy = ddx / length, ddy / length
    slope = (z1 - z0) / length
    ix, iy, step_x, step_y, t_max_x, t_max_y, t_dx, t_dy = _dda_start(x0, y0, dx, dy, cs)
    t = 0.0
    while t < length:
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
            return 2.0
        t_next = min(t_max_x, t_max_y, length)
        h = top[iy, ix]
        z_in = z0 + slope * t
        z_out = z0 + slope * t_next
        if h > min(z_in, z_out):
            if z_in < h:
                return t / length
            # descending onto the column's top inside the cell
            return ((h - z0) / slope) / length
        if t_max_x < t_max_y:
            t = t_max_x
            t_max_x += t_dx
            ix += step_x
        else:
            t = t_max_y
            t_max_y += t_dy
            iy += step_y
    return 2.0


@njit(cache=True)
def line_of_sight(top, cs, x0, y0, z0, x1, y1, z1):
    """True when nothing solid lies between the two points."""
    return segment_hit(top, cs, x0, y0, z0, x1, y1, z1) > 1.0


@njit(cache=True)
def depth_column(tops, levels, cs0, x, y, dx, dy, eye, tan_rows, inv_cos_rows, depth_range, max_top,
                 opp_d, opp_top, out, col):
    """Fill ``out[:, col]`` with distances (m, capped at depth_range) along one
    image column whose horizontal direction is (dx, dy).

    Row r looks at elevation tangent ``tan_rows[r]`` (row 0 at the top). The
    opponent, if this column's ray crosses its body at horizontal distance
    ``opp_d`` (< 0: it does not), is a column of height ``opp_top``.
    """
    n_rows = tan_rows.shape[0]
    r = n_rows - 1
    t = 0.0
    opp_pending = opp_d >= 0.0
    done = False
    for level in range(LOD_LEVELS):
        if done:
            break
        t_end = min(DEPTH_LOD_DISTANCES[level], depth_range)
        if t >= t_end:
            continue
        base, ny, nx, ix, iy, step_x, step_y, t_max_x, t_max_y, t_dx, t_dy = _level_start(
            levels, level, cs0, x, y, dx, dy, t)
        while t < t_end:
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                done = True
                break
            t_next = min(t_max_x, t_max_y, t_end)
            if opp_pending and opp_d <= t_next:
                opp_pending = False
                d = max(opp_d, 0.05)
                while r >= 0 and eye + d * tan_rows[r] <= opp_top:
                    out[r, col] = d * inv_cos_rows[r]
                    r -= 1
            h = tops[base + iy * nx + ix]
            d = max(t, 0.05)
            while r >= 0 and eye + d * tan_rows[r] <= h:
                out[r, col] = d * inv_cos_rows[r]
                r -= 1
            while r >= 0 and eye + t_next * tan_rows[r] <= h:
                out[r, col] = ((h - eye) / tan_rows[r]) * inv_cos_rows[r]
                r -= 1
            if r < 0 or (tan_rows[r] >= 0.0 and eye + t_next * tan_rows[r] > max_top):
                done = True
                break
            if t_max_x < t_max_y:
                t = t_max_x
                t_max_x += t_dx
                ix += step_x
            else:
                t = t_max_y
                t_max_y += t_dy
                iy += step_y
    while r >= 0:
        out[r, col] = depth_range
        r -= 1


@njit(cache=True)
def lidar_ray(tops, kinds, levels, cs0, x, y, dx, dy, z, lidar_range, opp_d):
    """Walk a horizontal ray at height z. Returns (distance, kind, top height);
    kind is the obstacle kind (0 for bare ground), -1 for the opponent (when
    its body is crossed at ``opp_d`` before anything else) and -2 for nothing
    within range."""
    t = 0.0
    for level in range(LOD_LEVELS):
        t_end = min(LIDAR_LOD_DISTANCES[level], lidar_range)
        if t >= t_end:
            continue
        base, ny, nx, ix, iy, step_x, step_y, t_max_x, t_max_y, t_dx, t_dy = _level_start(
            levels, level, cs0, x, y, dx, dy, t)
        while t < t_end:
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                if 0.0 <= opp_d:
                    return opp_d, -1, 0.0
                return lidar_range, -2, 0.0
            if 0.0 <= opp_d <= t:
                return opp_d, -1, 0.0
            h = tops[base + iy * nx + ix]
            if h > z:
                return t, kinds[base + iy * nx + ix], h
            if t_max_x < t_max_y:
                t = t_max_x
                t_max_x += t_dx
                ix += step_x
            else:
                t = t_max_y
                t_max_y += t_dy
                iy += step_y
    if 0.0 <= opp_d < lidar_range:
        return opp_d, -1, 0.0
    return lidar_range, -2, 0.0


@njit(cache=True, inline="always")
def ray_disc(x, y, dx, dy, cx, cy, radius):
    """Horizontal distance along the unit 2-D ray to where it enters the disc,
    or -1 when it misses (0 when it starts inside)."""
    ox, oy = cx - x, cy - y
    along = ox * dx + oy * dy
    perp2 = ox * ox + oy * oy - along * along
    r2 = radius * radius
    if perp2 > r2:
        return -1.0
    half = math.sqrt(r2 - perp2)
    t0 = along - half
    if t0 >= 0.0:
        return t0
    if along + half >= 0.0:
        return 0.0
    return -1.0
