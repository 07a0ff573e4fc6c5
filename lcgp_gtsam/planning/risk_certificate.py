"""The risk certificate of a finished plan: an upper bound on P(any collision or intrusion).

Given the planned trajectories of the whole team, the deviation bound u_i,t of every robot at
every timestep (:mod:`lcgp_gtsam.planning.risk_deviation`, from the estimation covariance of
the *final* team network) and the plan's geometry, every way a run can collide or intrude is
covered by the events (docs/risk.md, section 3)

* ``obstacle (i, t)``, t >= 1: |d_i,t| > c_i,t, with c_i,t the obstacle clearance beyond r of
  the planned motions of i into and out of timestep t (between timesteps the deviation is
  (1 - s) d_t + s d_(t+1), never longer than the larger end, so a motion whose planned segment
  has clearance r + c keeps it whenever both ends' deviations are within c);
* ``separation (i, j, t)``: |d_i,t - d_j,t| > c_ij,t, c_ij,t the closest approach beyond 2 r of
  the two robots' planned motions into and out of t (the same argument on d_i - d_j).

The union bound over all of them, each with its Gaussian tail, is the certificate:

    P(any collision or intrusion) <= sum_events P(chi^2_D > c^2 / sd^2),

sd = u_i,t for an obstacle event (D = 2: obstacles are vertical prisms, only the horizontal
deviation counts), sd = sqrt(u_i^2 + u_j^2) (``pair_margin="rss"``: the two deviations not
negatively correlated) or u_i + u_j (``"sum"``: any correlation) for a pair (D the dimension).
Events with a large nominal clearance contribute nearly nothing, so the bound is far tighter
than a uniform split of delta over all (robot, timestep, pair) events. At t = 0 the team
stands at its starts (no event).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import chi2

from lcgp_gtsam.estimation.predicted_covariance import (
    block_sigma,
    filter_blocks_along,
    snapshot_blocks_along,
)
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.world import World
from lcgp_gtsam.planning.motion import closest_approach
from lcgp_gtsam.planning.risk_deviation import DeviationModel

#: Groups of events listed in a certificate's summary (largest first).
_SHOWN = 5


def estimation_sigma(
    scenario: Scenario, trajectories: np.ndarray, model: DeviationModel
) -> np.ndarray:
    """Worst-axis estimation sigma (n, T) of every robot of the planned team (anchors 0):
    the snapshot CRLB or the predicted iSAM2 filter covariance of the whole team."""
    traj = np.asarray(trajectories, dtype=float)
    n, T, d = traj.shape
    args = (traj, scenario.anchors, scenario.sensing_radius, scenario.noise)
    if model.estimator == "isam2":
        blocks = filter_blocks_along(*args, model.odometry_sigma)
    else:
        blocks = snapshot_blocks_along(*args)
    return block_sigma(blocks.reshape(n * T, d, d)).reshape(n, T)


def _tail(margin: np.ndarray, sd: np.ndarray, dof: int) -> np.ndarray:
    """P(|e| > margin) bound for a d-dimensional Gaussian e of worst-axis sigma ``sd``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(sd > 0, (np.maximum(margin, 0.0) / sd) ** 2, np.inf)
    p = chi2.sf(z, dof)
    p = np.where(sd > 0, p, np.where(margin >= 0, 0.0, 1.0))
    return np.where(np.isnan(p), 1.0, p)


def _around(per_step: np.ndarray) -> np.ndarray:
    """(..., T-1) per-step values -> (..., T-1) for timesteps 1..T-1: the min of the steps
    into and out of each timestep."""
    out = per_step.copy()
    out[..., :-1] = np.minimum(per_step[..., :-1], per_step[..., 1:])
    return out


@dataclass
class RiskCertificate:
    """The bound and where it comes from."""

    total: float
    obstacle: float
    separation: float
    #: the largest contributions, grouped per robot (obstacle) or pair (separation)
    groups: list[dict[str, Any]] = field(default_factory=list)
    #: (n, T) the deviation bounds u_i,t and the estimation sigmas s_i,t used
    deviation: np.ndarray | None = None
    estimate_sigma: np.ndarray | None = None

    def text(self, limit: int = 3) -> str:
        parts = [
            f"{g['kind']} {'-'.join(g['robots'])} {g['risk']:.3g} over {g['events']} "
            f"timestep(s) (t {g['t_first']}-{g['t_last']}; tightest: {g['margin_m']:.3g} m "
            f"beyond the radius, sd {g['sd_m']:.3g} m)"
            for g in self.groups[:limit]
        ]
        return "; ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        return {
            "bound": round_up(self.total),
            "obstacle": round_up(self.obstacle),
            "separation": round_up(self.separation),
            "largest": self.groups,
        }


