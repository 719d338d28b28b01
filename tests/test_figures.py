"""Experiment measurements: intervals, coverage cells, bullet offsets."""

import math

import numpy as np
import pytest

from league.figures import (
    coverage_counts, coverage_grid, impact_offsets, plot_bullets, plot_coverage, plot_winrate, spread_statistics,
    wilson_interval,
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


def test_a_shot_not_fired_at_the_target_has_no_offset_and_counts_as_wide():
    origin = np.array([[0.0, 0.0, 1.5]] * 3)
    target = np.array([[20.0, 0.0, 1.5]] * 3)
    impact = np.array([[40.0, 0.4, 1.5], [-10.0, 0.0, 1.5], [5.0, 10.0, 1.5]])  # at it, behind, 63 degrees off
    offsets = impact_offsets(origin, impact, target)
    assert offsets[0] == pytest.approx((-0.2, 0.0))
    assert np.isnan(offsets[1:]).all()
    stats = spread_statistics(offsets, hits=np.array([True, False, False]), confidence_radius=0.5)
    assert stats["shots"] == 3 and stats["wide"] == 2
    assert stats["mean_radius"] == pytest.approx(0.2) and stats["hit_rate"] == pytest.approx(1 / 3)
    assert stats["inside_confidence"] == pytest.approx(1 / 3)  # of all rounds, wide ones included


def test_coverage_counts_steps_per_cell():
    counts = coverage_counts(np.array([(1.0, 1.0), (2.0, 3.0), (15.0, 1.0), (99.9, 79.9)]), 100.0, 80.0, 10.0)
    assert counts.shape == (8, 10) and counts[0, 0] == 2 and counts[0, 1] == 1 and counts[7, 9] == 1
    assert counts.sum() == 4


def test_figures_are_written(tmp_path):
    rng = np.random.default_rng(0)
    walkable = np.ones((8, 10), bool)
    walkable[0, 0] = False
    fr = plot_coverage({"NSRL": coverage_counts(rng.uniform(0, 100, (50, 2)), 100, 80),
                        "RL": coverage_counts(rng.uniform(0, 30, (50, 2)), 100, 80)}, 100, 80, tmp_path / "c.png",
                       walkable)
    assert fr["NSRL"] > fr["RL"]
    panels = {"a": {10.0: rng.normal(0, 0.1, (100, 2)), 40.0: rng.normal(0, 0.3, (100, 2))},
              "b": {10.0: rng.normal(0, 0.4, (100, 2)), 40.0: np.zeros((0, 2))}}
    hits = {name: {d: np.hypot(*o.T) < 0.25 for d, o in per.items()} for name, per in panels.items()}
    stats = plot_bullets(panels, tmp_path / "b.png", hits, lambda d: 0.0267 * d, [(-0.25, -0.3, 0.5, 0.6)], "range")
    assert stats["a"][10.0]["mean_radius"] < stats["b"][10.0]["mean_radius"]
    assert stats["b"][40.0]["shots"] == 0
    plot_winrate({"NSRL": [(0, 3, 10), (100, 7, 10)], "RL": [(0, 3, 10), (100, 4, 10)]}, tmp_path / "w.png", "bt_easy")
    # every match won (a learning run's curve against bt_static): the interval's top rounds to a hair under 1,
    # which once stopped a 20-minute benchmark at its plot
    plot_winrate({"vs bt_static": [(0, 0, 24), (100, 24, 24)]}, tmp_path / "all.png", "bt_static")
    for name in ("c.png", "b.png", "w.png"):
        assert (tmp_path / name).stat().st_size > 1000
    assert spread_statistics(np.zeros((0, 2)))["shots"] == 0
