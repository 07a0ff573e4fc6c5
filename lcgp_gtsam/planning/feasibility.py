"""Necessary conditions for a plan that no planning order can fix, each with its evidence.

A prioritized planner that fails tries other planning orders; when the scenario itself rules
out every plan, that only wastes time and ends with a misleading per-robot reason. The checks
here are order-independent, so a failed one proves that no plan exists (for the planners it
blocks):

- ``start_lc`` / ``goal_lc``: every robot is at its start at t=0 and at its goal at the last
  timestep (robots arrive at different times, but the last configuration has them all at
  their goals), so both configurations of the whole team must satisfy the LC. The evidence
  gives lambda_min and the non-anchors with fewer than d robots in range (Lemma 1: F is
  singular), or with none at all. Blocks the planners that enforce the LC (LCGP).
- ``roadmap``: a robot's goal is not connected to its start on the roadmap. Blocks the roadmap
  planners; the evidence says whether start and goal are connected in free space (the bounds
  minus the obstacles inflated by the robot radius), i.e. whether more roadmap samples or
  longer edges can help.
- ``free_space``: a robot's goal is not in the free-space component of its start. Blocks every
  planner.
- ``separation``: two starts (or two goals) closer than 2 * robot radius. Blocks every planner.
  The schema rejects such scenarios already; this is for scenarios built otherwise.
- ``isolated``: a non-anchor whose free-space component lies farther than the sensing radius
  from every other robot's component can never measure a range, at any timestep (Lemma 1).
  Blocks the planners that enforce the LC.

- ``start_risk`` / ``goal_risk`` (with risk options, ``planning.risk``): a robot of the start
  or goal configuration cannot meet a margin even with the smallest CRLB any planning order
  can predict there (that of the whole team: a prefix of it has less information): the
  accuracy target ``crlb_max`` (both), and at the goal (reached at t >= 1, so with k_1 or
  more; at t = 0 the team stands exactly at its starts) its obstacle clearance, its
  separation from another robot or the LC margin. Blocks the planner asked about (the one
  with those options).

``check_feasibility`` runs them all (those relevant to one planner, with ``planner=``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import shapely

from lcgp_gtsam.model.roadmap import Roadmap
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.failure import FailureCause

if TYPE_CHECKING:
    from lcgp_gtsam.planning.result import PlanResult
    from lcgp_gtsam.planning.risk import RiskSettings

#: Which planners a reason blocks: every planner, those searching the roadmap, or those that
#: enforce the localizability constraint.
Scope = Literal["all", "roadmap", "lc"]

#: The registered planners that enforce the LC (the baselines ignore it).
LC_PLANNERS = frozenset({"lcgp"})

#: Relative slack before an LC measure counts as violated: a proof must not hinge on rounding.
_LC_RTOL = 1e-9

_SCOPE_TEXT = {
    "all": "blocks every planner",
    "roadmap": "blocks the roadmap planners",
    "lc": "blocks LCGP only: the baselines ignore the LC",
}


@dataclass(frozen=True)
class InfeasibilityReason:
    """One proven obstacle to any plan: what, for which robots, the evidence, whom it blocks."""

    #: START_LC, GOAL_LC, ROADMAP, FREE_SPACE, SEPARATION or ISOLATED (a text is read as such)
    kind: FailureCause
    robots: tuple[str, ...]
    evidence: str
    scope: Scope

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", FailureCause.of(self.kind))

    def blocks(self, planner: str, motion: str | None = None) -> bool:
        """Whether this rules out every plan of ``planner`` (its registered name).

        ``motion`` is the planner's motion model; looked up in the registry when not given
        (a planner not registered counts as continuous).
        """
        if self.scope == "all":
            return True
        if self.scope == "lc":
            return planner in LC_PLANNERS
        if motion is None:
            from lcgp_gtsam.planning.registry import planners

            spec = planners().get(planner)
            motion = spec.motion if spec is not None else "continuous"
        return motion == "roadmap"

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind.value,
            "robots": list(self.robots),
            "evidence": self.evidence,
            "blocks": self.scope,
        }

    def __str__(self) -> str:
        return f"{self.kind}: {self.evidence} ({_SCOPE_TEXT[self.scope]})"


@dataclass
class FeasibilityReport:
    """The outcome of ``check_feasibility``: empty ``reasons`` means nothing was proven."""

    scenario: str
    reasons: list[InfeasibilityReason] = field(default_factory=list)
    #: lambda_min(F) of the start and goal configurations (inf without non-anchors)
    lambda_min_start: float = float("inf")
    lambda_min_goal: float = float("inf")

    @property
    def feasible(self) -> bool:
        """True when no reason was found (for any planner); not a proof that a plan exists."""
        return not self.reasons

    def blocking(self, planner: str, motion: str | None = None) -> list[InfeasibilityReason]:
        """The reasons that rule out every plan of ``planner``."""
        return [r for r in self.reasons if r.blocks(planner, motion)]

    def summary(self, planner: str, motion: str | None = None) -> str:
        """One line naming the robots and the fault, for ``PlanResult.reason``."""
        parts = [r.evidence for r in self.blocking(planner, motion)]
        return "infeasible, no planning order can help: " + "; ".join(parts)

    def text(self) -> str:
        if not self.reasons:
            return f"feasibility {self.scenario}: no infeasibility found"
        lines = [f"feasibility {self.scenario}: INFEASIBLE ({len(self.reasons)} reason(s))"]
        lines += [f"  - {r}" for r in self.reasons]
        return "\n".join(lines)


def _fmt(v: float) -> str:
    return f"{max(v, 0.0):.4g}" if np.isfinite(v) else "inf"


def _configuration_lc(
    scenario: Scenario, points: np.ndarray, which: str
) -> tuple[float, InfeasibilityReason | None]:
    """lambda_min of one configuration of the whole team and the reason when it fails the LC."""
    from lcgp_gtsam.estimation.fim import fim_profile

    c = scenario.constraints
    anchors = scenario.anchors
    if anchors.all():
        return float("inf"), None
    lam_arr, tr_arr = fim_profile(
        points[:, None, :],
        anchors,
        scenario.sensing_radius,
        scenario.noise,
        coincident="singular",
    )
    lam, trace_inv = float(lam_arr[0]), float(tr_arr[0])
    if c.is_trivial:
        return lam, None
    failed = []
    beta, alpha = c.active_e_bound, c.a_bound
    if beta is not None and lam < beta * (1 - _LC_RTOL):
        failed.append(f"lambda_min = {_fmt(lam)} < {beta:g}")
    if alpha is not None:
        a_opt = -trace_inv
        if a_opt < float(alpha) - _LC_RTOL * max(1.0, abs(float(alpha))):
            a_txt = f"{a_opt:.4g}" if np.isfinite(a_opt) else "-inf (F singular)"
            failed.append(f"A-optimality = {a_txt} < {float(alpha):g}")
    if not failed:
        return lam, None
    d = scenario.dimension
    rho = scenario.sensing_radius
    names = scenario.robot_names
    dist = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    np.fill_diagonal(dist, np.inf)
    count = (dist < rho).sum(axis=1)
    alone = [names[i] for i in range(len(names)) if not anchors[i] and count[i] == 0]
    few = [names[i] for i in range(len(names)) if not anchors[i] and 0 < count[i] < d]
    detail = []
    if alone:
        detail.append(f"{', '.join(alone)} out of every robot's range (rho = {rho:g} m)")
    if few:
        detail.append(
            f"{', '.join(few)} with fewer than {d} robots in range (Lemma 1: F is singular)"
        )
    culprits = tuple(alone + few)
    if not culprits and beta is not None and lam < beta * (1 - _LC_RTOL):
        weakest = _weakest_robots(scenario, points)
        culprits = tuple(weakest)
        detail.append(f"least localizable (the eigenvector of lambda_min): {', '.join(weakest)}")
    evidence = f"the {which} configuration violates the LC ({', '.join(failed)})"
    if detail:
        evidence += ": " + "; ".join(detail)
    kind = FailureCause.START_LC if which == "start" else FailureCause.GOAL_LC
    return lam, InfeasibilityReason(kind, culprits, evidence, "lc")


def _configuration_risk(
    scenario: Scenario,
    world: World,
    points: np.ndarray,
    which: str,
    risk: RiskSettings,
    lc: bool,
) -> InfeasibilityReason | None:
    """The margins a configuration of the whole team fails (``planning.risk``), as one reason
    naming the robots and the margins; None when it meets them all."""
    from lcgp_gtsam.estimation.predicted_covariance import block_rms, crlb_blocks
    from lcgp_gtsam.planning.risk import point_clearance
    from lcgp_gtsam.planning.risk_certificate import goal_floor_events

    names = scenario.robot_names
    anchors = scenario.anchors
    blocks = crlb_blocks(points, anchors, scenario.sensing_radius, scenario.noise)
    rms = block_rms(blocks)
    moving = bool(np.any(scenario.starts != scenario.goals))
    margins = risk.delta is not None and which == "goal" and moving
    failed: list[str] = []
    culprits: list[str] = []

    def blame(*idx: int) -> None:
        for i in idx:
            if names[i] not in culprits:
                culprits.append(names[i])

    if risk.crlb_max is not None:
        for i in np.flatnonzero(~anchors & ~(rms <= risk.crlb_max)):
            failed.append(
                f"{names[i]} accuracy: CRLB {_fmt(rms[i])} m > crlb_max {risk.crlb_max:g}"
            )
            blame(int(i))
    floor = 0.0
    if margins and risk.delta is not None:
        clear = point_clearance(world, points)
        events = goal_floor_events(scenario, points, clear, risk.motion_noise, risk.pair_margin)
        floor = sum(e[2] for e in events)
        if not floor <= risk.delta:
            for robots, margin, p in sorted(events, key=lambda e: -e[2])[:4]:
                what = "obstacle" if len(robots) == 1 else "separation"
                failed.append(
                    f"{'-'.join(names[i] for i in robots)} {what}: {margin:.3g} m beyond the "
                    f"radius, P >= {p:.3g}"
                )
                blame(*robots)
    if not failed:
        return None
    shown = failed[:4] + ([f"{len(failed) - 4} more"] if len(failed) > 4 else [])
    if floor > 0.0 and risk.delta is not None and floor > risk.delta:
        evidence = (
            f"the {which} configuration cannot meet the risk bound: held at the last timestep "
            f"with the least deviation any plan has there (the motion noise alone, "
            f"{risk.motion_noise:g} m per axis) its events alone have probability bound "
            f"{floor:.3g} > delta {risk.delta:g}: {'; '.join(shown)}"
        )
    else:
        evidence = f"the {which} configuration cannot meet the risk options: {'; '.join(shown)}"
    kind = FailureCause.START_RISK if which == "start" else FailureCause.GOAL_RISK
    return InfeasibilityReason(kind, tuple(culprits), evidence, "all")


def _weakest_robots(scenario: Scenario, points: np.ndarray) -> list[str]:
    """The non-anchors carrying most of the eigenvector of lambda_min(F), largest first."""
    from lcgp_gtsam.estimation.fim import fim_numpy

    anchors = scenario.anchors
    fim = fim_numpy(points, anchors, scenario.sensing_radius, scenario.noise)
    _, vecs = np.linalg.eigh(fim)
    d = scenario.dimension
    weight = np.linalg.norm(vecs[:, 0].reshape(-1, d), axis=1)
    idx = np.flatnonzero(~anchors)
    order = np.argsort(-weight, kind="stable")
    names = scenario.robot_names
    return [names[idx[k]] for k in order if weight[k] >= 0.5 * weight[order[0]]]


def _free_components(world: World) -> shapely.Geometry:
    """The (x, y) free space: the bounding box minus the inflated obstacles."""
    b = world.bounds
    box = shapely.box(b[0, 0], b[1, 0], b[0, 1], b[1, 1])
    return box if world.inflated.is_empty else box.difference(world.inflated)


def _component_of(parts: list[shapely.Geometry], point: np.ndarray) -> int | None:
    """The index of the free-space component holding ``point`` (within 1e-6 m: a point on the
    boundary of the inflated obstacles is free), None when it is in none."""
    if not parts:
        return None
    dist = shapely.distance(parts, shapely.Point(float(point[0]), float(point[1])))
    k = int(np.argmin(dist))
    return k if dist[k] <= 1e-6 else None


def check_feasibility(
    scenario: Scenario,
    roadmap: Roadmap | None = None,
    *,
    planner: str | None = None,
    world: World | None = None,
    risk: RiskSettings | None = None,
) -> FeasibilityReport:
    """Order-independent necessary conditions of a plan (module docstring), with evidence.

    ``roadmap``: the roadmap to check connectivity on (built when needed and not given).
    ``planner``: only run the checks that can block that planner (e.g. no roadmap for a
    continuous planner, no LC for a baseline); all checks by default. ``risk``: the risk
    options of the plan, whose start and goal margins are checked too.
    """
    from lcgp_gtsam.model.roadmap import build_roadmap

    report = FeasibilityReport(scenario=scenario.name)
    add = report.reasons.append
    names = scenario.robot_names
    starts, goals = scenario.starts, scenario.goals
    motion = None
    if planner is not None:
        from lcgp_gtsam.planning.registry import planners

        spec = planners().get(planner)
        motion = spec.motion if spec is not None else "continuous"
    wants_lc = planner is None or planner in LC_PLANNERS
    wants_roadmap = planner is None or motion == "roadmap"

    # (c) separation of the starts and of the goals
    sep = 2.0 * scenario.robot_radius
    for which, pts in (("start", starts), ("goal", goals)):
        dist = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
        for i, j in zip(*np.nonzero(np.triu(dist < sep, 1)), strict=True):
            add(
                InfeasibilityReason(
                    FailureCause.SEPARATION,
                    (names[i], names[j]),
                    f"the {which}s of {names[i]} and {names[j]} are {dist[i, j]:.3f} m "
                    f"apart (need {sep:g})",
                    "all",
                )
            )

    # (a) the LC of the start and goal configurations
    if wants_lc:
        for which, pts in (("start", starts), ("goal", goals)):
            lam, reason = _configuration_lc(scenario, pts, which)
            setattr(report, f"lambda_min_{which}", lam)
            if reason is not None:
                add(reason)

    # (b) start and goal connected: in free space, and on the roadmap
    world = world if world is not None else World.from_scenario(scenario)

    # (e) the risk margins of the start and goal configurations
    if risk is not None and risk.active:
        for which, pts in (("start", starts), ("goal", goals)):
            reason = _configuration_risk(scenario, world, pts, which, risk, wants_lc)
            if reason is not None:
                add(reason)
    free = _free_components(world)
    parts = list(getattr(free, "geoms", [free]))
    comp_s = [_component_of(parts, p) for p in starts]
    comp_g = [_component_of(parts, p) for p in goals]
    # a start or goal in no component is inside an obstacle: the schema's business, not proven
    free_ok = [cs is None or cg is None or cs == cg for cs, cg in zip(comp_s, comp_g, strict=True)]
    for i, ok in enumerate(free_ok):
        if not ok:
            add(
                InfeasibilityReason(
                    FailureCause.FREE_SPACE,
                    (names[i],),
                    f"robot {names[i]}: its goal is not connected to its start in free space "
                    "(obstacles inflated by the robot radius): no planner and no roadmap can "
                    "join them",
                    "all",
                )
            )
    if wants_roadmap:
        from scipy.sparse.csgraph import connected_components

        rm = roadmap if roadmap is not None else build_roadmap(scenario, world)
        label = connected_components(rm.adjacency, directed=False)[1]
        for i in range(len(names)):
            if not free_ok[i]:
                continue  # already reported, for every planner
            if label[rm.start_nodes[i]] != label[rm.goal_nodes[i]]:
                add(
                    InfeasibilityReason(
                        FailureCause.ROADMAP,
                        (names[i],),
                        f"robot {names[i]}: its goal is not connected to its start on the "
                        "roadmap, though they are connected in free space (more "
                        "roadmap.samples or a longer roadmap.max_edge can help)",
                        "roadmap",
                    )
                )

    # (d) a non-anchor whose reachable region is out of everybody's range, forever
    if wants_lc and not scenario.constraints.is_trivial:
        rho = scenario.sensing_radius
        for i in range(len(names)):
            k_own = comp_s[i]
            if scenario.robots[i].anchor or k_own is None:
                continue
            own = parts[k_own]
            others = [
                parts[k] if k is not None else shapely.Point(starts[j][:2])
                for j, k in enumerate(comp_s)
                if j != i
            ]
            if others and all(own.distance(o) >= rho for o in others):
                add(
                    InfeasibilityReason(
                        FailureCause.ISOLATED,
                        (names[i],),
                        f"robot {names[i]}: every place it can reach is at least "
                        f"rho = {rho:g} m from every place another robot can reach: it never "
                        "measures a range (Lemma 1)",
                        "lc",
                    )
                )
    return report


def infeasible_result(
    scenario: Scenario, planner: str, report: FeasibilityReport, elapsed: float
) -> PlanResult:
    """The failed ``PlanResult`` of a scenario proven infeasible for ``planner``: no ordering
    tried, every robot unplanned at its start, the reasons in ``info["infeasible"]``."""
    from lcgp_gtsam.planning.result import PlanResult

    blocking = report.blocking(planner)
    return PlanResult(
        planner=planner,
        scenario=scenario,
        success=False,
        trajectories=scenario.starts[:, None, :].copy(),
        planned=np.zeros(len(scenario.robots), dtype=bool),
        attempts=[],
        timing={"feasibility": elapsed, "setup": 0.0, "search": 0.0, "total": elapsed},
        reason=report.summary(planner),
        lambda_min=None,
        cause=blocking[0].kind if blocking else FailureCause.UNKNOWN,
        info={"infeasible": [r.to_dict() for r in blocking]},
    )
