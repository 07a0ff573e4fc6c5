"""Reproduce the paper's Table I and figures: plan, check, evaluate every case and planner.

Built only on the public API (``plan``, ``check_trajectories``, ``evaluate``), so it doubles as
an example. Every (case, planner) gets its own plan directory with its evaluation, so any
number in the table can be traced to files; the table is rewritten after every row, so an
interrupted run keeps the rows it finished.

Layout of ``out``:

    table1.csv, table1.md     one row per case and planner, ours beside the paper's numbers
    sweep.csv                 case 3 planned by LCGP at several E-optimality bounds
    figures/*.png, *.gif      snapshots, MLE bars, lambda_min profiles, animation, trade-off
    case<k>/<planner>/        plan directory (scenario.yaml, trajectories.csv, plan.json,
                              check.txt) with evaluation/ and evaluation-paper/
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.plan_dir import PLAN, load_plan_result, write_plan
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.model.schema import load_scenario
from lcgp_gtsam.montecarlo import evaluate
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.result import TIMING_DECIMALS
from lcgp_gtsam.verify import check_trajectories

PLANNERS = ("lcgp", "astar", "rrt", "potential-field")
GRAPH_PLANNERS = ("lcgp", "astar")
CASE_FILES = {
    1: "case1-rectangle-6robots.yaml",
    2: "case2-curve-maze-8robots.yaml",
    3: "case3-adversarial1-8robots.yaml",
    4: "case4-adversarial1-12robots.yaml",
    5: "case5-adversarial1-20robots.yaml",
}
ENV = {1: "low", 2: "medium", 3: "high", 4: "high", 5: "high"}
DEFAULT_SWEEP = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


def paper_table() -> pd.DataFrame:
    """The paper's Table I (bundled as package data)."""
    with resources.files("lcgp_gtsam.data").joinpath("paper_table1.csv").open() as fh:
        return pd.read_csv(fh)


def default_scenario_dir() -> Path:
    """``data/scenarios`` of the working directory, else of the source checkout."""
    here = Path("data/scenarios")
    if here.is_dir():
        return here
    return Path(__file__).resolve().parent.parent / "data" / "scenarios"


@dataclass
class ReproduceResult:
    out: Path
    table: pd.DataFrame
    sweep: pd.DataFrame | None
    figures: list[Path] = field(default_factory=list)
    elapsed: float = 0.0


def _stat(summary: dict[str, Any], key: str) -> dict[str, float]:
    s = summary.get(key) or {}
    return {
        k: (float("nan") if s.get(k) is None else float(s[k]))
        for k in ("mean", "ci95_low", "ci95_high")
    }


def _row(case: int, scn: Scenario, planner: str, res, rep, ev, ev_paper) -> dict[str, Any]:
    row: dict[str, Any] = {
        "case": case,
        "robots": len(scn.robots),
        "env": ENV.get(case, ""),
        "planner": planner,
        "success": bool(res.success),
        # from the value as plan.json stores it, so that a resumed run (which reads plan.json)
        # writes the same table: rounding 0.1234499 to 4 places directly gives 0.1234, through
        # the stored 0.12345 it gives 0.1235
        "planning_time_s": round(round(res.timing["total"], TIMING_DECIMALS), 4),
        "orderings": res.orderings_tried if planner in GRAPH_PLANNERS + ("rrt",) else None,
        "timesteps": res.num_timesteps,
        "ad_m": round(float(res.path_lengths().mean()), 4) if res.success else float("nan"),
        "geometry_ok": rep.geometry_ok,
        "lc_violating_timesteps": rep.lc_violating_timesteps,
        "min_lambda_min": float(np.min(rep.lambda_min)) if len(rep.lambda_min) else float("nan"),
        "reason": res.reason or "",
    }
    for prefix, e in (("", ev), ("variant_", ev_paper)):
        for metric in ("ale", "mle"):
            st = _stat(e.summary, metric) if e is not None else _stat({}, metric)
            row[f"{prefix}{metric}_m"] = st["mean"]
            if not prefix:
                row[f"{metric}_ci95_low"] = st["ci95_low"]
                row[f"{metric}_ci95_high"] = st["ci95_high"]
    row["crlb_mean_m"] = ev.summary["crlb_mean"] if ev is not None else float("nan")
    row["unlocalizable_timesteps"] = ev.summary["unlocalizable_timesteps"] if ev else None
    row["trials"] = ev.summary["trials"] if ev is not None else 0
    return row


