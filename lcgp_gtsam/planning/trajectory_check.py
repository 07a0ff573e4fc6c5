"""Independent verification of any trajectories against their scenario.

Nothing here calls the planners' code: obstacle clearance is computed from the exact disc and
polygon geometry (not the inflated world the planners search), inter-robot clearance from
the closed-form closest approach of two constant-velocity motions written out again here, and
the LC from the GTSAM FIM (the definition: ``fim_profile(method="gtsam")``), not the fast
incremental check. So a planner bug cannot hide behind a shared helper.

Checks: starts and goals; every step is a roadmap edge or a wait (``motion="roadmap"``) or a
straight segment (``motion="continuous"``) no longer than ``max_step`` (the planner's own step:
:func:`planner_step_bound`); no step leaves the bounds or passes closer than the robot radius to
an obstacle; no two robots closer than 2 * robot radius at or between timesteps; no robot faster
than its speed limit (``max_speed``) or accelerating harder than its acceleration limit
(``max_accel``), where the scenario gives them; the LC at every timestep.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import shapely
from scipy.spatial import cKDTree

from lcgp_gtsam._blas_threads import single_threaded_blas
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_profile
from lcgp_gtsam.model.roadmap import build_roadmap
from lcgp_gtsam.model.scenario import Scenario, trajectory_array

Motion = Literal["roadmap", "continuous"]
#: Positions closer than this are "the same point" (CSV round trip keeps 9 significant digits).
POSITION_TOL = 1e-6
#: A step's speed may exceed the limit by this fraction (float round-off of the subdivision).
SPEED_RTOL = 1e-7
#: Clearances may fall short of the required value by this much (float round-off).
CLEARANCE_TOL = 1e-7


@dataclass(frozen=True)
class Violation:
    kind: str  # start, goal, teleport, step, speed, accel, bounds, obstacle, collision, lc
    t: int  # timestep (for a motion: the step t -> t + 1)
    robots: tuple[str, ...]
    detail: str

    def __str__(self) -> str:
        who = f"[{', '.join(self.robots)}]" if self.robots else "network"
        return f"t={self.t} {self.kind} {who}: {self.detail}"


@dataclass
class CheckReport:
    scenario: str
    motion: str
    timesteps: int
    violations: list[Violation] = field(default_factory=list)
    lambda_min: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lc_ok: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: robots without a trajectory (a failed plan's partial result): not checked
    unplanned: tuple[str, ...] = ()
    #: the fastest step of a speed-limited robot as a fraction of its limit (None: no limits)
    speed_use: float | None = None
    #: the hardest acceleration of an acceleration-limited robot as a fraction of its limit
    accel_use: float | None = None
    #: the longest step allowed (m), None: not bounded
    max_step: float | None = None

    @property
    def counts(self) -> dict[str, int]:
        return dict(Counter(v.kind for v in self.violations))

    @property
    def geometry_ok(self) -> bool:
        return not any(v.kind != "lc" for v in self.violations)

    @property
    def lc_violating_timesteps(self) -> int:
        return int((~self.lc_ok).sum())

    @property
    def violating_timesteps(self) -> int:
        """Timesteps with at least one violation of any kind."""
        return len({v.t for v in self.violations})

    @property
    def partial(self) -> bool:
        """Whether some robots have no trajectory (a failed plan): only the others were checked."""
        return bool(self.unplanned)

    @property
    def ok(self) -> bool:
        """No violation, and every robot planned (a partial plan is not a plan)."""
        return not self.violations and not self.unplanned

    def text(self, limit: int = 10) -> str:
        bound = "" if self.max_step is None else f" (steps <= {self.max_step:g} m)"
        lines = [
            f"check {self.scenario}: {self.timesteps} timesteps, motion model {self.motion}{bound}",
        ]
        if self.unplanned:
            lines = [
                f"PARTIAL plan of {self.scenario} (planning failed): only the planned robots "
                f"are checked; {self.timesteps} timesteps, motion model {self.motion}",
                f"  unplanned (not checked): {', '.join(self.unplanned)}",
            ]
        lines += [
            f"  geometry: {'ok' if self.geometry_ok else 'VIOLATED'}"
            + "".join(f", {k} {n}" for k, n in sorted(self.counts.items()) if k != "lc"),
            *self._use_text("speed", "speed", "fastest step", "max_speed", self.speed_use),
            *self._use_text(
                "acceleration", "accel", "hardest change of velocity", "max_accel", self.accel_use
            ),
            f"  LC: {self.lc_violating_timesteps} of {self.timesteps} timesteps violate it"
            + _lambda_text(self.lambda_min),
            f"  violating timesteps: {self.violating_timesteps}",
        ]
        for v in self.violations[:limit]:
            lines.append(f"  - {v}")
        if len(self.violations) > limit:
            lines.append(f"  ... and {len(self.violations) - limit} more")
        return "\n".join(lines)

    def _use_text(self, what: str, kind: str, which: str, key: str, use: float | None) -> list[str]:
        """The line of a motion limit: VIOLATED exactly when a violation of ``kind`` was found
        (the check's tolerances, not the rounded fraction, decide)."""
        if use is None:
            return []
        verdict = "VIOLATED" if kind in self.counts else "ok"
        return [f"  {what}: {verdict}, {which} at {100 * use:.1f}% of its robot's {key}"]


def _lambda_text(lam: np.ndarray) -> str:
    if not len(lam):
        return ""
    low = float(np.min(lam))
    return f" (min lambda_min {max(low, 0.0):.4g})" if np.isfinite(low) else " (no non-anchor)"


def _segment_point_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from each segment a[k]-b[k] (k, 2) to each point c[j] (j, 2): (k, j)."""
    ab = (b - a)[:, None, :]
    ac = c[None, :, :] - a[:, None, :]
    denom = np.einsum("kjd,kjd->kj", ab, ab)
    s = np.where(denom > 0, np.einsum("kjd,kjd->kj", ac, ab) / np.where(denom > 0, denom, 1), 0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(ac - s[..., None] * ab, axis=2)


def _pair_min_distance(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Closest approach of every robot pair during one step: (n, n) matrix.

    Robot i moves p0[i] -> p1[i] at constant velocity over the step; the relative position
    r(s) = (p0[i] - p0[j]) + s ((p1[i] - p1[j]) - (p0[i] - p0[j])) is minimised over s in [0, 1].
    """
    r0 = p0[:, None, :] - p0[None, :, :]
    r1 = p1[:, None, :] - p1[None, :, :]
    dv = r1 - r0
    a = np.sum(dv * dv, axis=2)
    b = np.sum(r0 * dv, axis=2)
    s = np.clip(np.divide(-b, a, out=np.zeros_like(a), where=a > 0), 0.0, 1.0)
    r = r0 + s[..., None] * dv
    return np.sqrt(np.sum(r * r, axis=2))


def _planned_mask(planned: np.ndarray | None, n: int) -> np.ndarray:
    """``planned`` as n booleans (all True when None); ``InputError`` on another shape."""
    if planned is None:
        return np.ones(n, dtype=bool)
    mask = np.asarray(planned)
    if mask.shape != (n,) or mask.dtype != bool:
        raise InputError(
            "planned", f"expected {n} booleans (one per robot), got shape {mask.shape} {mask.dtype}"
        )
    return mask


def planner_step_bound(
    scenario: Scenario, planner: str | None, options: Mapping[str, Any] | None = None
) -> float | None:
    """The longest step a plan of ``planner`` can make in ``scenario``: a roadmap planner's
    longest roadmap edge (the scenario's ``roadmap.max_edge``), a continuous planner's ``step``
    option (from ``options``, else its declared default); None for a planner that is not
    installed or declares no step."""
    from lcgp_gtsam.planning.registry import planners

    spec = planners().get(planner) if isinstance(planner, str) else None
    if spec is None:
        return None
    if spec.motion == "roadmap":
        return float(scenario.roadmap.max_edge)
    step = (options or {}).get("step")
    if step is None and spec.has_option("step"):
        step = spec.option("step").default
    if isinstance(step, bool) or not isinstance(step, int | float) or not step > 0:
        return None
    return float(step)


def on_roadmap_nodes(
    scenario: Scenario, trajectories: np.ndarray, planned: np.ndarray | None = None
) -> bool:
    """Whether every position of the (planned) robots is a node of the scenario's roadmap."""
    traj = trajectory_array(scenario, trajectories)
    sel = _planned_mask(planned, traj.shape[0])
    points = traj[sel].reshape(-1, traj.shape[2])
    if not len(points):
        return True
    dist, _ = cKDTree(build_roadmap(scenario).positions).query(points)
    return bool(np.all(dist <= POSITION_TOL))


def motion_to_check(
    scenario: Scenario,
    trajectories: np.ndarray,
    planner: str | None,
    options: Mapping[str, Any] | None = None,
    *,
    verified: bool,
    planned: np.ndarray | None = None,
) -> tuple[Motion, float | None]:
    """(motion model, longest step) to check trajectories against, for a plan that says it was
    made by ``planner`` with ``options``.

    ``verified`` (the plan's fingerprint reproduces planner and options): that planner's motion
    model and step (:func:`planner_step_bound`). Otherwise the claim is not trusted: roadmap
    motion when every position is a roadmap node, else continuous motion with steps no longer
    than the roadmap's longest edge, or than the claimed planner's step where that is shorter
    (a claim can only tighten the check).
    """
    from lcgp_gtsam.planning.registry import planners

    spec = planners().get(planner) if isinstance(planner, str) else None
    if verified and spec is not None:
        return spec.motion, planner_step_bound(scenario, planner, options)
    if on_roadmap_nodes(scenario, trajectories, planned):
        return "roadmap", float(scenario.roadmap.max_edge)
    bound = float(scenario.roadmap.max_edge)
    claimed = planner_step_bound(scenario, planner, options) if spec is not None else None
    return "continuous", bound if claimed is None else min(bound, claimed)


def _checked_input(scenario: Scenario, trajectories: object, motion: object) -> np.ndarray:
    """The arguments of ``check_trajectories`` validated: ``InputError`` naming the argument."""
    if not isinstance(scenario, Scenario):
        raise InputError("scenario", f"expected a Scenario, got {type(scenario).__name__}")
    if motion not in ("roadmap", "continuous"):
        raise InputError("motion", f"must be 'roadmap' or 'continuous', got {motion!r:.60}")
    return trajectory_array(scenario, trajectories)


def check_trajectories(
    scenario: Scenario,
    trajectories: np.ndarray,
    motion: Motion = "roadmap",
    planned: np.ndarray | None = None,
    max_step: float | None = None,
) -> CheckReport:
    """Verify (n, T, d) trajectories against ``scenario`` (see the module docstring).

    ``max_step``: no step may be longer (m; :func:`planner_step_bound` gives a planner's own
    step); None leaves the step length unbounded.

    ``planned`` (n booleans, the ``planned`` of a failed ``PlanResult``) restricts the check to
    those robots: the others have no trajectory (they wait at their starts), so their starts,
    goals, motions, collisions with them and their part of the network are not checked; the
    report lists them as ``unplanned``.
    """
    traj = _checked_input(scenario, trajectories, motion)
    n, T, _ = traj.shape
    names = scenario.robot_names
    sel = _planned_mask(planned, n)
    rep = CheckReport(
        scenario=scenario.name,
        motion=motion,
        timesteps=T,
        unplanned=tuple(names[i] for i in np.flatnonzero(~sel)),
        max_step=_checked_step(max_step),
    )
    add = rep.violations.append

    _check_endpoints(scenario, traj, sel, add)
    if motion == "roadmap" and T > 1:
        _check_roadmap_steps(scenario, traj, sel, add)
    rep.speed_use = _check_speeds(scenario, traj, sel, add)
    rep.accel_use = _check_accels(scenario, traj, sel, add)
    if rep.max_step is not None and T > 1:
        _check_step_length(scenario, traj, sel, rep.max_step, add)
    _check_bounds(scenario, traj, sel, add)
    _check_obstacles(scenario, traj, sel, add)
    _check_collisions(scenario, traj, sel, add)
    rep.lambda_min, rep.lc_ok = _check_lc(scenario, traj, sel, add)
    rep.violations.sort(key=lambda v: (v.t, v.kind))
    return rep


def _check_endpoints(
    scenario: Scenario, traj: np.ndarray, sel: np.ndarray, add: Callable[[Violation], None]
) -> None:
    """Every planned robot starts at its start and ends at its goal."""
    T = traj.shape[1]
    for i, r in enumerate(scenario.robots):
        if not sel[i]:
            continue
        if np.linalg.norm(traj[i, 0] - np.array(r.start)) > POSITION_TOL:
            add(
                Violation(
                    "start",
                    0,
                    (r.name,),
                    f"starts at {traj[i, 0].round(3).tolist()}, not at its start {list(r.start)}",
                )
            )
        if np.linalg.norm(traj[i, -1] - np.array(r.goal)) > POSITION_TOL:
            add(
                Violation(
                    "goal",
                    T - 1,
                    (r.name,),
                    f"ends at {traj[i, -1].round(3).tolist()}, not at its goal {list(r.goal)}",
                )
            )


def _check_roadmap_steps(
    scenario: Scenario, traj: np.ndarray, sel: np.ndarray, add: Callable[[Violation], None]
) -> None:
    """Roadmap motion: every position a roadmap node, every move a roadmap edge (or a wait)."""
    n, T, d = traj.shape
    names = scenario.robot_names
    rm = build_roadmap(scenario)
    tree = cKDTree(rm.positions)
    dist, node = tree.query(traj.reshape(-1, d))
    node = node.reshape(n, T)
    off = dist.reshape(n, T) > POSITION_TOL
    for i in map(int, np.flatnonzero(sel)):
        for t in range(T):
            if off[i, t]:
                add(Violation("teleport", t, (names[i],), "position is not a roadmap node"))
        for t in range(T - 1):
            u, v = node[i, t], node[i, t + 1]
            if not (off[i, t] or off[i, t + 1]) and u != v and not rm.graph.has_edge(u, v):
                jump = float(np.linalg.norm(traj[i, t + 1] - traj[i, t]))
                add(
                    Violation(
                        "teleport",
                        t,
                        (names[i],),
                        f"step {t}->{t + 1} jumps {jump:.2f} m between nodes that "
                        "share no roadmap edge",
                    )
                )


def _check_speeds(
    scenario: Scenario, traj: np.ndarray, sel: np.ndarray, add: Callable[[Violation], None]
) -> float | None:
    """No robot faster than its speed limit, at or between timesteps; returns the fastest
    step's speed over its robot's limit (None when no checked robot has a limit).

    A step moves at constant velocity along a straight segment, so the speed during step
    t -> t + 1 is its length over ``dt``, the same at every instant of the step; it may exceed
    the limit by a relative ``SPEED_RTOL`` plus ``POSITION_TOL`` metres (positions read back
    from a CSV). The limits are read from the scenario's fields here, not from the planners'
    helpers.
    """
    names = scenario.robot_names
    use: float | None = None
    for i in map(int, np.flatnonzero(sel)):
        robot = scenario.robots[i]
        limit = robot.max_speed if robot.max_speed is not None else scenario.max_speed
        if limit is None:
            continue
        bound = limit * scenario.dt
        steps = np.linalg.norm(np.diff(traj[i], axis=0), axis=1)
        use = max(use or 0.0, float(steps.max(initial=0.0)) / bound)
        for t in np.flatnonzero(steps > bound * (1 + SPEED_RTOL) + POSITION_TOL).tolist():
            speed = steps[t] / scenario.dt
            add(
                Violation(
                    "speed",
                    t,
                    (names[i],),
                    f"moves {steps[t]:.3f} m in step {t}->{t + 1}: {speed:.3f} m/s, "
                    f"above max_speed {limit:g} m/s (dt {scenario.dt:g} s)",
                )
            )
    return use


def _check_accels(
    scenario: Scenario, traj: np.ndarray, sel: np.ndarray, add: Callable[[Violation], None]
) -> float | None:
    """No robot accelerating harder than its acceleration limit; returns the hardest
    acceleration over its robot's limit (None when no checked robot has a limit).

    The velocity of step t -> t + 1 is its displacement over ``dt``; the robot starts and ends
    at rest. The acceleration at timestep t is the change of velocity there over ``dt``:
    ``|d_t - d_(t-1)| / dt**2`` with ``d_t`` the displacement of step t -> t + 1 (zero before
    the first step and after the last). Slack as for the speed.
    """
    names = scenario.robot_names
    dt = scenario.dt
    use: float | None = None
    for i in map(int, np.flatnonzero(sel)):
        robot = scenario.robots[i]
        limit = robot.max_accel if robot.max_accel is not None else scenario.max_accel
        if limit is None:
            continue
        bound = limit * dt * dt  # the largest change of displacement between two steps
        d = np.diff(traj[i], axis=0)
        rest = np.zeros((1, traj.shape[2]))
        change = np.linalg.norm(np.diff(np.vstack([rest, d, rest]), axis=0), axis=1)
        use = max(use or 0.0, float(change.max(initial=0.0)) / bound)
        for t in np.flatnonzero(change > bound * (1 + SPEED_RTOL) + 2 * POSITION_TOL).tolist():
            accel = change[t] / (dt * dt)
            add(
                Violation(
                    "accel",
                    t,
                    (names[i],),
                    f"changes velocity by {change[t] / dt:.3f} m/s at timestep {t}: "
                    f"{accel:.3f} m/s^2, above max_accel {limit:g} m/s^2 (dt {dt:g} s)",
                )
            )
    return use


def _checked_step(max_step: object) -> float | None:
    """``max_step`` as a positive float (None: unbounded); ``InputError`` otherwise."""
    if max_step is None:
        return None
    ok = isinstance(max_step, int | float) and not isinstance(max_step, bool)
    if not ok or not 0 < float(max_step) < np.inf:  # type: ignore[arg-type]
        raise InputError("max_step", f"must be a positive number or None, got {max_step!r:.60}")
    return float(max_step)  # type: ignore[arg-type]


def _check_step_length(
    scenario: Scenario,
    traj: np.ndarray,
    sel: np.ndarray,
    max_step: float,
    add: Callable[[Violation], None],
) -> None:
    """No move longer than ``max_step`` (within the position tolerance)."""
    names = scenario.robot_names
    length = np.linalg.norm(np.diff(traj, axis=1), axis=2)
    too_long = (length > max_step + POSITION_TOL) & sel[:, None]
    for i, t in zip(*np.nonzero(too_long), strict=True):
        add(
            Violation(
                "step",
                int(t),
                (names[i],),
                f"step {t}->{t + 1} moves {length[i, t]:.3f} m, more than the longest step "
                f"{max_step:g} m",
            )
        )


def _check_bounds(
    scenario: Scenario, traj: np.ndarray, sel: np.ndarray, add: Callable[[Violation], None]
) -> None:
    """Every position inside the bounds (within the clearance tolerance)."""
    names = scenario.robot_names
    lo = np.array([b[0] for b in scenario.bounds])
    hi = np.array([b[1] for b in scenario.bounds])
    outside = np.any((traj < lo - CLEARANCE_TOL) | (traj > hi + CLEARANCE_TOL), axis=2)
    outside &= sel[:, None]
    for i, t in zip(*np.nonzero(outside), strict=True):
        add(Violation("bounds", int(t), (names[i],), "outside the bounds"))


def _check_obstacles(
    scenario: Scenario, traj: np.ndarray, sel: np.ndarray, add: Callable[[Violation], None]
) -> None:
    """Exact discs and polygons against every step's segment (waits included)."""
    n, T, _ = traj.shape
    names = scenario.robot_names
    radius = scenario.robot_radius
    circles = scenario.circle_obstacles()
    polys = [shapely.Polygon(p) for ob in scenario.obstacles for p in ob.polygons()]
    steps_a = traj[:, :-1, :2].reshape(-1, 2) if T > 1 else traj[:, :, :2].reshape(-1, 2)
    steps_b = traj[:, 1:, :2].reshape(-1, 2) if T > 1 else steps_a
    n_steps = max(T - 1, 1)
    clearance = np.full(len(steps_a), np.inf)
    if len(circles):
        for k0 in range(0, len(steps_a), 512):
            sl = slice(k0, k0 + 512)
            dd = _segment_point_distance(steps_a[sl], steps_b[sl], circles[:, :2]) - circles[:, 2]
            clearance[sl] = dd.min(axis=1)
    if polys:
        lines = shapely.linestrings(np.stack([steps_a, steps_b + 1e-12], axis=1))
        for poly in polys:
            clearance = np.minimum(clearance, shapely.distance(poly, lines))
    clearance.reshape(n, n_steps)[~sel] = np.inf
    for k in np.flatnonzero(clearance < radius - CLEARANCE_TOL):
        i, t = divmod(int(k), n_steps)
        add(
            Violation(
                "obstacle",
                t,
                (names[i],),
                f"passes {max(clearance[k], 0):.3f} m from an obstacle (robot radius {radius:g})",
            )
        )


def _check_collisions(
    scenario: Scenario, traj: np.ndarray, sel: np.ndarray, add: Callable[[Violation], None]
) -> None:
    """Robot pairs apart by 2 x robot_radius at every timestep and along every step."""
    n, T, _ = traj.shape
    names = scenario.robot_names
    radius = scenario.robot_radius
    min_sep = 2 * radius
    iu = np.triu_indices(n, 1)
    both = sel[iu[0]] & sel[iu[1]]
    iu = (iu[0][both], iu[1][both])
    for t in range(max(T - 1, 1)):
        p0 = traj[:, t]
        p1 = traj[:, t + 1] if T > 1 else p0
        dmin = _pair_min_distance(p0, p1)[iu]
        for k in np.flatnonzero(dmin < min_sep - CLEARANCE_TOL):
            i, j = iu[0][k], iu[1][k]
            add(
                Violation(
                    "collision",
                    t,
                    (names[i], names[j]),
                    f"{dmin[k]:.3f} m apart during step {t}->{t + 1} (need {min_sep:g})",
                )
            )


def _check_lc(
    scenario: Scenario, traj: np.ndarray, sel: np.ndarray, add: Callable[[Violation], None]
) -> tuple[np.ndarray, np.ndarray]:
    """The LC at every timestep, from the GTSAM FIM (a timestep with coincident robots has no
    defined FIM: singular, so it violates every active bound). Returns lambda_min and the
    per-timestep verdicts."""
    T = traj.shape[1]
    anchors = scenario.anchors[sel]
    lam = np.full(T, np.inf)
    ok = np.ones(T, dtype=bool)
    c = scenario.constraints
    if not anchors.all():
        with single_threaded_blas():  # one eigendecomposition per timestep: see _blas_threads
            lam, trace_inv = fim_profile(
                traj[sel],
                anchors,
                scenario.sensing_radius,
                scenario.noise,
                method="gtsam",
                coincident="singular",
            )
        ok = c.satisfied_measures(lam, trace_inv)
        for t in np.flatnonzero(~ok).tolist():
            add(
                Violation(
                    "lc",
                    t,
                    (),
                    f"lambda_min = {lam[t]:.4g}, bound {c.e_bound}, A-bound {c.a_bound}",
                )
            )
    return lam, ok
