"""Ray casting through the map's 2.5-D height grid, compiled with numba.

The map is a grid of columns: each cell is solid from below up to
``top[iy, ix]`` (the ground, or the top of the obstacle standing on it).
Every ray is a 2-D DDA walk over the cells it crosses; within a cell the ray's
height varies linearly, so "does the ray pass below the column's top" is exact.

Perception rays (depth image, lidar) walk a pyramid of max-pooled copies of
the grid ("maximum mipmaps", Tevs et al., *Maximum Mipmaps for Fast, Accurate,
and Scalable Dynamic Height Field Rendering*, 2008): a cell of level k covers
2**k base cells and holds the tallest of them. A ray that passes above a
coarse cell's top all the way across it passes above everything inside, so it
skips the cell whole; otherwise it steps down a level. Hits are only ever
taken on the 0.5 m grid, so a perception ray sees what the plain walk sees,
in fewer steps over open ground. Each depth-image column is resolved in one
walk: rows are filled bottom-up as the walk passes the heights they look at.
While any open row of a column looks down, the lowest of them grazes the
ground it is about to meet, so the pyramid would step down at nearly every
cell: the column walks the base grid plainly (about a quarter less time than
climbing the pyramid beyond the first 12 m, as it did before). Once every open
row looks up, over the open sky, it crosses cells of 4 m (``SKY_LEVEL``) while
the lowest open row passes above them, and goes on in the pyramid from the
first it does not.

Roofs (``ceiling[0]`` the underside, ``ceiling[1]`` the top of the slab over a cell; +inf and -inf where
there is none) are a second solid a ray may pass below or above: level 0 of the pyramid holds the columns
alone, the coarser levels the taller of the columns and the roofs, so that every walk looks at a roofed
cell on the 0.5 m grid. A map without roofs passes ``NO_ROOFS`` (one cell), and the walks skip the roof
grid: such a map costs what it cost before roofs.

Shots and lines of sight use the plain walk of the 0.5 m grid.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Level k of the pyramid has cells of 2**k base cells: 0.5 m up to 4 m. Coarser cells more often hold
# something taller than the ray, so a walk that climbs to them steps down again: with levels up to 32 m, the
# lidar took up to 10% longer, and a depth column's walk over the sky crossing cells of 2-16 m was fastest on 4 m.
PYRAMID_LEVELS = 4
# The level a depth column's walk over the open sky crosses plainly.
SKY_LEVEL = PYRAMID_LEVELS - 1
_FAR = 1.0e30
ROOF_KIND = 1  # what the lidar reports for a roof's edge: a building
# The ceiling a map without roofs hands the kernels: one cell, so that their walks skip the roof grid.
NO_ROOFS = np.array([np.inf, -np.inf], np.float32).reshape(2, 1, 1)
NO_ROOFS.setflags(write=False)  # read-only, like a map's grids: one compiled type
# A walk that steps down a level at distance t picks the child cell holding
# the point at t + _NUDGE: the one the ray enters when t lies on a border.
_NUDGE = 1.0e-6


def build_pyramid(top: np.ndarray, ceiling: np.ndarray | None = None):
    """Max-pooled copies of ``top`` per level, packed into one flat array; from level 1 on the roofs'
    tops (``ceiling[1]``) count too.

    Level k (cells of ``2**k`` base cells) occupies
    ``tops[levels[k, 0]:][: levels[k, 1] * levels[k, 2]]`` row-major with
    ``levels[k, 1:3] = (ny, nx)``: one array type, cheap to index in the hot
    loops. Odd edges are padded with a very low height, so padding never
    occludes. Returns ``(tops, levels)``.
    """
    t_levels = [np.asarray(top, np.float32)]
    for level in range(1, PYRAMID_LEVELS):
        t = t_levels[-1] if level > 1 or ceiling is None else np.maximum(t_levels[0], ceiling[1])
        t = np.pad(t, ((0, t.shape[0] % 2), (0, t.shape[1] % 2)), constant_values=-1.0e6)
        ny, nx = t.shape[0] // 2, t.shape[1] // 2
        t_levels.append(t.reshape(ny, 2, nx, 2).max(axis=(1, 3)))
    levels = np.zeros((PYRAMID_LEVELS, 3), np.int64)
    offset = 0
    for i, t in enumerate(t_levels):
        levels[i] = offset, t.shape[0], t.shape[1]
        offset += t.size
    tops = np.concatenate([t.ravel() for t in t_levels]).astype(np.float32)
    return tops, levels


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
def _roof_entry(lo, hi, z_in, z_out, t, t_next, z0, slope):
    """Where (distance along the walk) a ray crossing a cell from t to t_next at heights z_in -> z_out first
    meets the roof slab [lo, hi] over it, or _FAR."""
    if max(z_in, z_out) <= lo or min(z_in, z_out) >= hi:
        return _FAR
    if lo <= z_in <= hi:
        return t  # through the slab's edge
    # from below (rising) or from above (falling) inside the cell
    return ((lo if z_in < lo else hi) - z0) / slope


@njit(cache=True)
def segment_hit(top, ceiling, cs, x0, y0, z0, x1, y1, z1):
    """Fraction in [0, 1] of the segment p0 -> p1 at which it first enters a
    solid column or a roof, or 2.0 when the segment is clear."""
    ny, nx = top.shape
    roofs = ceiling.shape[1] > 1  # a map without roofs passes NO_ROOFS: the walk reads no roof grid
    ddx, ddy = x1 - x0, y1 - y0
    length = math.sqrt(ddx * ddx + ddy * ddy)
    if length < 1e-9:
        ix, iy = int(x0 / cs), int(y0 / cs)
        if 0 <= ix < nx and 0 <= iy < ny and (top[iy, ix] > min(z0, z1) or (
                roofs and ceiling[0, iy, ix] < max(z0, z1) and ceiling[1, iy, ix] > min(z0, z1))):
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
        lo = ceiling[0, iy, ix] if roofs else math.inf
        roof = _FAR if lo == math.inf else _roof_entry(lo, ceiling[1, iy, ix], z_in, z_out, t, t_next, z0, slope)
        if h > min(z_in, z_out):
            # into the column's side, or descending onto its top inside the cell
            column = t if z_in < h else (h - z0) / slope
            return min(column, roof) / length
        if roof < _FAR:
            return roof / length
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
def line_of_sight(top, ceiling, cs, x0, y0, z0, x1, y1, z1):
    """True when nothing solid lies between the two points."""
    return segment_hit(top, ceiling, cs, x0, y0, z0, x1, y1, z1) > 1.0


@njit(cache=True, inline="always")
def _exits(ix, iy, cs, x, y, inv_dx, inv_dy):
    """Distances along the ray (x, y) + t (dx, dy) at which it leaves cell
    (ix, iy) of size cs across an x border and across a y border."""
    if inv_dx > 0.0:
        t_x = ((ix + 1) * cs - x) * inv_dx
    elif inv_dx < 0.0:
        t_x = (ix * cs - x) * inv_dx
    else:
        t_x = _FAR
    if inv_dy > 0.0:
        t_y = ((iy + 1) * cs - y) * inv_dy
    elif inv_dy < 0.0:
        t_y = (iy * cs - y) * inv_dy
    else:
        t_y = _FAR
    return t_x, t_y


@njit(cache=True, inline="always")
def _inverse(d):
    return 1.0 / d if d != 0.0 else 0.0


@njit(cache=True, inline="always")
def _child(i, cs_child, p):
    """Index of the child (half as wide) of cell i that holds coordinate p."""
    return 2 * i + 1 if p >= (2 * i + 1) * cs_child else 2 * i


@njit(cache=True, inline="always")
def _fill_opponent(eye, tan_rows, inv_cos_rows, opp_d, opp_top, out, col, r):
    """Fill the open rows that meet the opponent's body; returns the lowest row still open."""
    d = max(opp_d, 0.05)
    while r >= 0 and eye + d * tan_rows[r] <= opp_top:
        out[r, col] = min(d * inv_cos_rows[r], 1.0)
        r -= 1
    return r


