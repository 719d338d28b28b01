"""A navigation mesh of the map's walkable ground, with A* and string pulling.

Build: the walkable area is the map minus every obstacle footprint grown by
``NAVMESH_CLEARANCE`` (the agent's radius plus a margin for the 0.5 m
collision grid) and minus every cell of the map's blocked grid grown by
``BLOCKED_MARGIN`` (the grid is what collision refuses, and on diagonals it
reaches further than the clearance; steep ground is in it too), so that no
straight segment of a path crosses a cell the agent may not enter. The area
is cut into square tiles (bounding the size of triangles, which keeps the corridor choice of A* honest in wide open fields) and each
tile is triangulated by shapely's constrained Delaunay triangulation.
Triangles sharing an edge are neighbours.

Query: weighted A* over triangles (each triangle entered at the point of its
portal nearest to where the previous one was entered), then the "simple stupid
funnel" pass over the corridor's portals, giving the straight path of corner
points. The mesh is cached on disk per map content hash.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import math
import os
import weakref
from pathlib import Path

import numpy as np
import shapely
from numba import njit
from shapely.geometry import box
from shapely.strtree import STRtree

from envs.arena_map import AGENT_RADIUS, DISC_KINDS, ArenaMap

log = logging.getLogger(__name__)

NAVMESH_CLEARANCE = AGENT_RADIUS + 0.6  # metres kept from every obstacle footprint and the map edge
# metres kept from every cell of the map's blocked grid: the grid (cells whose centre is within AGENT_RADIUS of
# an obstacle cell, steep ground) reaches up to ~1.5 m from a footprint on diagonals, past the clearance above,
# and a path the agent follows must never lead into a cell its collision refuses
BLOCKED_MARGIN = 0.4
TILE_SIZE = 20.0  # metres; triangles never span more than a tile
SNAP_RADIUS = 3.0  # a query point this close to the mesh is moved onto it
# Weighted A*: the corridor found is at most this factor longer than the best one;
# measured on the default map, 1.2 costs 0.4% of path length and saves 8x the expansions.
HEURISTIC_WEIGHT = 1.2
MAX_PATH_CORNERS = 512
# A cached mesh is reused only when this very file built it.
_BUILD_HASH = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]


def cache_dir() -> Path:
    """Where built meshes are kept: $ARENA_CACHE_DIR, else ~/.cache/arena-league."""
    root = os.environ.get("ARENA_CACHE_DIR") or Path.home() / ".cache" / "arena-league"
    return Path(root) / "navmesh"


# The navmesh of each map object in this process (its triangle grid alone is a map-sized array, and
# rasterising it takes about 30 ms): the arenas of one map share its arrays.
_BUILT: "weakref.WeakKeyDictionary[ArenaMap, Navmesh]" = weakref.WeakKeyDictionary()


class Navmesh:
    """Triangles of the walkable ground and path queries over them."""

    def __init__(self, triangles: np.ndarray, neighbours: np.ndarray, width: float, height: float,
                 cell_size: float = 0.5):
        self.triangles = np.ascontiguousarray(triangles, np.float64)  # (T, 3, 2), counter-clockwise
        self.neighbours = np.ascontiguousarray(neighbours, np.int32)  # (T, 3): across edge k = (v[k], v[k+1])
        self.width, self.height, self.cell_size = float(width), float(height), float(cell_size)
        self.component = _components(self.neighbours)
        # the piece a match is played on, the largest by area (the others are pockets the obstacles cut off)
        area = np.abs(_signed_area(self.triangles))
        self.main_component = int(np.argmax(np.bincount(self.component, weights=area))) if len(area) else -1
        self.triangle_grid = np.full((int(round(height / cell_size)), int(round(width / cell_size))), -1, np.int32)
        _rasterise_triangles(self.triangles, cell_size, self.triangle_grid)
        self._new_scratch()

    def _new_scratch(self) -> None:
        n = len(self.triangles)
        # A* scratch, reused by every query (a stamp marks what the current query touched)
        self._g = np.zeros(n)
        self._came = np.zeros(n, np.int32)
        self._entry = np.zeros((n, 2))
        self._stamp = np.zeros(n, np.int32)
        self._closed = np.zeros(n, np.int32)
        self._heap_key = np.zeros(8 * n + 16)
        self._heap_node = np.zeros(8 * n + 16, np.int32)
        self._query = 0
        self.last_corridor = np.zeros(0, np.int32)  # triangles of the last query's path, start first
        self._corners = np.zeros((MAX_PATH_CORNERS, 2))

    # -- build and cache ---------------------------------------------------------

    def sharing_mesh(self) -> "Navmesh":
        """Another navmesh over the same triangles, grids and components (read only, shared), with its own
        query scratch: what each arena of one map needs."""
        other = copy.copy(self)  # shallow: the mesh's arrays are shared
        other._new_scratch()
        return other

    @classmethod
    def for_map(cls, arena_map: ArenaMap, use_cache: bool = True) -> "Navmesh":
        """The map's navmesh: shared with the other arenas of this map object in the process (lanes of a
        match runner, a collector's envs), else from the disk cache when one was built before."""
        if use_cache:
            built = _BUILT.get(arena_map)
            if built is None:
                built = _BUILT[arena_map] = cls._load_or_build(arena_map)
            return built.sharing_mesh()
        return cls._load_or_build(arena_map, use_cache=False)

    @classmethod
    def _load_or_build(cls, arena_map: ArenaMap, use_cache: bool = True) -> "Navmesh":
        key = hashlib.sha256(f"{arena_map.content_hash()}:{_BUILD_HASH}".encode()).hexdigest()[:32]
        path = cache_dir() / f"{key}.npz"
        if use_cache and path.exists():
            try:
                with np.load(path, allow_pickle=False) as f:
                    tris, nbrs = f["triangles"], f["neighbours"]
                if tris.ndim == 3 and tris.shape[1:] == (3, 2) and nbrs.shape == (len(tris), 3):
                    return cls(tris, nbrs, arena_map.width, arena_map.height, arena_map.cell_size)
                log.warning("navmesh cache %s has the wrong shapes; rebuilding", path)
            except (OSError, ValueError, KeyError) as err:
                log.warning("navmesh cache %s unreadable (%s); rebuilding", path, err)
        mesh = cls.build(arena_map)
        if use_cache:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
            with open(tmp, "wb") as f:
                np.savez(f, triangles=mesh.triangles, neighbours=mesh.neighbours)
            os.replace(tmp, path)
        return mesh

    @classmethod
    def build(cls, arena_map: ArenaMap) -> "Navmesh":
        c = NAVMESH_CLEARANCE
        w, h = arena_map.width, arena_map.height
        grown = _grown_footprints(arena_map.obstacles, c) + _blocked_shapes(arena_map.blocked, arena_map.cell_size,
                                                                               BLOCKED_MARGIN)
        tree = STRtree(grown) if grown else None
        triangles = []
        for x0 in np.arange(0.0, w, TILE_SIZE):
            for y0 in np.arange(0.0, h, TILE_SIZE):
                tile = box(max(x0, c), max(y0, c), min(x0 + TILE_SIZE, w - c), min(y0 + TILE_SIZE, h - c))
                if tile.is_empty or tile.area <= 0:
                    continue
                if tree is not None:
                    hits = tree.query(tile)
                    if len(hits):
                        tile = tile.difference(shapely.union_all([grown[i] for i in hits]))
                if tile.is_empty:
                    continue
                for tri in shapely.constrained_delaunay_triangles(tile).geoms:
                    triangles.append(np.asarray(tri.exterior.coords)[:3])
        # one coordinate per shared vertex: neighbouring tiles compute their common
        # boundary points separately, and the funnel compares vertices for equality
        tris = np.round(np.array(triangles, np.float64).reshape(-1, 3, 2), 5)
        # counter-clockwise, and no slivers of zero area
        area = _signed_area(tris)
        tris[area < 0] = tris[area < 0][:, ::-1]
        tris = tris[np.abs(area) > 1e-9]
        return cls(tris, _neighbours(tris), w, h, arena_map.cell_size)

    # -- queries -------------------------------------------------------------------

    def locate(self, x: float, y: float) -> tuple[int, float, float]:
        """(triangle, x, y) of the mesh point nearest (x, y) within SNAP_RADIUS, or (-1, x, y)."""
        return _locate(self.triangles, self.triangle_grid, self.cell_size, x, y, SNAP_RADIUS)

    def on_main_piece(self, x: float, y: float) -> bool:
        """Whether (x, y) snaps onto the mesh's main piece, so a path from the rest of the map reaches it."""
        t, _, _ = self.locate(x, y)
        return t >= 0 and self.component[t] == self.main_component

    def find_path(self, start, goal) -> np.ndarray | None:
        """Corner points (K, 2) of a short walkable path from start to goal,
        starting and ending at the query points; None when no path exists
        (a point off the mesh, or in another connected part of it)."""
        sx, sy = float(start[0]), float(start[1])
        gx, gy = float(goal[0]), float(goal[1])
        self._query += 1
        n, n_tri = _find_path(self.triangles, self.neighbours, self.component, self.triangle_grid, self.cell_size,
                       sx, sy, gx, gy, SNAP_RADIUS, self._g, self._came, self._entry, self._stamp, self._closed,
                       self._heap_key, self._heap_node, self._query, self._corners)
        self.last_corridor = self._heap_node[:n_tri][::-1].copy()
        if n <= 0:
            return None
        return self._corners[:n].copy()

    @property
    def num_triangles(self) -> int:
        return len(self.triangles)

    def walkable_polygon(self):
        """The mesh as one shapely geometry (for tests and pictures)."""
        return shapely.union_all(shapely.polygons(self.triangles))


