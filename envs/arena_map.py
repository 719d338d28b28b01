"""The arena map: a ground heightfield plus static obstacles, its raster
grids, its spawn regions, and the ``.npz`` file format (docs/map_format.md).

Coordinate frame
----------------
World metres, right-handed, z up: x runs east from 0 to ``width``, y runs
north from 0 to ``height``; the map is the rectangle [0, width] x [0, height].
Yaw is measured counter-clockwise from +x, in radians.

Grids
-----
Every grid is ``(ny, nx)`` with ``ny = height / cell_size`` rows and
``nx = width / cell_size`` columns and is indexed ``grid[iy, ix]``; cell
``(ix, iy)`` is the square ``[ix*cs, (ix+1)*cs) x [iy*cs, (iy+1)*cs)`` and its
values are taken at its centre ``((ix+0.5)*cs, (iy+0.5)*cs)``. Row 0 is the
south edge.

* ``ground`` (stored): ground height in metres at the cell centres.
* ``obstacles`` (stored): one row per obstacle, ``kind, cx, cy, half_length,
  half_width, yaw, height``; ``kind`` is ``1 + OBSTACLE_KINDS.index(name)``.
  Rectangles have their length along the yaw direction; the disc kinds
  (rock, tree) use ``half_length`` as the radius. ``height`` is above the
  local ground, so an obstacle's top follows the terrain under it.
* ``roofs`` (stored, format version 2): one row per roof, ``cx, cy,
  half_length, half_width, yaw, bottom, top``, a slab over the rectangle from
  ``bottom`` to ``top`` above the local ground (rooms, and the lintels of their
  doors and windows).
* ``top`` (derived): ground plus the height of the tallest obstacle that
  overlaps the cell, or the ground itself in the open. Line-of-sight and
  depth rays march over this.
* ``ceiling`` (derived): ``(2, ny, nx)``, the underside and the top of the roof
  over each cell (+inf and -inf where none); rays pass below or above it.
* ``kind`` (derived): 0 in the open, else the kind of that tallest obstacle.
* ``blocked`` (derived): where an agent's centre may not stand. Obstacles
  are rasterised conservatively (any overlap with the cell square counts) and
  then grown by ``AGENT_RADIUS``; steep ground and a margin of
  ``AGENT_RADIUS`` along the map edge are blocked too.

Spawn regions
-------------
The map is cut into 4 columns x 2 rows of equal rectangles (250 x 200 m on
the default map); region ``row * 4 + col``, row 0 being the south half.
"""

from __future__ import annotations

import hashlib
import math
import os
import struct
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from envs.spaces import OBSTACLE_KINDS

__all__ = [
    "AGENT_RADIUS", "MAX_SLOPE_DEG", "FORMAT_VERSION", "DEFAULT_WIDTH", "DEFAULT_HEIGHT", "DEFAULT_CELL_SIZE",
    "REGION_COLS", "REGION_ROWS", "NUM_REGIONS", "KIND_BUILDING", "KIND_WALL", "KIND_LOW_WALL", "KIND_FENCE",
    "KIND_CRATE", "KIND_ROCK", "KIND_TREE", "DISC_KINDS", "BASE_COUNTS", "MAP_FIELDS", "MAP_FIELDS_V2", "OBSTACLE_COLUMNS", "ROOF_COLUMNS",
    "MapFileError", "ArenaMap", "check_generation_args", "generate_map", "load_map", "spawn_regions", "region_of",
]

AGENT_RADIUS = 0.4
MAX_SLOPE_DEG = 30.0
FORMAT_VERSION = 2  # the newest this code reads and writes (1 is read too)

DEFAULT_WIDTH = 1000.0
DEFAULT_HEIGHT = 400.0
DEFAULT_CELL_SIZE = 0.5

REGION_COLS = 4
REGION_ROWS = 2
NUM_REGIONS = REGION_COLS * REGION_ROWS

# Kind codes as stored in the file (0 is open ground in the derived grid).
KIND_BUILDING, KIND_WALL, KIND_LOW_WALL, KIND_FENCE, KIND_CRATE, KIND_ROCK, KIND_TREE = range(1, 8)
assert OBSTACLE_KINDS == ("building", "wall", "low_wall", "fence", "crate", "rock", "tree")
DISC_KINDS = frozenset({KIND_ROCK, KIND_TREE})

# Obstacle counts on the default 1000 x 400 m map at density 1; other maps
# scale them by area.
BASE_COUNTS = {
    "building": 60, "wall": 150, "low_wall": 250, "fence": 100, "crate": 300, "rock": 200, "tree": 500,
}
_BASE_AREA = DEFAULT_WIDTH * DEFAULT_HEIGHT

MAP_FIELDS = ("format_version", "width", "height", "cell_size", "ground", "obstacles")
# Version 2 adds roofs: overhead slabs that rays, bullets and sight pass beneath (rooms, door and window
# lintels). A map without roofs is saved as version 1, which every reader takes.
MAP_FIELDS_V2 = MAP_FIELDS + ("roofs",)
OBSTACLE_COLUMNS = ("kind", "cx", "cy", "half_length", "half_width", "yaw", "height")
ROOF_COLUMNS = ("cx", "cy", "half_length", "half_width", "yaw", "bottom", "top")

# Generated obstacles keep at least twice this much open ground between any
# two footprints and from the map edge. The blocked grid grows each obstacle
# by up to ~1.1 m (conservative cells plus the agent radius), so 3 m leaves a
# walkable corridor everywhere: no obstacles fuse into walls that could cut the
# open space in two or wall off a pocket.
_CLEARANCE = 1.5
_RESERVE_CELL = 1.0


