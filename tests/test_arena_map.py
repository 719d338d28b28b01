"""The arena map: generation, rasterisation, blocked grid, regions, file format."""

from __future__ import annotations

import math
import os
import time

import numba
import numpy as np
import pytest
import shapely

from envs import arena_map as am
from envs.arena_map import (
    AGENT_RADIUS, BASE_COUNTS, KIND_CRATE, KIND_FENCE, KIND_ROCK, KIND_TREE, KIND_WALL, MAP_FIELDS, ArenaMap,
    MapFileError, generate_map, load_map, region_of, spawn_regions,
)
from envs.spaces import OBSTACLE_KINDS


@numba.njit(cache=False)
def _label(free, eight):
    """Connected components of the free cells (4- or 8-connected): labels, count."""
    ny, nx = free.shape
    lab = np.full((ny, nx), -1, np.int32)
    stack = np.empty(ny * nx + 1, np.int64)
    n = 0
    for sy in range(ny):
        for sx in range(nx):
            if not free[sy, sx] or lab[sy, sx] >= 0:
                continue
            lab[sy, sx] = n
            stack[0] = sy * nx + sx
            top = 1
            while top > 0:
                top -= 1
                y = stack[top] // nx
                x = stack[top] % nx
                for dy in range(-1, 2):
                    for dx in range(-1, 2):
                        if (dy == 0 and dx == 0) or (not eight and dy != 0 and dx != 0):
                            continue
                        yy, xx = y + dy, x + dx
                        if 0 <= yy < ny and 0 <= xx < nx and free[yy, xx] and lab[yy, xx] < 0:
                            lab[yy, xx] = n
                            stack[top] = yy * nx + xx
                            top += 1
            n += 1
    return lab, n


@pytest.fixture(scope="module")
def default_map() -> ArenaMap:
    return generate_map()


def _flat(width, height, obstacles, cs=0.5):
    ny, nx = round(height / cs), round(width / cs)
    return ArenaMap.from_arrays(width, height, cs, np.zeros((ny, nx), np.float32),
                                np.asarray(obstacles, np.float32).reshape(-1, 7))


def _cell_centres(m: ArenaMap):
    x = (np.arange(m.nx) + 0.5) * m.cell_size
    y = (np.arange(m.ny) + 0.5) * m.cell_size
    return np.meshgrid(x, y)  # (ny, nx) each


# --------------------------------------------------------------------------
# Generation
# --------------------------------------------------------------------------


def test_default_map_generation_time():
    t = time.perf_counter()
    m = generate_map()
    dt = time.perf_counter() - t
    print(f"\ngenerate_map() 1000 x 400 m at 0.5 m: {dt:.2f} s, {len(m.obstacles)} obstacles {m.kind_counts()}")


def test_same_seed_same_map_bit_for_bit(default_map):
    again = generate_map(seed=0)
    for name in ("ground", "obstacles", "top", "kind", "blocked"):
        a, b = getattr(default_map, name), getattr(again, name)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes(), name
    assert default_map.content_hash() == again.content_hash()


def test_different_seed_different_map(default_map):
    other = generate_map(seed=1)
    assert not np.array_equal(other.ground, default_map.ground)
    assert not np.array_equal(other.obstacles, default_map.obstacles)
    assert other.content_hash() != default_map.content_hash()


def test_default_map_shapes_and_dtypes(default_map):
    m = default_map
    assert (m.ny, m.nx) == (800, 2000)
    for name, dtype in (("ground", np.float32), ("top", np.float32), ("kind", np.int8), ("blocked", np.bool_)):
        a = getattr(m, name)
        assert a.shape == (800, 2000) and a.dtype == dtype and a.flags.c_contiguous, name
    assert m.obstacles.dtype == np.float32 and m.obstacles.shape[1] == 7 and m.obstacles.flags.c_contiguous


def test_default_map_has_every_kind_near_its_count(default_map):
    counts = default_map.kind_counts()
    assert list(counts) == list(OBSTACLE_KINDS)
    for name, want in BASE_COUNTS.items():
        assert counts[name] >= 0.9 * want, (name, counts[name], want)
        assert (default_map.kind == OBSTACLE_KINDS.index(name) + 1).any(), name


