"""The scenario: everything a planning problem is made of, validated once, then immutable.

A scenario is loaded from YAML (``load_scenario``) or built in Python (``Scenario.from_dict``).
Every mistake a user can make is reported as a ``ScenarioError`` that names the field and the
problem in one line, so the command line can print it and exit 2 instead of a traceback.
Geometric checks (starts inside obstacles, ...) live here too because they are part of "is this
a usable scenario", and they use the same ``World`` the planners use.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import yaml

from lcgp_gtsam.errors import ScenarioError
from lcgp_gtsam.estimation.lc import LocalizabilityConstraint
from lcgp_gtsam.model.noise import NOISE_MODELS, RangeNoise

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
    """Halton roadmap parameters (paper section V: 850 samples, edges under 2 m, 9 neighbours).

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
    constraints: LocalizabilityConstraint = field(
        default_factory=lambda: LocalizabilityConstraint(e_optimality=0.25)
    )
    robot_radius: float = 0.2
    roadmap: RoadmapSettings = field(default_factory=RoadmapSettings)
    seed: int = 0
    order: tuple[str, ...] | None = None
    description: str = ""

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

    def circle_obstacles(self) -> np.ndarray:
        """All disc obstacles as an (m, 3) array of (cx, cy, r)."""
        rows = [c for ob in self.obstacles for c in ob.circles()]
        return np.array(rows, dtype=float).reshape(-1, 3)

    def obstacle_geometries(self) -> list[shapely.Geometry]:
        """Exact obstacle footprints as shapely geometry (discs as buffered points)."""
        geoms: list[shapely.Geometry] = []
        for cx, cy, r in self.circle_obstacles():
            geoms.append(shapely.Point(cx, cy).buffer(r, quad_segs=32))
        for ob in self.obstacles:
            geoms.extend(shapely.Polygon(p) for p in ob.polygons())
        return geoms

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
            "noise": {"model": self.noise.model, "sigma": self.noise.sigma},
            "constraints": {
                "e_optimality": self.constraints.e_optimality,
                "a_optimality": self.constraints.a_optimality,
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
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "scenario") -> Scenario:
        """Validate plain data and build a scenario; ``ScenarioError`` on the first problem."""
        return _Parser(source).scenario(data)


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario YAML file."""
    path = Path(path)
    src = str(path)
    if not path.exists():
        raise ScenarioError(src, "no such file")
    if path.is_dir():
        raise ScenarioError(src, "is a directory, expected a scenario YAML file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(src, f"cannot be read ({exc.__class__.__name__})") from None
    return parse_scenario(text, source=src)


def parse_scenario(text: str, *, source: str = "scenario") -> Scenario:
    """Parse YAML text into a validated scenario."""
    if not text.strip():
        raise ScenarioError(source, "file is empty")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ScenarioError(source, f"not valid YAML{where}: {problem}") from None
    if data is None:
        raise ScenarioError(source, "file is empty")
    return Scenario.from_dict(data, source=source)


# ---------------------------------------------------------------------------------------------
# Validation: one small method per field, each raising with the field's dotted path.

_TOP_KEYS = {
    "name": True,
    "dimension": False,
    "bounds": True,
    "obstacles": False,
    "robots": True,
    "sensing_radius": False,
    "noise": False,
    "constraints": False,
    "robot_radius": False,
    "roadmap": False,
    "seed": False,
    "order": False,
    "description": False,
}


def _fmt(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:g}" for v in p) + ")"


class _Parser:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, fld: str, problem: str) -> ScenarioError:
        return ScenarioError(fld, problem)

    # -- primitive readers --------------------------------------------------------------------

    def mapping(self, value: Any, fld: str, allowed: Mapping[str, bool]) -> dict[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(fld, f"expected a mapping, got {type(value).__name__}")
        unknown = [k for k in value if k not in allowed]
        if unknown:
            raise self.fail(
                f"{fld}.{unknown[0]}" if fld else str(unknown[0]),
                f"unknown key (allowed: {', '.join(allowed)})",
            )
        missing = [k for k, req in allowed.items() if req and k not in value]
        if missing:
            raise self.fail(f"{fld}.{missing[0]}" if fld else missing[0], "missing required key")
        return dict(value)

    def number(self, value: Any, fld: str, *, positive: bool = False, min_: float | None = None):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(fld, f"expected a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(fld, f"must be finite, got {value!r}")
        if positive and v <= 0:
            raise self.fail(fld, f"must be positive, got {value!r}")
        if min_ is not None and v < min_:
            raise self.fail(fld, f"must be at least {min_:g}, got {value!r}")
        return v

    def integer(self, value: Any, fld: str, *, min_: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(fld, f"expected an integer, got {value!r}")
        if min_ is not None and value < min_:
            raise self.fail(fld, f"must be at least {min_}, got {value}")
        return int(value)

    def boolean(self, value: Any, fld: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(fld, f"expected true or false, got {value!r}")
        return value

    def string(self, value: Any, fld: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(fld, f"expected a non-empty string, got {value!r}")
        return value

    def point(self, value: Any, fld: str, dim: int) -> tuple[float, ...]:
        if not isinstance(value, Sequence) or isinstance(value, str):
            raise self.fail(fld, f"expected a point [{', '.join(AXES[:dim])}], got {value!r}")
        if len(value) != dim:
            raise self.fail(fld, f"expected {dim} coordinates, got {len(value)}")
        return tuple(self.number(v, f"{fld}[{k}]") for k, v in enumerate(value))

    def sequence(self, value: Any, fld: str) -> list[Any]:
        if not isinstance(value, Sequence) or isinstance(value, str):
            raise self.fail(fld, f"expected a list, got {type(value).__name__}")
        return list(value)

    # -- fields -------------------------------------------------------------------------------

    def scenario(self, data: Any) -> Scenario:
        if not isinstance(data, Mapping):
            raise self.fail(self.source, "expected a YAML mapping of scenario fields at top level")
        top = self.mapping(data, "", _TOP_KEYS)
        name = self.string(top["name"], "name")
        dim = self.integer(top.get("dimension", 2), "dimension")
        if dim not in (2, 3):
            raise self.fail("dimension", f"must be 2 or 3, got {dim}")
        bounds = self.bounds(top["bounds"], dim)
        obstacles = tuple(
            self.obstacle(o, f"obstacles[{k}]")
            for k, o in enumerate(self.sequence(top.get("obstacles", []) or [], "obstacles"))
        )
        robots = self.robots(top["robots"], dim)
        sensing = self.number(top.get("sensing_radius", 8.0), "sensing_radius", positive=True)
        noise = self.noise(top.get("noise", {}))
        constraints = self.constraints(top.get("constraints", {}))
        radius = self.number(top.get("robot_radius", 0.2), "robot_radius", positive=True)
        roadmap = self.roadmap(top.get("roadmap", {}))
        seed = self.integer(top.get("seed", 0), "seed", min_=0)
        order = self.order(top.get("order"), robots)
        description = top.get("description", "") or ""
        if not isinstance(description, str):
            raise self.fail("description", "expected a string")
        scn = Scenario(
            name=name,
            dimension=dim,
            bounds=bounds,
            obstacles=obstacles,
            robots=robots,
            sensing_radius=sensing,
            noise=noise,
            constraints=constraints,
            robot_radius=radius,
            roadmap=roadmap,
            seed=seed,
            order=order,
            description=description,
        )
        self.geometry(scn)
        return scn

    def bounds(self, value: Any, dim: int) -> tuple[tuple[float, float], ...]:
        allowed = {a: True for a in AXES[:dim]}
        if isinstance(value, Mapping) and dim == 2 and "z" in value:
            raise self.fail("bounds.z", "given for a 2-D scenario (set dimension: 3)")
        b = self.mapping(value, "bounds", allowed)
        out = []
        for a in AXES[:dim]:
            lo, hi = self.point(b[a], f"bounds.{a}", 2)
            if not lo < hi:
                raise self.fail(f"bounds.{a}", f"lower bound {lo:g} must be below upper {hi:g}")
            out.append((lo, hi))
        return tuple(out)

    def obstacle(self, value: Any, fld: str) -> Obstacle:
        kinds = {"circle": False, "circle_row": False, "polygon": False}
        ob = self.mapping(value, fld, kinds)
        if len(ob) != 1:
            raise self.fail(fld, "expected exactly one of circle, circle_row, polygon")
        kind, spec = next(iter(ob.items()))
        f = f"{fld}.{kind}"
        if kind == "circle":
            s = self.mapping(spec, f, {"center": True, "radius": True})
            return Circle(
                center=self.point(s["center"], f"{f}.center", 2),  # type: ignore[arg-type]
                radius=self.number(s["radius"], f"{f}.radius", positive=True),
            )
        if kind == "circle_row":
            s = self.mapping(spec, f, {"from": True, "to": True, "count": True, "radius": True})
            return CircleRow(
                start=self.point(s["from"], f"{f}.from", 2),  # type: ignore[arg-type]
                stop=self.point(s["to"], f"{f}.to", 2),  # type: ignore[arg-type]
                count=self.integer(s["count"], f"{f}.count", min_=1),
                radius=self.number(s["radius"], f"{f}.radius", positive=True),
            )
        s = self.mapping(spec, f, {"points": True})
        pts = self.sequence(s["points"], f"{f}.points")
        if len(pts) < 3:
            raise self.fail(f"{f}.points", f"a polygon needs at least 3 points, got {len(pts)}")
        points = tuple(self.point(p, f"{f}.points[{k}]", 2) for k, p in enumerate(pts))
        poly = shapely.Polygon(points)
        if not poly.is_valid or poly.area <= 0:
            raise self.fail(f"{f}.points", "not a simple polygon with positive area")
        return Polygon(points=points)  # type: ignore[arg-type]

    def robots(self, value: Any, dim: int) -> tuple[Robot, ...]:
        items = self.sequence(value, "robots")
        if not items:
            raise self.fail("robots", "at least one robot is needed")
        robots: list[Robot] = []
        for k, item in enumerate(items):
            fld = f"robots[{k}]"
            keys = {"name": False, "start": True, "goal": True, "anchor": False}
            r = self.mapping(item, fld, keys)
            name = self.string(r["name"], f"{fld}.name") if "name" in r else f"r{k}"
            robots.append(
                Robot(
                    name=name,
                    start=self.point(r["start"], f"{fld}.start", dim),
                    goal=self.point(r["goal"], f"{fld}.goal", dim),
                    anchor=self.boolean(r.get("anchor", False), f"{fld}.anchor"),
                )
            )
        seen: dict[str, int] = {}
        for k, r in enumerate(robots):
            if r.name in seen:
                raise self.fail(
                    f"robots[{k}].name", f"{r.name!r} is already robots[{seen[r.name]}]"
                )
            seen[r.name] = k
        n_anchor = sum(r.anchor for r in robots)
        if n_anchor == 0:
            raise self.fail("robots", "no anchor robot (set anchor: true on at least one)")
        if n_anchor < dim + 1:
            warnings.warn(
                f"robots: only {n_anchor} anchor(s); the paper's theory assumes at least {dim + 1}",
                ScenarioWarning,
                stacklevel=2,
            )
        return tuple(robots)

    def noise(self, value: Any) -> RangeNoise:
        n = self.mapping(value or {}, "noise", {"model": False, "sigma": False})
        model = n.get("model", "gaussian")
        if model not in NOISE_MODELS:
            choices = " or ".join(NOISE_MODELS)
            raise self.fail("noise.model", f"unknown model {model!r} (use {choices})")
        sigma = self.number(n.get("sigma", 0.25), "noise.sigma", positive=True)
        return RangeNoise(model=model, sigma=sigma)

    def constraints(self, value: Any) -> LocalizabilityConstraint:
        c = self.mapping(value or {}, "constraints", {"e_optimality": False, "a_optimality": False})
        e = c.get("e_optimality", 0.25)
        a = c.get("a_optimality")
        e_val = None if e is None else self.number(e, "constraints.e_optimality", min_=0.0)
        a_val = None if a is None else self.number(a, "constraints.a_optimality")
        if a_val is not None and a_val > 0:
            raise self.fail(
                "constraints.a_optimality", f"-trace(F^-1) is never positive, got {a_val:g}"
            )
        return LocalizabilityConstraint(e_optimality=e_val, a_optimality=a_val)

    def roadmap(self, value: Any) -> RoadmapSettings:
        allowed = {
            "samples": False,
            "max_edge": False,
            "neighbors": False,
            "margin": False,
            "scramble": False,
        }
        r = self.mapping(value or {}, "roadmap", allowed)
        d = RoadmapSettings()
        return RoadmapSettings(
            samples=self.integer(r.get("samples", d.samples), "roadmap.samples", min_=1),
            max_edge=self.number(r.get("max_edge", d.max_edge), "roadmap.max_edge", positive=True),
            neighbors=self.integer(r.get("neighbors", d.neighbors), "roadmap.neighbors", min_=1),
            margin=self.number(r.get("margin", d.margin), "roadmap.margin", min_=0.0),
            scramble=self.boolean(r.get("scramble", d.scramble), "roadmap.scramble"),
        )

    def order(self, value: Any, robots: tuple[Robot, ...]) -> tuple[str, ...] | None:
        if value is None:
            return None
        names = [self.string(v, f"order[{k}]") for k, v in enumerate(self.sequence(value, "order"))]
        known = {r.name for r in robots}
        for k, n in enumerate(names):
            if n not in known:
                raise self.fail(f"order[{k}]", f"unknown robot {n!r}")
        if len(set(names)) != len(names) or set(names) != known:
            missing = sorted(known - set(names))
            problem = f"missing {', '.join(missing)}" if missing else "a robot is listed twice"
            raise self.fail("order", f"must list every robot exactly once ({problem})")
        return tuple(names)

    def geometry(self, scn: Scenario) -> None:
        """Starts and goals inside the bounds, in free space, and apart from each other."""
        from lcgp_gtsam.model.world import World  # late import: world depends on this module

        world = World.from_scenario(scn)
        for which in ("start", "goal"):
            pts = np.array([getattr(r, which) for r in scn.robots], dtype=float)
            inside = world.in_bounds(pts)
            free = world.points_free(pts)
            for k, r in enumerate(scn.robots):
                p = getattr(r, which)
                fld = f"robots[{k}].{which}"
                if not inside[k]:
                    raise self.fail(fld, f"{_fmt(p)} of {r.name} is outside the bounds")
                if not free[k]:
                    raise self.fail(
                        fld,
                        f"{_fmt(p)} of {r.name} is inside an obstacle "
                        f"(or closer than robot_radius {scn.robot_radius:g} to one)",
                    )
            min_sep = 2 * scn.robot_radius
            diff = pts[:, None, :] - pts[None, :, :]
            dist = np.sqrt((diff**2).sum(-1))
            for i in range(len(pts)):
                for j in range(i):
                    if dist[i, j] < 1e-9:
                        raise self.fail(
                            f"robots[{i}].{which}",
                            f"{scn.robots[i].name} shares its {which} {_fmt(pts[i])} "
                            f"with {scn.robots[j].name}",
                        )
                    if dist[i, j] < min_sep:
                        raise self.fail(
                            f"robots[{i}].{which}",
                            f"{scn.robots[i].name} is {dist[i, j]:.3g} m from "
                            f"{scn.robots[j].name}, closer than 2 * robot_radius = {min_sep:g}",
                        )
