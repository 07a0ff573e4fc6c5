"""The world answers one question for planners: is this point, or this straight motion, free?

Obstacles are shapely 2 footprints inflated by the robot radius, so a robot's centre may be
anywhere the inflated set does not cover. In 3-D a footprint is a vertical prism through the
whole height, so the tests only need the (x, y) projection. Discs are approximated by polygons
that *circumscribe* the true disc (never inscribe it), so "free" here implies free in the exact
geometry; the cost is at most a millimetre of lost free space at the default resolution.
All queries are vectorized over many points or segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import Geometry

#: Segments per quarter circle of a disc's polygon.
QUAD_SEGS = 16
#: Grow a buffer distance by this factor so the polygon circumscribes the exact disc.
_CIRCUMSCRIBE = 1.0 / math.cos(math.pi / (4 * QUAD_SEGS))


def _circumscribed_buffer(geom: Geometry, distance: float) -> Geometry:
    if distance <= 0:
        return geom
    return geom.buffer(distance * _CIRCUMSCRIBE, quad_segs=QUAD_SEGS)


@dataclass(frozen=True, eq=False)
class World:
    """Bounds plus inflated obstacles, with vectorized free-space queries."""

    dimension: int
    bounds: np.ndarray  # (d, 2): lower, upper per axis
    polygons: tuple[Geometry, ...]  # exact polygon footprints (not inflated)
    circles: np.ndarray  # (k, 3) disc obstacles (cx, cy, r), not inflated
    clearance: float  # the robot radius
    inflated: Geometry  # union of the inflated footprints, prepared

    @classmethod
    def build(
        cls,
        dimension: int,
        bounds: np.ndarray,
        footprints: list[Geometry],
        clearance: float,
        circles: np.ndarray | None = None,
    ) -> World:
        """Inflate and union the obstacles once; ``circles`` (cx, cy, r) are added as discs."""
        shapes = [_circumscribed_buffer(g, clearance) if clearance > 0 else g for g in footprints]
        discs = np.zeros((0, 3)) if circles is None else np.asarray(circles, float).reshape(-1, 3)
        if len(discs):
            centres = shapely.points(discs[:, :2])
            shapes.extend(
                shapely.buffer(
                    centres, (discs[:, 2] + clearance) * _CIRCUMSCRIBE, quad_segs=QUAD_SEGS
                )
            )
        union = shapely.union_all(shapes) if shapes else shapely.GeometryCollection()
        shapely.prepare(union)
        return cls(
            dimension=dimension,
            bounds=np.asarray(bounds, dtype=float).reshape(dimension, 2),
            polygons=tuple(footprints),
            circles=discs,
            clearance=float(clearance),
            inflated=union,
        )

    @classmethod
    def from_scenario(cls, scenario) -> World:
        polys = [shapely.Polygon(p) for ob in scenario.obstacles for p in ob.polygons()]
        return cls.build(
            scenario.dimension,
            np.array(scenario.bounds, dtype=float),
            polys,
            scenario.robot_radius,
            circles=scenario.circle_obstacles(),
        )

    # -- queries --------------------------------------------------------------------------------

    def in_bounds(self, points: np.ndarray) -> np.ndarray:
        """Whether each point (n, d) lies in the closed bounding box."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return np.all((p >= self.bounds[:, 0]) & (p <= self.bounds[:, 1]), axis=1)

    def points_free(self, points: np.ndarray) -> np.ndarray:
        """Whether a robot centred at each point (n, d) is in the bounds and clear of obstacles."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        ok = self.in_bounds(p)
        if not self.inflated.is_empty and ok.any():
            hit = shapely.intersects_xy(self.inflated, p[:, 0], p[:, 1])
            ok &= ~hit
        return ok

    def segments_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether the straight motions a[k] -> b[k] keep the robot clear of every obstacle.

        The bounding box is convex, so both ends inside means the whole segment is inside.
        """
        a = np.atleast_2d(np.asarray(a, dtype=float))
        b = np.atleast_2d(np.asarray(b, dtype=float))
        ok = self.in_bounds(a) & self.in_bounds(b)
        if self.inflated.is_empty or not ok.any():
            return ok
        moving = np.any(np.abs(a[:, :2] - b[:, :2]) > 0, axis=1)
        idx = np.flatnonzero(ok & moving)
        if len(idx):
            coords = np.stack([a[idx, :2], b[idx, :2]], axis=1)
            lines = shapely.linestrings(coords)
            ok[idx] = ~shapely.intersects(self.inflated, lines)
        still = np.flatnonzero(ok & ~moving)
        if len(still):
            ok[still] = ~shapely.intersects_xy(self.inflated, a[still, 0], a[still, 1])
        return ok

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        return bool(self.segments_free(np.asarray(a)[None], np.asarray(b)[None])[0])