def test_generated_obstacles_follow_the_kind_conventions(default_map):
    o = default_map.obstacles
    disc = np.isin(o[:, 0], [KIND_ROCK, KIND_TREE])
    assert np.all(o[disc, 3] == o[disc, 4]) and np.all(o[disc, 5] == 0)
    low = o[o[:, 0] == am.KIND_LOW_WALL]
    assert np.all((low[:, 6] >= 0.9) & (low[:, 6] <= 1.1))  # crouch cover: under a crouching eye at 1.0 m
    fences = o[o[:, 0] == KIND_FENCE]
    assert np.allclose(fences[:, 4], 0.075)


def test_every_spawn_region_has_cover(default_map):
    o = default_map.obstacles
    regions = region_of(o[:, 1], o[:, 2], default_map.width, default_map.height)
    for r in range(8):
        here = o[regions == r]
        assert (here[:, 0] == am.KIND_BUILDING).sum() >= 3, r
        assert len(here) >= 100, r


def test_open_space_is_connected_and_walkable(default_map):
    m = default_map
    # Slope alone blocks nothing on gentle hills.
    assert not am._steep(m.ground, m.cell_size).any()
    _, n = _label(~m.blocked, False)
    assert n == 1
    assert 0.6 < (~m.blocked).mean() < 0.97


def test_small_map_keeps_every_kind():
    m = generate_map(100.0, 80.0, seed=3)
    assert all(c >= 1 for c in m.kind_counts().values()), m.kind_counts()
    _, n = _label(~m.blocked, False)
    assert n == 1


def test_density_zero_has_no_obstacles_and_density_scales():
    empty = generate_map(200.0, 100.0, seed=0, obstacle_density=0.0)
    assert empty.obstacles.shape == (0, 7) and not empty.kind.any()
    sparse = generate_map(200.0, 100.0, seed=0, obstacle_density=0.5)
    dense = generate_map(200.0, 100.0, seed=0, obstacle_density=2.0)
    assert len(dense.obstacles) > 2 * len(sparse.obstacles)


@pytest.mark.parametrize("kwargs, name", [
    (dict(width=0.0), "width"),
    (dict(width=-10.0), "width"),
    (dict(height=float("nan")), "height"),
    (dict(height=float("inf")), "height"),
    (dict(width=100.25), "width"),         # not a multiple of 0.5 m cells
    (dict(cell_size=0.0), "cell_size"),
    (dict(obstacle_density=-0.1), "obstacle_density"),
    (dict(obstacle_density=float("nan")), "obstacle_density"),
    (dict(seed=-1), "seed"),
    (dict(seed=1.5), "seed"),
])
def test_generate_map_rejects_bad_arguments(kwargs, name):
    args = dict(width=100.0, height=80.0) | kwargs
    with pytest.raises(ValueError, match=name):
        generate_map(**args)


# --------------------------------------------------------------------------
# Rasterisation and the derived grids
# --------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 0.37, math.pi / 4, 1.2, math.pi / 2, 2.9])
def test_thin_fence_is_an_unbroken_line_an_agent_cannot_cross(yaw):
    # A 0.15 m fence right across a 40 x 30 m map, off the cell grid.
    cx, cy = 20.1, 15.13
    m = _flat(40.0, 30.0, [[KIND_FENCE, cx, cy, 40.0, 0.075, yaw, 1.8]])
    d = np.array([math.cos(yaw), math.sin(yaw)])
    t = np.arange(-40.0, 40.0, 0.01)
    px, py = cx + t * d[0], cy + t * d[1]
    inside = (px > 0) & (px < 40) & (py > 0) & (py < 30)
    ix, iy = m.cell_of(px[inside], py[inside])
    assert np.all(m.kind[iy, ix] == KIND_FENCE)
    assert np.all(m.blocked[iy, ix])
    # And no 8-connected chain of free cells gets from one side to the other.
    gx, gy = _cell_centres(m)
    side = (gx - cx) * -d[1] + (gy - cy) * d[0]  # signed distance from the centre line
    lab, _ = _label(~m.blocked, True)
    a = set(np.unique(lab[(side > 1.0) & ~m.blocked]))
    b = set(np.unique(lab[(side < -1.0) & ~m.blocked]))
    assert a and b and not (a & b)