def path_length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if path is not None and len(path) > 1 else 0.0


# ============================================================================
# Mesh building helpers
# ============================================================================


def _grown_footprints(obstacles: np.ndarray, clearance: float) -> list:
    """Each obstacle's footprint grown by the clearance, with few vertices (the
    mesh's size follows them): rectangles grow exactly, discs become the
    octagon drawn round the grown circle."""
    octagon = np.exp(1j * (np.pi / 8 + np.arange(8) * np.pi / 4)) / math.cos(math.pi / 8)
    shapes = []
    for kind, cx, cy, hl, hw, yaw, _height in obstacles.astype(np.float64):
        if int(kind) in DISC_KINDS:
            ring = (hl + clearance) * octagon
            shapes.append(shapely.Polygon(np.stack([cx + ring.real, cy + ring.imag], axis=1)))
        else:
            corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [hl + clearance, hw + clearance]
            c, s = math.cos(yaw), math.sin(yaw)
            shapes.append(shapely.Polygon(np.stack([cx + c * corners[:, 0] - s * corners[:, 1],
                                                    cy + s * corners[:, 0] + c * corners[:, 1]], axis=1)))
    return shapes


def _blocked_shapes(blocked: np.ndarray, cs: float, margin: float) -> list:
    """The blocked grid's cells as polygons grown by ``margin``: row runs of cells merged, then simplified
    within half the margin (so the result still covers every blocked cell, with few vertices)."""
    boxes = []
    for iy in range(blocked.shape[0]):
        row = np.concatenate([[False], blocked[iy], [False]])
        edges = np.flatnonzero(row[1:] != row[:-1])
        for x0, x1 in zip(edges[::2], edges[1::2]):
            boxes.append(box(x0 * cs, iy * cs, x1 * cs, (iy + 1) * cs))
    if not boxes:
        return []
    merged = shapely.union_all(boxes).buffer(margin, join_style="mitre").simplify(0.85 * margin)
    return list(getattr(merged, "geoms", [merged]))


