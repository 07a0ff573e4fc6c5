"""Which measured ranges are non-line-of-sight: the straight segment between the two robots
crosses an obstacle of the world (its footprint, not inflated by the robot radius; in 3-D the
prism's (x, y) footprint). Shapely answers it for all pairs of a timestep at once."""

from __future__ import annotations

import numpy as np
import shapely
from shapely import Geometry

from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World


def obstacle_footprints(scenario: Scenario) -> Geometry:
    """The union of the scenario's obstacle footprints (discs as circumscribing polygons)."""
    polys = [shapely.Polygon(p) for ob in scenario.obstacles for p in ob.polygons()]
    world = World.build(
        scenario.dimension,
        np.array(scenario.bounds, dtype=float),
        polys,
        0.0,
        circles=scenario.circle_obstacles(),
    )
    return world.inflated


def blocked_pairs(obstacles: Geometry, positions: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(k,) bool: whether the segment of each pair (k, 2) of (n, d) ``positions`` crosses
    ``obstacles``."""
    p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if p.shape[0] == 0 or obstacles.is_empty:
        return np.zeros(p.shape[0], dtype=bool)
    pos = np.asarray(positions, dtype=float)[:, :2]
    lines = shapely.linestrings(np.stack([pos[p[:, 0]], pos[p[:, 1]]], axis=1))
    return np.asarray(shapely.intersects(obstacles, lines), dtype=bool)
