"""The settled map style (``terrain: settled``): settlements along streets, walled compounds with gates,
roads between them, fields, woods, rocky slopes, ridges of 30-60 m and a ravine crossed at bridges and
fords.

The result is an ordinary :class:`~envs.arena_map.ArenaMap` (ground, obstacles and roofs, the file format
of ``docs/map_format.md``): everything here is a way of choosing those arrays, so every reader of a map
(the kernels, the navmesh, the renderer, the BTs) takes a settled map as it is.

The order of the work matters, because each layer constrains the next:

1. the plan: settlement sites (one per spawn region, kept off the ravine; a hamlet of one street where
   the regions are too small for a village, as on quickstart's 200 x 160 m arena), the ravine's course
   and its crossings;
2. the relief, damped to level ground round the settlements and down to a valley floor along the
   ravine's course;
3. roads, routed between the settlements over the relief (a least-cost walk that keeps to gentle
   grades and crosses the ravine's course only at a bridge; none between hamlets, a short walk apart),
   then graded into the ground; then the ravine cut into the valley floor, with fords and bridges where
   the plan put them;
4. obstacles: streets and roads are kept clear, then lots along the streets (houses, most with rooms
   under a roof, and compounds whose walls enclose a yard with a gate on the street), bridge railings,
   fenced and walled fields, woods under a canopy, rocks on the slopes, crates.

The same arguments give the same map bit for bit. The default map's figures are in the README
(``python -m envs --stats --terrain settled``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from envs import arena_map as am
from envs.config import MAX_MAP_KNOB
from envs.arena_map import (KIND_BUILDING, KIND_CRATE, KIND_FENCE, KIND_LOW_WALL, KIND_ROCK, KIND_TREE, KIND_WALL,
                            MAX_SLOPE_DEG, _CLEARANCE, ArenaMap, _Placer, spawn_regions)
from envs.navmesh import _heap_pop, _heap_push  # the navmesh's binary heap, for the roads' walk

# Named knobs (each multiplies its part of the map; 0 leaves it out), in [0, MAX_MAP_KNOB].
KNOBS = ("settlements", "woods", "relief")

# The ravine: depth and half-width of its V (40 degrees: too steep to climb), and its crossings.
RAVINE_DEPTH_M = 6.0
RAVINE_HALF_WIDTH_M = 7.0
FORD_HALF_WIDTH_M = 5.0  # the level bottom of a ford, across the flow
FORD_DEPTH_M = 1.5
FORD_BANK_M = 16.0  # a ford's banks run this far out: 1.5 m over 16 m, about 5 degrees
BRIDGE_HALF_WIDTH_M = 3.0
ROAD_HALF_WIDTH_M = 3.0
ROAD_SHOULDER_M = 5.0
STREET_HALF_WIDTH_M = 4.0
# Houses one can go into: walls 0.3 m thick, a roof 0.3 m thick whose underside is the lintel of every
# door and window; doors wide enough that the navmesh (which keeps more clearance than the blocked grid,
# most on diagonals: 3.2 m closed about one door in thirteen) keeps a way through them at every angle.
P_ROOMS = 0.7  # of the houses along the streets (big enough for rooms)
WALL_HALF_M = 0.15
ROOM_HEIGHT_M = 3.0
ROOF_UNDERSIDE_M = 2.7
DOOR_WIDTH_M = 3.6
WINDOW_SILL_M = 1.15  # above a crouched head (1.08 m): a window is cover to duck behind between shots
ROAD_MAX_GRADE = math.tan(math.radians(12.0))
# A spawn region too small for a village's radius (under VILLAGE_MIN_RADIUS_M: a region under 100 m across)
# gets a hamlet instead, for the cross streets of a village would leave no lot between them: one street of
# HAMLET_STREET_M with its houses beside it, within a radius that holds their lots.
VILLAGE_MIN_RADIUS_M = 30.0
HAMLET_RADIUS_M = 28.0
HAMLET_STREET_M = 36.0
_ROUTE_CELL = 4.0  # metres per cell of the road-routing grid


@dataclass
class Settlement:
    x: float
    y: float
    yaw: float  # the direction of its main street
    radius: float
    hamlet: bool = False  # a small map's settlement: one street, a few houses beside it
    streets: list = field(default_factory=list)  # ((x0, y0), (x1, y1)) centre lines
    buildings: int = 0
    compounds: list = field(default_factory=list)  # (cx, cy, half_length, half_width, yaw, gate (x, y))
    # (cx, cy, half_length, half_width, yaw, door (x, y) on the outer face, a point 2 m inside the door)
    houses_with_rooms: list = field(default_factory=list)


@dataclass
class SettledPlan:
    """What the generator laid out, beyond the two arrays of the map: for statistics, pictures and tests."""

    settlements: list = field(default_factory=list)
    roads: list = field(default_factory=list)  # (K, 2) polylines
    ravine: np.ndarray | None = None  # (K, 2) centre line, west to east
    bridges: list = field(default_factory=list)  # x of each causeway's centre
    fords: list = field(default_factory=list)  # x of each ford's centre
    woods: list = field(default_factory=list)  # (x, y, radius)
    fields: list = field(default_factory=list)  # (cx, cy, half_length, half_width, yaw)


def check_knobs(**knobs: float) -> dict[str, float]:
    """The named knobs as floats, or a ValueError naming the one out of range."""
    out = {}
    for name, value in knobs.items():
        if name not in KNOBS:
            raise ValueError(f"unknown map knob {name!r}; expected one of {', '.join(KNOBS)}")
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        if isinstance(value, bool) or not (math.isfinite(v) and 0.0 <= v <= MAX_MAP_KNOB):
            raise ValueError(f"map knob {name} must be a number in [0, {MAX_MAP_KNOB:g}], got {value!r}")
        out[name] = v
    return out


def generate_settled_map(width: float = am.DEFAULT_WIDTH, height: float = am.DEFAULT_HEIGHT, seed: int = 0,
                         obstacle_density: float = 1.0, cell_size: float = am.DEFAULT_CELL_SIZE, *,
                         settlements: float = 1.0, woods: float = 1.0, relief: float = 1.0) -> ArenaMap:
    """The settled map of these arguments (see the module docstring)."""
    return plan_settled_map(width, height, seed, obstacle_density, cell_size, settlements=settlements,
                            woods=woods, relief=relief)[0]


def plan_settled_map(width: float = am.DEFAULT_WIDTH, height: float = am.DEFAULT_HEIGHT, seed: int = 0,
                     obstacle_density: float = 1.0, cell_size: float = am.DEFAULT_CELL_SIZE, *,
                     settlements: float = 1.0, woods: float = 1.0,
                     relief: float = 1.0) -> tuple[ArenaMap, SettledPlan]:
    """The settled map and the plan it was built from."""
    width, height, cell_size, seed, density = am.check_generation_args(width, height, seed, obstacle_density,
                                                                       cell_size)
    k = check_knobs(settlements=settlements, woods=woods, relief=relief)
    rng = np.random.default_rng(seed)
    nx, ny = am._grid_count(width, cell_size), am._grid_count(height, cell_size)
    xs = (np.arange(nx) + 0.5) * cell_size
    ys = (np.arange(ny) + 0.5) * cell_size
    plan = SettledPlan()
    # the relief shrinks on maps smaller than 400 x 400 m, so that a small arena keeps walkable slopes
    scale = min(1.0, min(width / am.DEFAULT_WIDTH * 2.5, height / am.DEFAULT_HEIGHT))

    ravine_y = _plan_ravine(rng, plan, width, height, xs)
    _plan_settlements(rng, plan, width, height, k["settlements"], ravine_y, xs)

    ground = _relief(rng, width, height, xs, ys, k["relief"] * scale)
    ground *= _level_mask(plan, xs, ys, ravine_y)
    ground += _roughness(rng, width, height, xs, ys, 0.6 * min(1.0, k["relief"]))
    for s in plan.settlements:  # settle each site on its own level ground
        ground += _bump(xs, ys, s.x, s.y, s.radius, s.radius + 45.0) * (_mean_near(ground, xs, ys, s) - ground)
    ground = _route_roads(rng, plan, ground, width, height, cell_size, ravine_y, xs, ys)
    if ravine_y is not None:  # after the roads, so that grading a road's approach never fills the ravine
        ground = _cut_ravine(ground, plan, xs, ys, ravine_y)
    ground -= ground.min()

    placer = _Placer(width, height)
    _keep_clear(placer, plan, ravine_y, xs)
    counts = _counts(width, height, density)
    for s in plan.settlements:
        (_build_hamlet if s.hamlet else _build_settlement)(rng, placer, s, k["settlements"], density)
    _bridge_railings(placer, plan, ravine_y, xs)
    _fields(rng, placer, plan, width, height, counts)
    _woods(rng, placer, plan, width, height, k["woods"] * density)
    _rocks(rng, placer, ground, cell_size, width, height, counts["rock"])
    _crates(rng, placer, plan, width, height, counts["crate"])

    obstacles = np.array(placer.rows, dtype=np.float32).reshape(-1, len(am.OBSTACLE_COLUMNS))
    roofs = np.array(placer.roofs, dtype=np.float32).reshape(-1, len(am.ROOF_COLUMNS))
    arena_map = ArenaMap.from_arrays(width, height, cell_size, ground.astype(np.float32), obstacles, roofs=roofs,
                                     source="generate_settled_map")
    return arena_map, plan


# --------------------------------------------------------------------------
# The plan
# --------------------------------------------------------------------------


def _plan_ravine(rng, plan: SettledPlan, width: float, height: float, xs: np.ndarray):
    """The ravine's centre line y(x) across the map, west to east, near the border of the two rows of spawn
    regions, or None on a map too small for it. Crossings: a bridge in each column of regions, fords
    between them (so no stretch of ravine is more than a few hundred metres from a way across)."""
    if width < 500.0 or height < 250.0:
        return None
    u = rng.uniform
    a1, l1, p1 = u(0.05, 0.09) * height, u(0.55, 0.9) * width, u(0.0, 2.0 * math.pi)
    a2, l2, p2 = u(0.01, 0.03) * height, u(0.15, 0.3) * width, u(0.0, 2.0 * math.pi)
    y = 0.5 * height + a1 * np.sin(2.0 * math.pi * xs / l1 + p1) + a2 * np.sin(2.0 * math.pi * xs / l2 + p2)
    plan.ravine = np.stack([xs[::8], y[::8]], axis=1)
    rw = width / am.REGION_COLS
    for c in range(am.REGION_COLS):
        plan.bridges.append(float(u((c + 0.3) * rw, (c + 0.7) * rw)))
    edges = [0.0] + plan.bridges + [width]
    for a, b in zip(edges[:-1], edges[1:]):  # one ford between each pair of bridges, and at each end
        lo, hi = a + 0.25 * (b - a), b - 0.25 * (b - a)
        lo, hi = max(lo, 25.0), min(hi, width - 25.0)
        if hi > lo:
            plan.fords.append(float(u(lo, hi)))
    return y


def _ravine_distance(ravine_y, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Distance (m) of every cell centre from the ravine's centre line, across its flow."""
    slope = np.gradient(ravine_y, xs)
    return np.abs(ys[:, None] - ravine_y[None, :]) / np.sqrt(1.0 + slope * slope)[None, :]


