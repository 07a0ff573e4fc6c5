"""The cell grid of the LC kernels' range queries, against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from lcgp_gtsam.estimation.cell_grid import block_of, build_grid


def _within(points: np.ndarray, x: np.ndarray, radius: float) -> np.ndarray:
    diff = points - x
    return np.flatnonzero(np.sqrt((diff * diff).sum(axis=1)) < radius)


def _near(points: np.ndarray, x: np.ndarray, radius: float) -> np.ndarray:
    geometry, start, items = build_grid(points, radius)
    lo, hi = block_of(float(x[0]), float(x[1]), geometry, start)
    return items[lo:hi].copy()


@pytest.mark.parametrize("dim", [2, 3])
def test_near_lists_every_robot_in_range_once_and_in_order(dim):
    rng = np.random.default_rng(3)
    points = rng.uniform(0.0, 60.0, size=(300, dim))
    radius = 8.0
    queries = np.vstack([rng.uniform(-10.0, 70.0, size=(200, dim)), points[:50]])
    for x in queries:
        got = _near(points, x, radius)
        assert np.all(np.diff(got) > 0)  # increasing, no repeats
        assert set(_within(points, x, radius)) <= set(got)
        assert len(got) < len(points)  # the grid does cull


def test_points_on_cell_boundaries_and_at_the_radius():
    radius = 1.0
    # a lattice with spacing equal to the radius: many points on the cell edges
    g = np.arange(0.0, 10.0 + 1e-9, 1.0)
    points = np.array([(a, b) for a in g for b in g])
    for x in points[::7]:
        for shift in (0.0, 1e-12, -1e-12, 0.5):
            q = x + shift
            got = _near(points, q, radius * (1.0 + 1e-12))
            assert set(_within(points, q, radius * (1.0 + 1e-12))) <= set(got)


def test_far_points_degenerate_and_empty_grids():
    radius = 2.0
    points = np.zeros((5, 2))  # all at one place: one cell
    assert list(_near(points, np.array([1.0, 1.0]), radius)) == [0, 1, 2, 3, 4]
    assert len(_near(points, np.array([1e300, -1e300]), radius)) == 0
    assert len(_near(np.zeros((0, 2)), np.array([0.0, 0.0]), radius)) == 0
    # a long thin team: the cells are widened so that the grid stays small, still correct
    line = np.column_stack([np.linspace(0.0, 1e6, 50), np.zeros(50)])
    geometry, _start, items = build_grid(line, 1e-3)
    assert (geometry[3] - 2) * (geometry[4] - 2) <= 4 * 50 + 17
    assert sorted(set(items)) == list(range(50))
    for x in line:
        assert set(_within(line, x, 1e-3)) <= set(_near(line, x, 1e-3))