@njit(cache=True, inline="always")
def _fill_cell(eye, tan_rows, inv_cos_rows, h, t, t_next, out, col, r):
    """Fill the open rows that meet a base cell of top h crossed from t to t_next: on its side, or
    from above; returns the lowest row still open."""
    d = max(t, 0.05)
    while r >= 0 and eye + d * tan_rows[r] <= h:
        out[r, col] = min(d * inv_cos_rows[r], 1.0)
        r -= 1
    while r >= 0 and eye + t_next * tan_rows[r] <= h:
        out[r, col] = min(((h - eye) / tan_rows[r]) * inv_cos_rows[r], 1.0)
        r -= 1
    return r


@njit(cache=True)  # not inlined: it keeps the hot loops of depth_column small on maps without roofs
def _roof_rows(eye, tan_rows, lo, hi, t, t_next, r, roof_d):
    """Rows 0..r (the open ones) that meet a roof slab [lo, hi] over a base cell crossed from t to t_next:
    the horizontal distance of the first meeting into ``roof_d`` (cells come nearest first, so a row's
    first is its nearest)."""
    d0 = max(t, 0.05)
    for row in range(r + 1):
        if roof_d[row] < _FAR:
            continue
        tan = tan_rows[row]
        z_in, z_out = eye + d0 * tan, eye + t_next * tan
        if max(z_in, z_out) <= lo or min(z_in, z_out) >= hi:
            continue
        if lo <= z_in <= hi:
            roof_d[row] = d0
        else:
            roof_d[row] = ((lo if z_in < lo else hi) - eye) / tan