def _plan_settlements(rng, plan: SettledPlan, width: float, height: float, amount: float, ravine_y,
                      xs: np.ndarray) -> None:
    """One settlement per spawn region (none at ``settlements=0``), off the ravine."""
    if amount <= 0.0:
        return
    rw, rh = width / am.REGION_COLS, height / am.REGION_ROWS
    radius = min(60.0, 0.3 * min(rw, rh)) * min(1.0, 0.6 + 0.4 * amount)
    hamlet = radius < VILLAGE_MIN_RADIUS_M
    if hamlet:
        radius = HAMLET_RADIUS_M
    for x0, y0, x1, y1 in spawn_regions(width, height):
        # in the middle half of the region; a hamlet, whose lots fill its radius, wholly on the map
        lo_x, hi_x = x0 + 0.25 * rw, x1 - 0.25 * rw
        lo_y, hi_y = y0 + 0.25 * rh, y1 - 0.25 * rh
        if hamlet:
            lo_x, lo_y = max(lo_x, radius), max(lo_y, radius)
            hi_x, hi_y = max(min(hi_x, width - radius), lo_x), max(min(hi_y, height - radius), lo_y)
        best = None
        for _ in range(200):
            x = rng.uniform(lo_x, hi_x)
            y = rng.uniform(lo_y, hi_y)
            if ravine_y is not None:
                d = abs(y - float(np.interp(x, xs, ravine_y)))
                if d < radius + 30.0:
                    continue
            best = (x, y)
            break
        if best is None:
            best = (0.5 * (x0 + x1), y0 + 0.3 * rh if y0 < 0.5 * height else y1 - 0.3 * rh)
        s = Settlement(best[0], best[1], float(rng.uniform(0.0, math.pi)), radius, hamlet)
        c, si = math.cos(s.yaw), math.sin(s.yaw)
        half = 0.5 * HAMLET_STREET_M if hamlet else 0.9 * s.radius
        s.streets.append(((s.x - c * half, s.y - si * half), (s.x + c * half, s.y + si * half)))
        for off in (() if hamlet else (-0.35, 0.35)):  # a village's two cross streets
            ox, oy = s.x + c * off * s.radius, s.y + si * off * s.radius
            h2 = 0.55 * s.radius
            s.streets.append(((ox + si * h2, oy - c * h2), (ox - si * h2, oy + c * h2)))
        plan.settlements.append(s)


