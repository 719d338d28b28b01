"""Measurements and figures of the paper's experiments: win rate with
intervals, map coverage, bullet spread. Pure functions over recorded data;
the experiment runner feeds them."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

COVERAGE_CELL = 10.0  # metres; a cell counts as visited when any recorded position falls in it
WIDE_ANGLE_DEG = 45.0  # a shot further than this off the line to the target was not fired at it


def wilson_interval(successes: float, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (draws may count half)."""
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)


def coverage_counts(positions: np.ndarray, width: float, height: float, cell: float = COVERAGE_CELL) -> np.ndarray:
    """(ny, nx) int grid: how many recorded positions (x, y) fall in each cell."""
    nx, ny = int(math.ceil(width / cell)), int(math.ceil(height / cell))
    pos = np.asarray(positions, np.float64).reshape(-1, 2)
    ix = np.clip((pos[:, 0] / cell).astype(int), 0, nx - 1)
    iy = np.clip((pos[:, 1] / cell).astype(int), 0, ny - 1)
    counts = np.zeros((ny, nx), np.int64)
    np.add.at(counts, (iy, ix), 1)
    return counts


def coverage_grid(positions: np.ndarray, width: float, height: float, cell: float = COVERAGE_CELL) -> np.ndarray:
    """(ny, nx) bool grid of the cells holding at least one position (x, y)."""
    return coverage_counts(positions, width, height, cell) > 0


