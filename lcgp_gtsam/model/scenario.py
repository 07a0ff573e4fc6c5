"""The scenario: everything a planning problem is made of, validated once, then immutable.

These are the value types (obstacles, robots, roadmap settings, the scenario). They are built
only through the schema (:mod:`lcgp_gtsam.model.schema`): ``load_scenario`` for YAML files and
bundled names, ``Scenario.from_dict`` for plain data, so every scenario in memory is valid.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeModel, RangeNoise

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


@dataclass(frozen=True)
class Scenario:
    """A complete, validated planning problem. Build with ``from_dict`` or ``load_scenario``."""

    name: str
    dimension: int
    bounds: tuple[tuple[float, float], ...]
    obstacles: tuple[Obstacle, ...]
    robots: tuple[Robot, ...]
    sensing_radius: float = 8.0
    noise: RangeNoise = field(default_factory=RangeNoise)
    #: What the estimator assumes (the YAML ``estimator:`` block); None: matched to ``noise``.
    estimator: RangeModel | None = None
    constraints: LocalizabilityConstraint = field(
        default_factory=lambda: LocalizabilityConstraint(e_bound=0.25)
    )
    robot_radius: float = 0.2
    roadmap: RoadmapSettings = field(default_factory=RoadmapSettings)
    seed: int = 0
    order: tuple[str, ...] | None = None
    description: str = ""
    #: Duration of one timestep in seconds: time = t * dt in exported trajectories and estimates.
    dt: float = 1.0

    # -- derived views ------------------------------------------------------------------------

    @property
    def robot_names(self) -> list[str]:
        return [r.name for r in self.robots]

    @property
    def anchors(self) -> np.ndarray:
        """Boolean anchor flag per robot, in file order."""
        return np.array([r.anchor for r in self.robots], dtype=bool)

    @property
    def starts(self) -> np.ndarray:
        return np.array([r.start for r in self.robots], dtype=float)

    @property
    def goals(self) -> np.ndarray:
        return np.array([r.goal for r in self.robots], dtype=float)

    def robot_index(self, name: str) -> int:
        for i, r in enumerate(self.robots):
            if r.name == name:
                return i
        raise KeyError(name)

    def planning_order(self, order: Sequence[str] | None = None) -> list[int]:
        """Robot indices in planning order: anchors first, each group in the given order.

        ``order`` (or the scenario's own ``order``, else file order) ranks the robots; anchors
        are always moved in front because the LC of a non-anchor is defined by them.
        """
        names = list(order) if order is not None else list(self.order or self.robot_names)
        idx = [self.robot_index(n) for n in names]
        return [i for i in idx if self.robots[i].anchor] + [
            i for i in idx if not self.robots[i].anchor
        ]

    @property
    def range_model(self) -> RangeModel:
        """The estimator's range model: the ``estimator:`` block, or matched to ``noise``."""
        return self.estimator if self.estimator is not None else RangeModel.matched(self.noise)

    def circle_obstacles(self) -> np.ndarray:
        """All disc obstacles as an (m, 3) array of (cx, cy, r)."""
        rows = [c for ob in self.obstacles for c in ob.circles()]
        return np.array(rows, dtype=float).reshape(-1, 3)

    def with_changes(self, **changes: Any) -> Scenario:
        """A copy with some fields replaced, validated again (e.g. another E-optimality bound)."""
        data = self.to_dict()
        data.update(changes)
        return Scenario.from_dict(data)

    # -- (de)serialization --------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form that ``from_dict`` accepts back (what a scenario YAML file holds)."""
        out: dict[str, Any] = {
            "name": self.name,
            "dimension": self.dimension,
            "bounds": {AXES[k]: list(b) for k, b in enumerate(self.bounds)},
            "obstacles": [ob.to_dict() for ob in self.obstacles],
            "robots": [
                {"name": r.name, "start": list(r.start), "goal": list(r.goal), "anchor": r.anchor}
                for r in self.robots
            ],
            "sensing_radius": self.sensing_radius,
            "noise": self.noise.to_dict(),
            "constraints": {
                "e_bound": self.constraints.e_bound,
                "a_bound": self.constraints.a_bound,
            },
            "robot_radius": self.robot_radius,
            "roadmap": {
                "samples": self.roadmap.samples,
                "max_edge": self.roadmap.max_edge,
                "neighbors": self.roadmap.neighbors,
                "margin": self.roadmap.margin,
                "scramble": self.roadmap.scramble,
            },
            "seed": self.seed,
        }
        if self.order is not None:
            out["order"] = list(self.order)
        if self.description:
            out["description"] = self.description
        if self.estimator is not None:
            out["estimator"] = self.estimator.to_dict()
        if self.dt != 1.0:  # omitted at its default, so older plans keep their fingerprints
            out["dt"] = self.dt
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "scenario") -> Scenario:
        """Validate plain data and build a scenario; ``ScenarioError`` on the first problem."""
        from lcgp_gtsam.model.schema import scenario_from_data  # the schema builds this class

        return scenario_from_data(data, source=source)
