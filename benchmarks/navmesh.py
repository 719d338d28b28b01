"""Navmesh build time and path queries/s between random points of the default map, one core.

    python benchmarks/navmesh.py [--queries N]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from envs.arena_map import generate_map
from envs.navmesh import Navmesh, path_length


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--queries", type=int, default=4000)
    args = parser.parse_args()
    arena_map = generate_map()
    t0 = time.perf_counter()
    mesh = Navmesh.build(arena_map)
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    points = []
    while len(points) < 2 * args.queries:
        x, y = rng.uniform(0, arena_map.width), rng.uniform(0, arena_map.height)
        if mesh.locate(x, y)[0] >= 0:
            points.append((x, y))
    mesh.find_path(points[0], points[1])  # compile
    t0 = time.perf_counter()
    lengths = [path_length(mesh.find_path(points[2 * i], points[2 * i + 1])) for i in range(args.queries)]
    rate = args.queries / (time.perf_counter() - t0)
    print(f"default map: {mesh.num_triangles:,} triangles, built in {build_s:.2f} s")
    print(f"path queries: {rate:,.0f} /s (mean path {np.mean(lengths):.0f} m, random point pairs)")


if __name__ == "__main__":
    main()