def _signed_area(tris: np.ndarray) -> np.ndarray:
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _neighbours(tris: np.ndarray) -> np.ndarray:
    """Triangle across each edge, matching edges by their (rounded) end points."""
    keys = np.round(tris * 1e5).astype(np.int64)
    edge_owner: dict[tuple, tuple[int, int]] = {}
    nbrs = np.full((len(tris), 3), -1, np.int32)
    for t in range(len(tris)):
        for k in range(3):
            p, q = tuple(keys[t, k]), tuple(keys[t, (k + 1) % 3])
            key = (p, q) if p <= q else (q, p)
            other = edge_owner.pop(key, None)
            if other is None:
                edge_owner[key] = (t, k)
            else:
                nbrs[t, k] = other[0]
                nbrs[other[0], other[1]] = t
    return nbrs


def _components(nbrs: np.ndarray) -> np.ndarray:
    comp = np.full(len(nbrs), -1, np.int32)
    _label_components(nbrs, comp)
    return comp


@njit(cache=True)
def _label_components(nbrs, comp):
    stack = np.empty(len(nbrs), np.int32)
    label = 0
    for s in range(len(nbrs)):
        if comp[s] >= 0:
            continue
        top = 0
        stack[0] = s
        comp[s] = label
        while top >= 0:
            t = stack[top]
            top -= 1
            for k in range(3):
                u = nbrs[t, k]
                if u >= 0 and comp[u] < 0:
                    comp[u] = label
                    top += 1
                    stack[top] = u
        label += 1