class MapFileError(ValueError):
    """A map file, or arrays handed to ``ArenaMap.from_arrays``, break the format.

    ``source`` names the file (or the caller), ``field`` the offending field
    (None when the file as a whole is unreadable).
    """

    def __init__(self, source: str, field: str | None, problem: str):
        self.source = source
        self.field = field
        where = f"field {field!r} " if field is not None else ""
        super().__init__(f"{source}: {where}{problem}")


# --------------------------------------------------------------------------
# Rasterisation
# --------------------------------------------------------------------------


def _footprint_cells(kind: int, cx: float, cy: float, hl: float, hw: float, yaw: float,
                     cs: float, nx: int, ny: int):
    """Cells of an ``(ny, nx)`` grid of ``cs`` cells whose square overlaps the footprint.

    Returns ``(y0, y1, x0, x1, mask)`` with ``mask`` over ``[y0:y1, x0:x1]``,
    or None when the footprint misses the grid. Overlap is strict (a shared
    edge or corner does not count), so an axis-aligned box on grid lines
    covers exactly the cells inside it.
    """
    h = 0.5 * cs
    if kind in DISC_KINDS:
        ex = ey = hl
    else:
        c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
        ex = hl * c + hw * s
        ey = hl * s + hw * c
    x0 = max(int(math.floor((cx - ex) / cs)), 0)
    x1 = min(int(math.floor((cx + ex) / cs)) + 1, nx)
    y0 = max(int(math.floor((cy - ey) / cs)), 0)
    y1 = min(int(math.floor((cy + ey) / cs)) + 1, ny)
    if x0 >= x1 or y0 >= y1:
        return None
    dx = (np.arange(x0, x1, dtype=np.float64) + 0.5) * cs - cx
    dy = (np.arange(y0, y1, dtype=np.float64) + 0.5) * cs - cy
    if kind in DISC_KINDS:
        # Exact disc-square test: distance from the centre to the square's
        # nearest point.
        qx = np.maximum(np.abs(dx) - h, 0.0)
        qy = np.maximum(np.abs(dy) - h, 0.0)
        mask = (qy[:, None] ** 2 + qx[None, :] ** 2) < hl * hl
    else:
        # Separating-axis test, square against oriented rectangle. The world
        # axes are covered by a 1-D test each; the rectangle's own axes by
        # projecting the centre offset.
        co, si = math.cos(yaw), math.sin(yaw)
        mx = np.abs(dx) < h + ex
        my = np.abs(dy) < h + ey
        reach = h * (abs(co) + abs(si))
        du = dy[:, None] * si + dx[None, :] * co
        dv = dy[:, None] * co - dx[None, :] * si
        mask = (np.abs(du) < hl + reach) & (np.abs(dv) < hw + reach) & my[:, None] & mx[None, :]
    return y0, y1, x0, x1, mask


