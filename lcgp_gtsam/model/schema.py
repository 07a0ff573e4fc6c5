"""The scenario schema: YAML text or plain data -> a validated :class:`Scenario`.

Every mistake a user can make is reported as a ``ScenarioError`` that names the field and the
problem in one line, so the command line can print it and exit 2 instead of a traceback.
Geometric checks (starts inside obstacles, ...) live here too because they are part of "is this
a usable scenario", and they use the same ``World`` the planners use.
"""

from __future__ import annotations

import difflib
import math
import reprlib
import unicodedata
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np
import shapely
import yaml
from scipy.spatial import cKDTree

from lcgp_gtsam.errors import InputError, ScenarioError
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.motion_limits import MAX_SUBDIVISION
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
from lcgp_gtsam.model.world import World

#: Old names of the constraint keys, still read: e_optimality is e_bound, a_optimality a_bound.
LEGACY_CONSTRAINT_KEYS = ("e_optimality", "a_optimality")

# Limits (documented in the README): past them a scenario is an InputError naming the field,
# instead of an allocation that exhausts memory or a computation that never ends.
#: YAML nesting depth (a scenario needs about 6: obstacles / polygon / points / point).
MAX_YAML_DEPTH = 32
#: YAML nodes after expanding every alias (10,000 robots take about 150,000).
MAX_YAML_NODES = 1_000_000
#: Largest integer (in size) a YAML file may hold: every integer field (a seed included) fits
#: in 64 bits, and a longer one would overflow a float or a NumPy integer later.
MAX_YAML_INT = 2**64 - 1
#: Robots of one scenario (the planners and the checker hold every pair of some of them).
MAX_ROBOTS = 10_000
#: Unicode categories a robot name may not contain: control characters (a carriage return,
#: a tab, a NUL) and line or paragraph separators.
_NAME_FORBIDDEN = frozenset({"Cc", "Zl", "Zp"})
#: Roadmap samples (the roadmap, its edges and the time sweep grow with them).
MAX_SAMPLES = 200_000
#: Roadmap neighbors per node.
MAX_NEIGHBORS = 100
#: Obstacle discs in total, circle_row discs included (each becomes a 64-gon in the world).
MAX_DISCS = 100_000
#: Polygon vertices in total.
MAX_POLYGON_POINTS = 1_000_000
#: Largest absolute coordinate of the bounds and the obstacles, in metres.
MAX_COORDINATE = 1.0e6
#: Noise sigma: at least this fraction of the world's largest side (Gaussian) or this value
#: (log-normal, where sigma is relative), so the Fisher weights stay finite and meaningful.
MIN_SIGMA_RELATIVE = 1.0e-9
#: Largest sigma: Gaussian, this many times the world's largest side; log-normal, this value.
MAX_SIGMA_RELATIVE = 1.0e3
MAX_LOGNORMAL_SIGMA = 10.0

T = TypeVar("T")

_SHOW = reprlib.Repr()
_SHOW.maxstring = 40
_SHOW.maxother = 40
_SHOW.maxlist = _SHOW.maxtuple = _SHOW.maxdict = _SHOW.maxset = 4
_SHOW.maxlevel = 2