def round_up(v: float) -> float | None:
    """A probability bound rounded up to 6 significant digits (None: infinite)."""
    if not np.isfinite(v):
        return None
    return float(f"{v * (1.0 + 2e-6):.6g}") if v > 0 else 0.0


def certify(
    scenario: Scenario,
    world: World,
    trajectories: np.ndarray,
    model: DeviationModel,
    pair_margin: str = "rss",
) -> RiskCertificate:
    """The certificate of a plan of the whole team (module docstring)."""
    from lcgp_gtsam.planning.risk import segment_clearance

    traj = np.asarray(trajectories, dtype=float)
    n, T, d = traj.shape
    names = scenario.robot_names
    anchors = scenario.anchors
    r = scenario.robot_radius
    s = estimation_sigma(scenario, traj, model)
    u = model.profile(s)
    u[anchors] = 0.0
    if T < 2:
        return RiskCertificate(0.0, 0.0, 0.0, [], u, s)
    # obstacles: per robot and step
    a = traj[:, :-1].reshape(-1, d)
    b = traj[:, 1:].reshape(-1, d)
    clear = segment_clearance(world, a, b).reshape(n, T - 1) - r
    c_obs = _around(clear)  # (n, T-1) for t = 1..T-1
    p_obs = _tail(c_obs, u[:, 1:], min(d, 2))
    groups: list[dict[str, Any]] = []

    def group(
        kind: str, robots: tuple[str, ...], p: np.ndarray, c: np.ndarray, sd: np.ndarray
    ) -> None:
        total = float(p.sum())
        if not total > 0:
            return
        live = np.flatnonzero(p > 0)
        k = int(np.argmax(p))
        groups.append(
            {
                "kind": kind,
                "robots": list(robots),
                "risk": round_up(total),
                "events": int(live.size),
                "t_first": int(live[0]) + 1,
                "t_last": int(live[-1]) + 1,
                "margin_m": round(float(c[k]), 6),
                "sd_m": round(float(sd[k]), 6) if np.isfinite(sd[k]) else float("inf"),
            }
        )

    for i in range(n):
        group("obstacle", (names[i],), p_obs[i], c_obs[i], u[i, 1:])
    # pairs
    p_sep_total = 0.0
    if n > 1:
        ii, jj = np.triu_indices(n, 1)
        dist = closest_approach(traj[ii, :-1], traj[ii, 1:], traj[jj, :-1], traj[jj, 1:])
        c_sep = _around(dist - 2.0 * r)
        ui, uj = u[ii, 1:], u[jj, 1:]
        sd = ui + uj if pair_margin == "sum" else np.sqrt(ui * ui + uj * uj)
        p_sep = _tail(c_sep, sd, d)
        p_sep_total = float(p_sep.sum())
        for k in range(len(ii)):
            group("separation", (names[ii[k]], names[jj[k]]), p_sep[k], c_sep[k], sd[k])
    groups.sort(key=lambda g: -(g["risk"] or 0.0))
    p_obs_total = float(p_obs.sum())
    return RiskCertificate(
        p_obs_total + p_sep_total, p_obs_total, p_sep_total, groups[:_SHOWN], u, s
    )


def goal_floor_events(
    scenario: Scenario,
    goals: np.ndarray,
    clearance: np.ndarray,
    motion_noise: float,
    pair_margin: str = "rss",
) -> list[tuple[tuple[int, ...], float, float]]:
    """The goal configuration's events at the last timestep of any plan, each with its
    margin beyond the radius and its tail at the least deviation any plan has there: the
    motion noise of the last step alone (it is independent of everything before, so the
    deviation's variance is at least its own; anchors 0). Every certificate contains these
    events with at least these tails (a smaller margin, a larger sd), so their sum is a
    lower bound on any plan's certificate: above delta, no plan can be certified."""
    g = np.asarray(goals, dtype=float)
    n, d = g.shape
    anchors = scenario.anchors
    r = scenario.robot_radius
    q = np.where(anchors, 0.0, float(motion_noise))
    out: list[tuple[tuple[int, ...], float, float]] = []
    c = np.asarray(clearance, dtype=float) - r
    p = _tail(c, q, min(d, 2))
    for k in np.flatnonzero(p > 0).tolist():
        out.append(((k,), float(c[k]), float(p[k])))
    for i in range(n):
        for j in range(i + 1, n):
            cij = float(np.linalg.norm(g[i] - g[j])) - 2 * r
            sd = q[i] + q[j] if pair_margin == "sum" else math.hypot(q[i], q[j])
            pij = float(_tail(np.array(cij), np.array(sd), d))
            if pij > 0:
                out.append(((i, j), cij, pij))
    return out