def _shapely_cells(m: ArenaMap):
    gx, gy = _cell_centres(m)
    h = 0.5 * m.cell_size
    return shapely.box(gx - h, gy - h, gx + h, gy + h)


@pytest.mark.parametrize("seed", range(4))
def test_rasterisation_is_conservative_and_tight(seed):
    """Every cell the footprint overlaps is marked; every marked cell at least touches it."""
    rng = np.random.default_rng(seed)
    for _ in range(8):
        kind = int(rng.integers(1, 8))
        cx, cy = rng.uniform(2.0, 18.0, 2)
        if kind in (KIND_ROCK, KIND_TREE):
            hl = hw = rng.uniform(0.1, 3.0)
            yaw = 0.0
        else:
            hl, hw = rng.uniform(0.05, 6.0), rng.uniform(0.05, 2.0)
            yaw = rng.uniform(-math.pi, math.pi)
        m = _flat(20.0, 20.0, [[kind, cx, cy, hl, hw, yaw, 1.0]])
        row = m.obstacles[0].astype(np.float64)
        cells = _shapely_cells(m)
        if kind in (KIND_ROCK, KIND_TREE):
            dist = shapely.distance(shapely.Point(row[1], row[2]), cells)
            overlap, touch = dist < row[3] - 1e-6, dist <= row[3] + 1e-6
        else:
            c, s = math.cos(row[5]), math.sin(row[5])
            u, v = np.array([c, s]) * row[3], np.array([-s, c]) * row[4]
            ctr = row[1:3]
            rect = shapely.Polygon([ctr + u + v, ctr - u + v, ctr - u - v, ctr + u - v])
            overlap = shapely.area(shapely.intersection(rect, cells)) > 1e-6
            touch = shapely.distance(rect, cells) <= 1e-6
        marked = m.kind > 0
        assert np.all(marked[overlap]), "a cell the footprint overlaps was left open"
        assert np.all(touch[marked]), "a cell the footprint does not touch was marked"


def test_tallest_obstacle_wins_and_top_follows_the_ground():
    ground = np.linspace(0.0, 2.0, 40 * 40, dtype=np.float32).reshape(40, 40)
    obstacles = np.array([[KIND_WALL, 10.0, 10.0, 5.0, 0.25, 0.0, 3.0],
                          [KIND_CRATE, 10.0, 10.0, 1.0, 1.0, 0.0, 2.0],
                          [KIND_TREE, 15.0, 15.0, 0.5, 0.5, 0.0, 9.0]], np.float32)
    m = ArenaMap.from_arrays(20.0, 20.0, 0.5, ground, obstacles)
    ix, iy = m.cell_of(10.1, 10.1)
    assert m.kind[iy, ix] == KIND_WALL and m.top[iy, ix] == np.float32(ground[iy, ix] + np.float32(3.0))
    ix, iy = m.cell_of(10.0, 10.8)  # crate only
    assert m.kind[iy, ix] == KIND_CRATE and m.top[iy, ix] == ground[iy, ix] + np.float32(2.0)
    ix, iy = m.cell_of(15.0, 15.0)
    assert m.kind[iy, ix] == KIND_TREE
    open_ = m.kind == 0
    assert open_.any() and np.array_equal(m.top[open_], ground[open_])


def test_blocked_is_the_edge_margin_on_an_empty_map():
    m = _flat(20.0, 10.0, [])
    gx, gy = _cell_centres(m)
    near_edge = (gx <= AGENT_RADIUS) | (gx >= 20.0 - AGENT_RADIUS) | (gy <= AGENT_RADIUS) | (gy >= 10.0 - AGENT_RADIUS)
    assert np.array_equal(m.blocked, near_edge)
    assert m.blocked[0, :].all() and m.blocked[-1, :].all() and m.blocked[:, 0].all() and m.blocked[:, -1].all()
    assert not m.blocked[1:-1, 1:-1].any()


