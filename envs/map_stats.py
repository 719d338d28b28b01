"""What a map offers a fight, in numbers and in a picture: cover, relief, buildings, reachability.

    python -m envs --stats [--terrain settled] [--map-picture PATH]

``map_stats`` is read from the map's arrays alone, so it describes a saved map as well as a generated
one; ``draw_map`` adds a settled map's roads and ravine when given its plan.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from envs.arena_map import (KIND_BUILDING, KIND_WALL, MAX_SLOPE_DEG, NUM_REGIONS, ArenaMap, _shift_or, _steep,
                            spawn_regions)

COVER_HEIGHT_M = 0.9  # an obstacle at least this tall hides a crouched body
COVER_REACH_M = 10.0
_COVER_CELL_M = 2.0  # the grid the "within 10 m of cover" share is counted on
ROOM_ROOF_M = 4.0  # a roof whose underside is lower than this over the ground is a room's; higher, a canopy


@njit(cache=True)
def _label(open_cells, labels):
    """4-connected components of the open cells: labels 1.., 0 where closed; returns the sizes (index =
    label)."""
    ny, nx = open_cells.shape
    stack = np.empty(ny * nx, np.int64)
    sizes = [0]
    n = 0
    for sy in range(ny):
        for sx in range(nx):
            if not open_cells[sy, sx] or labels[sy, sx] != 0:
                continue
            n += 1
            labels[sy, sx] = n
            top, size = 1, 0
            stack[0] = sy * nx + sx
            while top > 0:
                top -= 1
                v = stack[top]
                y, x = v // nx, v % nx
                size += 1
                for k in range(4):
                    yy = y + (1 if k == 0 else (-1 if k == 1 else 0))
                    xx = x + (1 if k == 2 else (-1 if k == 3 else 0))
                    if 0 <= yy < ny and 0 <= xx < nx and open_cells[yy, xx] and labels[yy, xx] == 0:
                        labels[yy, xx] = n
                        stack[top] = yy * nx + xx
                        top += 1
            sizes.append(size)
    return np.array(sizes, np.int64)


def walkable_components(arena_map: ArenaMap) -> tuple[np.ndarray, np.ndarray]:
    """(labels, sizes): the map's walkable cells (not ``blocked``) in 4-connected pieces, labelled 1..n
    (0: blocked); ``sizes[label]`` cells each."""
    labels = np.zeros(arena_map.blocked.shape, np.int64)
    sizes = _label(~arena_map.blocked, labels)
    return labels, sizes


def reachable(arena_map: ArenaMap) -> np.ndarray:
    """The walkable cells of the largest connected piece: where a match can be played out."""
    labels, sizes = walkable_components(arena_map)
    if len(sizes) < 2:
        return np.zeros(labels.shape, bool)
    return labels == int(np.argmax(sizes[1:]) + 1)


def room_roofs(arena_map: ArenaMap) -> np.ndarray:
    """Cells under a roof low enough to be a room's (its underside within ROOM_ROOF_M of the ground); higher
    roofs are the woods' canopy."""
    return arena_map.ceiling[0] - arena_map.ground < ROOM_ROOF_M