@njit(cache=True)
def _rasterise_triangles(tris, cs, grid):
    ny, nx = grid.shape
    for t in range(tris.shape[0]):
        x0 = min(tris[t, 0, 0], tris[t, 1, 0], tris[t, 2, 0])
        x1 = max(tris[t, 0, 0], tris[t, 1, 0], tris[t, 2, 0])
        y0 = min(tris[t, 0, 1], tris[t, 1, 1], tris[t, 2, 1])
        y1 = max(tris[t, 0, 1], tris[t, 1, 1], tris[t, 2, 1])
        for iy in range(max(int(y0 / cs), 0), min(int(y1 / cs) + 1, ny)):
            for ix in range(max(int(x0 / cs), 0), min(int(x1 / cs) + 1, nx)):
                if _inside(tris, t, (ix + 0.5) * cs, (iy + 0.5) * cs):
                    grid[iy, ix] = t


# ============================================================================
# Query kernels
# ============================================================================


@njit(cache=True, inline="always")
def _cross(ax, ay, bx, by, cx, cy):
    """Twice the signed area of (a, b, c): > 0 when c lies left of a -> b."""
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True, inline="always")
def _same(ax, ay, bx, by):
    return (ax - bx) ** 2 + (ay - by) ** 2 < 1e-12


@njit(cache=True)
def _inside(tris, t, x, y):
    return (_cross(tris[t, 0, 0], tris[t, 0, 1], tris[t, 1, 0], tris[t, 1, 1], x, y) >= -1e-9
            and _cross(tris[t, 1, 0], tris[t, 1, 1], tris[t, 2, 0], tris[t, 2, 1], x, y) >= -1e-9
            and _cross(tris[t, 2, 0], tris[t, 2, 1], tris[t, 0, 0], tris[t, 0, 1], x, y) >= -1e-9)


@njit(cache=True)
def _closest_on_segment(ax, ay, bx, by, px, py):
    dx, dy = bx - ax, by - ay
    n2 = dx * dx + dy * dy
    u = 0.0 if n2 <= 0 else min(max(((px - ax) * dx + (py - ay) * dy) / n2, 0.0), 1.0)
    return ax + u * dx, ay + u * dy


@njit(cache=True)
def _closest_in_triangle(tris, t, x, y):
    if _inside(tris, t, x, y):
        return x, y
    best, bx, by = math.inf, x, y
    for k in range(3):
        cx, cy = _closest_on_segment(tris[t, k, 0], tris[t, k, 1], tris[t, (k + 1) % 3, 0], tris[t, (k + 1) % 3, 1], x, y)
        d = (cx - x) ** 2 + (cy - y) ** 2
        if d < best:
            best, bx, by = d, cx, cy
    return bx, by


