"""Receding-horizon replanning during a closed-loop run.

When a replan is due at timestep t - every ``every`` timesteps (t = every, 2 every, ...), or
when some non-anchor's estimate is farther than ``on_deviation`` metres from its planned
position at t - the team plans the rest of its motion again, from where it believes it is: the
scenario with every non-anchor's start replaced by its current estimate and every anchor's by
its known position (``dataclasses.replace``), the same goals, through
:func:`lcgp_gtsam.planning.plan` with the same planner and options, but one: a replan continues
a motion that has already started, so the anchors are held at its start only for what is left of
the original plan's hold, ``anchor_release = max(0, R - t)`` with ``R`` the original plan's
release time in timesteps (``ReplanPolicy.anchor_release``; for planners with that option).
Holding them for the full ``R`` again, as a fresh plan does, delays every robot by up to ``R``
timesteps at each replan: replanning every ``K <= R`` timesteps then makes no progress at all
until the replans stop, and the team loiters in its transitional configurations, where the LC is
weakest, for twice as long. A plan made with a risk bound is replanned with the same bound and
margin options, and with the deviation model of the team that executes it (its estimator,
odometry, controller, gain and motion noise: ``executing_team_options``), so that each new
plan's margins are those of the executing team; where the planner takes the start's own
estimation error (``start_sigma``), the planning layer's ``replan_options`` gives it from the
estimates. On success the new plan replaces the remaining one (its first configuration is
timestep t); a failed replan (no plan, or a start the planner refuses) keeps the old plan.
Replans are made only while t is within the original plan's duration (t < T - 1), so that a run
ends even when every new plan is longer than the replanning period. Every replan is recorded
with its trigger, planning time and outcome. Planning times are wall-clock measurements: they
are the one output that differs between otherwise identical runs.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lcgp_gtsam.errors import LCGPError
from lcgp_gtsam.model.scenario import Scenario

TRIGGERS: tuple[str, ...] = ("every", "deviation")

#: The planner options that describe the team executing a risk-bounded plan (its deviation
#: model) and the execution setting each one takes: a replan's margins are those of the team
#: as it really executes, whatever the original plan assumed.
TEAM_OPTIONS: tuple[tuple[str, str], ...] = (
    ("risk_estimator", "estimator"),
    ("odometry_sigma", "odometry_sigma"),
    ("controller", "controller"),
    ("gain", "gain"),
    ("motion_noise", "motion_noise"),
)


def executing_team_options(
    declared: Callable[[str], bool], options: dict[str, Any], team: dict[str, Any]
) -> dict[str, Any]:
    """The replan options of a plan made with ``options``: unchanged unless they ask for a
    risk bound (``risk`` not None), then with every option of :data:`TEAM_OPTIONS` that the
    planner declares (``declared(name)`` true) set from ``team`` (the execution's estimator,
    odometry sigma, controller, gain and motion noise; the gain only for the tracking
    controller, ``odometry_sigma`` only for isam2)."""
    out = dict(options)
    if options.get("risk") is None:
        return out
    for option, setting in TEAM_OPTIONS:
        if not declared(option) or setting not in team:
            continue
        if option == "gain" and team.get("controller") != "tracking":
            continue
        if option == "odometry_sigma" and team.get("estimator") != "isam2":
            continue
        out[option] = team[setting]
    return out


@dataclass(frozen=True)
class ReplanPolicy:
    """When to replan (``every`` timesteps, ``on_deviation`` metres; None: never) and with
    which planner and options."""

    every: int | None
    on_deviation: float | None
    planner: str
    options: dict[str, Any] = field(default_factory=dict)
    #: The original plan's anchor release time in timesteps (None: the planner has no
    #: ``anchor_release`` option).
    anchor_release: int | None = None
    #: Whether the planner takes ``start_sigma`` (the start's own estimation error).
    start_sigma: bool = False

    def options_at(self, t: int) -> dict[str, Any]:
        """The planner options of a replan at timestep ``t``."""
        if self.anchor_release is None:
            return dict(self.options)
        return {**self.options, "anchor_release": max(0, self.anchor_release - t)}


@dataclass(frozen=True)
class Replan:
    """One replan: timestep, trigger (``every`` or ``deviation``), planning seconds, whether
    it gave a plan, and why not (empty on success); the new plan's timesteps (0 without)."""

    t: int
    trigger: str
    seconds: float
    success: bool
    reason: str = ""
    timesteps: int = 0


def replan_due(
    policy: ReplanPolicy, t: int, estimates: np.ndarray, planned: np.ndarray
) -> str | None:
    """The trigger of a replan due at timestep ``t`` (> 0), or None. ``estimates`` and
    ``planned`` (m, d): the non-anchors' estimates and planned positions at t."""
    if t <= 0:
        return None
    if policy.every is not None and t % policy.every == 0:
        return "every"
    if policy.on_deviation is not None and estimates.shape[0]:
        deviation = np.sqrt(np.sum((estimates - planned) ** 2, axis=1))
        if float(deviation.max()) > policy.on_deviation:
            return "deviation"
    return None


def replan_from(
    policy: ReplanPolicy, scenario: Scenario, belief: np.ndarray, t: int, trigger: str
) -> tuple[np.ndarray | None, Replan]:
    """Plan again from ``belief`` (n, d): the new (T', n, d) positions (None on failure) and
    the record of the replan."""
    from lcgp_gtsam.planning.api import plan

    robots = tuple(
        dataclasses.replace(r, start=tuple(float(v) for v in belief[i]))
        for i, r in enumerate(scenario.robots)
    )
    restarted = dataclasses.replace(scenario, robots=robots)
    began = time.perf_counter()
    try:
        options = policy.options_at(t)
        if policy.start_sigma and options.get("risk") is not None:
            options = _from_estimates(options, restarted, belief)
        result = plan(restarted, policy.planner, **options)
    except LCGPError as exc:  # InputError too: e.g. an estimate inside an obstacle
        seconds = time.perf_counter() - began
        return None, Replan(t, trigger, seconds, False, str(exc).splitlines()[0])
    seconds = time.perf_counter() - began
    if not result.success:
        return None, Replan(t, trigger, seconds, False, str(result.reason or "no plan"))
    new = np.ascontiguousarray(np.transpose(result.trajectories, (1, 0, 2)), dtype=float)
    return new, Replan(t, trigger, seconds, True, timesteps=int(new.shape[0]))


def _from_estimates(options: dict[str, Any], scenario: Scenario, belief: np.ndarray) -> dict:
    """A risk replan's options from the team's estimates: the planning layer's
    ``replan_options`` (the start's estimation error as ``start_sigma``, from the CRLB at
    the estimates), where the planning layer provides it; else the options unchanged."""
    from lcgp_gtsam.planning import risk

    make = getattr(risk, "replan_options", None)
    return dict(options) if make is None else dict(make(options, scenario, belief))