# --------------------------------------------------------------------------
# Ground
# --------------------------------------------------------------------------


def _relief(rng, width: float, height: float, xs, ys, amount: float) -> np.ndarray:
    """Ridges (long, some with flanks too steep to climb, always with walkable ends), round hills that
    can be walked up from every side, and valleys."""
    ground = np.zeros((len(ys), len(xs)), np.float64)
    if amount <= 0.0:
        return ground
    area = width * height / (am.DEFAULT_WIDTH * am.DEFAULT_HEIGHT)
    u = rng.uniform
    X, Y = xs[None, :], ys[:, None]

    def feature(cx, cy, along, across, yaw, amp):
        c, s = math.cos(yaw), math.sin(yaw)
        du = (X - cx) * c + (Y - cy) * s
        dv = -(X - cx) * s + (Y - cy) * c
        return amp * np.exp(-0.5 * (du / along) ** 2) * np.exp(-0.5 * (dv / across) ** 2)

    for _ in range(max(1, int(round(3 * area)))):  # ridges: 30-60 m, across-sigma 28-55 m (20-50 degrees)
        ground += feature(u(0.0, width), u(0.0, height), u(110.0, 220.0), u(28.0, 55.0), u(0.0, math.pi),
                          u(30.0, 60.0) * amount)
    for _ in range(max(1, int(round(5 * area)))):  # hills: slopes of at most 25 degrees
        amp = u(8.0, 30.0) * amount
        sigma = max(amp / (0.6 * math.tan(math.radians(25.0))), u(25.0, 70.0))
        ground += feature(u(0.0, width), u(0.0, height), sigma, sigma, 0.0, amp)
    for _ in range(max(1, int(round(2 * area)))):  # valleys
        amp = u(6.0, 15.0) * amount
        ground -= feature(u(0.0, width), u(0.0, height), u(80.0, 160.0), u(40.0, 80.0), u(0.0, math.pi), amp)
    return ground