@njit(cache=True)
def _locate(tris, grid, cs, x, y, snap):
    ny, nx = grid.shape
    ix, iy = int(math.floor(x / cs)), int(math.floor(y / cs))
    if 0 <= ix < nx and 0 <= iy < ny:
        t = grid[iy, ix]
        if t >= 0 and _inside(tris, t, x, y):
            return t, x, y
    r = int(math.ceil(snap / cs))
    best_t, best_d, bx, by = -1, snap * snap, x, y
    for jy in range(max(iy - r, 0), min(iy + r + 1, ny)):
        for jx in range(max(ix - r, 0), min(ix + r + 1, nx)):
            t = grid[jy, jx]
            if t < 0:
                continue
            cx, cy = _closest_in_triangle(tris, t, x, y)
            d = (cx - x) ** 2 + (cy - y) ** 2
            if d <= best_d:
                best_t, best_d, bx, by = t, d, cx, cy
    return best_t, bx, by


@njit(cache=True)
def _heap_push(keys, nodes, size, key, node):
    i = size
    keys[i], nodes[i] = key, node
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        nodes[parent], nodes[i] = nodes[i], nodes[parent]
        i = parent
    return size + 1


@njit(cache=True)
def _heap_pop(keys, nodes, size):
    node = nodes[0]
    size -= 1
    keys[0], nodes[0] = keys[size], nodes[size]
    i = 0
    while True:
        left, right, smallest = 2 * i + 1, 2 * i + 2, i
        if left < size and keys[left] < keys[smallest]:
            smallest = left
        if right < size and keys[right] < keys[smallest]:
            smallest = right
        if smallest == i:
            break
        keys[smallest], keys[i] = keys[i], keys[smallest]
        nodes[smallest], nodes[i] = nodes[i], nodes[smallest]
        i = smallest
    return node, size


@njit(cache=True)
def _shared_edge(tris, nbrs, t, u):
    for k in range(3):
        if nbrs[t, k] == u:
            return k
    return -1


@njit(cache=True)
def _find_path(tris, nbrs, comp, grid, cs, sx, sy, gx, gy, snap, g, came, entry, stamp, closed, heap_key,
               heap_node, query, corners):
    """Write the corners of the path into ``corners`` and the corridor of
    triangles, goal first, into ``heap_node``; returns both counts, 0 if no path."""
    st, ssx, ssy = _locate(tris, grid, cs, sx, sy, snap)
    gt, sgx, sgy = _locate(tris, grid, cs, gx, gy, snap)
    if st < 0 or gt < 0 or comp[st] != comp[gt]:
        return 0, 0
    # A* over triangles
    stamp[st] = query
    g[st] = 0.0
    came[st] = -1
    entry[st, 0], entry[st, 1] = ssx, ssy
    size = _heap_push(heap_key, heap_node, 0, math.hypot(sgx - ssx, sgy - ssy), st)
    found = st == gt
    cap = heap_key.shape[0] - 4
    while size > 0 and not found:
        t, size = _heap_pop(heap_key, heap_node, size)
        if closed[t] == query:
            continue
        closed[t] = query
        if t == gt:
            found = True
            break
        ex, ey = entry[t, 0], entry[t, 1]
        for k in range(3):
            u = nbrs[t, k]
            if u < 0 or closed[u] == query:
                continue
            ax, ay = tris[t, k, 0], tris[t, k, 1]
            bx, by = tris[t, (k + 1) % 3, 0], tris[t, (k + 1) % 3, 1]
            # enter u at the portal point nearest to the current entry, kept off the portal's ends
            mx, my = ax + 0.1 * (bx - ax), ay + 0.1 * (by - ay)
            nx_, ny_ = bx - 0.1 * (bx - ax), by - 0.1 * (by - ay)
            px, py = _closest_on_segment(mx, my, nx_, ny_, ex, ey)
            cost = g[t] + math.hypot(px - ex, py - ey)
            if u == gt:
                cost += math.hypot(sgx - px, sgy - py)
            if stamp[u] != query or cost < g[u]:
                stamp[u] = query
                g[u] = cost
                came[u] = t
                entry[u, 0], entry[u, 1] = px, py
                if size < cap:
                    h = 0.0 if u == gt else HEURISTIC_WEIGHT * math.hypot(sgx - px, sgy - py)
                    size = _heap_push(heap_key, heap_node, size, cost + h, u)
    if not found:
        return 0, 0
    # the corridor, start to goal
    n_tri = 0
    t = gt
    while t >= 0:
        heap_node[n_tri] = t
        n_tri += 1
        t = came[t]
    # portals (left, right) as seen walking from start to goal
    n_portals = n_tri + 1
    portals = np.empty((n_portals, 4))
    portals[0, 0], portals[0, 1], portals[0, 2], portals[0, 3] = ssx, ssy, ssx, ssy
    for i in range(1, n_tri):
        a = heap_node[n_tri - i]
        b = heap_node[n_tri - i - 1]
        k = _shared_edge(tris, nbrs, a, b)
        # a is counter-clockwise, so crossing edge (v[k], v[k+1]) v[k+1] is on the left
        portals[i, 0], portals[i, 1] = tris[a, (k + 1) % 3, 0], tris[a, (k + 1) % 3, 1]
        portals[i, 2], portals[i, 3] = tris[a, k, 0], tris[a, k, 1]
    portals[n_portals - 1, 0], portals[n_portals - 1, 1] = sgx, sgy
    portals[n_portals - 1, 2], portals[n_portals - 1, 3] = sgx, sgy
    # string pulling
    n = 0
    if ssx != sx or ssy != sy:
        corners[n, 0], corners[n, 1] = sx, sy
        n += 1
    n = _funnel(portals, corners, n)
    if (sgx != gx or sgy != gy) and n < corners.shape[0]:
        corners[n, 0], corners[n, 1] = gx, gy
        n += 1
    return n, n_tri