@njit(cache=True, inline="always")
def _next_cell(ix, iy, t_x, t_y, cs, adx, ady, step_x, step_y, last_x, last_y):
    """On to the next cell of a level: (t, ix, iy, t_x, t_y, whether the step also leaves the parent)."""
    if t_x < t_y:
        return t_x, ix + step_x, iy, t_x + cs * adx, t_y, (ix & 1) == last_x
    return t_y, ix, iy + step_y, t_x, t_y + cs * ady, (iy & 1) == last_y


@njit(cache=True, inline="always")
def _level(levels, level, cs0):
    """A pyramid level's cell size, offset and size."""
    return cs0 * (1 << level), levels[level, 0], levels[level, 1], levels[level, 2]


@njit(cache=True)
def coarsest_clear_level(tops, levels, cs0, x, y, z):
    """The coarsest level whose cell holding (x, y) lies wholly below height z (0 when none does; the top
    level off the map): where a walk from (x, y) that stays at height z or climbs may start. A walk from the
    top level would step down through the same cells first (the lidar's every ray)."""
    for level in range(PYRAMID_LEVELS - 1, 0, -1):
        cs, base, ny, nx = _level(levels, level, cs0)
        ix, iy = int(math.floor(x / cs)), int(math.floor(y / cs))
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny or tops[base + iy * nx + ix] <= z:
            return level
    return 0


