"""Reproduce the paper's Table I and figures: plan, check, evaluate every case and planner.

Built only on the public API (``plan``, ``check_trajectories``, ``evaluate``), so it doubles as
an example. Every (case, planner) gets its own plan directory with its evaluation, so any
number in the table can be traced to files; the table is rewritten after every row, so an
interrupted run keeps the rows it finished. The paper's cases are the bundled ones
(``model.bundled``), so it runs from any folder; the planners, their motion models and which
of them report orderings come from the planner registry.

It is a study (``lcgp_gtsam.study``) with its own files: every plan is made first, on local
worker processes or on a Dask cluster when asked (``plan_all``; plans are deterministic, so
the table does not depend on where they ran, planning times aside), then each plan is checked
and evaluated in table order, the trials on the same workers or cluster.

Layout of ``out``:

    table1.csv, table1.md     one row per case and planner, ours beside the paper's numbers
    tradeoff.csv              case 3 planned by LCGP at several E-optimality bounds
    tradeoff/beta-<b>/        the plan directory of each bound, with its evaluation/
    figures/*.png, *.gif      snapshots, MLE bars, lambda_min profiles, animation, trade-off
                              (*.pdf with figure_style="paper", or figure_format's type)
    case<k>/<planner>/        plan directory (scenario.yaml, trajectories.csv, plan.json,
                              check.txt) with evaluation/ and evaluation-paper/
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.evaluation_dir import EVALUATION, PAPER_EVALUATION, evaluate_into
from lcgp_gtsam.io.plan_dir import CHECK_TXT, FIGURES, PLAN, load_plan_result, write_plan
from lcgp_gtsam.model.bundled import (
    PAPER_CASE_ENVIRONMENTS,
    PAPER_CASES,
    data_files,
    paper_case_file,
)
from lcgp_gtsam.model.scenario import Scenario, parse_scenario
from lcgp_gtsam.planning import get_planner, plan
from lcgp_gtsam.planning.registry import planners as registered_planners
from lcgp_gtsam.planning.registry import rules_preset
from lcgp_gtsam.planning.trajectory_check import check_trajectories
from lcgp_gtsam.report.style import FIGURE_FORMATS
from lcgp_gtsam.study.dispatch import run_tasks
from lcgp_gtsam.study.tasks import outcome_columns, summary_stat

#: E-optimality bounds of the case-3 trade-off study.
DEFAULT_TRADEOFF = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


def paper_table() -> pd.DataFrame:
    """The paper's Table I (bundled as package data)."""
    with data_files().joinpath("paper_table1.csv").open() as fh:
        return pd.read_csv(fh)


def case_text(case: int, scenario_dir: str | Path | None = None) -> tuple[str, str]:
    """(YAML text, source name) of paper case ``case``: the bundled file, or the file of the
    same name in ``scenario_dir``."""
    name = f"{PAPER_CASES[case]}.yaml"
    if scenario_dir is None:
        return paper_case_file(case).read_text(encoding="utf-8"), name
    path = Path(scenario_dir) / name
    if not path.is_file():
        raise InputError("--scenarios", f"{scenario_dir} has no {name}")
    return path.read_text(encoding="utf-8"), str(path)


@dataclass
class ReproduceResult:
    out: Path
    table: pd.DataFrame
    tradeoff: pd.DataFrame | None
    figures: list[Path] = field(default_factory=list)
    elapsed: float = 0.0


def _row(case: int, scn: Scenario, planner: str, res, rep, ev, ev_paper) -> dict[str, Any]:
    row: dict[str, Any] = {
        "case": case,
        "robots": len(scn.robots),
        "env": PAPER_CASE_ENVIRONMENTS.get(case, ""),
        "planner": planner,
    }
    return {**row, **outcome_columns(planner, res, rep, ev, ev_paper)}