def walkable_cells(blocked: np.ndarray, map_cell: float, cell: float = COVERAGE_CELL) -> np.ndarray:
    """(ny, nx) bool grid of the coverage cells where an agent can stand somewhere (from the map's
    fine ``blocked`` grid of ``map_cell`` metres): a cell inside a building cannot be visited."""
    k = int(round(cell / map_cell))
    fy, fx = blocked.shape
    ny, nx = -(-fy // k), -(-fx // k)
    padded = np.ones((ny * k, nx * k), bool)
    padded[:fy, :fx] = blocked
    return ~padded.reshape(ny, k, nx, k).all(axis=(1, 3))


def coverage_fraction(counts: np.ndarray, walkable: np.ndarray | None = None) -> float:
    """Share of the cells (of the walkable ones, when given) that were visited."""
    visited = np.asarray(counts) > 0
    if walkable is None:
        return float(visited.mean())
    return float((visited & walkable).sum() / max(int(walkable.sum()), 1))


def plot_coverage(counts: Mapping[str, np.ndarray], width: float, height: float, path: Path,
                  walkable: np.ndarray | None = None, title: str = "") -> dict[str, float]:
    """Heat maps of the steps spent in each cell, one agent per row (log colour scale; cells where
    nobody can stand in grey); returns the visited share of each (of the walkable cells, when given)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap, LogNorm

    fractions = {name: coverage_fraction(c, walkable) for name, c in counts.items()}
    top = max([int(np.max(c)) for c in counts.values()] + [1])
    aspect = height / width
    fig, axes = plt.subplots(len(counts), 1, figsize=(10, 1.2 + 9.0 * aspect * len(counts)), squeeze=False)
    image = None
    for ax, (name, c) in zip(axes[:, 0], counts.items()):
        extent = (0, width, 0, height)
        if walkable is not None:
            ax.imshow(~walkable, origin="lower", extent=extent, cmap=ListedColormap(["white", "0.75"]),
                      vmin=0, vmax=1, interpolation="nearest")
        shown = np.ma.masked_where(np.asarray(c) <= 0, c)
        image = ax.imshow(shown, origin="lower", extent=extent, cmap="viridis",
                          norm=LogNorm(vmin=1, vmax=max(top, 2)), interpolation="nearest")
        cells = int((np.asarray(c) > 0).sum())
        of = "walkable " if walkable is not None else ""
        ax.set_title(f"{name}: {100 * fractions[name]:.1f}% of the map's {of}{COVERAGE_CELL:g} m cells visited "
                     f"({cells} cells)")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    if image is not None:
        fig.colorbar(image, ax=axes[:, 0].tolist(), label="steps spent in the cell", shrink=0.9)
    if title:
        fig.suptitle(textwrap.fill(title, 100), y=0.98)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return fractions


def impact_offsets(origins: np.ndarray, impacts: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Where each shot passed the target, in metres in the plane through the
    target facing the shooter: (right, up) offsets from the target point. A shot
    more than ``WIDE_ANGLE_DEG`` off the line to the target was not fired at it
    (its crossing, if any, is far out or behind): its offsets are NaN."""
    o, i, t = (np.asarray(a, np.float64).reshape(-1, 3) for a in (origins, impacts, targets))
    aim = t - o
    dist = np.linalg.norm(aim, axis=1, keepdims=True)
    forward = aim / dist
    shot = i - o
    along = (shot * forward).sum(axis=1, keepdims=True)
    wide = along[:, 0] <= np.linalg.norm(shot, axis=1) * math.cos(math.radians(WIDE_ANGLE_DEG))
    crossing = o + shot * (dist / np.maximum(along, 1e-9))  # where the ray meets the target plane
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.maximum(np.linalg.norm(right, axis=1, keepdims=True), 1e-9)
    up = np.cross(right, forward)
    d = crossing - t
    out = np.stack([(d * right).sum(axis=1), (d * up).sum(axis=1)], axis=1)
    out[wide] = np.nan
    return out


def spread_statistics(offsets: np.ndarray, hits: np.ndarray | None = None,
                      confidence_radius: float | None = None) -> dict[str, float]:
    """Spread of (right, up) offsets in metres: mean and median (CEP50) radius, largest radius,
    centre and standard deviation per axis, over the rounds fired at the target; ``wide``: the
    rounds that were not (NaN offsets, see :func:`impact_offsets`). With ``hits``, the share of
    all rounds that hit; with ``confidence_radius``, the share of all rounds inside it."""
    offsets = np.asarray(offsets, np.float64).reshape(-1, 2)
    aimed = ~np.isnan(offsets).any(axis=1)
    r = np.hypot(offsets[aimed, 0], offsets[aimed, 1])
    nan = float("nan")
    out = {"shots": int(len(offsets)), "wide": int((~aimed).sum()), "mean_radius": nan, "cep50": nan,
           "max_radius": nan, "mean_right": nan, "mean_up": nan, "std_right": nan, "std_up": nan}
    if len(r):
        a = offsets[aimed]
        out.update(mean_radius=float(r.mean()), cep50=float(np.median(r)), max_radius=float(r.max()),
                   mean_right=float(a[:, 0].mean()), mean_up=float(a[:, 1].mean()),
                   std_right=float(a[:, 0].std()), std_up=float(a[:, 1].std()))
    if hits is not None:
        out["hit_rate"] = float(np.mean(hits)) if len(offsets) else nan
    if confidence_radius is not None:
        out["confidence_radius"] = float(confidence_radius)
        out["inside_confidence"] = float((r <= confidence_radius).sum() / len(offsets)) if len(offsets) else nan
    return out


def plot_bullets(panels: Mapping[str, Mapping[float, np.ndarray]], path: Path,
                 hits: Mapping[str, Mapping[float, np.ndarray]] | None = None,
                 confidence_radius: Callable[[float], float] | None = None,
                 silhouette: Sequence[tuple[float, float, float, float]] = (),
                 title: str = "") -> dict[str, dict[float, dict[str, float]]]:
    """Impacts around the target, a row per distance and a column per agent: ``panels[agent][distance]``
    holds (right, up) offsets in metres from the aim point in the target plane. ``silhouette``
    draws the target's body as rectangles (x, y, width, height) relative to the aim point;
    ``confidence_radius(distance)`` the shooting rule's region. Rows share their scale, so agents
    compare at a glance; rounds beyond it are counted in the panel. Returns the statistics of every
    panel (:func:`spread_statistics`)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(panels)
    distances = sorted({d for per in panels.values() for d in per})
    stats: dict[str, dict[float, dict[str, float]]] = {name: {} for name in names}
    fig, axes = plt.subplots(len(distances), len(names), figsize=(4.6 * len(names), 4.3 * len(distances)),
                             squeeze=False)
    for row, distance in enumerate(distances):
        radius = confidence_radius(distance) if confidence_radius else None
        row_offsets = [np.asarray(panels[n].get(distance, np.zeros((0, 2)))).reshape(-1, 2) for n in names]
        radii = np.concatenate([np.hypot(o[:, 0], o[:, 1]) for o in row_offsets])
        radii = radii[~np.isnan(radii)]
        floor = max(1.0, 2.0 * radius if radius else 0.0)
        lim = min(max(floor, 1.1 * float(np.percentile(radii, 90)) if len(radii) else 0.0), 6.0 * floor)
        for col, (name, o) in enumerate(zip(names, row_offsets)):
            ax = axes[row, col]
            h = None if hits is None else np.asarray(hits[name].get(distance, np.zeros(0, bool)), bool)
            st = spread_statistics(o, h, radius)
            stats[name][distance] = st
            for x, y, w, hh in silhouette:
                ax.add_patch(plt.Rectangle((x, y), w, hh, color="0.85", zorder=0))
            if radius:
                ax.add_patch(plt.Circle((0, 0), radius, fill=False, linestyle="--", color="tab:red", zorder=1,
                                        label=f"rule's region ({radius:.2f} m)"))
            ax.plot([0], [0], marker="+", color="black", markersize=8, markeredgewidth=0.8, zorder=2)
            if len(o):
                hit = np.zeros(len(o), bool) if h is None else h
                ax.scatter(o[~hit, 0], o[~hit, 1], s=12, alpha=0.6, color="tab:blue", zorder=3, linewidths=0,
                           label="missed")
                ax.scatter(o[hit, 0], o[hit, 1], s=12, alpha=0.6, color="tab:green", zorder=3, linewidths=0,
                           label="hit")
            outside = int((np.abs(o) > lim).any(axis=1).sum()) if len(o) else 0
            lines = [f"{st['shots']} rounds" + (f", {100 * st['hit_rate']:.0f}% hit" if len(o) and h is not None
                                                else "")]
            if len(o) > st["wide"]:
                lines.append(f"mean r {st['mean_radius']:.2f} m, CEP50 {st['cep50']:.2f} m")
                lines.append(f"sd right {st['std_right']:.2f} m, up {st['std_up']:.2f} m")
                if radius:
                    lines.append(f"{100 * st['inside_confidence']:.0f}% inside the rule's region")
            if outside:
                lines.append(f"{outside} off this plot")
            if st["wide"]:
                lines.append(f"{st['wide']} not at the target (> {WIDE_ANGLE_DEG:g} deg off)")
            ax.text(0.02, 0.98, "\n".join(lines), transform=ax.transAxes, va="top", fontsize=8,
                    bbox=dict(facecolor="white", alpha=0.8, edgecolor="none"))
            ax.set_title(f"{name}, target at {distance:g} m")
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_aspect("equal")
            ax.set_xlabel("right of the aim point (m)")
            ax.set_ylabel("above the aim point (m)")
            if row == 0 and col == 0:
                ax.legend(loc="lower right", fontsize=8)
    if title:
        fig.suptitle(textwrap.fill(title, 40 * len(names) + 20))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return stats


def plot_winrate(curves: Mapping[str, Sequence[tuple[int, float, int]]], path: Path, opponent: str,
                 measure: str = "win rate", title: str = "") -> None:
    """A rate against frames trained, one line per agent, with 95% Wilson intervals (shaded and as
    error bars). Each point is (frames, successes, games); ``measure`` names what is counted."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    fig, ax = plt.subplots(figsize=(8, 4.8))
    styles = [("o", "-"), ("s", "--"), ("^", ":"), ("D", "-.")]
    span = max([p[0] for points in curves.values() for p in points] + [1])
    for k, (name, points) in enumerate(curves.items()):
        if not points:
            continue
        frames = np.array([p[0] for p in points], np.float64)
        rate = np.array([p[1] / max(p[2], 1) for p in points])
        lo_hi = np.array([wilson_interval(p[1], p[2]) for p in points])
        marker, linestyle = styles[k % len(styles)]
        line, = ax.plot(frames, rate, marker=marker, linestyle=linestyle,
                        label=f"{name} (last: {100 * rate[-1]:.0f}%, {points[-1][2]} games)")
        # the error bars of the curves side by side, not on top of each other
        dodge = (k - (len(curves) - 1) / 2) * 0.008 * span
        # (clipped: at 0 or all won the interval's end can round to a hair inside the rate, and
        # matplotlib refuses a negative error bar)
        yerr = np.clip([rate - lo_hi[:, 0], lo_hi[:, 1] - rate], 0.0, None)
        ax.errorbar(frames + dodge, rate, yerr=yerr, fmt="none",
                    ecolor=line.get_color(), capsize=3, alpha=0.8)
        ax.fill_between(frames, lo_hi[:, 0], lo_hi[:, 1], alpha=0.12, color=line.get_color())
    ax.set_ylim(-0.02, 1.02)
    ax.xaxis.set_major_formatter(EngFormatter())
    ax.set_xlabel("frames trained (one frame: one step of one match)")
    ax.set_ylabel(f"{measure} vs {opponent}")
    ax.set_title(textwrap.fill(title or f"{measure} vs {opponent} over training (95% Wilson intervals)", 80))
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figures_to_tensorboard(log_dir: Path, figures: Mapping[str, Path], step: int) -> None:
    """PNG figures (tag -> file) as images of the tensorboard log in ``log_dir``, at ``step`` (frames)."""
    import matplotlib.image
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(log_dir)) as writer:
        for tag, path in figures.items():
            writer.add_image(tag, matplotlib.image.imread(path)[..., :3], global_step=step, dataformats="HWC")