def _rasterise(obstacles: np.ndarray, cs: float, nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """Tallest obstacle height above ground and its kind, per cell."""
    tall = np.zeros((ny, nx), np.float32)
    kind = np.zeros((ny, nx), np.int8)
    for row in obstacles.astype(np.float64):
        k = int(row[0])
        got = _footprint_cells(k, row[1], row[2], row[3], row[4], row[5], cs, nx, ny)
        if got is None:
            continue
        y0, y1, x0, x1, mask = got
        t = tall[y0:y1, x0:x1]
        # Strictly taller wins, so the earlier row wins a tie: the grids do
        # not depend on anything but the row order.
        m = mask & (np.float32(row[6]) > t)
        t[m] = np.float32(row[6])
        kind[y0:y1, x0:x1][m] = k
    return tall, kind


def _rasterise_roofs(roofs: np.ndarray, ground: np.ndarray, cs: float) -> np.ndarray:
    """(2, ny, nx) float32: the underside and the top (m) of the roof over each cell, +inf and -inf where
    none; where roofs overlap, the lowest underside and the highest top."""
    ny, nx = ground.shape
    ceiling = np.empty((2, ny, nx), np.float32)
    ceiling[0], ceiling[1] = np.inf, -np.inf
    for cx, cy, hl, hw, yaw, bottom, top in roofs.astype(np.float64):
        got = _footprint_cells(KIND_BUILDING, cx, cy, hl, hw, yaw, cs, nx, ny)
        if got is None:
            continue
        y0, y1, x0, x1, mask = got
        g = ground[y0:y1, x0:x1]
        lo, hi = ceiling[0, y0:y1, x0:x1], ceiling[1, y0:y1, x0:x1]
        lo[mask] = np.minimum(lo[mask], g[mask] + np.float32(bottom))
        hi[mask] = np.maximum(hi[mask], g[mask] + np.float32(top))
    return ceiling


def _shift_or(out: np.ndarray, src: np.ndarray, dy: int, dx: int) -> None:
    """out[y, x] |= src[y + dy, x + dx] where both are inside the grid."""
    ny, nx = src.shape
    if abs(dy) >= ny or abs(dx) >= nx:
        return
    oy = slice(max(-dy, 0), ny - max(dy, 0))
    sy = slice(max(dy, 0), ny - max(-dy, 0))
    ox = slice(max(-dx, 0), nx - max(dx, 0))
    sx = slice(max(dx, 0), nx - max(-dx, 0))
    out[oy, ox] |= src[sy, sx]


def _dilate(occupied: np.ndarray, cs: float, radius: float) -> np.ndarray:
    """Cells whose centre lies within ``radius`` of the square of an occupied cell."""
    out = occupied.copy()
    reach = int(math.ceil(radius / cs + 0.5))
    for dy in range(-reach, reach + 1):
        gy = max(abs(dy) - 0.5, 0.0) * cs
        for dx in range(-reach, reach + 1):
            if dx == 0 and dy == 0:
                continue
            gx = max(abs(dx) - 0.5, 0.0) * cs
            if gx * gx + gy * gy <= radius * radius:
                _shift_or(out, occupied, dy, dx)
    return out


def _steep(ground: np.ndarray, cs: float) -> np.ndarray:
    """Cells whose ground slopes more than MAX_SLOPE_DEG: per axis the steeper of the steps to the two
    neighbours. (A centred difference would read the bottom of a V-shaped ravine, and a ridge's crest, as
    level: its two sides cancel.)"""
    g = ground.astype(np.float64)

    def steepest_step(axis: int) -> np.ndarray:
        if g.shape[axis] < 2:
            return np.zeros_like(g)
        d = np.abs(np.diff(g, axis=axis))
        pad = [(0, 0), (0, 0)]
        pad[axis] = (1, 0)
        before = np.pad(d, pad)
        pad[axis] = (0, 1)
        return np.maximum(before, np.pad(d, pad))

    return np.hypot(steepest_step(0), steepest_step(1)) > math.tan(math.radians(MAX_SLOPE_DEG)) * cs


def _edge_margin(ny: int, nx: int, cs: float, width: float, height: float, radius: float) -> np.ndarray:
    x = (np.arange(nx) + 0.5) * cs
    y = (np.arange(ny) + 0.5) * cs
    mx = (x <= radius) | (x >= width - radius)
    my = (y <= radius) | (y >= height - radius)
    return my[:, None] | mx[None, :]


# --------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------


def _grid_count(length: float, cs: float) -> int | None:
    """length / cs when that is (within rounding) a positive whole number."""
    q = length / cs
    n = round(q)
    if n < 1 or abs(q - n) > 1e-9 * max(1.0, q):
        return None
    return int(n)


def _scalar(source: str, name: str, value: Any, integer: bool) -> float | int:
    a = np.asarray(value)
    if a.shape != ():
        raise MapFileError(source, name, f"has shape {a.shape}, expected a scalar")
    ok = a.dtype.kind in ("i", "u") if integer else a.dtype.kind in ("i", "u", "f")
    if not ok:
        want = "an integer" if integer else "a real number"
        raise MapFileError(source, name, f"has dtype {a.dtype}, expected {want}")
    if integer:
        return int(a)
    v = float(a)
    if not math.isfinite(v) or v <= 0.0:
        raise MapFileError(source, name, f"is {v!r}, expected a finite number > 0 (metres)")
    return v


def _float_array(source: str, name: str, value: Any) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype.kind != "f":
        raise MapFileError(source, name, f"has dtype {a.dtype}, expected float32")
    return a


def _row_check(source: str, field: str, rows: np.ndarray, columns: tuple[str, ...]):
    """``bad_rows(mask, problem, col)``: a MapFileError naming the first row where ``mask`` holds, its column
    and what was expected there."""
    def bad_rows(mask: np.ndarray, problem: str, col: int) -> None:
        if mask.any():
            i = int(np.flatnonzero(mask)[0])
            raise MapFileError(source, field, f"row {i} column {columns[col]!r} is {rows[i, col]!r}, "
                                              f"expected {problem}")
    return bad_rows


def _validated(source: str, fields: dict[str, Any]) -> dict[str, Any]:
    """The fields, checked and normalised (float32, C order), or MapFileError. ``roofs`` comes back as
    an (N, 7) array, empty for a version-1 map."""
    if "format_version" not in fields:
        raise MapFileError(source, "format_version", f"is missing; a map holds exactly {', '.join(MAP_FIELDS)}")
    # The version first: it says which fields the map holds.
    version = _scalar(source, "format_version", fields["format_version"], integer=True)
    if version not in (1, 2):
        raise MapFileError(source, "format_version", f"is {version}, expected 1 or 2")
    names = MAP_FIELDS if version == 1 else MAP_FIELDS_V2
    missing = [n for n in names if n not in fields]
    if missing:
        raise MapFileError(source, missing[0], f"is missing; a version-{version} map holds exactly {', '.join(names)}")
    extra = sorted(set(fields) - set(names))
    if extra:
        raise MapFileError(source, extra[0], f"is not part of the format; a version-{version} map holds exactly "
                                             f"{', '.join(names)}")
    width = _scalar(source, "width", fields["width"], integer=False)
    height = _scalar(source, "height", fields["height"], integer=False)
    cs = _scalar(source, "cell_size", fields["cell_size"], integer=False)
    nx = _grid_count(width, cs)
    if nx is None:
        raise MapFileError(source, "width", f"is {width:g} m, expected a whole multiple of cell_size {cs:g} m")
    ny = _grid_count(height, cs)
    if ny is None:
        raise MapFileError(source, "height", f"is {height:g} m, expected a whole multiple of cell_size {cs:g} m")

    ground = _float_array(source, "ground", fields["ground"])
    if ground.shape != (ny, nx):
        raise MapFileError(source, "ground", f"has shape {ground.shape}, expected ({ny}, {nx}) for a "
                                             f"{width:g} x {height:g} m map at {cs:g} m cells")
    ground = np.ascontiguousarray(ground, dtype=np.float32)
    if not np.isfinite(ground).all():
        iy, ix = np.argwhere(~np.isfinite(ground))[0]
        raise MapFileError(source, "ground", f"holds {ground[iy, ix]} at [{iy}, {ix}], expected finite heights (m)")

    obstacles = _float_array(source, "obstacles", fields["obstacles"])
    if obstacles.ndim != 2 or obstacles.shape[1] != len(OBSTACLE_COLUMNS):
        raise MapFileError(source, "obstacles", f"has shape {obstacles.shape}, expected (N, 7) rows of "
                                                f"{', '.join(OBSTACLE_COLUMNS)}")
    obstacles = np.ascontiguousarray(obstacles, dtype=np.float32)
    o = obstacles.astype(np.float64)

    bad_rows = _row_check(source, "obstacles", obstacles, OBSTACLE_COLUMNS)

    for col in range(o.shape[1]):
        bad_rows(~np.isfinite(o[:, col]), "a finite number", col)
    k = o[:, 0]
    bad_rows((k != np.round(k)) | (k < 1) | (k > len(OBSTACLE_KINDS)),
             "an integer kind in 1..7 (" + ", ".join(f"{i + 1} {n}" for i, n in enumerate(OBSTACLE_KINDS)) + ")", 0)
    bad_rows((o[:, 1] < 0) | (o[:, 1] > width), f"a centre x inside the map, 0..{width:g} m", 1)
    bad_rows((o[:, 2] < 0) | (o[:, 2] > height), f"a centre y inside the map, 0..{height:g} m", 2)
    bad_rows(o[:, 3] <= 0, "a half length (or radius) > 0 m", 3)
    bad_rows(o[:, 4] <= 0, "a half width > 0 m", 4)
    bad_rows(o[:, 6] <= 0, "a height above ground > 0 m", 6)
    disc = np.isin(k, list(DISC_KINDS))
    bad_rows(disc & (o[:, 4] != o[:, 3]), "equal to half_length for a rock or tree (a disc)", 4)
    bad_rows(disc & (o[:, 5] != 0), "0 for a rock or tree (a disc)", 5)
    roofs = np.zeros((0, len(ROOF_COLUMNS)), np.float32)
    if version == 2:
        roofs = _validated_roofs(source, fields["roofs"], width, height)
    return dict(format_version=version, width=width, height=height, cell_size=cs, ground=ground, obstacles=obstacles,
                roofs=roofs)


def _validated_roofs(source: str, value: Any, width: float, height: float) -> np.ndarray:
    roofs = _float_array(source, "roofs", value)
    if roofs.ndim != 2 or roofs.shape[1] != len(ROOF_COLUMNS):
        raise MapFileError(source, "roofs", f"has shape {roofs.shape}, expected (N, 7) rows of {', '.join(ROOF_COLUMNS)}")
    roofs = np.ascontiguousarray(roofs, dtype=np.float32)
    r = roofs.astype(np.float64)

    bad_rows = _row_check(source, "roofs", roofs, ROOF_COLUMNS)

    for col in range(r.shape[1]):
        bad_rows(~np.isfinite(r[:, col]), "a finite number", col)
    bad_rows((r[:, 0] < 0) | (r[:, 0] > width), f"a centre x inside the map, 0..{width:g} m", 0)
    bad_rows((r[:, 1] < 0) | (r[:, 1] > height), f"a centre y inside the map, 0..{height:g} m", 1)
    bad_rows(r[:, 2] <= 0, "a half length > 0 m", 2)
    bad_rows(r[:, 3] <= 0, "a half width > 0 m", 3)
    bad_rows(r[:, 5] <= 0, "an underside above the ground, > 0 m", 5)
    bad_rows(r[:, 6] <= r[:, 5], "a top above the roof's underside (column 'bottom')", 6)
    return roofs


# --------------------------------------------------------------------------
# The map
# --------------------------------------------------------------------------


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ArenaMap:
    """A validated map and its derived grids (see the module docstring).

    All arrays are read-only: the derived grids and ``content_hash`` are
    computed once from the stored fields and must not drift from them.
    Building one directly validates like ``from_arrays``.
    """

    width: float
    height: float
    cell_size: float
    ground: np.ndarray
    obstacles: np.ndarray
    roofs: np.ndarray = field(default_factory=lambda: np.zeros((0, len(ROOF_COLUMNS)), np.float32))
    top: np.ndarray = field(init=False, repr=False)
    ceiling: np.ndarray = field(init=False, repr=False)
    kind: np.ndarray = field(init=False, repr=False)
    blocked: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        v = _validated("ArenaMap", dict(format_version=FORMAT_VERSION, width=self.width, height=self.height,
                                        cell_size=self.cell_size, ground=self.ground, obstacles=self.obstacles,
                                        roofs=self.roofs))
        cs, ground, obstacles = v["cell_size"], v["ground"], v["obstacles"]
        # Own copies, so that a caller changing its arrays cannot change the map.
        ground = _frozen(np.array(ground, dtype=np.float32, order="C", copy=True))
        obstacles = _frozen(np.array(obstacles, dtype=np.float32, order="C", copy=True))
        roofs = _frozen(np.array(v["roofs"], dtype=np.float32, order="C", copy=True))
        ny, nx = ground.shape
        tall, kind = _rasterise(obstacles, cs, nx, ny)
        top = ground + tall
        blocked = _dilate(kind > 0, cs, AGENT_RADIUS)
        blocked |= _steep(ground, cs)
        blocked |= _edge_margin(ny, nx, cs, v["width"], v["height"], AGENT_RADIUS)
        for name, value in (("width", v["width"]), ("height", v["height"]), ("cell_size", cs),
                            ("ground", ground), ("obstacles", obstacles), ("roofs", roofs), ("top", _frozen(top)),
                            ("ceiling", _frozen(_rasterise_roofs(roofs, ground, cs))),
                            ("kind", _frozen(kind)), ("blocked", _frozen(blocked)), ("_hash", None)):
            object.__setattr__(self, name, value)

    def __repr__(self) -> str:
        return (f"ArenaMap({self.width:g} x {self.height:g} m, {self.cell_size:g} m cells, "
                f"{len(self.obstacles)} obstacles, hash {self.content_hash()[:12]})")

    # ---- construction and files ------------------------------------------

    @classmethod
    def from_arrays(cls, width: float, height: float, cell_size: float, ground: Any, obstacles: Any, *,
                    roofs: Any = None, source: str = "ArenaMap.from_arrays") -> "ArenaMap":
        """A map from arrays built in code, validated as a file would be.

        ``ground`` is ``(height/cell_size, width/cell_size)`` floats, ``obstacles``
        ``(N, 7)`` floats (N may be 0), ``roofs`` None or ``(N, 7)`` floats (ROOF_COLUMNS).
        Raises MapFileError naming ``source``.
        """
        roofs = np.zeros((0, len(ROOF_COLUMNS)), np.float32) if roofs is None else roofs
        v = _validated(source, dict(format_version=FORMAT_VERSION, width=width, height=height,
                                    cell_size=cell_size, ground=ground, obstacles=obstacles, roofs=roofs))
        return cls(v["width"], v["height"], v["cell_size"], v["ground"], v["obstacles"], v["roofs"])

    def save(self, path: str | os.PathLike) -> None:
        """Write the map as ``.npz`` to exactly ``path``, atomically.

        The archive is written to a temporary file in the same folder and moved
        over ``path`` only once complete, so a crash leaves the old file (or
        none), never half a file.
        """
        path = Path(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez_compressed(f, **self._stored_fields())
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            raise

    @property
    def format_version(self) -> int:
        """The version the map is saved as: 1 without roofs (readable by every reader), else 2."""
        return 2 if len(self.roofs) else 1

    def _stored_fields(self) -> dict[str, np.ndarray]:
        fields = dict(
            format_version=np.asarray(self.format_version, np.int64),
            width=np.asarray(self.width, np.float64),
            height=np.asarray(self.height, np.float64),
            cell_size=np.asarray(self.cell_size, np.float64),
            ground=self.ground,
            obstacles=self.obstacles,
        )
        if self.format_version == 2:
            fields["roofs"] = self.roofs
        return fields

    def content_hash(self) -> str:
        """sha256 hex of the stored fields: equal maps, equal hashes (the navmesh cache key)."""
        if self._hash is None:
            h = hashlib.sha256()
            h.update(struct.pack("<qddd", self.format_version, self.width, self.height, self.cell_size))
            for a in (self.ground, self.obstacles) + ((self.roofs,) if len(self.roofs) else ()):
                h.update(struct.pack("<qq", *a.shape))
                h.update(np.ascontiguousarray(a, dtype="<f4").tobytes())
            object.__setattr__(self, "_hash", h.hexdigest())
        return self._hash

    # ---- queries ----------------------------------------------------------

    @property
    def nx(self) -> int:
        return self.ground.shape[1]

    @property
    def ny(self) -> int:
        return self.ground.shape[0]

    def cell_of(self, x, y):
        """Cell ``(ix, iy)`` holding the point, clamped onto the grid.

        Scalars give ints, arrays give int64 arrays (broadcast).
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            raise ValueError("cell_of: x and y must be finite")
        ix = np.clip(np.floor(x / self.cell_size), 0, self.nx - 1).astype(np.int64)
        iy = np.clip(np.floor(y / self.cell_size), 0, self.ny - 1).astype(np.int64)
        ix, iy = np.broadcast_arrays(ix, iy)
        if ix.ndim == 0:
            return int(ix), int(iy)
        return ix.copy(), iy.copy()

    def ground_height(self, x, y):
        """Ground height (m) at world points, bilinear between cell centres.

        Outside the lattice of cell centres (the outer half cell, or off the
        map) the edge value holds. Vectorised; scalars give a numpy float.
        """
        cs = self.cell_size
        gx = np.asarray(x, dtype=np.float64) / cs - 0.5
        gy = np.asarray(y, dtype=np.float64) / cs - 0.5
        gx, gy = np.broadcast_arrays(gx, gy)
        g = self.ground

        def split(t: np.ndarray, n: int):
            t = np.clip(t, 0.0, n - 1)
            i0 = np.clip(np.floor(t).astype(np.int64), 0, max(n - 2, 0))
            i1 = np.minimum(i0 + 1, n - 1)
            return i0, i1, t - i0

        x0, x1, fx = split(gx, self.nx)
        y0, y1, fy = split(gy, self.ny)
        south = g[y0, x0] * (1.0 - fx) + g[y0, x1] * fx
        north = g[y1, x0] * (1.0 - fx) + g[y1, x1] * fx
        out = south * (1.0 - fy) + north * fy
        return out[()] if out.ndim == 0 else out

    def obstacle_footprints(self) -> list:
        """Shapely Polygons of the obstacle footprints, in row order.

        Discs become 32-gons drawn round (not inside) the circle, so that a
        polygon never under-covers the obstacle it stands for.
        """
        import shapely

        o = self.obstacles.astype(np.float64)
        out = [None] * len(o)
        disc = np.isin(o[:, 0], list(DISC_KINDS))
        rect = np.flatnonzero(~disc)
        if len(rect):
            r = o[rect]
            c, s = np.cos(r[:, 5]), np.sin(r[:, 5])
            u = np.stack([c, s], axis=1) * r[:, 3:4]
            v = np.stack([-s, c], axis=1) * r[:, 4:5]
            ctr = r[:, 1:3]
            corners = np.stack([ctr + u + v, ctr - u + v, ctr - u - v, ctr + u - v], axis=1)
            for i, p in zip(rect, shapely.polygons(corners)):
                out[i] = p
        discs = np.flatnonzero(disc)
        if len(discs):
            quad_segs = 8
            grow = 1.0 / math.cos(math.pi / (4 * quad_segs))
            d = o[discs]
            polys = shapely.buffer(shapely.points(d[:, 1:3]), d[:, 3] * grow, quad_segs=quad_segs)
            for i, p in zip(discs, polys):
                out[i] = p
        return out

    def kind_counts(self) -> dict[str, int]:
        """Number of obstacles of each kind, by name."""
        k = self.obstacles[:, 0].astype(np.int64)
        return {name: int((k == i + 1).sum()) for i, name in enumerate(OBSTACLE_KINDS)}

    def spawn_regions(self) -> np.ndarray:
        return spawn_regions(self.width, self.height)

    def region_of(self, x, y):
        return region_of(x, y, self.width, self.height)


def load_map(path: str | os.PathLike) -> ArenaMap:
    """Read and validate a map file written by ``ArenaMap.save`` (or by hand).

    Raises MapFileError (a ValueError) naming the file, the field and what was
    expected; a missing file raises FileNotFoundError as usual.
    """
    source = os.fspath(path)
    if os.path.isdir(source):
        raise MapFileError(source, None, "is a directory, expected an .npz map file")
    try:
        archive = np.load(source, allow_pickle=False)
    except (FileNotFoundError, PermissionError):
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        raise MapFileError(source, None, f"is not an .npz map archive ({e})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise MapFileError(source, None, "is a single .npy array, expected an .npz map archive "
                                         f"holding {', '.join(MAP_FIELDS)}")
    fields: dict[str, Any] = {}
    with archive:
        for name in archive.files:
            try:
                fields[name] = archive[name]
            except ValueError as e:
                raise MapFileError(source, name, f"cannot be read without pickle ({e}); "
                                                 "expected a plain numeric array") from None
            except Exception as e:  # a damaged member: zlib.error, BadZipFile, ...
                raise MapFileError(source, name, f"is damaged ({type(e).__name__}: {e})") from None
    v = _validated(source, fields)
    return ArenaMap(v["width"], v["height"], v["cell_size"], v["ground"], v["obstacles"], v["roofs"])


# --------------------------------------------------------------------------
# Spawn regions
# --------------------------------------------------------------------------


def _check_size(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number > 0 (metres), got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0 (metres), got {value!r}")
    return v


def _region_edges(width: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    return np.linspace(0.0, width, REGION_COLS + 1), np.linspace(0.0, height, REGION_ROWS + 1)


def spawn_regions(width: float = DEFAULT_WIDTH, height: float = DEFAULT_HEIGHT) -> np.ndarray:
    """The 8 spawn regions as ``(8, 4)`` float64 rows ``[x0, y0, x1, y1]``.

    4 columns x 2 rows; region ``row * 4 + col``, row 0 the south half.
    Neighbours share their edge exactly, so the regions tile the map.
    """
    width, height = _check_size("width", width), _check_size("height", height)
    xe, ye = _region_edges(width, height)
    out = np.empty((NUM_REGIONS, 4), np.float64)
    for row in range(REGION_ROWS):
        for col in range(REGION_COLS):
            out[row * REGION_COLS + col] = (xe[col], ye[row], xe[col + 1], ye[row + 1])
    return out


def region_of(x, y, width: float = DEFAULT_WIDTH, height: float = DEFAULT_HEIGHT):
    """Spawn region index of a point on the map (arrays give int64 arrays).

    A point on an inner edge belongs to the region east / north of it (the
    rectangles are half-open), the map's own east and north edges to the last
    column and row. Points off the map raise ValueError.
    """
    width, height = _check_size("width", width), _check_size("height", height)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    off = ~((x >= 0) & (x <= width)) | ~((y >= 0) & (y <= height))
    if off.any():
        raise ValueError(f"region_of: point off the {width:g} x {height:g} m map (x in 0..{width:g}, "
                         f"y in 0..{height:g})")
    xe, ye = _region_edges(width, height)
    col = np.clip(np.searchsorted(xe, x, side="right") - 1, 0, REGION_COLS - 1)
    row = np.clip(np.searchsorted(ye, y, side="right") - 1, 0, REGION_ROWS - 1)
    r = (row * REGION_COLS + col).astype(np.int64)
    return int(r) if r.ndim == 0 else r


# --------------------------------------------------------------------------
# Generation
# --------------------------------------------------------------------------


class _Placer:
    """Accepts obstacles that keep ``_CLEARANCE`` on every side clear.

    Each accepted footprint, grown by the clearance, is rasterised onto a
    coarse reservation grid (conservatively, as on the map); a candidate whose
    grown footprint touches a reserved cell is refused. Disjoint conservative
    cell sets imply the grown shapes are disjoint, so any two footprints end
    up at least twice the clearance apart.
    """

    def __init__(self, width: float, height: float):
        self.width, self.height = width, height
        self.nx = int(math.ceil(width / _RESERVE_CELL))
        self.ny = int(math.ceil(height / _RESERVE_CELL))
        self.reserved = np.zeros((self.ny, self.nx), bool)
        # The border ring keeps footprints at least 2 x clearance off the edge.
        b = int(math.ceil(_CLEARANCE / _RESERVE_CELL))
        self.reserved[:b, :] = self.reserved[-b:, :] = True
        self.reserved[:, :b] = self.reserved[:, -b:] = True
        self.rows: list[tuple[float, ...]] = []
        self.roofs: list[tuple[float, ...]] = []

    def place(self, kind: int, cx: float, cy: float, hl: float, hw: float, yaw: float, h: float) -> bool:
        """Add the obstacle when it keeps its clearance; whether it did."""
        if not (0.0 < cx < self.width and 0.0 < cy < self.height):
            return False
        row = self._row(kind, cx, cy, hl, hw, yaw, h)
        if not self._claim(kind, row[1], row[2], row[3] + _CLEARANCE, row[4] + _CLEARANCE, row[5], check=True):
            return False
        self.rows.append(row)
        return True

    def reserve(self, cx: float, cy: float, hl: float, hw: float, yaw: float) -> bool:
        """Claim a rectangle and its clearance for obstacles placed inside it with ``add`` (a walled
        compound); whether it was free."""
        if not (0.0 < cx < self.width and 0.0 < cy < self.height):
            return False
        return self._claim(KIND_WALL, cx, cy, hl + _CLEARANCE, hw + _CLEARANCE, yaw, check=True)

    def mark(self, cx: float, cy: float, hl: float, hw: float, yaw: float) -> None:
        """Keep a rectangle clear of every later obstacle (a road, a street), whatever is there already."""
        self._claim(KIND_WALL, cx, cy, hl, hw, yaw, check=False)

    def add(self, kind: int, cx: float, cy: float, hl: float, hw: float, yaw: float, h: float) -> None:
        """Add an obstacle without a check, inside a rectangle claimed by ``reserve`` or ``mark``."""
        self.rows.append(self._row(kind, cx, cy, hl, hw, yaw, h))

    def add_roof(self, cx: float, cy: float, hl: float, hw: float, yaw: float, bottom: float, top: float) -> None:
        """Add a roof (ROOF_COLUMNS) over a rectangle claimed by ``reserve``."""
        yaw = math.remainder(yaw, 2.0 * math.pi)
        self.roofs.append(tuple(float(np.float32(v)) for v in (cx, cy, hl, hw, yaw, bottom, top)))

    @staticmethod
    def _row(kind, cx, cy, hl, hw, yaw, h) -> tuple[float, ...]:
        if kind in DISC_KINDS:
            hw, yaw = hl, 0.0
        else:
            yaw = math.remainder(yaw, 2.0 * math.pi)
        # Round to the stored precision first so the rows are what the map sees.
        return tuple(float(np.float32(v)) for v in (kind, cx, cy, hl, hw, yaw, h))

    def _claim(self, kind, cx, cy, hl, hw, yaw, check: bool) -> bool:
        got = _footprint_cells(kind, cx, cy, hl, hw, yaw, _RESERVE_CELL, self.nx, self.ny)
        if got is None:
            return False
        y0, y1, x0, x1, mask = got
        window = self.reserved[y0:y1, x0:x1]
        if check and (window & mask).any():
            return False
        window |= mask
        return True


def _hills(rng: np.random.Generator, width: float, height: float, cs: float, nx: int, ny: int) -> np.ndarray:
    """Gentle hills: a sum of separable Gaussian bumps and hollows.

    Each bump's steepest slope is amplitude / sigma * exp(-1/2) <= 4/25 * 0.61,
    about 5.5 degrees; even a few overlapping stay far below MAX_SLOPE_DEG.
    """
    n = max(1, int(round(40 * width * height / _BASE_AREA)))
    x = (np.arange(nx) + 0.5) * cs
    y = (np.arange(ny) + 0.5) * cs
    ground = np.zeros((ny, nx), np.float64)
    for _ in range(n):
        bx = rng.uniform(-0.1 * width, 1.1 * width)
        by = rng.uniform(-0.1 * height, 1.1 * height)
        sx, sy = rng.uniform(25.0, 100.0, size=2)  # widths (2 sigma) 50-200 m
        amp = rng.uniform(1.0, 4.0) * (1.0 if rng.random() < 0.7 else -0.6)
        gx = np.exp(-0.5 * ((x - bx) / sx) ** 2)
        gy = np.exp(-0.5 * ((y - by) / sy) ** 2)
        ground += amp * np.outer(gy, gx)
    ground -= ground.min()
    return ground.astype(np.float32)


def _counts(width: float, height: float, density: float) -> dict[str, int]:
    if density == 0.0:
        return {k: 0 for k in BASE_COUNTS}
    scale = width * height / _BASE_AREA * density
    return {k: max(1, int(round(n * scale))) for k, n in BASE_COUNTS.items()}


def _lines(rng, placer: _Placer, kind: int, target: int, size, segs, gap, thick: float, tall) -> int:
    """Place up to ``target`` straight segments in broken lines (gaps to walk through)."""
    placed, tries = 0, 0
    while placed < target and tries < 20 * target + 20:
        tries += 1
        px, py = rng.uniform(0.0, placer.width), rng.uniform(0.0, placer.height)
        yaw = rng.uniform(0.0, math.pi)
        d = np.array([math.cos(yaw), math.sin(yaw)])
        p = np.array([px, py])
        for _ in range(int(rng.integers(segs[0], segs[1] + 1))):
            if placed >= target:
                break
            hl = 0.5 * rng.uniform(*size)
            c = p + d * hl
            j = yaw + rng.normal(0.0, 0.02)
            if placer.place(kind, c[0], c[1], hl, thick, j, rng.uniform(*tall)):
                placed += 1
            p = c + d * (hl + rng.uniform(*gap))
    return placed


def _scatter(rng, placer: _Placer, kind: int, target: int, where, shape) -> int:
    """Place up to ``target`` obstacles: ``where()`` gives (cx, cy, grid yaw),
    ``shape(grid_yaw)`` gives (half_length, half_width, yaw, height)."""
    placed, tries = 0, 0
    while placed < target and tries < 30 * target + 30:
        tries += 1
        cx, cy, grid_yaw = where()
        hl, hw, yaw, h = shape(grid_yaw)
        if placer.place(kind, cx, cy, hl, hw, yaw, h):
            placed += 1
    return placed


def check_generation_args(width, height, seed, obstacle_density, cell_size) -> tuple[float, float, float, int, float]:
    """A generator's arguments checked: (width, height, cell_size, seed, density), or a ValueError naming
    the bad one."""
    width = _check_size("width", width)
    height = _check_size("height", height)
    cell_size = _check_size("cell_size", cell_size)
    for name, length in (("width", width), ("height", height)):
        if _grid_count(length, cell_size) is None:
            raise ValueError(f"{name} must be a whole multiple of cell_size ({cell_size:g} m), got {length:g}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    try:
        density = float(obstacle_density)
    except (TypeError, ValueError):
        raise ValueError(f"obstacle_density must be a finite number >= 0, got {obstacle_density!r}") from None
    if not math.isfinite(density) or density < 0.0:
        raise ValueError(f"obstacle_density must be a finite number >= 0, got {obstacle_density!r}")
    return width, height, cell_size, int(seed), density


def generate_map(width: float = DEFAULT_WIDTH, height: float = DEFAULT_HEIGHT, seed: int = 0,
                 obstacle_density: float = 1.0, cell_size: float = DEFAULT_CELL_SIZE) -> ArenaMap:
    """A procedural map: hills, villages, broken lines of walls and fences, woods, scatter.

    The same arguments give the same map bit for bit (one
    ``np.random.default_rng(seed)`` drives everything). Obstacle counts are
    ``BASE_COUNTS`` scaled by map area and ``obstacle_density`` (at least one
    of each kind when the density is > 0, none at 0). Every obstacle keeps at
    least 3 m of open ground to every other one and 3 m to the edge, so the
    walkable space stays one connected piece; on a map too small or crowded
    for that, fewer obstacles than asked are placed. Every spawn region gets a
    village, so every region has cover.
    """
    width, height, cell_size, seed, density = check_generation_args(width, height, seed, obstacle_density, cell_size)
    rng = np.random.default_rng(seed)
    nx, ny = _grid_count(width, cell_size), _grid_count(height, cell_size)
    ground = _hills(rng, width, height, cell_size, nx, ny)
    counts = _counts(width, height, density)
    placer = _Placer(width, height)
    W, H = width, height
    u = rng.uniform

    # Villages: one per spawn region, so every region has buildings to fight
    # round. A village has its own street grid orientation.
    regions = spawn_regions(W, H)
    rw, rh = W / REGION_COLS, H / REGION_ROWS
    spread = min(35.0, 0.22 * min(rw, rh))
    villages = []
    for x0, y0, x1, y1 in regions:
        villages.append((u(x0 + 0.3 * rw, x1 - 0.3 * rw), u(y0 + 0.3 * rh, y1 - 0.3 * rh), u(0.0, 0.5 * math.pi)))
    order = rng.permutation(len(villages))

    def in_village(scale: float, village=None):
        def where():
            vx, vy, vyaw = villages[order[int(rng.integers(len(villages)))]] if village is None else village
            return vx + rng.normal(0.0, spread * scale), vy + rng.normal(0.0, spread * scale), vyaw
        return where

    def anywhere():
        return u(0.0, W), u(0.0, H), 0.0

    def square_yaw(vyaw: float) -> float:
        # Houses and compound walls follow their village's street grid.
        return vyaw + 0.5 * math.pi * int(rng.integers(4)) + rng.normal(0.0, 0.03)

    # Buildings, dealt round the villages in turn.
    for i in range(counts["building"]):
        _scatter(rng, placer, KIND_BUILDING, 1, in_village(1.0, villages[order[i % len(villages)]]),
                 lambda g: (0.5 * u(8.0, 30.0), 0.5 * u(8.0, 30.0), square_yaw(g), u(4.0, 12.0)))

    # Walls: a third as compound walls in the villages, the rest as broken
    # lines across the country.
    n = counts["wall"]
    k = n // 3
    _scatter(rng, placer, KIND_WALL, k, in_village(1.4),
             lambda g: (0.5 * u(8.0, 30.0), 0.25, square_yaw(g), u(2.5, 4.0)))
    _lines(rng, placer, KIND_WALL, n - k, (8.0, 30.0), (2, 5), (3.0, 8.0), 0.25, (2.5, 4.0))

    # Fences: field boundaries, long broken lines.
    _lines(rng, placer, KIND_FENCE, counts["fence"], (10.0, 40.0), (2, 4), (3.0, 6.0), 0.075, (1.5, 2.0))

    # Low walls: crouch cover, some round the villages, most out in the open
    # in short rows.
    n = counts["low_wall"]
    k = n // 4
    _scatter(rng, placer, KIND_LOW_WALL, k, in_village(1.6),
             lambda g: (0.5 * u(3.0, 10.0), 0.2, square_yaw(g), u(0.9, 1.1)))
    _lines(rng, placer, KIND_LOW_WALL, n - k, (3.0, 10.0), (1, 3), (3.0, 6.0), 0.2, (0.9, 1.1))

    # Crates: half by the houses, half in small dumps out in the country.
    def crate(g):
        return u(0.5, 1.2), u(0.5, 1.2), u(0.0, math.pi), u(1.0, 2.4)

    n = counts["crate"]
    k = n // 2
    _scatter(rng, placer, KIND_CRATE, k, in_village(1.2), crate)
    dumps = [anywhere()[:2] for _ in range(max(1, int(round(0.15 * (n - k)))))]

    def near_dump():
        dx, dy = dumps[int(rng.integers(len(dumps)))]
        return dx + rng.normal(0.0, 6.0), dy + rng.normal(0.0, 6.0), 0.0

    _scatter(rng, placer, KIND_CRATE, n - k, near_dump, crate)

    # Rocks: anywhere.
    _scatter(rng, placer, KIND_ROCK, counts["rock"], anywhere, lambda g: (u(0.8, 3.0), 0.0, 0.0, u(0.8, 2.5)))

    # Trees: most in woods, the rest scattered.
    def tree(g):
        return u(0.25, 0.6), 0.0, 0.0, u(6.0, 12.0)

    n = counts["tree"]
    k = (3 * n) // 5
    woods = [(*anywhere()[:2], u(12.0, 30.0)) for _ in range(max(1, int(round(k / 40))))]

    def in_wood():
        wx, wy, ws = woods[int(rng.integers(len(woods)))]
        return wx + rng.normal(0.0, ws), wy + rng.normal(0.0, ws), 0.0

    _scatter(rng, placer, KIND_TREE, k, in_wood, tree)
    _scatter(rng, placer, KIND_TREE, n - k, anywhere, tree)

    obstacles = np.array(placer.rows, dtype=np.float32).reshape(-1, len(OBSTACLE_COLUMNS))
    return ArenaMap.from_arrays(width, height, cell_size, ground, obstacles, source="generate_map")