def _cover_near(arena_map: ArenaMap) -> np.ndarray:
    """Per cell: an obstacle at least COVER_HEIGHT_M tall stands within COVER_REACH_M (counted on a 2 m
    grid, so within about a metre)."""
    tall = (arena_map.top - arena_map.ground) >= COVER_HEIGHT_M
    k = int(round(_COVER_CELL_M / arena_map.cell_size))
    ny, nx = tall.shape
    cy, cx = -(-ny // k), -(-nx // k)
    pad = np.zeros((cy * k, cx * k), bool)
    pad[:ny, :nx] = tall
    coarse = pad.reshape(cy, k, cx, k).any(axis=(1, 3))
    near = coarse.copy()
    r = int(math.ceil(COVER_REACH_M / _COVER_CELL_M))
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if (dx * dx + dy * dy) * _COVER_CELL_M ** 2 > COVER_REACH_M ** 2 or (dx == 0 and dy == 0):
                continue
            _shift_or(near, coarse, dy, dx)
    return np.repeat(np.repeat(near, k, axis=0), k, axis=1)[:ny, :nx]


def map_stats(arena_map: ArenaMap) -> dict:
    """The map's figures: relief, slopes, cover, buildings, and what can be reached, in all and per spawn
    region."""
    m = arena_map
    cs = m.cell_size
    walk = ~m.blocked
    gy, gx = np.gradient(m.ground.astype(np.float64), cs)
    slope_deg = np.degrees(np.arctan(np.hypot(gx, gy)))
    steep = _steep(m.ground, cs)
    near = _cover_near(m)
    main = reachable(m)
    kinds = m.obstacles[:, 0].astype(int) if len(m.obstacles) else np.zeros(0, int)
    # a building is a connected block of building cells (a house with rooms is many wall rows)
    building_cells = m.kind == KIND_BUILDING
    building_labels = np.zeros(building_cells.shape, np.int64)
    _label(building_cells, building_labels)
    roofed = room_roofs(m)
    roof_labels = np.zeros(roofed.shape, np.int64)
    n_roofed = len(_label(roofed, roof_labels)) - 1
    indoors = roofed & walk
    canopy = (m.ceiling[0] < np.inf) & ~roofed
    out = {
        "size_m": [m.width, m.height],
        "relief_m": float(m.ground.max() - m.ground.min()),
        "steepest_walkable_deg": float(slope_deg[walk & ~steep].max()) if (walk & ~steep).any() else 0.0,
        "steep_share": float(steep.mean()),
        "walkable_share": float(walk.mean()),
        "cover_within_10m_share": float(near[walk].mean()) if walk.any() else 0.0,
        "far_from_cover_share": float(1.0 - near[walk].mean()) if walk.any() else 0.0,
        "buildings": int(building_labels.max()),
        "buildings_with_rooms": int(n_roofed),
        "walls": int((kinds == KIND_WALL).sum()),
        "obstacles": int(len(kinds)),
        "interior_area_m2": float(indoors.sum() * cs * cs),  # walkable ground under a room's roof
        "canopy_area_m2": float(canopy.sum() * cs * cs),
        "unreachable_share": float((walk & ~main).sum() / max(walk.sum(), 1)),
        "regions": [],
    }
    ny, nx = m.ground.shape
    yc = (np.arange(ny) + 0.5) * cs
    xc = (np.arange(nx) + 0.5) * cs
    for r, (x0, y0, x1, y1) in enumerate(spawn_regions(m.width, m.height)):
        iy = (yc >= y0) & (yc < y1)
        ix = (xc >= x0) & (xc < x1)
        w = walk[np.ix_(iy, ix)]
        window = np.ix_(iy, ix)
        out["regions"].append({
            "region": r,
            "relief_m": float(np.ptp(m.ground[np.ix_(iy, ix)])),
            "walkable_share": float(w.mean()),
            "cover_within_10m_share": float(near[np.ix_(iy, ix)][w].mean()) if w.any() else 0.0,
            "open_share": float(1.0 - near[np.ix_(iy, ix)][w].mean()) if w.any() else 0.0,
            "buildings": int(len(np.unique(building_labels[window][building_labels[window] > 0]))),
            "interior_area_m2": float(indoors[window].sum() * cs * cs),
            "unreachable_share": float((w & ~main[np.ix_(iy, ix)]).sum() / max(w.sum(), 1)),
        })
    assert len(out["regions"]) == NUM_REGIONS
    return out


def format_stats(stats: dict) -> str:
    """The figures as a few lines of text."""
    w, h = stats["size_m"]
    lines = [
        f"map {w:g} x {h:g} m: relief {stats['relief_m']:.1f} m, steepest walkable slope "
        f"{stats['steepest_walkable_deg']:.1f} deg (limit {MAX_SLOPE_DEG:g}), too steep {100 * stats['steep_share']:.1f}%",
        f"walkable {100 * stats['walkable_share']:.1f}%, of it within 10 m of cover "
        f"{100 * stats['cover_within_10m_share']:.1f}%, cut off from the rest {100 * stats['unreachable_share']:.2f}%",
        f"{stats['obstacles']} obstacles: {stats['buildings']} buildings ({stats['buildings_with_rooms']} with "
        f"rooms under a roof), {stats['walls']} walls; interior area {stats['interior_area_m2']:,.0f} m2, "
        f"under canopy {stats['canopy_area_m2']:,.0f} m2",
        "region  relief  walkable  near cover  buildings  indoors  cut off",
    ]
    for r in stats["regions"]:
        lines.append(f"{r['region']:>6}  {r['relief_m']:5.1f} m  {100 * r['walkable_share']:7.1f}%  "
                     f"{100 * r['cover_within_10m_share']:9.1f}%  {r['buildings']:9d}  "
                     f"{r['interior_area_m2']:5.0f} m2  {100 * r['unreachable_share']:6.2f}%")
    return "\n".join(lines)


def draw_map(arena_map: ArenaMap, path, plan=None, title: str | None = None) -> None:
    """The map from above, north up: the ground hill-shaded with 5 m contours, obstacles by kind, ground
    too steep to walk, the spawn regions, and (given a settled map's plan) its roads and ravine; with a
    legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LightSource
    from matplotlib.patches import Patch

    from envs.render import KIND_COLOURS
    from envs.spaces import OBSTACLE_KINDS

    m = arena_map
    extent = (0.0, m.width, 0.0, m.height)
    fig, ax = plt.subplots(figsize=(14, 14 * m.height / m.width + 1.2), dpi=110)
    ground = m.ground.astype(np.float64)
    shade = LightSource(azdeg=315, altdeg=40).hillshade(ground, vert_exag=2.0, dx=m.cell_size, dy=m.cell_size)
    base = np.array([150, 178, 118], float) / 255.0
    rgb = base[None, None, :] * (0.55 + 0.45 * shade[..., None])
    steep = _steep(m.ground, m.cell_size)
    rgb[steep] = rgb[steep] * 0.55 + np.array([0.45, 0.35, 0.3]) * 0.45
    from envs.render import ROOM_COLOUR

    rooms = room_roofs(m)
    rgb[rooms] = ROOM_COLOUR / 255.0
    canopy = (m.ceiling[0] < np.inf) & ~rooms
    rgb[canopy] = rgb[canopy] * 0.5 + np.array([0.1, 0.35, 0.12]) * 0.5
    kind = m.kind.astype(int)
    solid = kind > 0
    rgb[solid] = KIND_COLOURS[kind[solid]] / 255.0
    ax.imshow(rgb, origin="lower", extent=extent, interpolation="nearest")
    levels = np.arange(math.floor(ground.min() / 5) * 5, ground.max() + 5, 5.0)
    if len(levels) > 1:
        ax.contour(ground, levels=levels, origin="lower", extent=extent, colors="k", linewidths=0.3, alpha=0.35)
    handles = []
    if plan is not None:
        for line in plan.roads:
            ax.plot(line[:, 0], line[:, 1], color="#d9c48c", lw=1.6, alpha=0.9, solid_capstyle="round")
        if plan.roads:
            handles.append(plt.Line2D([], [], color="#d9c48c", lw=2, label="road"))
        if plan.ravine is not None:
            ax.plot(plan.ravine[:, 0], plan.ravine[:, 1], color="#4a7fb5", lw=1.2)
            handles.append(plt.Line2D([], [], color="#4a7fb5", lw=2, label="ravine (crossed at bridges and fords)"))
            for fx in plan.fords:
                fy = float(np.interp(fx, plan.ravine[:, 0], plan.ravine[:, 1]))
                ax.plot(fx, fy, marker="v", color="#4a7fb5", ms=6, mec="white", mew=0.6)
            handles.append(plt.Line2D([], [], color="#4a7fb5", marker="v", ls="", mec="white", label="ford"))
    for x0, y0, x1, y1 in spawn_regions(m.width, m.height):
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="white", lw=0.8, ls="--", alpha=0.7))
    for r, (x0, y0, x1, y1) in enumerate(spawn_regions(m.width, m.height)):
        ax.text(x0 + 4, y1 - 4, f"region {r}", color="white", fontsize=8, va="top")
    present = sorted(set(np.unique(kind[solid]).tolist()))
    handles += [Patch(color=KIND_COLOURS[k] / 255.0, label=OBSTACLE_KINDS[k - 1].replace("_", " ")) for k in present]
    if rooms.any():
        handles.append(Patch(color=ROOM_COLOUR / 255.0, label="floor under a roof (rooms)"))
    if canopy.any():
        handles.append(Patch(color=tuple(base * 0.5 + np.array([0.1, 0.35, 0.12]) * 0.5), label="under the woods' canopy"))
    handles.append(Patch(color=tuple(base * 0.55 + np.array([0.45, 0.35, 0.3]) * 0.45), label=f"steeper than {MAX_SLOPE_DEG:g} deg"))
    handles.append(plt.Line2D([], [], color="k", lw=0.5, alpha=0.5, label="5 m contours"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=6, fontsize=9, frameon=False)
    ax.set_xlim(0, m.width)
    ax.set_ylim(0, m.height)
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