def _with_paper(table: pd.DataFrame) -> pd.DataFrame:
    paper = paper_table().rename(
        columns={
            "planning_time_s": "paper_time_s",
            "orderings": "paper_orderings",
            "ale_m": "paper_ale_mean",
            "mle_m": "paper_mle_mean",
            "ad_m": "paper_ad_mean",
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
        "MLE (m) [95% CI] | avail. | AD (m) | LC-viol. steps | unloc. steps | CRLB (m) | "
        "paper-variant ALE / MLE | paper: time / ord. / ALE / MLE / AD |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in table.to_dict("records"):
        ale = (
            f"{_fmt(r['ale_mean'])} [{_fmt(r['ale_ci95_low'])}, {_fmt(r['ale_ci95_high'])}]"
            if r["success"]
            else "-"
        )
        mle = (
            f"{_fmt(r['mle_mean'])} [{_fmt(r['mle_ci95_low'])}, {_fmt(r['mle_ci95_high'])}]"
            if r["success"]
            else "-"
        )
        paper = " / ".join(
            _fmt(r.get(k), dg)
            for k, dg in (
                ("paper_time_s", 3),
                ("paper_orderings", 0),
                ("paper_ale_mean", 3),
                ("paper_mle_mean", 3),
                ("paper_ad_mean", 2),
            )
        )
        if isinstance(r.get("paper_note"), str) and r["paper_note"]:
            paper += f" ({r['paper_note']})"
        ok = "yes" if r["success"] else "no"
        lines.append(
            f"| {r['case']} | {r['robots']} | {r['env']} | {r['planner']} | {ok} | "
            f"{_fmt(r['planning_time_s'])} | {_fmt(r['orderings'], 0)} | {ale} | {mle} | "
            f"{_fmt(r.get('availability_mean')) if r['success'] else '-'} | "
            f"{_fmt(r['ad_mean'], 2)} | {r['lc_violating_timesteps']} | "
            f"{_fmt(r['unlocalizable_timesteps'], 0)} | {_fmt(r['crlb_mean'])} | "
            f"{_fmt(r['variant_ale_mean'])} / {_fmt(r['variant_mle_mean'])} | {paper} |"
        )
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class PlanJob:
    """One plan of the study: what a worker needs to run ``plan`` (see :func:`plan_job`)."""

    scenario: Scenario
    planner: str
    rules: str
    options: tuple[tuple[str, Any], ...]


def plan_job(job: PlanJob) -> Any:
    """The ``PlanResult`` of ``job`` (runs here, in a worker process or on a Dask worker)."""
    return plan(job.scenario, job.planner, rules=job.rules, **dict(job.options))


def plan_all(
    jobs: Sequence[PlanJob],
    *,
    workers: int = 1,
    client: Any = None,
    done: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """Every job's ``PlanResult`` in job order, planned on ``client`` (Dask), on ``workers``
    local processes or here; ``done(k, result)`` is called as each plan finishes."""
    results: list[Any] = [None] * len(jobs)
    finished = run_tasks(plan_job, jobs, workers=workers, client=client)
    try:
        for k, res in finished:
            results[k] = res
            if done is not None:
                done(k, res)
    finally:
        close = getattr(finished, "close", None)
        if close is not None:
            close()
    return results


def _options_for(planner: str, plan_options: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    # each planner gets the options it takes (anchor_release is LCGP's, order is not the
    # potential field's, ...)
    spec = get_planner(planner, field="--planners")
    return tuple((k, v) for k, v in plan_options.items() if spec.has_option(k))


def _check_and_evaluate(
    scn: Scenario,
    planner: str,
    res: Any,
    plan_dir: Path,
    *,
    trials: int,
    paper_trials: int,
    seed: int,
    workers: int,
    dask: Any,
    resume: bool = False,
    solver: str = "gtsam",
):
    rep = check_trajectories(scn, res.trajectories, get_planner(planner).motion)
    (plan_dir / CHECK_TXT).write_text(rep.text(limit=50) + "\n")
    ev = ev_paper = None
    if res.success and trials > 0:
        ev = evaluate_into(
            plan_dir / EVALUATION,
            scn,
            res.trajectories,
            trials=trials,
            seed=seed,
            workers=workers,
            dask=dask,
            resume=resume,
            solver=solver,
        )
        if paper_trials > 0:
            ev_paper = evaluate_into(
                plan_dir / PAPER_EVALUATION,
                scn,
                res.trajectories,
                trials=paper_trials,
                seed=seed,
                workers=workers,
                dask=dask,
                paper_metrics=True,
                resume=resume,
                solver=solver,
            )
    return rep, ev, ev_paper


def run_tradeoff(
    scn: Scenario,
    out: Path,
    bounds: Sequence[float],
    *,
    trials: int,
    seed: int,
    workers: int,
    dask_address: Any = None,
    max_orderings: int,
    log: Callable[[str], None],
    lcgp_options: dict[str, Any] | None = None,
    solver: str = "gtsam",
) -> pd.DataFrame:
    """LCGP on one scenario at several E-optimality bounds (the localizability / distance
    trade-off); the table stops at the first failure. Plans go to ``out/beta-<b>``, the table
    to ``tradeoff.csv`` beside ``out``. The bounds are planned at once (on ``workers``
    processes, or on Dask: ``dask_address`` is an address or a ``Client``), then evaluated in
    order; plans are deterministic, so this gives the table a bound-by-bound run gives."""
    options = {"max_orderings": max_orderings, **(lcgp_options or {})}
    rules = options.pop("rules", "default")
    scenarios = [
        scn.with_changes(
            constraints={"e_optimality": float(beta), "a_optimality": scn.constraints.a_bound}
        )
        for beta in bounds
    ]
    jobs = [PlanJob(s, "lcgp", rules, tuple(options.items())) for s in scenarios]
    client, owned = _client(dask_address)
    try:
        results = plan_all(jobs, workers=workers, client=client)
        rows = []
        for beta, s, res in zip(bounds, scenarios, results, strict=True):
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
                ev = evaluate_into(
                    d / EVALUATION,
                    s,
                    res.trajectories,
                    trials=trials,
                    seed=seed,
                    workers=workers,
                    dask=client,
                    solver=solver,
                )
                for metric in ("ale", "mle", "ad"):
                    st = summary_stat(ev.summary, metric)
                    row[f"{metric}_mean"] = st["mean"]
                    row[f"{metric}_ci95_low"] = st["ci95_low"]
                    row[f"{metric}_ci95_high"] = st["ci95_high"]
                if res.lambda_min is not None:
                    row["min_lambda_min"] = float(np.min(res.lambda_min))
                row["trials"] = int(ev.summary["trials"])
            rows.append(row)
            log(
                f"  trade-off beta={beta:g}: {'ok' if res.success else 'failed'} "
                f"({res.timing['total']:.2f} s)"
            )
            pd.DataFrame(rows).to_csv(out.parent / "tradeoff.csv", index=False)
            if not res.success:
                break
    finally:
        if owned:
            client.close()
    return pd.DataFrame(rows)


def _client(dask: Any) -> tuple[Any, bool]:
    """(client or None, whether this call opened it) for an address, a Client or None."""
    from lcgp_gtsam.montecarlo.executors import dask_client

    return dask_client(dask) if dask is not None else (None, False)


def reproduce(
    out: str | Path,
    *,
    cases: Sequence[int] = tuple(PAPER_CASES),
    planners: Sequence[str] | None = None,
    trials: int = 20,
    paper_trials: int | None = None,
    seed: int = 0,
    workers: int = 1,
    dask_address: Any = None,
    scenario_dir: str | Path | None = None,
    tradeoff: Sequence[float] | None = DEFAULT_TRADEOFF,
    tradeoff_case: int | None = None,
    figures: bool = True,
    max_orderings: int = 10,
    order: str | None = None,
    anchor_release: int | str | None = None,
    rules: str = "default",
    resume: bool = False,
    solver: str = "gtsam",
    figure_style: str = "screen",
    figure_format: str | None = None,
    log: Callable[[str], None] = print,
) -> ReproduceResult:
    """Plan, check and evaluate every case with every planner; write the table and figures.

    ``planners``: names of registered planners (default: every registered planner).
    ``trials``: Monte Carlo trials per plan (ours); ``paper_trials``: trials of the paper's
    own variant (default trials // 4, at least 1; each is an ensemble of ten solves).
    ``order`` ("auto" or "file") and ``anchor_release`` ("auto" or timesteps) go to the
    planners that take them; None leaves each planner's default ("auto" for both), or the
    preset's: ``rules="paper"`` is file order and anchor release 0 (see ``plan``).
    ``scenario_dir``: a folder holding the case files (default: the bundled ones). The
    trade-off study runs on ``tradeoff_case`` (default: case 3 when it is included, else the
    first case). ``resume``: reuse plan directories already in ``out`` and complete their
    evaluations (finished Monte Carlo chunks are kept), so an interrupted run picks up where
    it stopped. ``solver``: the Monte Carlo MAP solver of every evaluation, "gtsam" (the
    reference) or "batched" (see ``evaluate``). ``figure_style``: "screen" (PNGs) or "paper"
    (serif PDFs at a paper's column width, :mod:`lcgp_gtsam.report.style`); ``figure_format``:
    "png", "pdf" or "svg" instead of the style's file type; the animation is a GIF either way.

    Where it runs: every plan first (``workers`` > 1: that many local processes; otherwise
    one after the other here), then the evaluations, their trials on ``workers`` processes.
    ``dask_address``: a Dask scheduler address or a ``dask.distributed.Client``; plans and
    trials then run on that cluster. The table is the same wherever it ran, planning times
    aside (measured where each plan ran, so under the load of the plans running beside it).
    """
    t_start = time.perf_counter()
    if figures:
        from lcgp_gtsam.report.style import get_style

        get_style(figure_style, "figure_style")  # refused before any planning
        if figure_format is not None and figure_format not in FIGURE_FORMATS:
            choices = ", ".join(FIGURE_FORMATS)
            raise InputError("figure_format", f"expected one of {choices}, got {figure_format!r}")
    unknown = [c for c in cases if c not in PAPER_CASES]
    if unknown:
        raise InputError(
            "--cases",
            f"unknown case {unknown[0]} (choose from {', '.join(map(str, PAPER_CASES))})",
        )
    planners = list(planners) if planners is not None else list(registered_planners())
    for name in planners:
        get_planner(name, field="--planners")
    rules_preset(rules)
    if trials < 0:
        raise InputError("--trials", f"must be at least 0, got {trials}")
    paper_trials = max(1, trials // 4) if paper_trials is None else paper_trials
    if tradeoff_case is None:
        tradeoff_case = 3 if 3 in cases else (list(cases) or [3])[0]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    results: dict[tuple[int, str], Any] = {}
    scenarios: dict[int, Scenario] = {}
    texts: dict[int, str] = {}
    plan_options: dict[str, Any] = {"max_orderings": max_orderings}
    if order is not None:
        plan_options["order"] = order
    if anchor_release is not None:
        plan_options["anchor_release"] = anchor_release
    for case in cases:
        text, source = case_text(case, scenario_dir)
        scenarios[case] = parse_scenario(text, source=source)
        texts[case] = text
    pairs = [(case, planner) for case in cases for planner in planners]

    def plan_dir(case: int, planner: str) -> Path:
        return out / f"case{case}" / planner

    with contextlib.ExitStack() as stack:
        # connect first: a scheduler that cannot be reached must not cost the plans
        client, owned = _client(dask_address)
        if owned:
            stack.callback(client.close)
        for case, planner in pairs:
            if resume and (plan_dir(case, planner) / PLAN).is_file():
                results[(case, planner)] = load_plan_result(plan_dir(case, planner))
        todo = [pair for pair in pairs if pair not in results]
        jobs = [PlanJob(scenarios[c], p, rules, _options_for(p, plan_options)) for c, p in todo]

        def planned(k: int, res: Any) -> None:
            case, planner = todo[k]
            write_plan(plan_dir(case, planner), res, texts[case])
            results[(case, planner)] = res

        plan_all(jobs, workers=workers, client=client, done=planned)
        for case, planner in pairs:
            t0 = time.perf_counter()
            res = results[(case, planner)]
            scn = scenarios[case]
            rep, ev, ev_paper = _check_and_evaluate(
                scn,
                planner,
                res,
                plan_dir(case, planner),
                trials=trials,
                paper_trials=paper_trials,
                seed=seed,
                workers=workers,
                dask=client,
                resume=resume,
                solver=solver,
            )
            rows.append(_row(case, scn, planner, res, rep, ev, ev_paper))
            table = _with_paper(pd.DataFrame(rows))
            table.to_csv(out / "table1.csv", index=False)
            (out / "table1.md").write_text(table_markdown(table))
            status = "ok" if res.success else f"FAILED ({res.reason})"
            log(
                f"case {case} {planner:<16} {status}: plan {res.timing['total']:.2f} s, "
                f"LC-violating timesteps {rep.lc_violating_timesteps}, "
                f"{time.perf_counter() - t0:.1f} s evaluation"
            )
        table = _with_paper(pd.DataFrame(rows))

        tradeoff_df = None
        if tradeoff and tradeoff_case in scenarios and "lcgp" in planners:
            log(f"trade-off study on case {tradeoff_case}")
            lcgp_options = {k: v for k, v in plan_options.items() if k != "max_orderings"}
            tradeoff_df = run_tradeoff(
                scenarios[tradeoff_case],
                out / "tradeoff",
                tradeoff,
                trials=trials,
                seed=seed,
                workers=workers,
                dask_address=client,
                max_orderings=min(3, max_orderings),
                log=log,
                lcgp_options={**lcgp_options, "rules": rules},
                solver=solver,
            )

    written: list[Path] = []
    if figures:
        written = make_figures(
            out,
            table,
            scenarios,
            results,
            tradeoff_df,
            tradeoff_case,
            style=figure_style,
            image_format=figure_format,
        )
    return ReproduceResult(
        out=out,
        table=table,
        tradeoff=tradeoff_df,
        figures=written,
        elapsed=time.perf_counter() - t_start,
    )


def make_figures(
    out: Path,
    table: pd.DataFrame,
    scenarios: dict[int, Scenario],
    results: dict[tuple[int, str], Any],
    sweep: pd.DataFrame | None,
    sweep_case: int,
    *,
    style: str = "screen",
    image_format: str | None = None,
) -> list[Path]:
    """Fig. 2-like snapshots, Fig. 3-like MLE bars, lambda_min profiles, a GIF, the trade-off,
    in figure style ``style``, as files of type ``image_format`` (default: the style's; the
    GIF is a GIF in any style)."""
    from lcgp_gtsam.report.style import get_style, use_style

    chosen = get_style(style, "figure_style")
    ext = image_format or chosen.image_format
    with use_style(chosen):
        return _make_figures(out, table, scenarios, results, sweep, sweep_case, ext)


def _make_figures(
    out: Path,
    table: pd.DataFrame,
    scenarios: dict[int, Scenario],
    results: dict[tuple[int, str], Any],
    sweep: pd.DataFrame | None,
    sweep_case: int,
    ext: str,
) -> list[Path]:
    from lcgp_gtsam.report import figures as fig

    fdir = out / FIGURES
    fdir.mkdir(parents=True, exist_ok=True)
    # Each call saves its file; the returned figures are not registered with pyplot, so
    # dropping them frees them (there is nothing to close).
    written: list[Path] = []
    snap_case = 2 if (2, "lcgp") in results else next(iter(scenarios), None)
    if snap_case is not None and (snap_case, "lcgp") in results:
        res = results[(snap_case, "lcgp")]
        snap = fdir / f"snapshots_case{snap_case}.{ext}"
        fig.snapshots(
            scenarios[snap_case], res.trajectories, title=f"LCGP, case {snap_case}", path=snap
        )
        gif = fdir / f"lcgp_case{snap_case}.gif"
        fig.animate(scenarios[snap_case], res.trajectories, path=gif)
        written += [snap, gif]
    bars = fdir / f"mle_by_case.{ext}"
    fig.mle_bars(table, path=bars)
    written.append(bars)
    for case, scn in scenarios.items():
        profiles = {
            p: r.lambda_min
            for (c, p), r in results.items()
            if c == case and r.lambda_min is not None
        }
        lam_path = fdir / f"lambda_min_case{case}.{ext}"
        fig.lambda_min_plot(profiles, scn.constraints.e_bound, title=scn.name, path=lam_path)
        written.append(lam_path)
    if sweep is not None and len(sweep):
        refs = {}
        for p in ("astar", "rrt"):
            r = table[(table["case"] == sweep_case) & (table["planner"] == p)]
            if len(r) and bool(r["success"].iloc[0]):
                refs[p] = {
                    "mle_mean": float(r["mle_mean"].iloc[0]),
                    "ad_mean": float(r["ad_mean"].iloc[0]),
                }
        trade = fdir / f"tradeoff_case{sweep_case}.{ext}"
        fig.tradeoff(sweep, refs, path=trade)
        written.append(trade)
    return written