@njit(cache=True, inline="always")  # inlined into the image's loop over columns: no call per column
def depth_column(tops, levels, ceiling, cs0, x, y, dx, dy, eye, tan_rows, inv_cos_rows, depth_range, max_top,
                 opp_d, opp_top, out, col, roof_d):
    """Fill ``out[:, col]`` with the distances along one image column whose
    horizontal direction is (dx, dy), as fractions of ``depth_range``, at most 1:
    ``inv_cos_rows[r]`` is row r's ``1 / (cos(elevation) * depth_range)``, the
    factor from a horizontal distance to the image's value. Rows that see
    nothing within ``depth_range`` (horizontally) read 1.

    Row r looks at elevation tangent ``tan_rows[r]`` (row 0 at the top). The
    opponent, if this column's ray crosses its body at horizontal distance
    ``opp_d`` (< 0: it does not), is a column of height ``opp_top``.
    Columns fill the rows from the bottom up; a roof can stop a row above rows
    that go on (under the roof, out of a door), so its meetings are kept per
    row in ``roof_d`` (scratch, one per row) and the nearer of the two is taken.
    """
    roofs = ceiling.shape[1] > 1  # a map without roofs passes NO_ROOFS
    if roofs:
        roof_d[:] = _FAR
    r = tan_rows.shape[0] - 1  # the lowest row not yet filled
    highest = max(max_top, opp_top)  # no row that climbs above this meets anything more
    opp_pending = opp_d >= 0.0
    top_level = PYRAMID_LEVELS - 1
    inv_dx, inv_dy = _inverse(dx), _inverse(dy)
    step_x, step_y = (1 if inv_dx > 0.0 else -1), (1 if inv_dy > 0.0 else -1)
    # leaving a cell towards +x leaves its parent too when its index is odd; towards -x, when even
    last_x, last_y = (1 if inv_dx > 0.0 else 0), (1 if inv_dy > 0.0 else 0)
    adx, ady = abs(inv_dx), abs(inv_dy)
    level = 0
    cs, base, ny, nx = _level(levels, level, cs0)
    ix, iy = int(math.floor(x / cs)), int(math.floor(y / cs))
    t_x, t_y = _exits(ix, iy, cs, x, y, inv_dx, inv_dy)
    t = 0.0
    while t < depth_range:  # the plain walk of the base grid, while an open row looks down
        tan_low = tan_rows[r]
        t_opp = opp_d if opp_pending else _FAR
        if tan_low < 0.0:
            # the common step, kept small: a cell the lowest open row passes above, without a roof, short of
            # the opponent and of the range (the row's lowest point in the cell is at its far side, or at
            # _fill_cell's nearest distance of 5 cm)
            while 0 <= ix < nx and 0 <= iy < ny:
                t_next = min(t_x, t_y)
                if (t_next >= depth_range or t_next >= t_opp
                        or tops[iy * nx + ix] >= eye + max(t_next, 0.05) * tan_low
                        or (roofs and ceiling[0, iy, ix] < math.inf)):
                    break
                t, ix, iy, t_x, t_y, _ = _next_cell(ix, iy, t_x, t_y, cs, adx, ady, step_x, step_y, last_x, last_y)
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
            t = depth_range
            break
        h = tops[iy * nx + ix]
        t_next = min(t_x, t_y, depth_range)
        if roofs and ceiling[0, iy, ix] < math.inf:
            _roof_rows(eye, tan_rows, ceiling[0, iy, ix], ceiling[1, iy, ix], t, t_next, r, roof_d)
        if opp_pending and opp_d <= t_next:
            opp_pending = False
            r = _fill_opponent(eye, tan_rows, inv_cos_rows, opp_d, opp_top, out, col, r)
            if r < 0:
                t = depth_range
                break
        # the lowest open row is the lowest ray: a cell it passes above fills no row
        tan = tan_rows[r]
        if h >= eye + (max(t, 0.05) if tan >= 0.0 else max(t_next, 0.05)) * tan:
            r = _fill_cell(eye, tan_rows, inv_cos_rows, h, t, t_next, out, col, r)
            if r < 0:
                t = depth_range
                break
        looks_up = tan_rows[r] >= 0.0
        if looks_up and eye + t_next * tan_rows[r] > highest:
            t = depth_range
            break
        t, ix, iy, t_x, t_y, _ = _next_cell(ix, iy, t_x, t_y, cs, adx, ady, step_x, step_y, last_x, last_y)
        if looks_up:
            # every open row climbs from here, over the open sky: through the cells of one coarse level while
            # the lowest open row passes above them (it is lowest where it enters one), and on in the pyramid
            # from the first it does not, or from the opponent
            px, py = x + dx * (t + _NUDGE), y + dy * (t + _NUDGE)
            level = SKY_LEVEL
            cs, base, ny, nx = _level(levels, level, cs0)
            ix, iy = int(math.floor(px / cs)), int(math.floor(py / cs))
            t_x, t_y = _exits(ix, iy, cs, x, y, inv_dx, inv_dy)
            tan_low = tan_rows[r]
            t_opp = opp_d if opp_pending else _FAR
            while 0 <= ix < nx and 0 <= iy < ny:
                t_next = min(t_x, t_y)
                if tops[base + iy * nx + ix] >= eye + t * tan_low or t_next >= t_opp:
                    break
                if t_next >= depth_range or eye + t_next * tan_low > highest:
                    t = depth_range
                    break
                t, ix, iy, t_x, t_y, _ = _next_cell(ix, iy, t_x, t_y, cs, adx, ady, step_x, step_y, last_x, last_y)
            break
    while t < depth_range:  # the pyramid walk
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
            break
        h = tops[base + iy * nx + ix]
        t_next = min(t_x, t_y, depth_range)
        # The lowest open row is the lowest ray: if it stays above the cell's
        # top all across the cell, so does every other row.
        tan = tan_rows[r]
        low = eye + (t if tan >= 0.0 else t_next) * tan
        if h >= low and level > 0:
            level -= 1
            cs, base, ny, nx = _level(levels, level, cs0)
            ix = _child(ix, cs, x + dx * (t + _NUDGE))
            iy = _child(iy, cs, y + dy * (t + _NUDGE))
            t_x, t_y = _exits(ix, iy, cs, x, y, inv_dx, inv_dy)
            continue
        if roofs and level == 0 and ceiling[0, iy, ix] < math.inf:
            _roof_rows(eye, tan_rows, ceiling[0, iy, ix], ceiling[1, iy, ix], t, t_next, r, roof_d)
        if opp_pending and opp_d <= t_next:
            opp_pending = False
            r = _fill_opponent(eye, tan_rows, inv_cos_rows, opp_d, opp_top, out, col, r)
        if h >= low:  # a base cell the rows may hit
            r = _fill_cell(eye, tan_rows, inv_cos_rows, h, t, t_next, out, col, r)
        if r < 0 or (tan_rows[r] >= 0.0 and eye + t_next * tan_rows[r] > highest):
            break
        # on to the next cell of this level, and up a level on leaving the parent
        t, ix, iy, t_x, t_y, leaves_parent = _next_cell(ix, iy, t_x, t_y, cs, adx, ady, step_x, step_y, last_x,
                                                        last_y)
        if leaves_parent and level < top_level:
            level, ix, iy = level + 1, ix >> 1, iy >> 1
            cs, base, ny, nx = _level(levels, level, cs0)
            t_x, t_y = _exits(ix, iy, cs, x, y, inv_dx, inv_dy)
    while r >= 0:
        out[r, col] = 1.0
        r -= 1
    if roofs:
        for row in range(tan_rows.shape[0]):
            if roof_d[row] < _FAR:
                out[row, col] = min(out[row, col], roof_d[row] * inv_cos_rows[row])