def show(value: Any, limit: int = 60) -> str:
    """A short repr of a user's value for an error message (never longer than ``limit``)."""
    text = _SHOW.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _YAMLLimit(yaml.YAMLError):
    """A YAML document beyond a limit, or with a duplicate key: ``field`` and ``problem``."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(problem)
        self.field = field
        self.problem = problem


class _SafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that bounds nesting and alias expansion and rejects duplicate keys.

    Every composed node records its size and depth with every alias expanded, computed from its
    children's (an alias reuses its anchor's numbers), so an "alias bomb" that would expand to
    billions of nodes is rejected while it is composed, in time proportional to the text.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._level = 0
        self._size: dict[int, tuple[int, int]] = {}

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._level += 1
        if self._level > MAX_YAML_DEPTH:
            mark = self.peek_event().start_mark
            raise _YAMLLimit(
                "", f"nested deeper than {MAX_YAML_DEPTH} levels at line {mark.line + 1}"
            )
        is_alias = self.check_event(yaml.AliasEvent)
        mark = self.peek_event().start_mark
        node = super().compose_node(parent, index)
        self._level -= 1
        if is_alias:
            if id(node) not in self._size:
                raise _YAMLLimit("", f"recursive alias at line {mark.line + 1}")
            size, depth = self._size[id(node)]
        else:
            children: list[Any] = []
            if isinstance(node, yaml.SequenceNode):
                children = list(node.value)
            elif isinstance(node, yaml.MappingNode):
                children = [c for pair in node.value for c in pair]
            sizes = [self._size.get(id(c), (1, 1)) for c in children]
            size = 1 + sum(s for s, _ in sizes)
            depth = 1 + max((d for _, d in sizes), default=0)
            self._size[id(node)] = (size, depth)
        if size > MAX_YAML_NODES:
            raise _YAMLLimit(
                "",
                f"expands to more than {MAX_YAML_NODES:,} values (aliases included) "
                f"at line {mark.line + 1}",
            )
        if depth > MAX_YAML_DEPTH:
            raise _YAMLLimit(
                "",
                f"nested deeper than {MAX_YAML_DEPTH} levels (aliases included) "
                f"at line {mark.line + 1}",
            )
        return node

    def construct_yaml_int(self, node: Any) -> int:
        value = int(super().construct_yaml_int(node))
        if abs(value) > MAX_YAML_INT:
            raise _YAMLLimit(
                "",
                f"the integer at line {node.start_mark.line + 1} has "
                f"{len(str(abs(value)))} digits: too large for any field (at most 2**64 - 1)",
            )
        return value

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                    continue
                key = self.construct_object(key_node)
                line = key_node.start_mark.line + 1
                if key in seen:
                    raise _YAMLLimit(
                        str(key)[:40],
                        f"duplicate key at line {line} (first given at line {seen[key]})",
                    )
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


_SafeLoader.add_constructor("tag:yaml.org,2002:int", _SafeLoader.construct_yaml_int)


def scenario_fields(data: Any, *, source: str = "scenario") -> dict[str, Any]:
    """Validate plain data (what a scenario YAML file holds): the scenario's fields, each a
    value type, for ``Scenario(**fields)``; then :func:`check_scenario_geometry`."""
    return _Parser(source).scenario(data)


def check_scenario_geometry(scenario: Any, *, source: str = "scenario") -> None:
    """Starts and goals of a built scenario inside the bounds, in free space and apart."""
    _Parser(source).geometry(scenario)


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
    "estimator": False,
    "dt": False,
    "max_speed": False,
    "max_accel": False,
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
            key = str(unknown[0])[:40]
            shown = [k for k in allowed if k not in LEGACY_CONSTRAINT_KEYS]
            close = difflib.get_close_matches(key, list(allowed), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise self.fail(
                f"{fld}.{key}" if fld else key,
                f"unknown key ({hint}allowed: {', '.join(shown)})",
            )
        missing = [k for k, req in allowed.items() if req and k not in value]
        if missing:
            raise self.fail(f"{fld}.{missing[0]}" if fld else missing[0], "missing required key")
        return dict(value)

    def number(
        self,
        value: Any,
        fld: str,
        *,
        positive: bool = False,
        min_: float | None = None,
        max_: float | None = None,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(fld, f"expected a number, got {show(value)}")
        try:
            v = float(value)
        except OverflowError:
            raise self.fail(fld, f"too large, got {show(value)}") from None
        if not math.isfinite(v):
            raise self.fail(fld, f"must be finite, got {show(value)}")
        if positive and v <= 0:
            raise self.fail(fld, f"must be positive, got {show(value)}")
        if min_ is not None and v < min_:
            raise self.fail(fld, f"must be at least {min_:g}, got {show(value)}")
        if max_ is not None and v > max_:
            raise self.fail(fld, f"must be at most {max_:g}, got {show(value)}")
        return v

    def integer(
        self, value: Any, fld: str, *, min_: int | None = None, max_: int | None = None
    ) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(fld, f"expected an integer, got {show(value)}")
        if min_ is not None and value < min_:
            raise self.fail(fld, f"must be at least {min_}, got {show(value)}")
        if max_ is not None and value > max_:
            raise self.fail(
                fld, f"must be at most {max_:,} (a documented limit), got {show(value)}"
            )
        return int(value)

    def boolean(self, value: Any, fld: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(fld, f"expected true or false, got {show(value)}")
        return value

    def string(self, value: Any, fld: str, *, max_len: int = 200) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(fld, f"expected a non-empty string, got {show(value)}")
        if len(value) > max_len:
            raise self.fail(fld, f"longer than {max_len} characters: {show(value)}")
        return value

    def robot_name(self, value: Any, fld: str) -> str:
        """A robot's name, kept exactly as written; control characters and line breaks are
        refused (every file the tool writes must read back to the same name)."""
        name = self.string(value, fld, max_len=100)
        bad = next((c for c in name if unicodedata.category(c) in _NAME_FORBIDDEN), None)
        if bad is not None:
            raise self.fail(
                fld, f"{show(name)} contains the control character {bad!r} (U+{ord(bad):04X})"
            )
        return name

    def point(self, value: Any, fld: str, dim: int) -> tuple[float, ...]:
        if not isinstance(value, Sequence) or isinstance(value, str):
            raise self.fail(fld, f"expected a point [{', '.join(AXES[:dim])}], got {show(value)}")
        if len(value) != dim:
            raise self.fail(fld, f"expected {dim} coordinates, got {len(value)}")
        lim = MAX_COORDINATE
        return tuple(
            self.number(v, f"{fld}[{k}]", min_=-lim, max_=lim) for k, v in enumerate(value)
        )

    def sequence(self, value: Any, fld: str) -> list[Any]:
        if not isinstance(value, Sequence) or isinstance(value, str):
            raise self.fail(fld, f"expected a list, got {type(value).__name__}")
        return list(value)

    # -- fields -------------------------------------------------------------------------------

    def scenario(self, data: Any) -> dict[str, Any]:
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
        n_discs = sum(ob.count if isinstance(ob, CircleRow) else 1 for ob in obstacles)
        if n_discs > MAX_DISCS:
            raise self.fail("obstacles", f"{n_discs:,} discs, more than the limit {MAX_DISCS:,}")
        n_points = sum(len(ob.points) for ob in obstacles if isinstance(ob, Polygon))
        if n_points > MAX_POLYGON_POINTS:
            raise self.fail(
                "obstacles",
                f"{n_points:,} polygon points, more than the limit {MAX_POLYGON_POINTS:,}",
            )
        robots = self.robots(top["robots"], dim)
        sensing = self.number(top.get("sensing_radius", 8.0), "sensing_radius", positive=True)
        noise = self.noise(top.get("noise", {}), bounds)
        estimator = self.estimator(top.get("estimator"), noise, bounds)
        constraints = self.constraints(top.get("constraints", {}))
        radius = self.number(top.get("robot_radius", 0.2), "robot_radius", positive=True)
        roadmap = self.roadmap(top.get("roadmap", {}), bounds)
        seed = self.integer(top.get("seed", 0), "seed", min_=0)
        order = self.order(top.get("order"), robots)
        description = top.get("description", "") or ""
        if not isinstance(description, str):
            raise self.fail("description", "expected a string")
        dt = self.number(top.get("dt", 1.0), "dt", positive=True)
        max_speed = self.motion_limit(top.get("max_speed"), "max_speed")
        max_accel = self.motion_limit(top.get("max_accel"), "max_accel")
        self.check_subdivision(robots, max_speed, max_accel, dt, roadmap)
        return dict(
            name=name,
            dimension=dim,
            bounds=bounds,
            obstacles=obstacles,
            robots=robots,
            sensing_radius=sensing,
            noise=noise,
            estimator=estimator,
            constraints=constraints,
            robot_radius=radius,
            roadmap=roadmap,
            seed=seed,
            order=order,
            description=description,
            dt=dt,
            max_speed=max_speed,
            max_accel=max_accel,
        )

    def motion_limit(self, value: Any, fld: str) -> float | None:
        """A speed (m/s) or acceleration (m/s^2) limit (None: not given)."""
        if value is None:
            return None
        return self.number(value, fld, positive=True, max_=MAX_COORDINATE)

    def check_subdivision(
        self,
        robots: tuple[Robot, ...],
        max_speed: float | None,
        max_accel: float | None,
        dt: float,
        roadmap: RoadmapSettings,
    ) -> None:
        """The shortest step a robot's limits allow in one timestep (``max_speed * dt`` and
        ``max_accel * dt**2 / 2``, see :mod:`lcgp_gtsam.model.motion_limits`) splits a roadmap
        edge into at most ``MAX_SUBDIVISION`` sub-edges."""
        steps: list[tuple[float, str, str]] = []  # step (m), field, how it follows
        for k, r in enumerate(robots):
            for key, own, shared in (
                ("max_speed", r.max_speed, max_speed),
                ("max_accel", r.max_accel, max_accel),
            ):
                value = own if own is not None else shared
                if value is None:
                    continue
                fld = f"robots[{k}].{key}" if own is not None else key
                if key == "max_speed":
                    steps.append((value * dt, fld, f"{value:g} m/s x dt {dt:g} s"))
                else:
                    how = f"{value:g} m/s^2 x (dt {dt:g} s)^2 / 2"
                    steps.append((value * dt * dt / 2, fld, how))
        if not steps:
            return
        step, fld, how = min(steps, key=lambda s: s[0])
        if roadmap.max_edge / step > MAX_SUBDIVISION:
            raise self.fail(
                fld,
                f"{how} = {step:.3g} m per timestep would split a roadmap edge (up to max_edge "
                f"{roadmap.max_edge:g} m) into more than {MAX_SUBDIVISION} steps",
            )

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
                radius=self.number(s["radius"], f"{f}.radius", positive=True, max_=MAX_COORDINATE),
            )
        if kind == "circle_row":
            s = self.mapping(spec, f, {"from": True, "to": True, "count": True, "radius": True})
            return CircleRow(
                start=self.point(s["from"], f"{f}.from", 2),  # type: ignore[arg-type]
                stop=self.point(s["to"], f"{f}.to", 2),  # type: ignore[arg-type]
                count=self.integer(s["count"], f"{f}.count", min_=1, max_=MAX_DISCS),
                radius=self.number(s["radius"], f"{f}.radius", positive=True, max_=MAX_COORDINATE),
            )
        s = self.mapping(spec, f, {"points": True})
        pts = self.sequence(s["points"], f"{f}.points")
        if len(pts) > MAX_POLYGON_POINTS:
            raise self.fail(f"{f}.points", f"more than the limit of {MAX_POLYGON_POINTS:,} points")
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
        if len(items) > MAX_ROBOTS:
            raise self.fail("robots", f"{len(items):,} robots, more than the limit {MAX_ROBOTS:,}")
        robots: list[Robot] = []
        for k, item in enumerate(items):
            fld = f"robots[{k}]"
            keys = {
                "name": False,
                "start": True,
                "goal": True,
                "anchor": False,
                "max_speed": False,
                "max_accel": False,
            }
            spec = self.mapping(item, fld, keys)
            name = self.robot_name(spec["name"], f"{fld}.name") if "name" in spec else f"r{k}"
            robots.append(
                Robot(
                    name=name,
                    start=self.point(spec["start"], f"{fld}.start", dim),
                    goal=self.point(spec["goal"], f"{fld}.goal", dim),
                    anchor=self.boolean(spec.get("anchor", False), f"{fld}.anchor"),
                    max_speed=self.motion_limit(spec.get("max_speed"), f"{fld}.max_speed"),
                    max_accel=self.motion_limit(spec.get("max_accel"), f"{fld}.max_accel"),
                )
            )
        seen: dict[str, int] = {}
        for k, r in enumerate(robots):
            if r.name in seen:
                raise self.fail(
                    f"robots[{k}].name", f"{show(r.name)} is already robots[{seen[r.name]}]"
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

    def built(self, make: Callable[[], T]) -> T:
        """``make()``, its ``InputError`` (the constructor's own validation) as a
        ``ScenarioError`` of the same field."""
        try:
            return make()
        except ScenarioError:
            raise
        except InputError as exc:
            raise self.fail(exc.field, exc.problem) from None

    def world_sigma(self, law: RangeNoise | RangeModel, fld: str, bounds: Any) -> None:
        """The sigma bounds that depend on the world: a sigma in metres relative to the size of
        the world, a length-scaled law's (relative) sigma at most ``MAX_LOGNORMAL_SIGMA``."""
        if law.length_scaled:
            low, high = MIN_SIGMA_RELATIVE, MAX_LOGNORMAL_SIGMA
        else:
            side = max(hi - lo for lo, hi in bounds)
            low, high = MIN_SIGMA_RELATIVE * side, MAX_SIGMA_RELATIVE * side
        if not low <= law.sigma <= high:
            raise self.fail(
                f"{fld}.sigma",
                f"must be in [{low:.3g}, {high:.3g}] for this world, got {law.sigma:g}",
            )

    def noise(self, value: Any, bounds: tuple[tuple[float, float], ...]) -> RangeNoise:
        """The ``noise:`` block: its keys here, its values checked by ``RangeNoise``."""
        keys = ("model", "sigma", "nu", "bias", "outliers", "nlos")
        n = self.mapping(value or {}, "noise", dict.fromkeys(keys, False))
        fo, fn = "noise.outliers", "noise.nlos"
        self.mapping(n.get("outliers") or {}, fo, {"rate": False, "low": False, "high": False})
        self.mapping(n.get("nlos") or {}, fn, {"bias": False, "sigma_scale": False})
        noise = self.built(lambda: RangeNoise.from_dict(n))
        self.world_sigma(noise, "noise", bounds)
        return noise

    def estimator(
        self, value: Any, noise: RangeNoise, bounds: tuple[tuple[float, float], ...]
    ) -> RangeModel | None:
        """The ``estimator:`` block; missing keys are matched to the ``noise:`` block."""
        if value is None:
            return None
        keys = ("model", "sigma", "nu", "bias", "robust", "robust_k", "estimate_bias")
        allowed = dict.fromkeys((*keys, "bias_prior_sigma"), False)
        e = self.mapping(value, "estimator", allowed)
        model = self.built(lambda: RangeModel.from_dict(e, matched=noise))
        self.world_sigma(model, "estimator", bounds)
        return model

    def constraints(self, value: Any) -> LocalizabilityConstraint:
        allowed = {
            "e_bound": False,
            "a_bound": False,
            **dict.fromkeys(LEGACY_CONSTRAINT_KEYS, False),
        }
        c = self.mapping(value or {}, "constraints", allowed)
        keys = {}
        for new, old in (("e_bound", "e_optimality"), ("a_bound", "a_optimality")):
            if new in c and old in c:
                raise self.fail(f"constraints.{old}", f"give {new} or its old name {old}, not both")
            keys[new] = old if old in c else new
        e = c.get(keys["e_bound"], 0.25)
        a = c.get(keys["a_bound"])
        e_fld, a_fld = (f"constraints.{keys[k]}" for k in ("e_bound", "a_bound"))
        e_val = None if e is None else self.number(e, e_fld, min_=0.0)
        a_val = None if a is None else self.number(a, a_fld)
        if a_val is not None and a_val > 0:
            raise self.fail(a_fld, f"-trace(F^-1) is never positive, got {a_val:g}")
        return LocalizabilityConstraint(e_bound=e_val, a_bound=a_val)

    def roadmap(self, value: Any, bounds: tuple[tuple[float, float], ...]) -> RoadmapSettings:
        allowed = {
            "samples": False,
            "max_edge": False,
            "neighbors": False,
            "margin": False,
            "scramble": False,
        }
        r = self.mapping(value or {}, "roadmap", allowed)
        d = RoadmapSettings()
        settings = RoadmapSettings(
            samples=self.integer(
                r.get("samples", d.samples), "roadmap.samples", min_=1, max_=MAX_SAMPLES
            ),
            max_edge=self.number(r.get("max_edge", d.max_edge), "roadmap.max_edge", positive=True),
            neighbors=self.integer(
                r.get("neighbors", d.neighbors), "roadmap.neighbors", min_=1, max_=MAX_NEIGHBORS
            ),
            margin=self.number(r.get("margin", d.margin), "roadmap.margin", min_=0.0),
            scramble=self.boolean(r.get("scramble", d.scramble), "roadmap.scramble"),
        )
        for a, (lo, hi) in zip(AXES, bounds, strict=False):
            if 2 * settings.margin >= hi - lo:
                raise self.fail(
                    "roadmap.margin",
                    f"{settings.margin:g} leaves no sampling box (bounds.{a} is {hi - lo:g} wide)",
                )
        return settings

    def order(self, value: Any, robots: tuple[Robot, ...]) -> tuple[str, ...] | None:
        if value is None:
            return None
        names = [self.string(v, f"order[{k}]") for k, v in enumerate(self.sequence(value, "order"))]
        known = {r.name for r in robots}
        for k, n in enumerate(names):
            if n not in known:
                raise self.fail(f"order[{k}]", f"unknown robot {show(n)}")
        if len(set(names)) != len(names) or set(names) != known:
            missing = sorted(known - set(names))
            problem = f"missing {', '.join(missing)}" if missing else "a robot is listed twice"
            raise self.fail("order", f"must list every robot exactly once ({problem})")
        return tuple(names)

    def geometry(self, scn: Any) -> None:
        """Starts and goals inside the bounds, in free space, and apart from each other."""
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
            close = cKDTree(pts).query_pairs(max(min_sep, 1e-9), output_type="ndarray")
            if len(close):
                gap = np.linalg.norm(pts[close[:, 0]] - pts[close[:, 1]], axis=1)
                keep = (gap < min_sep) | (gap < 1e-9)
                close, gap = close[keep], gap[keep]
            if len(close):
                # the pair a scan over i, then j < i, meets first
                first = int(np.lexsort((close[:, 0], close[:, 1]))[0])
                j, i = (int(v) for v in close[first])
                if gap[first] < 1e-9:
                    raise self.fail(
                        f"robots[{i}].{which}",
                        f"{scn.robots[i].name} shares its {which} {_fmt(pts[i])} "
                        f"with {scn.robots[j].name}",
                    )
                raise self.fail(
                    f"robots[{i}].{which}",
                    f"{scn.robots[i].name} is {gap[first]:.3g} m from "
                    f"{scn.robots[j].name}, closer than 2 * robot_radius = {min_sep:g}",
                )