def test_blocked_edge_margin_on_the_default_map(default_map):
    b = default_map.blocked
    assert b[0, :].all() and b[-1, :].all() and b[:, 0].all() and b[:, -1].all()


def test_blocked_grows_obstacles_by_the_agent_radius():
    # A crate covering exactly the cells [20, 22) x [20, 22) (x, y in cells).
    m = _flat(20.0, 20.0, [[KIND_CRATE, 10.5, 10.5, 0.5, 0.5, 0.0, 1.0]])
    assert (m.kind > 0).sum() == 4
    gx, gy = _cell_centres(m)
    # Distance from each cell centre to the crate's square [10, 11]^2.
    dist = np.hypot(np.maximum(np.abs(gx - 10.5) - 0.5, 0), np.maximum(np.abs(gy - 10.5) - 0.5, 0))
    interior = (gx > 1) & (gx < 19) & (gy > 1) & (gy < 19)
    assert np.array_equal(m.blocked[interior], (dist <= AGENT_RADIUS)[interior])
    # The diagonal neighbour's centre is 0.35 m from the crate's corner, the next ring's 0.75 m.
    assert m.blocked[19, 19] and m.blocked[19, 20] and m.blocked[22, 22]
    assert not m.blocked[18, 20] and not m.blocked[18, 19] and not m.blocked[23, 21]


def test_steep_ground_is_blocked():
    cs, n = 0.5, 40
    x = (np.arange(n) + 0.5) * cs
    steep = np.tile(np.where(x < 10.0, 0.0, (x - 10.0) * math.tan(math.radians(45.0))), (n, 1)).astype(np.float32)
    gentle = np.tile(x * math.tan(math.radians(20.0)), (n, 1)).astype(np.float32)
    ms = ArenaMap.from_arrays(20.0, 20.0, cs, steep, np.zeros((0, 7), np.float32))
    mg = ArenaMap.from_arrays(20.0, 20.0, cs, gentle, np.zeros((0, 7), np.float32))
    assert ms.blocked[5:-5, 25:-5].all() and not ms.blocked[5:-5, 5:15].any()
    assert not mg.blocked[1:-1, 1:-1].any()


# --------------------------------------------------------------------------
# Spawn regions
# --------------------------------------------------------------------------


@pytest.mark.parametrize("width, height", [(1000.0, 400.0), (100.0, 80.0), (333.5, 71.0)])
def test_eight_regions_tile_the_map(width, height):
    r = spawn_regions(width, height)
    assert r.shape == (8, 4) and r.dtype == np.float64
    assert np.all(r[:, 2] > r[:, 0]) and np.all(r[:, 3] > r[:, 1])
    assert math.isclose(((r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])).sum(), width * height)
    assert r[:, 0].min() == 0 and r[:, 1].min() == 0 and r[:, 2].max() == width and r[:, 3].max() == height
    for i in range(8):
        row, col = divmod(i, 4)
        if col < 3:
            assert r[i, 2] == r[i + 1, 0] and r[i, 1] == r[i + 1, 1]  # east neighbour shares the edge
        if row == 0:
            assert r[i, 3] == r[i + 4, 1] and r[i, 0] == r[i + 4, 0]  # north neighbour shares the edge
    # Random points (and every region corner) fall in exactly the region region_of names.
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform([0, 0], [width, height], (2000, 2)), r[:, :2], r[:, 2:]])
    got = region_of(pts[:, 0], pts[:, 1], width, height)
    for (x, y), g in zip(pts, got):
        x0, y0, x1, y1 = r[g]
        assert x0 <= x <= x1 and y0 <= y <= y1
        inside = [(a <= x < b or (b == width and x == b)) and (c <= y < d or (d == height and y == d))
                  for a, c, b, d in r]
        assert inside.count(True) == 1 and inside.index(True) == g
        assert region_of(float(x), float(y), width, height) == g