@njit(cache=True, inline="always")  # inlined into the ring's loop: no call per ray
def lidar_ray(tops, levels, ceiling, kind, cs0, x, y, dx, dy, z, lidar_range, opp_d, start_level):
    """Walk a horizontal ray at height z from ``start_level`` (``coarsest_clear_level``). Returns (distance,
    kind, top height); kind is the obstacle kind (0 for bare ground), -1 for the opponent (when its body
    is crossed at ``opp_d`` before anything else) and -2 for nothing within range."""
    top_level = PYRAMID_LEVELS - 1
    roofs = ceiling.shape[1] > 1  # a map without roofs passes NO_ROOFS
    inv_dx, inv_dy = _inverse(dx), _inverse(dy)
    step_x, step_y = (1 if inv_dx > 0.0 else -1), (1 if inv_dy > 0.0 else -1)
    last_x, last_y = (1 if inv_dx > 0.0 else 0), (1 if inv_dy > 0.0 else 0)
    adx, ady = abs(inv_dx), abs(inv_dy)
    level = start_level
    cs, base, ny, nx = _level(levels, level, cs0)
    ix, iy = int(math.floor(x / cs)), int(math.floor(y / cs))
    t_x, t_y = _exits(ix, iy, cs, x, y, inv_dx, inv_dy)
    t = 0.0
    while t < lidar_range:
        if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
            break
        if 0.0 <= opp_d <= t:
            return opp_d, -1, 0.0
        h = tops[base + iy * nx + ix]
        if roofs and level == 0 and ceiling[0, iy, ix] <= z <= ceiling[1, iy, ix]:
            return t, ROOF_KIND, ceiling[1, iy, ix]
        if h > z:
            if level == 0:
                return t, kind[iy, ix], h
            level -= 1
            cs, base, ny, nx = _level(levels, level, cs0)
            ix = _child(ix, cs, x + dx * (t + _NUDGE))
            iy = _child(iy, cs, y + dy * (t + _NUDGE))
            t_x, t_y = _exits(ix, iy, cs, x, y, inv_dx, inv_dy)
            continue
        t, ix, iy, t_x, t_y, leaves_parent = _next_cell(ix, iy, t_x, t_y, cs, adx, ady, step_x, step_y, last_x,
                                                        last_y)
        if leaves_parent and level < top_level:
            level, ix, iy = level + 1, ix >> 1, iy >> 1
            cs, base, ny, nx = _level(levels, level, cs0)
            t_x, t_y = _exits(ix, iy, cs, x, y, inv_dx, inv_dy)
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