def _with_paper(table: pd.DataFrame) -> pd.DataFrame:
    paper = paper_table().rename(
        columns={
            "planning_time_s": "paper_time_s",
            "orderings": "paper_orderings",
            "ale_m": "paper_ale_m",
            "mle_m": "paper_mle_m",
            "ad_m": "paper_ad_m",
            "note": "paper_note",
        }
    )
    paper = paper.drop(columns=["robots", "env"])
    return table.merge(paper, on=["case", "planner"], how="left")


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if digits == 0:
        return str(int(v))
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def table_markdown(table: pd.DataFrame) -> str:
    """Table I as Markdown: ours (with 95% CIs) beside the paper's numbers."""
    head = (
        "| case | robots | env | planner | ok | time (s) | orderings | ALE (m) [95% CI] | "
        "MLE (m) [95% CI] | AD (m) | LC-viol. steps | unloc. steps | CRLB (m) | "
        "paper-variant ALE / MLE | paper: time / ord. / ALE / MLE / AD |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in table.to_dict("records"):
        ale = (
            f"{_fmt(r['ale_m'])} [{_fmt(r['ale_ci95_low'])}, {_fmt(r['ale_ci95_high'])}]"
            if r["success"]
            else "-"
        )
        mle = (
            f"{_fmt(r['mle_m'])} [{_fmt(r['mle_ci95_low'])}, {_fmt(r['mle_ci95_high'])}]"
            if r["success"]
            else "-"
        )
        paper = " / ".join(
            _fmt(r.get(k), dg)
            for k, dg in (
                ("paper_time_s", 3),
                ("paper_orderings", 0),
                ("paper_ale_m", 3),
                ("paper_mle_m", 3),
                ("paper_ad_m", 2),
            )
        )
        if isinstance(r.get("paper_note"), str) and r["paper_note"]:
            paper += f" ({r['paper_note']})"
        ok = "yes" if r["success"] else "no"
        lines.append(
            f"| {r['case']} | {r['robots']} | {r['env']} | {r['planner']} | {ok} | "
            f"{_fmt(r['planning_time_s'])} | {_fmt(r['orderings'], 0)} | {ale} | {mle} | "
            f"{_fmt(r['ad_m'], 2)} | {r['lc_violating_timesteps']} | "
            f"{_fmt(r['unlocalizable_timesteps'], 0)} | {_fmt(r['crlb_mean_m'])} | "
            f"{_fmt(r['variant_ale_m'])} / {_fmt(r['variant_mle_m'])} | {paper} |"
        )
    return "\n".join(lines) + "\n"


def _plan_case(
    scn: Scenario,
    planner: str,
    plan_dir: Path,
    source_text: str | None,
    *,
    trials: int,
    paper_trials: int,
    seed: int,
    workers: int,
    dask_address: str | None,
    plan_options: dict[str, Any],
    resume: bool = False,
):
    options = dict(plan_options) if planner in GRAPH_PLANNERS + ("rrt",) else {}
    if planner != "lcgp":
        options.pop("anchor_release", None)
    if resume and (plan_dir / PLAN).is_file():
        res = load_plan_result(plan_dir)
    else:
        res = plan(scn, planner, **options)
        write_plan(plan_dir, res, source_text)
    motion = "roadmap" if planner in GRAPH_PLANNERS else "continuous"
    rep = check_trajectories(scn, res.trajectories, motion)
    (plan_dir / "check.txt").write_text(rep.text(limit=50) + "\n")
    ev = ev_paper = None
    if res.success and trials > 0:
        ev = evaluate(
            scn,
            res.trajectories,
            trials=trials,
            seed=seed,
            workers=workers,
            dask_address=dask_address,
            out_dir=plan_dir / "evaluation",
            resume=resume,
        )
        if paper_trials > 0:
            ev_paper = evaluate(
                scn,
                res.trajectories,
                trials=paper_trials,
                seed=seed,
                workers=workers,
                dask_address=dask_address,
                paper_metrics=True,
                out_dir=plan_dir / "evaluation-paper",
                resume=resume,
            )
    return res, rep, ev, ev_paper


def run_sweep(
    scn: Scenario,
    out: Path,
    bounds: Sequence[float],
    *,
    trials: int,
    seed: int,
    workers: int,
    dask_address: str | None,
    max_orderings: int,
    log: Callable[[str], None],
    lcgp_options: dict[str, Any] | None = None,
) -> pd.DataFrame:
    """LCGP on one scenario at several E-optimality bounds; stops after the first failure."""
    rows = []
    for beta in bounds:
        s = scn.with_changes(
            constraints={"e_optimality": float(beta), "a_optimality": scn.constraints.a_bound}
        )
        res = plan(s, "lcgp", max_orderings=max_orderings, **(lcgp_options or {}))
        row: dict[str, Any] = {
            "bound": float(beta),
            "success": bool(res.success),
            "planning_time_s": round(res.timing["total"], 4),
            "orderings": res.orderings_tried,
            "reason": res.reason or "",
        }
        if res.success:
            d = out / f"beta-{beta:g}"
            write_plan(d, res)
            ev = evaluate(
                s,
                res.trajectories,
                trials=trials,
                seed=seed,
                workers=workers,
                dask_address=dask_address,
                out_dir=d / "evaluation",
            )
            for metric in ("ale", "mle", "ad"):
                st = _stat(ev.summary, metric)
                row[f"{metric}_mean"] = st["mean"]
                row[f"{metric}_ci_low"] = st["ci95_low"]
                row[f"{metric}_ci_high"] = st["ci95_high"]
            row["min_lambda_min"] = float(np.min(res.lambda_min))
        rows.append(row)
        log(
            f"  sweep beta={beta:g}: {'ok' if res.success else 'failed'} "
            f"({res.timing['total']:.2f} s)"
        )
        pd.DataFrame(rows).to_csv(out.parent / "sweep.csv", index=False)
        if not res.success:
            break
    return pd.DataFrame(rows)


def reproduce(
    out: str | Path,
    *,
    cases: Sequence[int] = (1, 2, 3, 4, 5),
    planners: Sequence[str] = PLANNERS,
    trials: int = 20,
    paper_trials: int | None = None,
    seed: int = 0,
    workers: int = 1,
    dask_address: str | None = None,
    scenario_dir: str | Path | None = None,
    sweep: Sequence[float] | None = DEFAULT_SWEEP,
    sweep_case: int | None = None,
    figures: bool = True,
    max_orderings: int = 10,
    order: str | None = "auto",
    anchor_release: int | str = "auto",
    resume: bool = False,
    log: Callable[[str], None] = print,
) -> ReproduceResult:
    """Plan, check and evaluate every case with every planner; write the table and figures.

    ``trials``: Monte Carlo trials per plan (ours); ``paper_trials``: trials of the paper's
    own variant (default trials // 4, at least 1; each is an ensemble of ten solves).
    ``order`` ("auto": ``localizable_order``; "file" or None: file order, the paper's rule) is
    used by every prioritized planner; ``anchor_release`` (LCGP only; "auto" or timesteps, 0 for
    the paper's unconstrained anchors) holds the anchors at their starts. The trade-off
    sweep runs on ``sweep_case`` (default: case 3 when it is included, else the first case).
    ``resume``: reuse plan directories already in ``out`` and complete their evaluations
    (finished Monte Carlo chunks are kept), so an interrupted run picks up where it stopped.
    """
    t_start = time.perf_counter()
    unknown = [c for c in cases if c not in CASE_FILES]
    if unknown:
        raise InputError("--cases", f"unknown case {unknown[0]} (choose from 1-5)")
    bad = [p for p in planners if p not in PLANNERS]
    if bad:
        raise InputError("--planners", f"unknown planner {bad[0]!r} ({', '.join(PLANNERS)})")
    if trials < 0:
        raise InputError("--trials", f"must be at least 0, got {trials}")
    paper_trials = max(1, trials // 4) if paper_trials is None else paper_trials
    if sweep_case is None:
        sweep_case = 3 if 3 in cases else (list(cases) or [3])[0]
    sdir = Path(scenario_dir) if scenario_dir else default_scenario_dir()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    results: dict[tuple[int, str], Any] = {}
    scenarios: dict[int, Scenario] = {}
    for case in cases:
        path = sdir / CASE_FILES[case]
        scn = load_scenario(path)
        scenarios[case] = scn
        plan_options: dict[str, Any] = {"max_orderings": max_orderings}
        if order is not None:
            plan_options["order"] = order
        for planner in planners:
            t0 = time.perf_counter()
            res, rep, ev, ev_paper = _plan_case(
                scn,
                planner,
                out / f"case{case}" / planner,
                path.read_text(),
                trials=trials,
                paper_trials=paper_trials,
                seed=seed,
                workers=workers,
                dask_address=dask_address,
                plan_options={**plan_options, "anchor_release": anchor_release},
                resume=resume,
            )
            results[(case, planner)] = res
            rows.append(_row(case, scn, planner, res, rep, ev, ev_paper))
            table = _with_paper(pd.DataFrame(rows))
            table.to_csv(out / "table1.csv", index=False)
            (out / "table1.md").write_text(table_markdown(table))
            status = "ok" if res.success else f"FAILED ({res.reason})"
            log(
                f"case {case} {planner:<16} {status}: plan {res.timing['total']:.2f} s, "
                f"LC-violating timesteps {rep.lc_violating_timesteps}, "
                f"{time.perf_counter() - t0:.1f} s with evaluation"
            )
    table = _with_paper(pd.DataFrame(rows))

    sweep_df = None
    if sweep and sweep_case in scenarios and "lcgp" in planners:
        log(f"trade-off sweep on case {sweep_case}")
        sweep_df = run_sweep(
            scenarios[sweep_case],
            out / "sweep",
            sweep,
            trials=trials,
            seed=seed,
            workers=workers,
            dask_address=dask_address,
            max_orderings=min(3, max_orderings),
            log=log,
            lcgp_options={"order": order, "anchor_release": anchor_release},
        )

    written: list[Path] = []
    if figures:
        written = make_figures(out, table, scenarios, results, sweep_df, sweep_case)
    return ReproduceResult(
        out=out, table=table, sweep=sweep_df, figures=written, elapsed=time.perf_counter() - t_start
    )


def make_figures(
    out: Path,
    table: pd.DataFrame,
    scenarios: dict[int, Scenario],
    results: dict[tuple[int, str], Any],
    sweep: pd.DataFrame | None,
    sweep_case: int,
) -> list[Path]:
    """Fig. 2-like snapshots, Fig. 3-like MLE bars, lambda_min profiles, a GIF, the trade-off."""
    from lcgp_gtsam.report import figures as fig

    fdir = out / "figures"
    fdir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    snap_case = 2 if (2, "lcgp") in results else next(iter(scenarios), None)
    if snap_case is not None and (snap_case, "lcgp") in results:
        res = results[(snap_case, "lcgp")]
        written.append(
            fig.snapshot_figure(
                scenarios[snap_case],
                res.trajectories,
                fdir / f"snapshots_case{snap_case}.png",
                title=f"LCGP, case {snap_case}",
            )
        )
        written.append(
            fig.animate_plan(
                scenarios[snap_case], res.trajectories, fdir / f"lcgp_case{snap_case}.gif"
            )
        )
    bars = table.rename(
        columns={"mle_m": "mle_mean", "mle_ci95_low": "mle_ci_low", "mle_ci95_high": "mle_ci_high"}
    )
    written.append(fig.mle_bar_chart(bars, fdir / "mle_by_case.png"))
    for case, scn in scenarios.items():
        profiles = {
            p: r.lambda_min
            for (c, p), r in results.items()
            if c == case and r.lambda_min is not None
        }
        written.append(
            fig.lambda_min_figure(
                scn.name,
                profiles,
                scn.constraints.e_bound,
                fdir / f"lambda_min_case{case}.png",
            )
        )
    if sweep is not None and len(sweep):
        refs = {}
        for p in ("astar", "rrt"):
            r = table[(table["case"] == sweep_case) & (table["planner"] == p)]
            if len(r) and bool(r["success"].iloc[0]):
                refs[p] = {
                    "mle_mean": float(r["mle_m"].iloc[0]),
                    "ad_mean": float(r["ad_m"].iloc[0]),
                }
        written.append(fig.tradeoff_figure(sweep, refs, fdir / f"tradeoff_case{sweep_case}.png"))
    return written
