"""Risk-bounded planning: chance constraints on collisions and intrusions as deterministic margins.

``plan(scenario, "lcgp", risk=delta)`` (and ``"astar"``) plans so that, under the model of
docs/risk.md, the executed run has a collision or an obstacle intrusion with probability at
most delta. Each robot's predicted estimation error at each timestep is its block of the
snapshot CRLB (:mod:`lcgp_gtsam.estimation.predicted_covariance`), predicted from the network
planned so far when the robot is planned (an upper bound on its block in the final network).
With sigma its worst-axis standard deviation and k_t from delta (``k_at``), the robot is
within rho = k_t sigma of its plan at timestep t except with the probability the union bound
allows, and the plan keeps, inside the valid sets:

* obstacle clearance >= r + rho at every state, and along every motion with the larger rho
  of the step's two ends;
* separation >= 2 r + k_t sqrt(sigma_i^2 + sigma_j^2) (``pair_margin="rss"``, the default)
  or 2 r + k_t (sigma_i + sigma_j) (``"sum"``) from every planned robot, at the timesteps and
  along the motion of each step (closest approach of the two segments, with the larger sigma
  of each robot's two ends and k_(t+1));
* with the LC's E bound (LCGP): lambda_min(F_plan) >= beta + D, D the certified drop of
  lambda_min when every robot moves within its rho (``estimation.fim_perturbation``), so that
  lambda_min >= beta holds at the true positions too (``lc_margin``);
* ``crlb_max``: every non-anchor's predicted RMS error sqrt(trace(block)) <= crlb_max.

Anchors know their positions and follow their plans (rho = 0). ``RobotRisk`` is the part a
robot's ``ValidSets`` asks (per state and per motion); ``RiskPlanning`` keeps, per planning
order prefix, the rho of every robot planned so far.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import shapely
from scipy.stats import chi2

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim_perturbation import pair_bounds, row_sums
from lcgp_gtsam.estimation.predicted_covariance import (
    CandidateCovariance,
    block_rms,
    block_sigma,
    crlb_blocks,
)
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.segment_clearance import circle_clearance
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.motion import closest_approach
from lcgp_gtsam.planning.registry import OptionSpec
from lcgp_gtsam.planning.risk_deviation import DeviationModel, resolve_gain

#: The risk options of the roadmap planners (``plan(..., risk=..., crlb_max=...)``).
RISK_OPTIONS: tuple[OptionSpec, ...] = (
    OptionSpec(
        "risk",
        float,
        None,
        help="allowed probability delta in (0, 1) that the executed run has any collision or "
        "obstacle intrusion: plans with k-sigma margins from the predicted CRLB "
        "(docs/risk.md); 'min': the smallest delta planned within distance_budget; None: no "
        "margins",
        keywords=("min",),
        nullable=True,
        above=0.0,
        maximum=1.0,
    ),
    OptionSpec(
        "crlb_max",
        float,
        None,
        help="accuracy target in metres: every non-anchor's predicted RMS error (sqrt of the "
        "trace of its CRLB block) <= this at every timestep; None: none",
        nullable=True,
        above=0.0,
    ),
    OptionSpec(
        "pair_margin",
        str,
        "rss",
        ("rss", "sum"),
        help="with risk: robot-robot separation 2r + k sqrt(sigma_i^2 + sigma_j^2) ('rss': "
        "assumes the two errors are not negatively correlated; a union over every pair too) "
        "or 2r + k (sigma_i + sigma_j) ('sum': for any correlation)",
    ),
    OptionSpec(
        "risk_estimator",
        str,
        "snapshot",
        ("snapshot", "isam2"),
        help="with risk: the estimator the executing team uses: 'snapshot' (each timestep's "
        "ranges alone, the CRLB) or 'isam2' (ranges fused with odometry, the predicted filter "
        "covariance)",
    ),
    OptionSpec(
        "odometry_sigma",
        float,
        0.1,
        help="with risk_estimator 'isam2': the odometry's sigma per axis per step (m)",
        above=0.0,
    ),
    OptionSpec(
        "controller",
        str,
        "waypoint",
        ("waypoint", "tracking"),
        help="with risk: how the executing robots follow the plan: 'waypoint' (the step from "
        "the estimate to the next waypoint) or 'tracking' (the planned step plus gain times "
        "the estimated deviation)",
    ),
    OptionSpec(
        "gain",
        float,
        None,
        help="with controller 'tracking': its gain in (0, 1]; None: the gain of least "
        "steady deviation at the team's typical predicted sigma (recorded in the plan)",
        nullable=True,
        above=0.0,
        maximum=1.0,
    ),
    OptionSpec(
        "motion_noise",
        float,
        0.05,
        help="with risk: the executing robots' motion noise per axis per step (m)",
        minimum=0.0,
    ),
    OptionSpec(
        "start_sigma",
        float,
        0.0,
        help="with risk: the worst-axis sigma (m) of every non-anchor's deviation at t = 0: 0 "
        "when the team stands at its starts; when the starts are the team's estimates (a "
        "replan during execution), the largest worst-axis sigma of those estimates",
        minimum=0.0,
    ),
    OptionSpec(
        "risk_unplanned",
        str,
        "line",
        ("line", "ignore"),
        help="with risk: where the search assumes the robots not yet planned when it "
        "predicts a robot's sigma: 'line' (from start to goal on the straight line at the "
        "roadmap's max_edge per timestep) or 'ignore' (absent)",
    ),
    OptionSpec(
        "lc_margin",
        bool,
        False,
        help="with risk and an E bound: also plan with the certified (Weyl) margin that "
        "keeps lambda_min >= beta at the true positions with the same probability; far more "
        "conservative than the collision margins (docs/risk.md)",
    ),
)

#: The risk options that describe the executing team (``RiskSettings`` fields).
EXECUTION_OPTION_NAMES = (
    "risk_estimator",
    "odometry_sigma",
    "controller",
    "gain",
    "motion_noise",
    "start_sigma",
    "risk_unplanned",
)


def recorded_options(values: dict[str, Any]) -> dict[str, Any]:
    """The resolved options a plan records: without the executing team's options
    (``EXECUTION_OPTION_NAMES``) at their defaults when neither ``risk`` nor ``crlb_max`` is
    set, since they then change nothing (so such a plan records what it did before they
    existed)."""
    if values.get("risk") is not None or values.get("crlb_max") is not None:
        return values
    defaults = {o.name: o.default for o in RISK_OPTIONS}
    return {
        k: v
        for k, v in values.items()
        if not (k in EXECUTION_OPTION_NAMES and k in defaults and v == defaults[k])
    }


def replan_options(
    options: dict[str, Any],
    scenario: Scenario,
    belief: np.ndarray,
    sigma: np.ndarray | float | None = None,
) -> dict[str, Any]:
    """The options to replan with from the team's estimates ``belief`` (n, d): the plan's own
    ``options`` (its risk options too), with ``start_sigma`` the largest worst-axis standard
    deviation of the non-anchors' estimates (docs/risk.md, section 8). ``sigma``: the
    estimates' worst-axis sigmas, one per robot (n,) or one number, when the executing team
    knows them (e.g. from iSAM2's marginals); None: the snapshot CRLB of the team at its
    estimates. Options without ``risk`` are returned unchanged (a copy)."""
    out = dict(options)
    if out.get("risk") is None:
        return out
    anchors = scenario.anchors
    pos = np.asarray(belief, dtype=float)
    if pos.shape != scenario.starts.shape:
        raise InputError("belief", f"expected shape {scenario.starts.shape}, got {pos.shape}")
    if sigma is None:
        values = block_sigma(crlb_blocks(pos, anchors, scenario.sensing_radius, scenario.noise))
    else:
        values = np.broadcast_to(np.asarray(sigma, dtype=float), (len(anchors),))
    free = values[~anchors]
    worst = float(free.max()) if free.size else 0.0
    if not (math.isfinite(worst) and worst >= 0.0):
        raise InputError("sigma", f"the estimates' sigma must be finite and >= 0, got {worst}")
    out["start_sigma"] = worst
    return out


#: Information (1/m^2, a 100 m prior) on each robot only assumed by the search, not planned:
#: keeps the network regular where an assumed robot is out of everybody's range.
_ASSUMED_PRIOR = 1e-4

#: Sum over t >= 0 of 6 / (pi^2 (t + 1)^2) is 1: the share of delta of timestep t.
_SERIES = 6.0 / math.pi**2


@dataclass(frozen=True)
class RiskSettings:
    """The risk options of one plan: delta (None: no margins), the accuracy target and
    whether the LC margin applies."""

    delta: float | None = None
    crlb_max: float | None = None
    lc_margin: bool = False
    pair_margin: str = "rss"
    estimator: str = "snapshot"
    odometry_sigma: float = 0.1
    controller: str = "waypoint"
    #: the gain asked (None: the best, resolved by ``resolved``)
    gain: float | None = None
    motion_noise: float = 0.05
    unplanned: str = "line"
    #: the deviation's worst-axis sigma at t = 0 (a plan from estimates)
    start_sigma: float = 0.0
    #: the uniform margin multiplier of the search (set by the certified planning loop)
    k_search: float | None = None
    #: the deviation model, once the gain is resolved (``resolved``)
    deviation: DeviationModel | None = None

    def resolved(self, scenario: Scenario) -> RiskSettings:
        """These settings with the deviation model built (the gain resolved from the
        scenario: the median worst-axis CRLB sigma of the non-anchors of the whole team at
        the starts and the goals)."""
        if self.deviation is not None:
            return self
        ref = reference_sigma(scenario) if self.gain is None else float("nan")
        g = resolve_gain(self.controller, self.gain, self.estimator, ref, self.motion_noise)
        model = DeviationModel(
            self.estimator,
            self.controller,
            g,
            self.motion_noise,
            self.odometry_sigma,
            self.start_sigma,
        )
        return replace(self, deviation=model)

    def events(self, non_anchors: int) -> int:
        """Events per timestep of the union bound: each non-anchor's error outside k sigma,
        and with ``"rss"`` each pair of non-anchors' error difference outside k sqrt(...)."""
        m = max(non_anchors, 1)
        return m if self.pair_margin == "sum" else m * (m + 1) // 2

    def pair_radius(self, k: float, sigma_i: np.ndarray, sigma_j: np.ndarray) -> np.ndarray:
        """The separation margin beyond 2r of two robots with worst-axis sigmas."""
        if self.pair_margin == "sum":
            return k * (sigma_i + sigma_j)
        return k * np.sqrt(sigma_i * sigma_i + sigma_j * sigma_j)

    @property
    def active(self) -> bool:
        return self.delta is not None or self.crlb_max is not None


def risk_settings(values: dict[str, Any]) -> RiskSettings | None:
    """The ``RiskSettings`` of resolved planner options, None when no risk option is set;
    ``InputError`` for a delta of 1 (the option's own check admits it) or ``"min"``, which
    is searched for by ``plan_min_risk``."""
    delta = values.get("risk")
    crlb_max = values.get("crlb_max")
    if delta is None and crlb_max is None:
        return None
    if delta == "min":
        delta = None
    elif delta is not None and not 0.0 < float(delta) < 1.0:
        raise InputError("risk", f"must be a probability in (0, 1) or 'min', got {delta!r}")
    gain = values.get("gain")
    return RiskSettings(
        delta,
        crlb_max,
        bool(values.get("lc_margin", False)),
        str(values.get("pair_margin", "rss")),
        str(values.get("risk_estimator", "snapshot")),
        float(values.get("odometry_sigma", 0.1)),
        str(values.get("controller", "waypoint")),
        None if gain is None else float(gain),
        float(values.get("motion_noise", 0.05)),
        str(values.get("risk_unplanned", "line")),
        float(values.get("start_sigma", 0.0)),
    )


def reference_sigma(scenario: Scenario) -> float:
    """The median worst-axis CRLB sigma of the non-anchors of the whole team at its starts
    and at its goals (finite ones; inf when none is finite): the sigma the best tracking
    gain is chosen for."""
    values = []
    for pts in (scenario.starts, scenario.goals):
        try:
            blocks = crlb_blocks(pts, scenario.anchors, scenario.sensing_radius, scenario.noise)
        except InputError:
            continue
        sig = block_sigma(blocks[~scenario.anchors])
        values.extend(sig[np.isfinite(sig)].tolist())
    return float(np.median(values)) if values else float("inf")


def k_at(delta: float, events: int, t: np.ndarray | int, dimension: int) -> np.ndarray:
    """The margin multiplier k_t at timestep t (docs/risk.md).

    delta is split over the timesteps as delta_t = delta 6 / (pi^2 (t + 1)^2) (a series
    summing to delta for any horizon) and equally over the ``events`` of a timestep
    (``RiskSettings.events``); k_t is the radius with P(chi^2_d > k_t^2) = delta_t / events,
    so a Gaussian error of covariance C lies outside k_t sqrt(lambda_max(C)) with at most that
    probability. In 2-D: k_t = sqrt(2 ln(events / delta_t)).
    """
    share = delta * _SERIES / (np.asarray(t, dtype=float) + 1.0) ** 2 / max(events, 1)
    return np.sqrt(chi2.isf(share, dimension))


# ---------------------------------------------------------------------------- clearances
def _polygon_distance(world: World, geoms: np.ndarray) -> np.ndarray:
    """Distance of each shapely geometry to the nearest polygon footprint (inf: none)."""
    out = np.full(len(geoms), np.inf)
    if not world.polygons or not len(geoms):
        return out
    tree = shapely.STRtree(list(world.polygons))
    (rows, _), dist = tree.query_nearest(geoms, return_distance=True, all_matches=False)
    np.minimum.at(out, rows, dist)
    return out


def _disc_distance(world: World, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each segment a[k] -> b[k] ((x, y) only) to the nearest disc obstacle, in
    closed form (:func:`~lcgp_gtsam.model.segment_clearance.circle_clearance`): the centre's
    distance to the segment minus the radius (0 inside)."""
    discs = world.circles
    if not len(discs) or not len(a):
        return np.full(len(a), np.inf)
    gap = circle_clearance(
        np.ascontiguousarray(a[:, :2], dtype=float),
        np.ascontiguousarray(b[:, :2], dtype=float),
        np.ascontiguousarray(discs[:, :3], dtype=float),
    )
    return np.maximum(gap, 0.0)


def point_clearance(world: World, points: np.ndarray) -> np.ndarray:
    """Distance (m) of each point's centre to the nearest obstacle footprint (not inflated;
    inf without obstacles; in 3-D, of the (x, y) projection: obstacles are vertical prisms)."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    return segment_clearance(world, p, p)


def segment_clearance(world: World, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (m) of each straight motion a[k] -> b[k] to the nearest obstacle footprint."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.atleast_2d(np.asarray(b, dtype=float))
    out = _disc_distance(world, a, b)
    if world.polygons:
        moving = np.any(a[:, :2] != b[:, :2], axis=1)
        geoms = np.empty(len(a), dtype=object)
        if moving.any():
            geoms[moving] = shapely.linestrings(np.stack([a[moving, :2], b[moving, :2]], axis=1))
        if (~moving).any():
            geoms[~moving] = shapely.points(a[~moving, :2])
        out = np.minimum(out, _polygon_distance(world, geoms))
    return out


@dataclass(frozen=True)
class RoadmapClearance:
    """Obstacle clearance of every roadmap node and directed edge (occupancy's edge ids)."""

    nodes: np.ndarray
    edges: np.ndarray

    @classmethod
    def build(
        cls, world: World, positions: np.ndarray, edge_from: np.ndarray, edge_to: np.ndarray
    ) -> RoadmapClearance:
        return cls(
            point_clearance(world, positions),
            segment_clearance(world, positions[edge_from], positions[edge_to]),
        )


# ---------------------------------------------------------------------------- planning
class RiskPlanning:
    """The risk model of one planning call: settings, clearances and the rho of every robot
    planned so far, per planning-order prefix."""

    def __init__(
        self,
        scenario: Scenario,
        settings: RiskSettings,
        clearance: RoadmapClearance,
    ) -> None:
        self.scenario = scenario
        self.settings = settings.resolved(scenario)
        model = self.settings.deviation
        assert model is not None
        self.deviation: DeviationModel = model
        self.clearance = clearance
        self.radius = scenario.robot_radius
        self.n_free = int(np.count_nonzero(~scenario.anchors))
        self._rho: dict[tuple[int, ...], np.ndarray] = {}
        self._sigma: dict[tuple[int, ...], np.ndarray] = {}
        self._k: dict[int, float] = {}

    def k(self, t: int) -> float:
        """k_t (0 without a delta: only ``crlb_max`` applies)."""
        d = self.settings.delta
        if d is None:
            return 0.0
        if self.settings.k_search is not None:
            return self.settings.k_search
        k = self._k.get(t)
        if k is None:
            events = self.settings.events(self.n_free)
            k = self._k[t] = float(k_at(d, events, t, self.scenario.dimension))
        return k

    def assumed(self, planned: Sequence[int], robot: int, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Positions (u, d) and anchor flags (u,) the search assumes at timestep t for the
        robots neither planned nor being planned (``risk_unplanned``): 'line', on the straight
        line from start to goal at the roadmap's max_edge per timestep; 'ignore': none."""
        sc = self.scenario
        d = sc.dimension
        if self.settings.unplanned == "ignore" or self.settings.delta is None:
            return np.zeros((0, d)), np.zeros(0, dtype=bool)
        taken = set(planned) | {robot}
        rest = [i for i in range(len(sc.robots)) if i not in taken]
        if not rest:
            return np.zeros((0, d)), np.zeros(0, dtype=bool)
        start, goal = sc.starts[rest], sc.goals[rest]
        span = np.linalg.norm(goal - start, axis=1)
        reach = t * float(sc.roadmap.max_edge)
        f = np.where(span > 0, np.minimum(reach / np.where(span > 0, span, 1.0), 1.0), 1.0)
        return start + f[:, None] * (goal - start), sc.anchors[rest]

    def store(self, prefix: Sequence[int], rho: np.ndarray, sigma: np.ndarray) -> None:
        self._rho[tuple(prefix)] = np.asarray(rho, dtype=float)
        self._sigma[tuple(prefix)] = np.asarray(sigma, dtype=float)

    def rho_of(self, robots: Sequence[int], t: int) -> np.ndarray:
        """rho (m,) at t of the planned robots ``robots`` (in planning order)."""
        out = np.zeros(len(robots))
        for k in range(len(robots)):
            r = self._rho.get(tuple(robots[: k + 1]))
            if r is not None and len(r):
                out[k] = r[min(t, len(r) - 1)]
        return out

    def sigma_of(self, robots: Sequence[int], t: int) -> np.ndarray:
        """sigma (m,) at t of the planned robots ``robots`` (anchors: 0)."""
        out = np.zeros(len(robots))
        for k in range(len(robots)):
            r = self._sigma.get(tuple(robots[: k + 1]))
            if r is not None and len(r):
                out[k] = r[min(t, len(r) - 1)]
        return out

    def predicted(self, robots: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """(rho, sigma) per timestep of the last robot of the prefix ``robots``."""
        key = tuple(robots)
        return self._rho[key], self._sigma[key]

    def store_path(
        self, valid: Any, robot_risk: RobotRisk, network: Any, robot: int, nodes: Sequence[int]
    ) -> None:
        """Record rho and sigma of ``robot`` along its path ``nodes`` (found against
        ``network`` with the valid sets ``valid``), held at its goal until the network's end."""
        horizon = max(len(nodes) - 1, network.end)
        rho = np.empty(horizon + 1)
        sigma = np.empty(horizon + 1)
        for t in range(horizon + 1):
            v = np.array([nodes[min(t, len(nodes) - 1)]])
            k = valid.row_of(t)
            if np.isnan(robot_risk.rho_row(v, k)[0]):
                valid.valid(v, t)
            rho[t] = robot_risk.rho_row(v, k)[0]
            sigma[t] = robot_risk.sigma_row(v, k)[0]
        self.store([*network.robots, robot], rho, sigma)

    def record(self, network: Any) -> dict[str, Any]:
        """What ``PlanResult.info["risk"]`` holds: the settings, k_0 and, per robot of the
        (last) planned network, its predicted sigma and rho at every timestep (m, rounded
        up to micrometres so that they stay upper bounds)."""
        s = self.settings
        names = self.scenario.robot_names
        predicted: dict[str, Any] = {}
        for k, i in enumerate(network.robots):
            key = tuple(network.robots[: k + 1])
            if key not in self._rho:
                continue
            predicted[names[i]] = {
                "sigma": _ceil6(self._sigma[key]),
                "rho": _ceil6(self._rho[key]),
            }
        model = self.deviation
        return {
            "delta": s.delta,
            "crlb_max": s.crlb_max,
            "lc_margin": s.lc_margin,
            "pair_margin": s.pair_margin,
            "estimator": model.estimator,
            "odometry_sigma": model.odometry_sigma if model.estimator == "isam2" else None,
            "controller": model.controller,
            "gain": round(model.gain, 6),
            "motion_noise": model.motion_noise,
            "start_sigma": model.start_sigma,
            "unplanned": s.unplanned,
            "non_anchors": self.n_free,
            "k_search": round(self.k(1), 6),
            "predicted": predicted,
        }


def _ceil6(values: np.ndarray) -> list[float | None]:
    return [float(math.ceil(v * 1e6) / 1e6) if math.isfinite(v) else None for v in values.tolist()]


_CLEARANCE_CACHE: tuple[Any, Any, RoadmapClearance] | None = None


def roadmap_clearance(world: World, roadmap: Any) -> RoadmapClearance:
    """The ``RoadmapClearance`` of ``roadmap`` (its directed edges numbered as in
    ``NetworkOccupancy``), kept for the last roadmap asked."""
    global _CLEARANCE_CACHE
    entry = _CLEARANCE_CACHE
    if entry is not None and entry[0] is roadmap and entry[1] is world:
        return entry[2]
    degree = np.array([len(nb) for nb in roadmap.neighbors], dtype=np.intp)
    edge_from = np.repeat(np.arange(len(degree), dtype=np.intp), degree)
    edge_to = (
        np.concatenate([np.asarray(nb, dtype=np.intp) for nb in roadmap.neighbors])
        if degree.sum()
        else np.zeros(0, dtype=np.intp)
    )
    clearance = RoadmapClearance.build(world, roadmap.positions, edge_from, edge_to)
    _CLEARANCE_CACHE = (roadmap, world, clearance)
    return clearance


def widest_route(
    clearance: RoadmapClearance, roadmap: Any, start: int, goal: int
) -> tuple[float, int, int] | None:
    """The maximin obstacle clearance of a roadmap route from ``start`` to ``goal`` (the
    bottleneck of the widest route: edges joined from the widest down until both ends are
    connected) and that edge's two nodes; None when they are not connected."""
    degree = np.array([len(nb) for nb in roadmap.neighbors], dtype=np.intp)
    edge_from = np.repeat(np.arange(len(degree), dtype=np.intp), degree)
    if not degree.sum():
        return None
    edge_to = np.concatenate([np.asarray(nb, dtype=np.intp) for nb in roadmap.neighbors])
    parent = list(range(len(degree)))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    start_room = float(min(clearance.nodes[start], clearance.nodes[goal]))
    if start == goal:
        return start_room, start, goal
    for e in np.argsort(-clearance.edges, kind="stable").tolist():
        a, b = find(int(edge_from[e])), find(int(edge_to[e]))
        if a != b:
            parent[a] = b
            if find(start) == find(goal):
                room = min(float(clearance.edges[e]), start_room)
                return room, int(edge_from[e]), int(edge_to[e])
    return None


class RobotRisk:
    """The risk conditions of one robot's states and motions against a planned network."""

    def __init__(
        self,
        planning: RiskPlanning,
        positions: np.ndarray,
        network: Any,
        robot: int,
        *,
        lc_bound: float | None,
    ) -> None:
        self.planning = planning
        self.positions = positions
        self.network = network
        self.robot = robot
        self.anchor = bool(planning.scenario.robots[robot].anchor)
        self.lc_bound = lc_bound if planning.settings.lc_margin else None
        self.n_nodes = len(planning.clearance.nodes)
        self._rho: dict[int, np.ndarray] = {}
        self._sigma: dict[int, np.ndarray] = {}
        self._cov: dict[int, CandidateCovariance] = {}
        self._rows: dict[int, np.ndarray] = {}
        self._planned: dict[tuple[str, int], np.ndarray] = {}
        self.rejections: dict[str, int] = {"obstacle": 0, "separation": 0, "lc": 0, "crlb": 0}
        #: the same counts per memo row
        self.row_rejections: dict[int, dict[str, int]] = {}
        #: per memo row, the obstacle-rejected state closest to its margin: (room beyond r,
        #: margin needed, k)
        self.obstacle_miss: dict[int, tuple[float, float, float]] = {}

    def planned_sigma(self, t: int) -> np.ndarray:
        """sigma (m,) of the planned robots at t (cached: the network is fixed)."""
        out = self._planned.get(("sigma", t))
        if out is None:
            out = self._planned[("sigma", t)] = self.planning.sigma_of(self.network.robots, t)
        return out

    def planned_rho(self, t: int) -> np.ndarray:
        """rho (m,) of the planned robots at t (cached)."""
        out = self._planned.get(("rho", t))
        if out is None:
            out = self._planned[("rho", t)] = self.planning.rho_of(self.network.robots, t)
        return out

    # -- per state ----------------------------------------------------------------------
    def _memo(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        if k not in self._rho:
            self._rho[k] = np.full(self.n_nodes, np.nan)
            self._sigma[k] = np.full(self.n_nodes, np.nan)
        return self._rho[k], self._sigma[k]

    def _covariance(self, k: int, others: np.ndarray) -> CandidateCovariance:
        cov = self._cov.get(k)
        if cov is None:
            sc = self.planning.scenario
            extra, extra_anchors = self.planning.assumed(self.network.robots, self.robot, k)
            prior = np.concatenate([np.zeros(len(others)), np.full(len(extra), _ASSUMED_PRIOR)])
            cov = CandidateCovariance(
                np.concatenate([others, extra]),
                np.concatenate([self.network.anchor_mask, extra_anchors]),
                sc.sensing_radius,
                sc.noise,
                prior if len(extra) else None,
            )
            self._cov[k] = cov
        return cov

    def evaluate(
        self,
        nodes: np.ndarray,
        pts: np.ndarray,
        k: int,
        others: np.ndarray,
        lambda_min: Any = None,
    ) -> np.ndarray:
        """The risk conditions of ``nodes`` (at ``pts``) at memo row k (the network's rows:
        timesteps after its end share row end), given the planned positions ``others``.
        ``lambda_min(points)`` gives the exact lambda_min of the network with a candidate
        (for the LC margin). Records rho and sigma of every node asked."""
        p = self.planning
        rho_memo, sigma_memo = self._memo(k)
        n = len(nodes)
        if self.anchor:
            sigma = np.zeros(n)
            rms = np.zeros(n)
        elif len(others) == 0 and not len(p.assumed(self.network.robots, self.robot, k)[0]):
            sigma = rms = np.full(n, np.inf)
        else:
            blocks = self._covariance(k, others).blocks(pts)
            sigma, rms = block_sigma(blocks), block_rms(blocks)
            if p.settings.delta is not None:  # the deviation from the plan, not the error
                sigma = p.deviation.search_sigma(sigma, k)
        # at t = 0 the team stands at its starts: no deviation yet (unless row 0 is also every
        # later timestep, a network that never moves)
        exact = k == 0 and self.network.end > 0
        kt = 0.0 if exact else p.k(k)
        rho = kt * sigma if kt > 0 else np.where(np.isfinite(sigma) | exact, 0.0, np.inf)
        ok = np.ones(n, dtype=bool)
        crlb_max = p.settings.crlb_max
        if crlb_max is not None and not self.anchor:
            bad = ~(rms <= crlb_max)
            self._count(k, "crlb", int(bad.sum()))
            ok &= ~bad
        if p.settings.delta is not None and not exact:
            room = p.clearance.nodes[nodes] - p.radius
            bad = ok & ~(room >= rho)
            self._count(k, "obstacle", int(bad.sum()))
            if bad.any():
                self._near_miss(k, room[bad], rho[bad], kt)
            ok &= ~bad
            if len(others) and ok.any():
                sigma_o = self.planned_sigma(k)
                idx = np.flatnonzero(ok)
                dist = np.sqrt(((pts[idx, None, :] - others[None, :, :]) ** 2).sum(axis=2))
                need = 2.0 * p.radius + p.settings.pair_radius(
                    kt, sigma[idx, None], sigma_o[None, :]
                )
                bad = ~np.all(dist >= need, axis=1)
                self._count(k, "separation", int(bad.sum()))
                ok[idx[bad]] = False
            if self.lc_bound is not None and not self.anchor and ok.any():
                idx = np.flatnonzero(ok)
                passed = self._lc_margin(pts[idx], rho[idx], k, others, lambda_min)
                self._count(k, "lc", int((~passed).sum()))
                ok[idx[~passed]] = False
        rho_memo[nodes] = np.where(ok, rho, np.inf)
        sigma_memo[nodes] = sigma
        return ok

    def _count(self, k: int, kind: str, n: int) -> None:
        self.rejections[kind] += n
        row = self.row_rejections.setdefault(k, dict.fromkeys(self.rejections, 0))
        row[kind] += n

    def _near_miss(self, k: int, room: np.ndarray, need: np.ndarray, kt: float) -> None:
        finite = np.isfinite(need)  # an undefined (nan) or infinite need misses by any room
        if not finite.any():
            return
        room, need = room[finite], need[finite]
        j = int(np.argmax(room - need))
        prev = self.obstacle_miss.get(k)
        if prev is None or room[j] - need[j] > prev[0] - prev[1]:
            self.obstacle_miss[k] = (float(room[j]), float(need[j]), kt)

    def rejections_text(self, k: int) -> str:
        """The states the margins rejected at memo row k, per margin, and the obstacle-
        rejected state that came closest there ('' when none was rejected)."""
        row = self.row_rejections.get(k, {})
        text = ", ".join(f"{kind} {n}" for kind, n in row.items() if n)
        miss = self.obstacle_miss.get(k)
        if miss is not None:
            room, need, kt = miss
            text += (
                f"; the closest of those the obstacle margin rejected has {max(room, 0.0):.2f} m "
                f"beyond r, needs {need:.2f} m = k {kt:.2f} x sd {need / kt if kt else 0.0:.3f} m"
            )
        return text

    def bottleneck_text(self, roadmap: Any, start: int, goal: int) -> str:
        """Where the obstacle margin is hardest to meet: the widest route of the roadmap from
        ``start`` to ``goal`` (its least obstacle clearance beyond r, the room) and the
        search's predicted deviation sd at that edge's ends; the margin needs k x sd <= room
        there. '' when the goal is not connected."""
        p = self.planning
        found = widest_route(p.clearance, roadmap, start, goal)
        if found is None:
            return ""
        room, edge_from, edge_to = found
        room -= p.radius
        at = roadmap.positions[edge_from]
        sd = np.inf
        for k in self._sigma:
            if k == 0 and self.network.end > 0:  # no deviation at the start
                continue
            v = self._sigma[k][[edge_from, edge_to]]
            if np.isfinite(v).any():
                sd = min(sd, float(np.nanmax(v)))
        where = "(" + ", ".join(f"{c:.1f}" for c in at) + ")"
        k1 = p.k(1)
        if not np.isfinite(sd):
            return (
                f"the widest route passes {room:.2f} m beyond r at {where}, which the search "
                f"never reached (at k {k1:.2f} it needs sd <= {room / k1:.3f} m there)"
            )
        return (
            f"the widest route passes {room:.2f} m beyond r at {where}, where the margin "
            f"needs k {k1:.2f} x sd {sd:.3f} m = {k1 * sd:.2f} m (sd <= {room / k1:.3f} m "
            f"would fit)"
        )

    def _lc_margin(
        self, pts: np.ndarray, rho: np.ndarray, k: int, others: np.ndarray, lambda_min: Any
    ) -> np.ndarray:
        """lambda_min(F_plan) >= beta + D(candidate), D the certified drop (module docs)."""
        p = self.planning
        sc = p.scenario
        anchors = self.network.anchor_mask
        rho_o = self.planned_rho(k)
        rows = self._rows.get(k)
        if rows is None:
            rows = self._rows[k] = row_sums(others, anchors, rho_o, sc.sensing_radius, sc.noise)
        dist = np.sqrt(((pts[:, None, :] - others[None, :, :]) ** 2).sum(axis=2))
        measured = dist < sc.sensing_radius
        safe = np.where(measured, dist, 1.0)
        b = np.where(
            measured,
            pair_bounds(safe, rho[:, None] + rho_o[None, :], sc.sensing_radius, sc.noise),
            0.0,
        )
        factor = np.where(anchors, 1.0, 2.0)[None, :]
        own = (b * factor).sum(axis=1)
        free = ~anchors
        theirs = np.where(free[None, :], rows[None, :] + 2.0 * b, 0.0)
        drop = np.maximum(own, theirs.max(axis=1) if theirs.shape[1] else 0.0)
        need = self.lc_bound + drop
        out = np.zeros(len(pts), dtype=bool)
        finite = np.flatnonzero(np.isfinite(need))
        if finite.size:
            out[finite] = lambda_min(pts[finite]) >= need[finite]
        return out

    def reject(self, nodes: np.ndarray, k: int) -> None:
        """Record ``nodes`` as invalid at memo row k for another reason (infinite rho)."""
        rho_memo, _ = self._memo(k)
        rho_memo[nodes] = np.inf

    def rho_row(self, nodes: np.ndarray, k: int) -> np.ndarray:
        rho_memo, _ = self._memo(k)
        return rho_memo[nodes]

    def sigma_row(self, nodes: np.ndarray, k: int) -> np.ndarray:
        _, sigma_memo = self._memo(k)
        return sigma_memo[nodes]

    # -- per motion ---------------------------------------------------------------------
    def motions_safe(
        self, t: int, src: np.ndarray, dst: np.ndarray, edges: np.ndarray | None, row: Any
    ) -> np.ndarray:
        """Whether the moves src -> dst during step t (along directed ``edges``, None for
        waits) keep the margins; ``row(t)`` maps a timestep to its memo row. Both ends must
        have been evaluated (a valid state at t, a valid state at t + 1)."""
        p = self.planning
        if p.settings.delta is None or len(src) == 0:
            return np.ones(len(src), dtype=bool)
        r0 = self.rho_row(src, row(t))
        r1 = self.rho_row(dst, row(t + 1))
        rho = np.fmax(r0, r1)
        rho = np.where(np.isnan(rho), np.inf, rho)
        ok = np.isfinite(rho)
        if edges is not None:
            ok &= p.clearance.edges[edges] - p.radius >= rho
        net = self.network
        if len(net) and ok.any():
            a0, a1 = net.at(t), net.at(t + 1)
            sigma_c = self.sigma_row(dst, row(t + 1))
            sigma_o = self.planned_sigma(t + 1)
            if t > 0 or net.end == 0:  # the deviation at t = 0 is nil (see ``evaluate``)
                sigma_c = np.fmax(sigma_c, self.sigma_row(src, row(t)))
                sigma_o = np.maximum(sigma_o, self.planned_sigma(t))
            idx = np.flatnonzero(ok)
            dist = closest_approach(
                self.positions[src[idx]][:, None, :],
                self.positions[dst[idx]][:, None, :],
                a0[None, :, :],
                a1[None, :, :],
            )
            need = 2.0 * p.radius + p.settings.pair_radius(
                p.k(t + 1), sigma_c[idx, None], sigma_o[None, :]
            )
            ok[idx] = np.all(dist >= need, axis=1)
        return ok
