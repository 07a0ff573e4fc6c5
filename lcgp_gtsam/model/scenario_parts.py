"""The parts a scenario is made of: obstacles, robots, roadmap settings (value types).

They are built by the schema (:mod:`lcgp_gtsam.model.schema`) and held by
:class:`lcgp_gtsam.model.scenario.Scenario`, which re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

AXES = ("x", "y", "z")


class ScenarioWarning(UserWarning):
    """A scenario that is usable but outside what the paper's theory assumes."""


# ---------------------------------------------------------------------------------------------
# Obstacles: kept as the user wrote them (so a scenario round-trips), expanded to shapely shapes.


@dataclass(frozen=True)
class Circle:
    """A disc obstacle (a vertical cylinder in 3-D)."""

    center: tuple[float, float]
    radius: float

    def circles(self) -> list[tuple[float, float, float]]:
        return [(self.center[0], self.center[1], self.radius)]

    def polygons(self) -> list[tuple[tuple[float, float], ...]]:
        return []

    def to_dict(self) -> dict[str, Any]:
        return {"circle": {"center": list(self.center), "radius": self.radius}}


@dataclass(frozen=True)
class CircleRow:
    """``count`` discs with centres spaced like ``numpy.linspace(start, stop, count)``: a wall."""

    start: tuple[float, float]
    stop: tuple[float, float]
    count: int
    radius: float

    def circles(self) -> list[tuple[float, float, float]]:
        xs = np.linspace(self.start[0], self.stop[0], self.count)
        ys = np.linspace(self.start[1], self.stop[1], self.count)
        return [(float(x), float(y), self.radius) for x, y in zip(xs, ys, strict=True)]

    def polygons(self) -> list[tuple[tuple[float, float], ...]]:
        return []

    def to_dict(self) -> dict[str, Any]:
        return {
            "circle_row": {
                "from": list(self.start),
                "to": list(self.stop),
                "count": self.count,
                "radius": self.radius,
            }
        }


@dataclass(frozen=True)
class Polygon:
    """A simple polygon obstacle (a vertical prism in 3-D)."""

    points: tuple[tuple[float, float], ...]

    def circles(self) -> list[tuple[float, float, float]]:
        return []

    def polygons(self) -> list[tuple[tuple[float, float], ...]]:
        return [self.points]

    def to_dict(self) -> dict[str, Any]:
        return {"polygon": {"points": [list(p) for p in self.points]}}


Obstacle = Circle | CircleRow | Polygon


@dataclass(frozen=True)
class Robot:
    """One robot: where it starts, where it must end, and whether it knows its position."""

    name: str
    start: tuple[float, ...]
    goal: tuple[float, ...]
    anchor: bool = False
    #: This robot's speed limit in m/s (None: the scenario's ``max_speed``, if any).
    max_speed: float | None = None
    #: This robot's acceleration limit in m/s^2 (None: the scenario's ``max_accel``, if any).
    max_accel: float | None = None


@dataclass(frozen=True)
class RoadmapSettings:
    """Halton roadmap parameters (paper section V: 850 samples, edges under 2 m, 9 neighbors).

    ``margin`` shrinks the sampling box inside the bounds (the paper samples [0.1, 34.9]^2).
    ``scramble`` uses a seeded, scrambled Halton sequence instead of the plain one.
    """

    samples: int = 850
    max_edge: float = 2.0
    neighbors: int = 9
    margin: float = 0.1
    scramble: bool = False