@njit(cache=True)
def _funnel(portals, corners, n):
    """The simple stupid funnel algorithm (Mononen); appends corners from index n.

    Portals are (left x, left y, right x, right y) as seen walking the corridor."""
    cap = corners.shape[0]
    apex_x, apex_y = portals[0, 0], portals[0, 1]
    left_x, left_y = portals[0, 0], portals[0, 1]
    right_x, right_y = portals[0, 2], portals[0, 3]
    apex_i = left_i = right_i = 0
    corners[n, 0], corners[n, 1] = apex_x, apex_y
    n += 1
    i = 1
    while i < portals.shape[0]:
        lx, ly, rx, ry = portals[i, 0], portals[i, 1], portals[i, 2], portals[i, 3]
        # tighten the right side: the new right point must not lie right of the funnel's right edge
        if _cross(apex_x, apex_y, right_x, right_y, rx, ry) >= 0.0:
            if _same(apex_x, apex_y, right_x, right_y) or _cross(apex_x, apex_y, left_x, left_y, rx, ry) < 0.0:
                right_x, right_y, right_i = rx, ry, i
            else:
                # the right edge crossed over the left one: the left point is a corner
                if n < cap:
                    corners[n, 0], corners[n, 1] = left_x, left_y
                    n += 1
                apex_x, apex_y, apex_i = left_x, left_y, left_i
                right_x, right_y, right_i = apex_x, apex_y, apex_i
                i = apex_i + 1
                continue
        # tighten the left side, mirrored
        if _cross(apex_x, apex_y, left_x, left_y, lx, ly) <= 0.0:
            if _same(apex_x, apex_y, left_x, left_y) or _cross(apex_x, apex_y, right_x, right_y, lx, ly) > 0.0:
                left_x, left_y, left_i = lx, ly, i
            else:
                if n < cap:
                    corners[n, 0], corners[n, 1] = right_x, right_y
                    n += 1
                apex_x, apex_y, apex_i = right_x, right_y, right_i
                left_x, left_y, left_i = apex_x, apex_y, apex_i
                i = apex_i + 1
                continue
        i += 1
    last_x, last_y = portals[portals.shape[0] - 1, 0], portals[portals.shape[0] - 1, 1]
    if n < cap and (corners[n - 1, 0] != last_x or corners[n - 1, 1] != last_y):
        corners[n, 0], corners[n, 1] = last_x, last_y
        n += 1
    return n
