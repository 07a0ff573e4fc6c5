"""The scenario: everything a planning problem is made of, validated once, then immutable.

``load_scenario`` reads YAML files and bundled names, ``Scenario.from_dict`` plain data; both
validate through the schema (:mod:`lcgp_gtsam.model.schema`), so every scenario in memory is
valid. The parts (obstacles, robots, roadmap settings) are in
:mod:`lcgp_gtsam.model.scenario_parts`.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from lcgp_gtsam._input_file import read_input_text
from lcgp_gtsam.errors import InputError, ScenarioError
from lcgp_gtsam.model.bundled import bundled_scenarios, find_bundled, scenario_aliases
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.noise import RangeModel, RangeNoise
from lcgp_gtsam.model.scenario_parts import (
    AXES,
    Circle,
    CircleRow,
    Obstacle,
    Polygon,
    RoadmapSettings,
    Robot,
    ScenarioWarning,
)
from lcgp_gtsam.model.schema import (
    _SafeLoader,
    _YAMLLimit,
    check_scenario_geometry,
    scenario_fields,
    show,
)

__all__ = [
    "AXES",
    "Circle",
    "CircleRow",
    "Obstacle",
    "Polygon",
    "RoadmapSettings",
    "Robot",
    "Scenario",
    "ScenarioWarning",
    "load_scenario",
    "parse_scenario",
    "trajectory_array",
]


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
    #: Speed limit of every robot in m/s (a robot's own ``max_speed`` overrides it); None: no
    #: limit, one roadmap edge per timestep (see :mod:`lcgp_gtsam.model.motion_limits`).
    max_speed: float | None = None
    #: Acceleration limit of every robot in m/s^2 (a robot's own ``max_accel`` overrides it);
    #: None: no limit.
    max_accel: float | None = None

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
            "robots": [_robot_dict(r) for r in self.robots],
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
        if self.max_speed is not None:  # omitted when unset, like dt
            out["max_speed"] = self.max_speed
        if self.max_accel is not None:
            out["max_accel"] = self.max_accel
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "scenario") -> Scenario:
        """Validate plain data and build a scenario; ``ScenarioError`` on the first problem."""
        scenario = cls(**scenario_fields(data, source=source))
        check_scenario_geometry(scenario, source=source)
        return scenario


def _robot_dict(r: Robot) -> dict[str, Any]:
    out: dict[str, Any] = {
        "name": r.name,
        "start": list(r.start),
        "goal": list(r.goal),
        "anchor": r.anchor,
    }
    if r.max_speed is not None:
        out["max_speed"] = r.max_speed
    if r.max_accel is not None:
        out["max_accel"] = r.max_accel
    return out


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario: a YAML file, or the name of a bundled one (``case3``).

    A path that exists is always read as a file; otherwise a bundled scenario of that name
    (see ``lcgp scenarios`` / :func:`lcgp_gtsam.model.bundled.bundled_scenarios`) is loaded.
    """
    src = str(path)
    p = Path(path)
    if not p.exists():
        bundled = find_bundled(src) if isinstance(path, str) else None
        if bundled is None:
            names = [*scenario_aliases(), *bundled_scenarios()]
            close = difflib.get_close_matches(src, names, n=1)
            hint = f" (did you mean the bundled scenario {close[0]!r}?)" if close else ""
            raise ScenarioError(src, f"no such file or bundled scenario{hint}")
        return parse_scenario(bundled.read_text(encoding="utf-8"), source=src)
    if p.is_dir():
        raise ScenarioError(src, "is a directory, expected a scenario YAML file")
    try:
        text = read_input_text(p, source=src)
    except InputError as exc:
        raise ScenarioError(exc.field, exc.problem) from None
    return parse_scenario(text, source=src)


def parse_scenario(text: str, *, source: str = "scenario") -> Scenario:
    """Parse YAML text into a validated scenario."""
    if not text.strip():
        raise ScenarioError(source, "file is empty")
    try:
        data = yaml.load(text, Loader=_SafeLoader)  # a SafeLoader subclass
    except _YAMLLimit as exc:
        raise ScenarioError(exc.field or source, exc.problem) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ScenarioError(source, f"not valid YAML{where}: {problem}") from None
    except (ValueError, OverflowError) as exc:  # e.g. an impossible !!timestamp
        raise ScenarioError(source, f"not valid YAML: {show(str(exc))}") from None
    if data is None:
        raise ScenarioError(source, "file is empty")
    return Scenario.from_dict(data, source=source)


def trajectory_array(scenario: Scenario, trajectories: object) -> np.ndarray:
    """``trajectories`` as the (n, T, d) float array of ``scenario``'s robots (T >= 1, finite),
    or ``InputError`` naming ``trajectories`` and what is wrong (the robot and timestep of a
    NaN)."""
    try:
        traj = np.asarray(trajectories, dtype=float)
    except (TypeError, ValueError, OverflowError):
        kind = type(trajectories).__name__
        raise InputError("trajectories", f"expected an (n, T, d) array, got {kind}") from None
    n, d = len(scenario.robots), scenario.dimension
    if traj.ndim != 3 or traj.shape[0] != n or traj.shape[2] != d or traj.shape[1] < 1:
        raise InputError(
            "trajectories",
            f"expected shape ({n}, T, {d}) with T >= 1 for the robots of {scenario.name!r}, "
            f"got {traj.shape}",
        )
    if not np.isfinite(traj).all():
        i, t = np.argwhere(~np.isfinite(traj).all(axis=2))[0]
        name = scenario.robots[i].name
        raise InputError("trajectories", f"robot {name} has a NaN or infinite coordinate at t={t}")
    return traj
