"""The work of one study task, run on a worker: plan, check, evaluate every seed.

:func:`run_plan_task` is a pure function of its :class:`PlanTask` (plans and Monte Carlo
trials are seeded), so where it runs (this process, a worker process, a Dask worker) changes
nothing but the planning time. It writes no file: the caller stores what it returns.
:func:`outcome_columns` is the one definition of the metric columns of a study row and of a
Table I row (named as :mod:`lcgp_gtsam.io.columns` describes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lcgp_gtsam.io.plan_dir import TIMING_DECIMALS


@dataclass(frozen=True)
class PlanTask:
    """Plan one :class:`~lcgp_gtsam.study.grid.PlanConfig` and evaluate it for ``seeds``."""

    config: Any
    seeds: tuple[int, ...]
    trials: int
    paper_trials: int
    init: str


@dataclass
class PlanOutcome:
    """What a task returns: the plan, its check report text and one row of metrics per seed."""

    result: Any
    check_text: str
    rows: dict[int, dict[str, Any]] = field(default_factory=dict)


#: The metric columns of a row (:func:`outcome_columns`), in the order written.
METRIC_COLUMNS = (
    "success",
    "planning_time_s",
    "orderings",
    "timesteps",
    "ad_mean",
    "geometry_ok",
    "lc_violating_timesteps",
    "min_lambda_min",
    "reason",
    "ale_mean",
    "ale_ci95_low",
    "ale_ci95_high",
    "mle_mean",
    "mle_ci95_low",
    "mle_ci95_high",
    "variant_ale_mean",
    "variant_mle_mean",
    "availability_mean",
    "availability_ci95_low",
    "availability_ci95_high",
    "crlb_mean",
    "unlocalizable_timesteps",
    "trials",
)


def summary_stat(summary: dict[str, Any], key: str) -> dict[str, float]:
    """mean, ci95_low and ci95_high of ``summary[key]`` (NaN where missing)."""
    s = summary.get(key) or {}
    return {
        k: (float("nan") if s.get(k) is None else float(s[k]))
        for k in ("mean", "ci95_low", "ci95_high")
    }


def prioritized(planner: str) -> bool:
    """Whether ``planner`` plans robots one after another (and so reports orderings)."""
    from lcgp_gtsam.planning.registry import planners

    spec = planners().get(planner)
    return spec is not None and spec.prioritized


def outcome_columns(planner: str, res: Any, rep: Any, ev: Any, ev_paper: Any) -> dict[str, Any]:
    """The metric columns of one row: the plan ``res``, its check report ``rep``, its Monte
    Carlo evaluation ``ev`` and the paper-variant evaluation ``ev_paper`` (None when not run)."""
    row: dict[str, Any] = {
        "success": bool(res.success),
        # from the value as plan.json stores it, so that a resumed run (which reads plan.json)
        # writes the same table: rounding 0.1234499 to 4 places directly gives 0.1234, through
        # the stored 0.12345 it gives 0.1235
        "planning_time_s": round(round(res.timing["total"], TIMING_DECIMALS), 4),
        "orderings": res.orderings_tried if prioritized(planner) else None,
        "timesteps": res.num_timesteps,
        "ad_mean": round(float(res.path_lengths().mean()), 4) if res.success else float("nan"),
        "geometry_ok": rep.geometry_ok,
        "lc_violating_timesteps": rep.lc_violating_timesteps,
        "min_lambda_min": float(np.min(rep.lambda_min)) if len(rep.lambda_min) else float("nan"),
        "reason": res.reason or "",
    }
    for prefix, e in (("", ev), ("variant_", ev_paper)):
        for metric in ("ale", "mle"):
            st = summary_stat(e.summary, metric) if e is not None else summary_stat({}, metric)
            row[f"{prefix}{metric}_mean"] = st["mean"]
            if not prefix:
                row[f"{metric}_ci95_low"] = st["ci95_low"]
                row[f"{metric}_ci95_high"] = st["ci95_high"]
    # fraction of trial-timesteps localized: ALE/MLE leave the others out
    av = (
        summary_stat(ev.summary, "availability")
        if ev is not None
        else summary_stat({}, "availability")
    )
    row["availability_mean"] = av["mean"]
    row["availability_ci95_low"] = av["ci95_low"]
    row["availability_ci95_high"] = av["ci95_high"]
    row["crlb_mean"] = ev.summary["crlb_mean"] if ev is not None else float("nan")
    row["unlocalizable_timesteps"] = ev.summary["unlocalizable_timesteps"] if ev else None
    row["trials"] = ev.summary["trials"] if ev is not None else 0
    return row


def plan_config(config: Any) -> Any:
    """The ``PlanResult`` of a :class:`~lcgp_gtsam.study.grid.PlanConfig`."""
    from lcgp_gtsam.planning import plan

    return plan(config.scenario, config.planner, rules=config.rules, **dict(config.options))


def run_plan_task(task: PlanTask) -> PlanOutcome:
    """Plan, check and evaluate (serially: the parallelism is across tasks)."""
    from lcgp_gtsam.montecarlo import EvaluationSettings, evaluate
    from lcgp_gtsam.planning import get_planner
    from lcgp_gtsam.planning.trajectory_check import check_trajectories, planner_step_bound

    cfg = task.config
    res = plan_config(cfg)
    step = planner_step_bound(cfg.scenario, cfg.planner, res.info.get("options"))
    motion = get_planner(cfg.planner).motion
    rep = check_trajectories(cfg.scenario, res.trajectories, motion, max_step=step)
    outcome = PlanOutcome(result=res, check_text=rep.text(limit=50))
    for seed in task.seeds:
        ev = ev_paper = None
        if res.success and task.trials > 0:
            settings = EvaluationSettings(trials=task.trials, seed=seed, init=task.init)
            ev = evaluate(cfg.scenario, res.trajectories, settings)
            if task.paper_trials > 0:
                paper = EvaluationSettings.from_options(
                    settings, trials=task.paper_trials, paper_metrics=True
                )
                ev_paper = evaluate(cfg.scenario, res.trajectories, paper)
        outcome.rows[seed] = outcome_columns(cfg.planner, res, rep, ev, ev_paper)
    return outcome