def test_default_regions_are_250_by_200_row_zero_south():
    r = spawn_regions()
    assert np.allclose(r[:, 2] - r[:, 0], 250.0) and np.allclose(r[:, 3] - r[:, 1], 200.0)
    assert np.all(r[:4, 1] == 0.0) and np.all(r[4:, 1] == 200.0)
    assert region_of(10.0, 10.0) == 0 and region_of(990.0, 10.0) == 3 and region_of(10.0, 390.0) == 4
    assert region_of(990.0, 390.0) == 7 and region_of(1000.0, 400.0) == 7
    with pytest.raises(ValueError):
        region_of(-1.0, 10.0)
    with pytest.raises(ValueError):
        region_of(10.0, float("nan"))


# --------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------


def _small_map() -> ArenaMap:
    return generate_map(40.0, 20.0, seed=5)


def test_save_load_round_trip_exact(tmp_path):
    m = _small_map()
    assert len(m.obstacles) > 0
    path = tmp_path / "map.npz"
    m.save(path)
    assert sorted(os.listdir(tmp_path)) == ["map.npz"]  # no temporary left behind
    with np.load(path, allow_pickle=False) as z:
        assert sorted(z.files) == sorted(MAP_FIELDS)
    back = load_map(path)
    assert (back.width, back.height, back.cell_size) == (m.width, m.height, m.cell_size)
    for name in ("ground", "obstacles", "top", "kind", "blocked"):
        a, b = getattr(m, name), getattr(back, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert back.content_hash() == m.content_hash()


def test_save_is_atomic(tmp_path, monkeypatch):
    m = _small_map()
    path = tmp_path / "map.npz"
    m.save(path)
    before = path.read_bytes()

    def crash(f, **fields):
        f.write(b"PK\x03\x04 half an archive")
        raise KeyboardInterrupt("power cut")

    monkeypatch.setattr(np, "savez_compressed", crash)
    with pytest.raises(KeyboardInterrupt):
        generate_map(40.0, 20.0, seed=6).save(path)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["map.npz"]
    assert load_map(path).content_hash() == m.content_hash()


def _fields(m: ArenaMap) -> dict:
    return {k: np.array(v) for k, v in m._stored_fields().items()}


def _with(field, value):
    def edit(f):
        f[field] = value(f) if callable(value) else value
    return edit


def _obstacle(col, value, row=0):
    def edit(f):
        o = f["obstacles"].copy()
        o[row, col] = value
        f["obstacles"] = o
    return edit


def _drop(field):
    def edit(f):
        del f[field]
    return edit


BAD_FILES = {
    **{f"missing_{name}": (_drop(name), name) for name in MAP_FIELDS},
    "extra_field": (_with("colour", np.array(3)), "colour"),
    "ground_wrong_shape": (_with("ground", np.zeros((10, 10), np.float32)), "ground"),
    "ground_transposed": (_with("ground", lambda f: f["ground"].T.copy()), "ground"),
    "obstacles_six_columns": (_with("obstacles", lambda f: f["obstacles"][:, :6].copy()), "obstacles"),
    "obstacles_one_dimensional": (_with("obstacles", lambda f: f["obstacles"].ravel()), "obstacles"),
    "width_array": (_with("width", np.array([40.0])), "width"),
    "ground_nan": (_with("ground", lambda f: np.where(np.arange(f["ground"].size).reshape(f["ground"].shape) == 7,
                                                       np.float32("nan"), f["ground"])), "ground"),
    "obstacles_inf": (_obstacle(3, np.inf), "obstacles"),
    "obstacles_nan_yaw": (_obstacle(5, np.nan), "obstacles"),
    "width_nan": (_with("width", np.array(np.nan)), "width"),
    "kind_zero": (_obstacle(0, 0.0), "obstacles"),
    "kind_eight": (_obstacle(0, 8.0), "obstacles"),
    "kind_fraction": (_obstacle(0, 2.5), "obstacles"),
    "version_three": (_with("format_version", np.array(3)), "format_version"),
    "version_two_without_roofs": (_with("format_version", np.array(2)), "roofs"),
    "version_one_with_roofs": (_with("roofs", np.zeros((0, 7), np.float32)), "roofs"),
    "version_float": (_with("format_version", np.array(1.0)), "format_version"),
    "ground_ints": (_with("ground", lambda f: f["ground"].astype(np.int32)), "ground"),
    "obstacles_strings": (_with("obstacles", lambda f: f["obstacles"].astype(str)), "obstacles"),
    "obstacles_pickled": (_with("obstacles", lambda f: np.array([None, 1], dtype=object)), "obstacles"),
    "centre_outside": (_obstacle(1, 41.0), "obstacles"),
    "centre_negative": (_obstacle(2, -0.5), "obstacles"),
    "zero_half_length": (_obstacle(3, 0.0), "obstacles"),
    "negative_height": (_obstacle(6, -1.0), "obstacles"),
    "width_not_cell_multiple": (_with("width", np.array(40.25)), "width"),
    "negative_cell_size": (_with("cell_size", np.array(-0.5)), "cell_size"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_malformed_file_names_the_field(tmp_path, case):
    edit, field = BAD_FILES[case]
    fields = _fields(_small_map())
    edit(fields)
    path = tmp_path / "map.npz"
    np.savez(path, **fields)
    with pytest.raises(MapFileError) as e:
        load_map(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: ") and f"field {field!r}" in msg, msg
    assert e.value.field == field


def test_disc_with_a_yaw_is_rejected(tmp_path):
    fields = _fields(_small_map())
    o = fields["obstacles"]
    i = int(np.flatnonzero(np.isin(o[:, 0], [KIND_ROCK, KIND_TREE]))[0])
    o[i, 5] = 0.3
    np.savez(tmp_path / "m.npz", **fields)
    with pytest.raises(MapFileError, match=f"row {i} column 'yaw'"):
        load_map(tmp_path / "m.npz")


def test_ground_shape_message_spells_out_the_expectation(tmp_path):
    fields = dict(format_version=np.array(1), width=np.array(1000.0), height=np.array(400.0),
                  cell_size=np.array(0.5), ground=np.zeros((10, 10), np.float32), obstacles=np.zeros((0, 7), np.float32))
    np.savez(tmp_path / "map.npz", **fields)
    with pytest.raises(MapFileError) as e:
        load_map(tmp_path / "map.npz")
    assert str(e.value) == (f"{tmp_path / 'map.npz'}: field 'ground' has shape (10, 10), expected (800, 2000) "
                            "for a 1000 x 400 m map at 0.5 m cells")


@pytest.mark.parametrize("how", ["text", "npy", "truncated", "empty"])
def test_not_an_npz_is_a_map_file_error(tmp_path, how):
    path = tmp_path / "map.npz"
    if how == "text":
        path.write_text("width = 1000\nheight = 400\n")
    elif how == "npy":
        with open(path, "wb") as f:
            np.save(f, np.zeros((3, 3)))
    elif how == "truncated":
        _small_map().save(path)
        path.write_bytes(path.read_bytes()[:200])
    else:
        path.write_bytes(b"")
    with pytest.raises(MapFileError) as e:
        load_map(path)
    assert str(e.value).startswith(f"{path}: ")


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_map(tmp_path / "nope.npz")


def test_from_arrays_validates_and_copies():
    ground = np.zeros((20, 40), np.float32)
    obstacles = np.array([[KIND_CRATE, 10.0, 5.0, 1.0, 1.0, 0.0, 1.5]], np.float32)
    m = ArenaMap.from_arrays(20.0, 10.0, 0.5, ground, obstacles)
    ground[:] = 5.0
    obstacles[0, 1] = 3.0
    assert not m.ground.any() and m.obstacles[0, 1] == 10.0
    with pytest.raises(ValueError):
        m.ground[0, 0] = 1.0  # read-only: the derived grids must not drift
    with pytest.raises(MapFileError, match="field 'ground'"):
        ArenaMap.from_arrays(20.0, 10.0, 0.5, np.zeros((10, 10), np.float32), obstacles)
    with pytest.raises(MapFileError, match="field 'obstacles'"):
        ArenaMap.from_arrays(20.0, 10.0, 0.5, np.zeros((20, 40)), [[9, 1, 1, 1, 1, 0, 1]])
    with pytest.raises(MapFileError, match="field 'obstacles'"):
        ArenaMap(20.0, 10.0, 0.5, np.zeros((20, 40), np.float32), np.array([[1, 30, 1, 1, 1, 0, 1]], np.float32))


def test_content_hash_follows_every_stored_field():
    m = _small_map()
    f = {k: m._stored_fields()[k] for k in ("width", "height", "cell_size", "ground", "obstacles")}
    base = m.content_hash()
    assert len(base) == 64 and base == ArenaMap.from_arrays(**f).content_hash()
    o = f["obstacles"].copy()
    o[0, 6] += 0.5
    assert ArenaMap.from_arrays(**(f | dict(obstacles=o))).content_hash() != base
    g = f["ground"].copy()
    g[3, 4] += 0.01
    assert ArenaMap.from_arrays(**(f | dict(ground=g))).content_hash() != base


# --------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------


def test_cell_of_clamps():
    m = _flat(20.0, 10.0, [])
    assert m.cell_of(0.0, 0.0) == (0, 0)
    assert m.cell_of(0.74, 0.26) == (1, 0)
    assert m.cell_of(20.0, 10.0) == (39, 19)
    assert m.cell_of(-5.0, 99.0) == (0, 19)
    ix, iy = m.cell_of(np.array([1.0, 19.99]), np.array([9.99, -1.0]))
    assert ix.tolist() == [2, 39] and iy.tolist() == [19, 0]


def test_ground_height_is_bilinear_between_cell_centres():
    rng = np.random.default_rng(0)
    ground = rng.uniform(0, 5, (20, 40)).astype(np.float32)
    m = ArenaMap.from_arrays(20.0, 10.0, 0.5, ground, np.zeros((0, 7), np.float32))
    gx, gy = _cell_centres(m)
    assert np.allclose(m.ground_height(gx, gy), ground)
    # Midway between four centres: their mean.
    x, y = 0.25 + 0.5 * 3 + 0.25, 0.25 + 0.5 * 7 + 0.25
    assert math.isclose(m.ground_height(x, y), ground[7:9, 3:5].astype(np.float64).mean(), rel_tol=1e-6)
    # A plane is reproduced exactly inside the lattice.
    plane = (0.3 * gx + 0.1 * gy).astype(np.float32)
    mp = ArenaMap.from_arrays(20.0, 10.0, 0.5, plane, np.zeros((0, 7), np.float32))
    px, py = rng.uniform(0.25, 19.75, 50), rng.uniform(0.25, 9.75, 50)
    assert np.allclose(mp.ground_height(px, py), 0.3 * px + 0.1 * py, atol=1e-4)
    assert math.isclose(m.ground_height(-3.0, -3.0), ground[0, 0], rel_tol=1e-6)


def test_obstacle_footprints(default_map):
    polys = default_map.obstacle_footprints()
    o = default_map.obstacles.astype(np.float64)
    assert len(polys) == len(o) and all(isinstance(p, shapely.Polygon) and p.is_valid for p in polys)
    disc = np.isin(o[:, 0], [KIND_ROCK, KIND_TREE])
    areas = shapely.area(polys)
    assert np.allclose(areas[~disc], 4 * o[~disc, 3] * o[~disc, 4], rtol=1e-5)
    # Disc polygons are drawn round the circle, never inside it.
    assert np.all(areas[disc] >= math.pi * o[disc, 3] ** 2)
    assert np.all(areas[disc] <= 1.02 * math.pi * o[disc, 3] ** 2)
    assert all(shapely.contains_xy(p, x, y) for p, x, y in zip(polys, o[:, 1], o[:, 2]))