def _roughness(rng, width: float, height: float, xs, ys, amp: float) -> np.ndarray:
    """Rough ground: value noise on a 12 m lattice, bilinear, +-amp metres."""
    lattice = 12.0
    gx, gy = int(width // lattice) + 2, int(height // lattice) + 2
    noise = rng.uniform(-amp, amp, size=(gy, gx))
    fx, fy = xs / lattice, ys / lattice
    ix, iy = np.minimum(fx.astype(int), gx - 2), np.minimum(fy.astype(int), gy - 2)
    tx, ty = _smoothstep(fx - ix)[None, :], _smoothstep(fy - iy)[:, None]  # no creases at the lattice lines
    a = noise[iy[:, None], ix[None, :]]
    b = noise[iy[:, None], ix[None, :] + 1]
    c = noise[iy[:, None] + 1, ix[None, :]]
    d = noise[iy[:, None] + 1, ix[None, :] + 1]
    return (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _bump(xs, ys, cx, cy, inner: float, outer: float) -> np.ndarray:
    """1 within ``inner`` of (cx, cy), easing to 0 at ``outer``."""
    d = np.hypot(xs[None, :] - cx, ys[:, None] - cy)
    return 1.0 - _smoothstep((d - inner) / (outer - inner))


def _level_mask(plan: SettledPlan, xs, ys, ravine_y) -> np.ndarray:
    """How much of the relief stands: little on the settlements' sites, none on the valley floor."""
    mask = np.ones((len(ys), len(xs)))
    for s in plan.settlements:
        mask *= 1.0 - 0.9 * _bump(xs, ys, s.x, s.y, s.radius + 10.0, s.radius + 110.0)
    if ravine_y is not None:
        mask *= _smoothstep((_ravine_distance(ravine_y, xs, ys) - 20.0) / 90.0)
    return mask


def _mean_near(ground, xs, ys, s: Settlement) -> float:
    ix = np.abs(xs - s.x) < s.radius
    iy = np.abs(ys - s.y) < s.radius
    return float(ground[np.ix_(iy, ix)].mean())


def _cut_ravine(ground, plan: SettledPlan, xs, ys, ravine_y) -> np.ndarray:
    """The V of the ravine, cut down from the valley floor; fords have gentle banks down to a level
    bottom, and bridges are causeways across at the banks' height."""
    d = _ravine_distance(ravine_y, xs, ys)
    floor = ground.copy()
    v = RAVINE_DEPTH_M * np.clip(1.0 - d / RAVINE_HALF_WIDTH_M, 0.0, 1.0)
    ford = FORD_DEPTH_M * np.clip(1.0 - (d - FORD_HALF_WIDTH_M) / FORD_BANK_M, 0.0, 1.0)
    at_ford = np.zeros(len(xs))
    for fx in plan.fords:
        at_ford = np.maximum(at_ford, 1.0 - _smoothstep((np.abs(xs - fx) - 4.0) / 6.0))
    cut = v * (1.0 - at_ford)[None, :] + ford * at_ford[None, :]
    for bx in plan.bridges:
        cut[:, np.abs(xs - bx) <= BRIDGE_HALF_WIDTH_M + 0.5] = 0.0
    return floor - cut


# --------------------------------------------------------------------------
# Roads
# --------------------------------------------------------------------------


def _route_roads(rng, plan: SettledPlan, ground, width, height, cs, ravine_y, xs, ys) -> np.ndarray:
    """Roads between the settlements (a spanning tree of the nearest ones, plus one more link), each the
    least-cost walk over a coarse grid that keeps to gentle grades, crosses the ravine only on a bridge
    and never runs steeper than the roads' limit; graded into the ground."""
    sites = plan.settlements
    if len(sites) < 2 or sites[0].hamlet:  # a small map's hamlets are a short walk apart, over open ground
        return ground
    k = max(1, int(round(_ROUTE_CELL / cs)))
    cny, cnx = ground.shape[0] // k, ground.shape[1] // k
    coarse = ground[:cny * k, :cnx * k].reshape(cny, k, cnx, k).mean(axis=(1, 3))
    closed = np.zeros((cny, cnx), np.bool_)
    if ravine_y is not None:
        d = _ravine_distance(ravine_y, xs, ys)[:cny * k, :cnx * k].reshape(cny, k, cnx, k).min(axis=(1, 3))
        closed = d < RAVINE_HALF_WIDTH_M + 2.0
        cx = (np.arange(cnx) + 0.5) * _ROUTE_CELL
        for bx in plan.bridges:
            closed[:, np.abs(cx - bx) <= 0.5 * _ROUTE_CELL] = False
    # links: Prim's spanning tree over straight distances, plus the shortest link it left out
    pts = np.array([(s.x, s.y) for s in sites])
    dist = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    links, inside = [], {0}
    while len(inside) < len(sites):
        i, j = min(((i, j) for i in inside for j in range(len(sites)) if j not in inside), key=lambda p: dist[p])
        links.append((i, j))
        inside.add(j)
    extra = sorted((dist[i, j], i, j) for i in range(len(sites)) for j in range(i + 1, len(sites))
                   if (i, j) not in links and (j, i) not in links)
    if extra:
        links.append(extra[0][1:])
    target = np.zeros_like(ground)
    weight = np.zeros_like(ground)
    nearest = np.full(ground.shape, np.inf)  # distance to the road point a cell took its height from
    for i, j in links:
        start = (min(int(pts[i, 1] / _ROUTE_CELL), cny - 1), min(int(pts[i, 0] / _ROUTE_CELL), cnx - 1))
        goal = (min(int(pts[j, 1] / _ROUTE_CELL), cny - 1), min(int(pts[j, 0] / _ROUTE_CELL), cnx - 1))
        cells = _least_cost_path(coarse, closed, _ROUTE_CELL, ROAD_MAX_GRADE, start, goal)
        if cells is None:
            continue
        line = _smooth_line((cells[:, ::-1] + 0.5) * _ROUTE_CELL)
        if ravine_y is not None:  # on a causeway the road keeps to its middle, between the railings
            yc = np.interp(line[:, 0], xs, ravine_y)
            for bx in plan.bridges:
                on = (np.abs(line[:, 0] - bx) < 3.0 * _ROUTE_CELL) & (np.abs(line[:, 1] - yc) < RAVINE_HALF_WIDTH_M + 4.0)
                line[on, 0] = bx
        plan.roads.append(line)
        _stamp_road(ground, line, cs, target, weight, nearest)
    return ground * (1.0 - weight) + target * weight


def _smooth_line(line: np.ndarray) -> np.ndarray:
    """The grid walk resampled every 2 m, its corners eased out (moving averages keeping the ends)."""
    seg = np.hypot(*np.diff(line, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(0.0, s[-1] + 1e-9, 2.0)
    line = np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], axis=1)
    win = 9  # 18 m
    if len(line) > win:
        for _ in range(2):
            pad = np.concatenate([np.repeat(line[:1], win // 2, 0), line, np.repeat(line[-1:], win // 2, 0)])
            sm = sum(pad[i:i + len(line)] for i in range(win)) / win
            sm[0], sm[-1] = line[0], line[-1]
            line = sm
    return line


def _stamp_road(ground, line, cs, target, weight, nearest) -> None:
    """Grade the ground along a road: the height of a moving average along it over the road's width,
    easing back to the natural ground over the shoulder."""
    ny, nx = ground.shape
    ix = np.clip((line[:, 0] / cs).astype(int), 0, nx - 1)
    iy = np.clip((line[:, 1] / cs).astype(int), 0, ny - 1)
    h = ground[iy, ix]
    win = 9
    pad = np.concatenate([np.repeat(h[:1], win // 2), h, np.repeat(h[-1:], win // 2)])
    h = np.convolve(pad, np.ones(win) / win, mode="valid")
    reach = ROAD_HALF_WIDTH_M + ROAD_SHOULDER_M
    r = int(math.ceil(reach / cs))
    for (x, y), z in zip(line, h):
        cx, cy = int(x / cs), int(y / cs)
        y0, y1, x0, x1 = max(cy - r, 0), min(cy + r + 1, ny), max(cx - r, 0), min(cx + r + 1, nx)
        if y0 >= y1 or x0 >= x1:
            continue
        gx = (np.arange(x0, x1) + 0.5) * cs - x
        gy = (np.arange(y0, y1) + 0.5) * cs - y
        d = np.hypot(gx[None, :], gy[:, None])
        w = 1.0 - _smoothstep((d - ROAD_HALF_WIDTH_M) / ROAD_SHOULDER_M)
        tw, tt, td = weight[y0:y1, x0:x1], target[y0:y1, x0:x1], nearest[y0:y1, x0:x1]
        better = (w > tw) | ((w == tw) & (d < td))  # on the road itself, the height of its nearest point
        tt[better] = z
        tw[better] = w[better]
        td[better] = d[better]


# a road's moves on the routing grid: 16 headings, so that it need not zigzag on open ground
_MOVES = np.array([(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1),
                   (1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1)], np.int64)


@njit(cache=True)
def _dijkstra(height, closed, cell, max_grade, sy, sx, gy, gx, came):
    """Least-cost 16-heading walk over a grid: each step costs its length times (1 + 30 grade^2), steps
    steeper than max_grade and closed cells are not taken. Fills ``came`` (-1 unreached); returns whether
    the goal was reached."""
    ny, nx = height.shape
    cost = np.full((ny, nx), np.inf)
    done = np.zeros((ny, nx), np.bool_)
    came[:] = -1
    cap = ny * nx * 16 + 16
    heap_k = np.empty(cap)
    heap_v = np.empty(cap, np.int64)
    cost[sy, sx] = 0.0
    size = _heap_push(heap_k, heap_v, 0, 0.0, sy * nx + sx)
    while size > 0:
        v, size = _heap_pop(heap_k, heap_v, size)
        y, x = v // nx, v % nx
        if done[y, x]:
            continue  # an older, costlier entry of a cell already settled
        done[y, x] = True
        if y == gy and x == gx:
            return True
        k = cost[y, x]  # a cell's first pop carries its lowest cost
        for step in range(16):
            dy, dx = _MOVES[step, 0], _MOVES[step, 1]
            yy, xx = y + dy, x + dx
            if yy < 0 or xx < 0 or yy >= ny or xx >= nx or done[yy, xx] or closed[yy, xx]:
                continue
            run = cell * math.sqrt(dx * dx + dy * dy)
            grade = abs(height[yy, xx] - height[y, x]) / run
            if grade > max_grade:
                continue
            c = k + run * (1.0 + 30.0 * grade * grade)
            if c < cost[yy, xx] and size < cap:
                cost[yy, xx] = c
                came[yy, xx] = y * nx + x
                size = _heap_push(heap_k, heap_v, size, c, yy * nx + xx)
    return False


def _least_cost_path(height, closed, cell, max_grade, start, goal):
    """Cells (K, 2) as (iy, ix) from start to goal, or None when the grades and the ravine allow no road."""
    came = np.empty(height.shape, np.int64)
    closed = closed.copy()
    closed[start] = closed[goal] = False
    if not _dijkstra(height, closed, cell, max_grade, start[0], start[1], goal[0], goal[1], came):
        return None
    nx = height.shape[1]
    v, out = goal[0] * nx + goal[1], []
    while v >= 0:
        out.append((v // nx, v % nx))
        if (v // nx, v % nx) == start:
            break
        v = came[v // nx, v % nx]
    return np.array(out[::-1], np.float64)


# --------------------------------------------------------------------------
# Obstacles
# --------------------------------------------------------------------------


def _counts(width: float, height: float, density: float) -> dict[str, int]:
    scale = width * height / (am.DEFAULT_WIDTH * am.DEFAULT_HEIGHT) * density
    base = {"rock": 380, "crate": 260, "field": 22}
    return {k: int(round(n * scale)) for k, n in base.items()}


def _mark_segment(placer: _Placer, a, b, half_width: float) -> None:
    """Reserve a strip (a road, a street) so that nothing is placed on it."""
    (x0, y0), (x1, y1) = a, b
    length = math.hypot(x1 - x0, y1 - y0)
    if length < 1e-6:
        return
    placer.mark(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * length + half_width, half_width,
                math.atan2(y1 - y0, x1 - x0))


def _keep_clear(placer: _Placer, plan: SettledPlan, ravine_y, xs) -> None:
    """Streets, roads and the ravine (with its fords' slopes) reserved: no obstacle is placed on them."""
    for s in plan.settlements:
        for a, b in s.streets:
            _mark_segment(placer, a, b, STREET_HALF_WIDTH_M)
    for line in plan.roads:  # inside a settlement its streets are the way through
        outside = np.ones(len(line), bool)
        for s in plan.settlements:
            outside &= np.hypot(line[:, 0] - s.x, line[:, 1] - s.y) > s.radius
        for a, b, out_a, out_b in zip(line[:-1], line[1:], outside[:-1], outside[1:]):
            if out_a or out_b:
                _mark_segment(placer, a, b, ROAD_HALF_WIDTH_M + 0.5)
    if ravine_y is not None:
        for a, b in zip(plan.ravine[:-1], plan.ravine[1:]):
            _mark_segment(placer, a, b, FORD_HALF_WIDTH_M + FORD_BANK_M)


def _build_settlement(rng, placer: _Placer, s: Settlement, amount: float, density: float) -> None:
    """Lots along both sides of each street, two deep: houses set back from the street, and compounds (a
    yard walled all round, a gate on the street or the lane behind, a house at the back of the yard)."""
    u = rng.uniform
    p_compound = min(0.6, 0.3 * amount)
    for (x0, y0), (x1, y1) in s.streets:
        length = math.hypot(x1 - x0, y1 - y0)
        dx, dy = (x1 - x0) / length, (y1 - y0) / length
        yaw = math.atan2(dy, dx)
        for side in (-1.0, 1.0):
            nxv, nyv = -dy * side, dx * side  # from the street towards the lots on this side
            t = u(2.0, 6.0)
            while t < length - 8.0:
                compound = rng.random() < p_compound
                lot_w = u(18.0, 26.0) if compound else u(12.0, 22.0)
                back = STREET_HALF_WIDTH_M + 3.5  # from the street's centre line to the lot
                for row in range(2):
                    lot_d = u(16.0, 24.0) if compound else u(12.0, 20.0)
                    if rng.random() < min(1.0, 0.85 * density) and (row == 0 or rng.random() < 0.6 * amount):
                        off = back + 0.5 * lot_d
                        cx = x0 + dx * (t + 0.5 * lot_w) + nxv * off
                        cy = y0 + dy * (t + 0.5 * lot_w) + nyv * off
                        if not (compound and _compound(rng, placer, s, cx, cy, 0.5 * lot_w, 0.5 * lot_d, yaw,
                                                       (nxv, nyv))):
                            hl, hw = 0.5 * lot_w - u(1.0, 3.0), 0.5 * lot_d - u(1.5, 4.0)
                            if rng.random() < P_ROOMS and hl >= 4.5 and hw >= 4.0:
                                if placer.reserve(cx, cy, hl, hw, yaw):
                                    _house_with_rooms(rng, placer, s, cx, cy, hl, hw, yaw, (nxv, nyv))
                                continue
                            tall = u(10.0, 14.0) if rng.random() < 0.08 else u(4.0, 9.0)
                            if placer.place(KIND_BUILDING, cx, cy, hl, hw, yaw + rng.normal(0.0, 0.02), tall):
                                s.buildings += 1
                    back += lot_d + 5.0
                    compound = rng.random() < p_compound
                t += lot_w + 5.0


def _build_hamlet(rng, placer: _Placer, s: Settlement, amount: float, density: float) -> None:
    """A small map's settlement: a few houses with rooms beside its one street and sometimes a walled
    compound, each tried at several places along either side (a neighbour's lot or the map's edge may
    refuse one)."""
    u = rng.uniform
    (x0, y0), (x1, y1) = s.streets[0]
    length = math.hypot(x1 - x0, y1 - y0)
    dx, dy = (x1 - x0) / length, (y1 - y0) / length
    yaw = math.atan2(dy, dx)
    houses = int(round(min(4.0, 2.0 + amount) * min(1.0, density)))
    compound = rng.random() < min(0.6, 0.3 * amount) * min(1.0, density)
    tries = 0
    while (houses > 0 or compound) and tries < 24:
        side = 1.0 if tries % 2 == 0 else -1.0
        tries += 1
        nxv, nyv = -dy * side, dx * side  # from the street towards the lot
        if compound:
            hl, hw = 0.5 * u(18.0, 24.0), 0.5 * u(16.0, 22.0)
        else:
            hl, hw = u(4.5, 7.0), u(4.0, 6.0)
        along = u(hl, length - hl)
        off = STREET_HALF_WIDTH_M + 2.0 * _CLEARANCE + hw + u(0.0, 3.0)  # set back from the street
        cx, cy = x0 + dx * along + nxv * off, y0 + dy * along + nyv * off
        if compound:
            compound = not _compound(rng, placer, s, cx, cy, hl, hw, yaw, (nxv, nyv))
        elif placer.reserve(cx, cy, hl, hw, yaw):
            _house_with_rooms(rng, placer, s, cx, cy, hl, hw, yaw, (nxv, nyv))
            houses -= 1


def _compound(rng, placer: _Placer, s: Settlement, cx, cy, hl, hw, yaw, towards) -> bool:
    """A walled yard of half sizes (hl along the street, hw away from it) with a gate in the street-side
    wall and a house at the back leaving a 3.5 m walk all round it. False when the lot is taken."""
    if not placer.reserve(cx, cy, hl, hw, yaw):
        return False
    u = rng.uniform
    c, si = math.cos(yaw), math.sin(yaw)
    nxv, nyv = towards  # away from the street: the yard's depth runs along it
    wall_h, t = u(2.4, 3.2), 0.25

    def at(a, b):  # a along the street, b away from it, from the yard's centre
        return cx + c * a + nxv * b, cy + si * a + nyv * b

    rows = []
    # back and the two sides, whole
    rows.append((*at(0.0, hw - t), hl, t, yaw))
    rows.append((*at(-(hl - t), 0.0), hw, t, yaw + 0.5 * math.pi))
    rows.append((*at(hl - t, 0.0), hw, t, yaw + 0.5 * math.pi))
    # the street side, in two pieces either side of the gate
    gate_half = 0.5 * u(3.5, 5.0)
    g = u(-(hl - gate_half - 2.0), hl - gate_half - 2.0)
    for a0, a1 in ((-hl, g - gate_half), (g + gate_half, hl)):
        if a1 - a0 > 0.2:
            rows.append((*at(0.5 * (a0 + a1), -(hw - t)), 0.5 * (a1 - a0), t, yaw))
    for x, y, a, b, w in rows:
        placer.add(KIND_WALL, x, y, a, b, w, wall_h)
    house_hl, house_hw = hl - 3.5 - 2 * t, 0.5 * (2 * hw - 2 * t - 3.5 - 6.0)
    if house_hl >= 3.0 and house_hw >= 2.5:  # a house at the back, the yard in front
        bx, by = at(0.0, hw - 2 * t - 3.5 - house_hw)
        placer.add(KIND_BUILDING, bx, by, house_hl, house_hw, yaw, u(4.0, 8.0))
        s.buildings += 1
    for _ in range(int(rng.integers(0, 3))):  # crates in the yard, clear of the gate
        ax, ay = at(u(-hl + 2.0, hl - 2.0), -(hw - 2.5))
        if abs(((ax - cx) * c + (ay - cy) * si) - g) > gate_half + 2.0:
            placer.add(KIND_CRATE, ax, ay, u(0.5, 0.9), u(0.5, 0.9), yaw, u(1.0, 1.8))
    s.compounds.append((cx, cy, hl, hw, yaw, at(g, -hw)))
    return True


def _wall_with_openings(placer: _Placer, at, a0, a1, b, yaw, height, openings) -> None:
    """A straight wall from a0 to a1 along one side of a house (at(a, b) places points), broken by
    ``openings``: (centre, half width, sill) each, a door (sill 0) or a window (the wall below the sill
    stays); the roof over the house is the lintel above every opening."""
    edges = [a0]
    for c, half, _ in sorted(openings):
        edges += [c - half, c + half]
    edges.append(a1)
    for i in range(0, len(edges), 2):
        lo, hi = edges[i], edges[i + 1]
        if hi - lo > 0.05:
            placer.add(KIND_BUILDING, *at(0.5 * (lo + hi), b), 0.5 * (hi - lo), WALL_HALF_M, yaw, height)
    for c, half, sill in openings:
        if sill > 0.0:
            placer.add(KIND_BUILDING, *at(c, b), half, WALL_HALF_M, yaw, sill)


def _house_with_rooms(rng, placer: _Placer, s: Settlement, cx, cy, hl, hw, yaw, towards) -> None:
    """A house one can go into: outer walls with a door on the street and windows, a partition with a
    doorway when it is long enough for two rooms, and a roof over all of it (the lintel of every opening).
    Its footprint is reserved already."""
    u = rng.uniform
    c, si = math.cos(yaw), math.sin(yaw)
    nxv, nyv = towards
    t = WALL_HALF_M

    def at(a, b):  # a along the street, b away from it
        return cx + c * a + nxv * b, cy + si * a + nyv * b

    def window(a_lo, a_hi):
        return (u(a_lo + 1.5, a_hi - 1.5), 0.5 * u(1.4, 2.2), WINDOW_SILL_M)

    # the street side: a door, and a window beside it when there is room
    door = (u(-hl + 2.5, hl - 2.5), 0.5 * DOOR_WIDTH_M, 0.0)
    front = [door]
    if hl >= 6.0:
        w = window(-hl, door[0] - door[1] - 0.5) if door[0] > 0 else window(door[0] + door[1] + 0.5, hl)
        if abs(w[0] - door[0]) > w[1] + door[1] + 0.5 and abs(w[0]) + w[1] < hl - 1.0:
            front.append(w)
    _wall_with_openings(placer, at, -hl, hl, -(hw - t), yaw, ROOM_HEIGHT_M, front)
    _wall_with_openings(placer, at, -hl, hl, hw - t, yaw, ROOM_HEIGHT_M, [window(-hl, hl)])  # the back

    def at_side(a, b):  # the side walls run away from the street: swap the axes
        return at(b, a)

    for side in (-1.0, 1.0):
        openings = [window(-hw, hw)] if hw >= 3.5 and rng.random() < 0.7 else []
        _wall_with_openings(placer, at_side, -hw + 2 * t, hw - 2 * t, side * (hl - t), yaw + 0.5 * math.pi,
                            ROOM_HEIGHT_M, openings)
    split = u(-0.3, 0.3) * hl
    if hl >= 6.0 and abs(split - door[0]) > door[1] + 1.5:  # two rooms: a partition across (clear of the door)
        gap = (u(-hw + 2.0, hw - 2.0), 0.5 * DOOR_WIDTH_M, 0.0)
        _wall_with_openings(placer, at_side, -hw + 2 * t, hw - 2 * t, split, yaw + 0.5 * math.pi, ROOM_HEIGHT_M, [gap])
    placer.add_roof(cx, cy, hl, hw, yaw, ROOF_UNDERSIDE_M, ROOM_HEIGHT_M)
    s.buildings += 1
    s.houses_with_rooms.append((cx, cy, hl, hw, yaw, at(door[0], -hw), at(door[0], -hw + 2.0)))


def _bridge_railings(placer: _Placer, plan: SettledPlan, ravine_y, xs) -> None:
    """Low walls along both sides of each causeway."""
    if ravine_y is None:
        return
    half = RAVINE_HALF_WIDTH_M + 2.0
    for bx in plan.bridges:
        yc = float(np.interp(bx, xs, ravine_y))
        for side in (-1.0, 1.0):
            placer.add(KIND_LOW_WALL, bx + side * (BRIDGE_HALF_WIDTH_M + 0.2), yc, half, 0.15, 0.5 * math.pi, 1.0)


def _broken_line(rng, placer: _Placer, kind, a, b, thick, tall, gap) -> None:
    """Segments from a to b with gaps to walk through."""
    (x0, y0), (x1, y1) = a, b
    length = math.hypot(x1 - x0, y1 - y0)
    if length < 1.0:
        return
    dx, dy = (x1 - x0) / length, (y1 - y0) / length
    t = rng.uniform(0.0, 3.0)
    while t < length - 2.0:
        seg = min(rng.uniform(8.0, 25.0), length - t)
        mid = t + 0.5 * seg
        placer.place(kind, x0 + dx * mid, y0 + dy * mid, 0.5 * seg, thick, math.atan2(dy, dx), rng.uniform(*tall))
        t += seg + rng.uniform(*gap)


def _fields(rng, placer: _Placer, plan: SettledPlan, width, height, counts) -> None:
    """Fields outside the settlements, fenced or walled along their edges (broken, with gaps)."""
    u = rng.uniform
    for _ in range(counts["field"]):
        cx, cy = u(0.0, width), u(0.0, height)
        if any(math.hypot(cx - s.x, cy - s.y) < s.radius + 40.0 for s in plan.settlements):
            continue
        hl, hw, yaw = u(25.0, 60.0), u(20.0, 45.0), u(0.0, math.pi)
        plan.fields.append((cx, cy, hl, hw, yaw))
        c, s = math.cos(yaw), math.sin(yaw)
        corners = [(cx + c * a - s * b, cy + s * a + c * b) for a, b in ((-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw))]
        stone = rng.random() < 0.35
        for i in range(4):
            if stone:
                _broken_line(rng, placer, KIND_LOW_WALL, corners[i], corners[(i + 1) % 4], 0.25, (0.9, 1.1),
                             (3.0, 6.0))
            else:
                _broken_line(rng, placer, KIND_FENCE, corners[i], corners[(i + 1) % 4], 0.075, (1.4, 1.9),
                             (3.0, 8.0))


def _woods(rng, placer: _Placer, plan: SettledPlan, width, height, amount: float) -> None:
    """Woods of close-set trees under a canopy (a roof over each crown, from 4.5-6 m up: it hides from
    above, not at eye level), and single trees in the open."""
    u = rng.uniform
    area = width * height / (am.DEFAULT_WIDTH * am.DEFAULT_HEIGHT)
    for _ in range(int(round(10 * area * amount))):
        wx, wy, wr = u(0.0, width), u(0.0, height), u(18.0, 45.0)
        if any(math.hypot(wx - s.x, wy - s.y) < s.radius + wr for s in plan.settlements):
            continue
        plan.woods.append((wx, wy, wr))
        for _ in range(int(wr * wr * math.pi / 20.0)):
            r, a = wr * math.sqrt(u(0.0, 1.0)), u(0.0, 2.0 * math.pi)
            x, y, tall = wx + r * math.cos(a), wy + r * math.sin(a), u(8.0, 16.0)
            if placer.place(KIND_TREE, x, y, u(0.25, 0.55), 0.0, 0.0, tall):
                crown = u(2.0, 3.2)
                placer.add_roof(x, y, crown, crown, u(0.0, 0.5 * math.pi), u(4.5, 6.0), tall)
    for _ in range(int(round(260 * area * amount))):
        placer.place(KIND_TREE, u(0.0, width), u(0.0, height), u(0.25, 0.5), 0.0, 0.0, u(6.0, 12.0))


def _rocks(rng, placer: _Placer, ground, cs, width, height, n: int) -> None:
    """Rocks where the ground slopes (rocky hillsides), a few anywhere."""
    gy, gx = np.gradient(ground, cs)
    slope = np.hypot(gx, gy)
    walkable = math.tan(math.radians(MAX_SLOPE_DEG))
    placed, tries = 0, 0
    while placed < n and tries < 40 * n + 40:
        tries += 1
        x, y = rng.uniform(0.0, width), rng.uniform(0.0, height)
        sl = slope[min(int(y / cs), ground.shape[0] - 1), min(int(x / cs), ground.shape[1] - 1)]
        if rng.random() > 0.15 + 3.0 * min(sl, walkable):
            continue
        if placer.place(KIND_ROCK, x, y, rng.uniform(0.5, 1.0) ** 2 * 3.0, 0.0, 0.0, rng.uniform(0.8, 2.5)):
            placed += 1


def _crates(rng, placer: _Placer, plan: SettledPlan, width, height, n: int) -> None:
    """Crates by the houses and in dumps out in the country."""
    u = rng.uniform
    sites = [(s.x, s.y, 0.8 * s.radius) for s in plan.settlements] or [(u(0, width), u(0, height), 30.0)]
    dumps = [(u(0.0, width), u(0.0, height), 6.0) for _ in range(max(1, n // 25))]
    for i in range(n):
        x, y, r = (sites if i % 2 == 0 else dumps)[int(rng.integers(len(sites if i % 2 == 0 else dumps)))]
        placer.place(KIND_CRATE, x + rng.normal(0.0, r), y + rng.normal(0.0, r), u(0.5, 1.2), u(0.5, 1.2),
                     u(0.0, math.pi), u(1.0, 2.4))
