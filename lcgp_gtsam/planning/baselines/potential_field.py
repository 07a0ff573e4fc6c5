"""Potential-field baseline with an E-optimality term, in the style of Le Ny & Chauviere (2018).

All robots move at once, one timestep per iteration, down the gradient of one potential:

    U = sum_i k_att ||x_i - g_i||                      attraction (conic: constant pull)
      + sum_i,obstacles U_rep(clearance)               repulsion from discs, polygons, bounds
      + sum_i<j U_rep(||x_i - x_j|| - 2 r)             repulsion between robots
      + k_lc * B(lambda_min(F(x)))                     localizability (E-optimality barrier)

with the classic repulsion U_rep(c) = k/2 (1/c - 1/c0)^2 for clearances c < c0 (Khatib) and the
barrier B(lam) = lam_act log(lam_act / lam) + lam - lam_act for lam < lam_act (zero above), whose
force (lam_act / lam - 1) grad lambda_min grows as lambda_min falls toward the bound. Its
gradient is exact: for the unit eigenvector v of lambda_min, d lambda / d x = v^T (dF/dx) v
(``lambda_min_gradient``), which is what Le Ny & Chauviere's E-optimality controller climbs.

Each robot moves along its force by ``step`` metres at most (less when the force is weaker than
the attraction alone, so the network settles into a minimum instead of dithering around it),
and a robot within one step of its goal snaps to it and stays. The original baseline had no
collision checks (docs/paper-cases.md); this one never penetrates anything: a move that is not
obstacle free (``World.segments_free``) or that comes closer than ``2 * robot_radius`` to
another robot's simultaneous move (``motion.closest_approach``) is halved a few times, then
dropped (the robot waits), which always leaves a collision-free step because the current
configuration is collision free.

A gradient method has no completeness: the plan fails with "stuck in a local minimum" when the
total distance to the goals has not improved for ``stall_window`` iterations, with
"iteration budget exhausted", or when the ``time_limit`` is reached (asked once per
iteration), and returns the partial trajectories. The paper reports exactly
that: success in the obstacle-free case 1, local minima in cases 2-5.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.linalg
import shapely

from lcgp_gtsam.estimation.fim import fim_numpy
from lcgp_gtsam.model.motion_limits import step_limits
from lcgp_gtsam.model.noise import RangeNoise
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.budget import TIME_LIMIT, Deadline
from lcgp_gtsam.planning.failure import FailureCause
from lcgp_gtsam.planning.motion import closest_approach
from lcgp_gtsam.planning.registry import OptionSpec, PlannerSpec
from lcgp_gtsam.planning.result import OrderingAttempt, PlanResult, lambda_min_profile

#: Clearances are floored here before 1/c terms, so a robot touching an inflated obstacle
#: (clearance 0, allowed) gets a large but finite push.
_MIN_CLEARANCE = 1e-3
#: lambda_min is floored here in the barrier, so a singular network gets a finite force.
_MIN_LAMBDA = 1e-6


def lambda_min_gradient(
    positions: np.ndarray, anchors: np.ndarray, sensing_radius: float, noise: RangeNoise
) -> tuple[float, np.ndarray]:
    """lambda_min(F) and its gradient with respect to every robot position, (n, d).

    F = sum over measured pairs of w(L) u u^T in the grounded rigidity-Laplacian layout
    (docs/localizability.md section 1). For a simple eigenvalue with unit eigenvector v (one
    d-block v_i per non-anchor, v_i = 0 for anchors) Hellmann-Feynman gives

        lambda = v^T F v = sum_pairs w(L) s^2,   s = u . a,   a = v_i - v_j,   delta = x_i - x_j,

    and with v held fixed, writing the weight's elasticity d log w / d log L as 2 - 2 gamma
    (gamma = 1 for a weight that does not depend on L, 2 for log-normal ranges),

        d(w s^2) / d delta = 2 w s / L (a - gamma s u),

    which adds to x_i and subtracts from x_j (anchors move too, so they get a gradient). The
    sensing horizon is a hard cutoff, so the gradient is that of the current measurement
    graph; it is undefined where lambda_min is repeated (any unit vector of its eigenspace is
    then used). Returns (inf, zeros) when there are no non-anchors.
    """
    pos = np.asarray(positions, dtype=float)
    anc = np.asarray(anchors, dtype=bool)
    n, d = pos.shape
    na = np.flatnonzero(~anc)
    if len(na) == 0:
        return float("inf"), np.zeros_like(pos)
    fim = fim_numpy(pos, anc, sensing_radius, noise)
    # only the smallest eigenpair is needed (several times cheaper than a full eigh)
    evals, evecs = scipy.linalg.eigh(fim, subset_by_index=[0, 0])
    lam = float(evals[0])
    v = np.zeros((n, d))
    v[na] = evecs[:, 0].reshape(len(na), d)
    delta = pos[:, None, :] - pos[None, :, :]  # (n, n, d)
    length = np.sqrt(np.einsum("ijk,ijk->ij", delta, delta))
    measured = (length < sensing_radius) & ~np.eye(n, dtype=bool)
    safe = np.where(measured, length, 1.0)
    u = delta / safe[..., None]
    a = v[:, None, :] - v[None, :, :]
    s = np.einsum("ijk,ijk->ij", u, a)
    coef = np.where(measured, 2.0 * noise.fisher_weight(safe) * s / safe, 0.0)
    gamma = 1.0 - 0.5 * noise.fisher_weight_elasticity(safe)  # w ~ L^(2 - 2 gamma) locally
    g = coef[..., None] * (a - gamma[..., None] * s[..., None] * u)  # g[i, j] = -g[j, i]
    return lam, g.sum(axis=1)


def _repulsion(clearance: np.ndarray, gain: float, influence: float) -> np.ndarray:
    """Magnitude -dU/dc of U = gain/2 (1/c - 1/c0)^2 for c < c0, zero beyond."""
    c = np.maximum(clearance, _MIN_CLEARANCE)
    return np.where(clearance < influence, gain * (1.0 / c - 1.0 / influence) / c**2, 0.0)


class _Field:
    """The forces of one scenario: obstacle geometry precomputed once, queries vectorized."""

    def __init__(self, scenario: Scenario, params: dict[str, float]) -> None:
        self.scenario = scenario
        self.p = params
        self.radius = scenario.robot_radius
        self.circles = scenario.circle_obstacles()
        self.polygons = [shapely.Polygon(pts) for ob in scenario.obstacles for pts in ob.polygons()]
        self.bounds = np.array(scenario.bounds, dtype=float)
        self.goals = scenario.goals
        self.anchors = scenario.anchors
        self.beta = scenario.constraints.e_bound

    def obstacle_force(self, x: np.ndarray) -> np.ndarray:
        """Repulsion from discs (exact), polygons (nearest points) and the bounding box."""
        gain, c0 = self.p["obstacle_gain"], self.p["obstacle_influence"]
        f = np.zeros_like(x)
        if len(self.circles):
            diff = x[:, None, :2] - self.circles[None, :, :2]  # (n, m, 2)
            dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
            clear = dist - self.circles[None, :, 2] - self.radius
            mag = _repulsion(clear, gain, c0) / np.maximum(dist, 1e-12)
            f[:, :2] += np.einsum("ij,ijk->ik", mag, diff)
        if self.polygons:
            pts = shapely.points(x[:, :2])
            lines = shapely.shortest_line(pts[:, None], np.array(self.polygons)[None, :])
            near = shapely.get_coordinates(lines).reshape(len(x), len(self.polygons), 2, 2)
            diff = near[:, :, 0, :] - near[:, :, 1, :]  # from the polygon to the robot
            dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
            mag = _repulsion(dist - self.radius, gain, c0) / np.maximum(dist, 1e-12)
            f[:, :2] += np.einsum("ij,ijk->ik", mag, diff)
        lo = x - self.bounds[:, 0] - self.radius
        hi = self.bounds[:, 1] - x - self.radius
        f += _repulsion(lo, gain, c0) - _repulsion(hi, gain, c0)
        return f

    def robot_force(self, x: np.ndarray) -> np.ndarray:
        n = len(x)
        diff = x[:, None, :] - x[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        other = ~np.eye(n, dtype=bool)
        clear = np.where(other, dist - 2.0 * self.radius, np.inf)
        mag = _repulsion(clear, self.p["robot_gain"], self.p["robot_influence"])
        mag = np.where(other, mag / np.maximum(dist, 1e-12), 0.0)
        return np.einsum("ij,ijk->ik", mag, diff)

    def lc_force(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """Barrier force k_lc (lam_act / lambda_min - 1) grad lambda_min below lam_act."""
        lam, grad = lambda_min_gradient(
            x, self.anchors, self.scenario.sensing_radius, self.scenario.noise
        )
        act = self.p["lc_activation"]
        if self.p["lc_gain"] == 0 or not np.isfinite(lam) or lam >= act:
            return np.zeros_like(x), lam
        return self.p["lc_gain"] * (act / max(lam, _MIN_LAMBDA) - 1.0) * grad, lam

    def total(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        to_goal = self.goals - x
        dist = np.linalg.norm(to_goal, axis=1, keepdims=True)
        attract = self.p["attraction"] * to_goal / np.maximum(dist, 1e-12)
        lc, lam = self.lc_force(x)
        return attract + self.obstacle_force(x) + self.robot_force(x) + lc, lam


def resolve_moves(
    world: World, x: np.ndarray, proposed: np.ndarray, min_separation: float, max_halvings: int
) -> np.ndarray:
    """Shrink the proposed simultaneous moves until none hits an obstacle or another robot.

    A robot in conflict has its move halved (``max_halvings`` times), then dropped. Dropping
    every move is always valid when ``x`` is collision free, and every round drops at least
    one robot once halving is exhausted, so this terminates.
    """
    n = len(x)
    move = proposed - x
    scale = np.ones(n)
    halvings = np.zeros(n, dtype=int)
    for _ in range(max_halvings + n + 1):
        new = np.where((scale == 1.0)[:, None], proposed, x + scale[:, None] * move)
        bad = ~world.segments_free(x, new)
        dist = closest_approach(x[:, None], new[:, None], x[None], new[None])
        np.fill_diagonal(dist, np.inf)
        bad |= (dist < min_separation).any(axis=1)
        bad &= scale > 0  # a robot that stays is never the one to blame
        if not bad.any():
            return new
        halvings[bad] += 1
        scale[bad] = np.where(halvings[bad] > max_halvings, 0.0, scale[bad] * 0.5)
    return x.copy()  # unreachable in practice; staying is always collision free


def plan_potential_field(
    scenario: Scenario,
    *,
    time_limit: float | None,
    step: float,
    attraction: float,
    obstacle_gain: float,
    obstacle_influence: float,
    robot_gain: float,
    robot_influence: float,
    lc_gain: float,
    lc_activation: float | None,
    max_iterations: int,
    stall_window: int,
    stall_tolerance: float,
    max_halvings: int,
) -> PlanResult:
    """Move all robots down the potential, one timestep per iteration, until all are home.

    ``step``: longest move per timestep (m; a robot's speed limit x ``dt`` lowers it for that
    robot). Gains: ``attraction`` (the pull's constant
    magnitude), ``obstacle_gain``/``obstacle_influence`` (repulsion and its range as clearance,
    m), ``robot_gain``/``robot_influence`` (the same between robot footprints), ``lc_gain`` and
    ``lc_activation`` (the E-optimality barrier acts below lambda_min = lc_activation; default
    4 x the scenario's E-optimality bound, 1.0 without one; ``lc_gain=0`` turns it off).
    Fails after ``max_iterations`` or when the summed distance to the goals has not improved by
    ``stall_tolerance`` m over ``stall_window`` iterations, or at the ``time_limit``. The field
    is simultaneous and deterministic: it has no planning order and nothing to seed. The
    defaults are in ``PLANNER_SPECS`` (``plan()`` passes every option).
    """
    deadline = Deadline(time_limit)
    t0 = time.perf_counter()
    world = World.from_scenario(scenario)
    beta = scenario.constraints.e_bound
    act = lc_activation if lc_activation is not None else (4.0 * beta if beta else 1.0)
    params: dict[str, Any] = {
        "step": step,
        "attraction": attraction,
        "obstacle_gain": obstacle_gain,
        "obstacle_influence": obstacle_influence,
        "robot_gain": robot_gain,
        "robot_influence": robot_influence,
        "lc_gain": lc_gain,
        "lc_activation": act,
        "max_iterations": max_iterations,
        "stall_window": stall_window,
        "stall_tolerance": stall_tolerance,
        "max_halvings": max_halvings,
    }
    field = _Field(scenario, params)
    t1 = time.perf_counter()

    goals = scenario.goals
    min_sep = 2.0 * scenario.robot_radius
    robot_step = np.minimum(step, step_limits(scenario))  # each robot's speed limit x dt
    x = scenario.starts.copy()
    path = [x.copy()]
    arrived = np.all(x == goals, axis=1)
    best = float(np.linalg.norm(goals - x, axis=1).sum())
    best_t = 0
    lc_active = 0
    shrunk = 0
    outcome: str | None = None
    t = 0
    while not arrived.all():
        if t >= max_iterations:
            outcome = "budget"
            break
        if deadline.expired():
            outcome = "time"
            break
        force, lam = field.total(x)
        lc_active += int(lam < act)
        norm = np.linalg.norm(force, axis=1)
        length = robot_step * np.minimum(1.0, norm / attraction)
        direction = force / np.maximum(norm, 1e-12)[:, None]
        proposed = x + length[:, None] * direction
        dist_goal = np.linalg.norm(goals - x, axis=1)
        snap = dist_goal <= robot_step
        proposed[snap] = goals[snap]
        proposed[arrived] = x[arrived]
        new = resolve_moves(world, x, proposed, min_sep, max_halvings)
        shrunk += int(np.any(np.abs(new - proposed) > 1e-12))
        x = new
        arrived = np.all(x == goals, axis=1)
        path.append(x.copy())
        t += 1
        total = float(np.linalg.norm(goals - x, axis=1).sum())
        if total < best - stall_tolerance:
            best, best_t = total, t
        elif t - best_t >= stall_window and not arrived.all():
            outcome = "stuck"
            break
    t2 = time.perf_counter()

    traj = np.stack(path, axis=1)  # (n, T + 1, d)
    names = scenario.robot_names
    remaining = np.linalg.norm(goals - x, axis=1)
    reason = None
    failed: str | None = None
    if outcome is not None:
        away = np.flatnonzero(~arrived)
        failed = names[int(away[np.argmax(remaining[away])])]
        # the farthest three by name, so the one-line reason stays short
        far = away[np.argsort(-remaining[away], kind="stable")][:3]
        who = f"{len(away)} robot(s), farthest " + ", ".join(
            f"{names[i]} ({remaining[i]:.2f} m)" for i in far
        )
        total = float(remaining.sum())
        if outcome == "stuck":
            reason = (
                f"stuck in a local minimum at t={t}: the total distance to the goals "
                f"({total:.2f} m) has not improved by {stall_tolerance:g} m in "
                f"{stall_window} iterations; not at their goals: {who}"
            )
        elif outcome == "time":
            reason = (
                f"{deadline.reason} at t={t} (total distance to the goals {total:.2f} m); "
                f"not at their goals: {who}"
            )
        else:
            reason = (
                f"iteration budget of {max_iterations} exhausted at t={t} (total "
                f"distance to the goals {total:.2f} m); not at their goals: {who}"
            )
    attempt = OrderingAttempt(
        order=names,
        success=outcome is None,
        failed_robot=failed,
        failed_timestep=t if outcome is not None else None,
        reason=reason,
        cause=_OUTCOME_CAUSE.get(outcome) if outcome is not None else None,
        search_time=t2 - t1,
        robots_planned=len(names),
    )
    planned = np.ones(len(names), dtype=bool)
    return PlanResult(
        planner="potential-field",
        scenario=scenario,
        success=outcome is None,
        trajectories=traj,
        planned=planned,
        attempts=[attempt],
        timing={"setup": t1 - t0, "search": t2 - t1, "total": t2 - t0},
        reason=reason,
        lambda_min=lambda_min_profile(scenario, traj, planned),
        info={
            "potential_field": params,
            "search": {
                "iterations": t,
                "lc_active_iterations": lc_active,
                "shrunk_iterations": shrunk,
                "arrived": int(arrived.sum()),
            },
        },
    )


#: The failure cause of each way the field stops short of the goals.
_OUTCOME_CAUSE = {
    "time": FailureCause.TIME_LIMIT,
    "budget": FailureCause.ITERATION_LIMIT,
    "stuck": FailureCause.LOCAL_MINIMUM,
}

PLANNER_SPECS = (
    PlannerSpec(
        name="potential-field",
        function=plan_potential_field,
        motion="continuous",
        prioritized=False,
        options=(
            TIME_LIMIT,
            OptionSpec("step", float, 1.0, help="longest move per timestep (m)", above=0.0),
            OptionSpec("attraction", float, 1.0, help="constant pull toward the goal", above=0.0),
            OptionSpec("obstacle_gain", float, 0.5, help="obstacle repulsion gain", minimum=0.0),
            OptionSpec(
                "obstacle_influence",
                float,
                1.5,
                help="clearance (m) below which obstacles repel",
                above=0.0,
            ),
            OptionSpec("robot_gain", float, 0.1, help="robot-robot repulsion gain", minimum=0.0),
            OptionSpec(
                "robot_influence",
                float,
                0.6,
                help="footprint clearance (m) below which robots repel each other",
                above=0.0,
            ),
            OptionSpec(
                "lc_gain", float, 1.0, help="E-optimality barrier gain (0: off)", minimum=0.0
            ),
            OptionSpec(
                "lc_activation",
                float,
                None,
                help="lambda_min below which the barrier acts (None: 4 x the scenario's "
                "E-bound, 1.0 without one)",
                nullable=True,
                above=0.0,
            ),
            OptionSpec("max_iterations", int, 500, help="iteration budget", minimum=0),
            OptionSpec(
                "stall_window",
                int,
                20,
                help="iterations without progress that count as a local minimum",
                minimum=1,
            ),
            OptionSpec(
                "stall_tolerance",
                float,
                0.1,
                help="progress (m of summed distance to the goals) that resets the stall count",
                minimum=0.0,
            ),
            OptionSpec(
                "max_halvings",
                int,
                3,
                help="halvings of a conflicting move before the robot waits instead",
                minimum=0,
            ),
        ),
        description="all robots at once down a potential with an E-optimality barrier "
        "(Le Ny & Chauviere style); no completeness",
    ),
)
