"""Measurements and figures of the paper's experiments: win rate with
intervals, map coverage, bullet spread. Pure functions over recorded data;
the experiment runner feeds them."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

COVERAGE_CELL = 10.0  # metres; a cell counts as visited when any recorded position falls in it


def wilson_interval(successes: float, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (draws may count half)."""
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


def coverage_grid(positions: np.ndarray, width: float, height: float, cell: float = COVERAGE_CELL) -> np.ndarray:
    """(ny, nx) bool grid of the cells holding at least one position (x, y)."""
    nx, ny = int(math.ceil(width / cell)), int(math.ceil(height / cell))
    grid = np.zeros((ny, nx), bool)
    pos = np.asarray(positions, np.float64).reshape(-1, 2)
    ix = np.clip((pos[:, 0] / cell).astype(int), 0, nx - 1)
    iy = np.clip((pos[:, 1] / cell).astype(int), 0, ny - 1)
    grid[iy, ix] = True
    return grid


def plot_coverage(grids: Mapping[str, np.ndarray], width: float, height: float, path: Path) -> dict[str, float]:
    """Side-by-side heat maps; returns the visited fraction of each."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fractions = {name: float(g.mean()) for name, g in grids.items()}
    fig, axes = plt.subplots(len(grids), 1, figsize=(9, 2.6 * len(grids)), squeeze=False)
    for ax, (name, grid) in zip(axes[:, 0], grids.items()):
        ax.imshow(grid, origin="lower", extent=(0, width, 0, height), cmap="viridis", vmin=0, vmax=1)
        ax.set_title(f"{name}: {100 * fractions[name]:.1f}% of the map's {COVERAGE_CELL:g} m cells visited")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return fractions


def impact_offsets(origins: np.ndarray, impacts: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Where each shot passed the target, in metres in the plane through the
    target facing the shooter: (right, up) offsets from the target point."""
    o, i, t = (np.asarray(a, np.float64).reshape(-1, 3) for a in (origins, impacts, targets))
    aim = t - o
    dist = np.linalg.norm(aim, axis=1, keepdims=True)
    forward = aim / dist
    shot = i - o
    along = (shot * forward).sum(axis=1, keepdims=True)
    crossing = o + shot * (dist / np.maximum(along, 1e-9))  # where the ray meets the target plane
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.maximum(np.linalg.norm(right, axis=1, keepdims=True), 1e-9)
    up = np.cross(right, forward)
    d = crossing - t
    return np.stack([(d * right).sum(axis=1), (d * up).sum(axis=1)], axis=1)


def spread_statistics(offsets: np.ndarray) -> dict[str, float]:
    r = np.hypot(offsets[:, 0], offsets[:, 1]) if len(offsets) else np.zeros(0)
    if not len(r):
        return {"shots": 0, "mean_radius": float("nan"), "cep50": float("nan"), "max_radius": float("nan"),
                "std_right": float("nan"), "std_up": float("nan")}
    return {"shots": int(len(r)), "mean_radius": float(r.mean()), "cep50": float(np.median(r)),
            "max_radius": float(r.max()), "std_right": float(offsets[:, 0].std()), "std_up": float(offsets[:, 1].std())}


def plot_bullets(offsets: Mapping[str, np.ndarray], path: Path, title: str = "") -> dict[str, dict[str, float]]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = {name: spread_statistics(o) for name, o in offsets.items()}
    fig, axes = plt.subplots(1, len(offsets), figsize=(4.2 * len(offsets), 4.2), squeeze=False)
    lim = max([np.abs(o).max() for o in offsets.values() if len(o)] + [0.5])
    for ax, (name, o) in zip(axes[0], offsets.items()):
        ax.scatter(o[:, 0], o[:, 1], s=6, alpha=0.5)
        ax.add_patch(plt.Circle((0, 0), 0.25, fill=False, linestyle="--", color="grey"))  # a torso's half width
        s = stats[name]
        ax.set_title(f"{name}\nmean r {s['mean_radius']:.2f} m, CEP50 {s['cep50']:.2f} m")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("right (m)")
        ax.set_ylabel("up (m)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return stats


def plot_winrate(curves: Mapping[str, Sequence[tuple[int, float, int]]], path: Path, opponent: str) -> None:
    """Win rate against frames trained, one line per agent, with Wilson intervals.
    Each point is (frames, score, games)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, points in curves.items():
        if not points:
            continue
        frames = np.array([p[0] for p in points])
        rate = np.array([p[1] / max(p[2], 1) for p in points])
        lo_hi = np.array([wilson_interval(p[1], p[2]) for p in points])
        ax.plot(frames, rate, marker="o", label=name)
        ax.fill_between(frames, lo_hi[:, 0], lo_hi[:, 1], alpha=0.2)
    ax.set_ylim(0, 1)
    ax.set_xlabel("frames trained")
    ax.set_ylabel(f"win rate vs {opponent}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
