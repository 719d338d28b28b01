"""Experiment measurements: intervals, coverage cells, bullet offsets."""

import math

import numpy as np
import pytest

from league.figures import (
    coverage_grid, impact_offsets, plot_bullets, plot_coverage, plot_winrate, spread_statistics, wilson_interval,
)


def test_wilson_interval_matches_known_binomial_cases():
    lo, hi = wilson_interval(50, 100)
    assert (lo, hi) == pytest.approx((0.4038, 0.5962), abs=1e-4)
    lo, hi = wilson_interval(9, 10)
    assert (lo, hi) == pytest.approx((0.5958, 0.9821), abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0


def test_a_walk_along_a_known_route_visits_exactly_its_cells():
    # along y = 55 from x = 0 to 95, then north along x = 95 up to y = 95
    route = [(x, 55.0) for x in np.arange(0, 95.0, 0.5)] + [(95.0, y) for y in np.arange(55.0, 95.0, 0.5)]
    grid = coverage_grid(np.array(route), 100.0, 100.0, cell=10.0)
    expected = np.zeros((10, 10), bool)
    expected[5, :] = True
    expected[5:, 9] = True
    assert np.array_equal(grid, expected)
    assert grid.mean() == pytest.approx(14 / 100)


def test_impact_offsets_measure_the_miss_in_the_target_plane():
    origin = np.array([[0.0, 0.0, 1.5]])
    target = np.array([[20.0, 0.0, 1.5]])
    # a shot 1 degree left and passing on to a wall at 40 m
    ang = math.radians(1.0)
    impact = np.array([[40.0, 40.0 * math.tan(ang), 1.5]])
    right, up = impact_offsets(origin, impact, target)[0]
    assert right == pytest.approx(-20.0 * math.tan(ang)) and up == pytest.approx(0.0, abs=1e-12)


def test_figures_are_written(tmp_path):
    rng = np.random.default_rng(0)
    fr = plot_coverage({"NSRL": coverage_grid(rng.uniform(0, 100, (50, 2)), 100, 80),
                        "RL": coverage_grid(rng.uniform(0, 30, (50, 2)), 100, 80)}, 100, 80, tmp_path / "c.png")
    assert fr["NSRL"] > fr["RL"]
    stats = plot_bullets({"a": rng.normal(0, 0.1, (100, 2)), "b": rng.normal(0, 0.4, (100, 2))}, tmp_path / "b.png")
    assert stats["a"]["mean_radius"] < stats["b"]["mean_radius"]
    plot_winrate({"NSRL": [(0, 3, 10), (100, 7, 10)], "RL": [(0, 3, 10), (100, 4, 10)]}, tmp_path / "w.png", "bt_easy")
    for name in ("c.png", "b.png", "w.png"):
        assert (tmp_path / name).stat().st_size > 1000
    assert spread_statistics(np.zeros((0, 2)))["shots"] == 0
