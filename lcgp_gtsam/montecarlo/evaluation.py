"""``evaluate``: Monte Carlo localization statistics of a plan, serial, multi-process or Dask.

The numbers come from :mod:`lcgp_gtsam.montecarlo.trials` (trials), where they run from
:mod:`lcgp_gtsam.montecarlo.executors`, the definitions from :mod:`lcgp_gtsam.montecarlo.metrics`,
the resumable chunk files from :mod:`lcgp_gtsam.montecarlo.files` (the result files are
written by :mod:`lcgp_gtsam.io.evaluation_dir`). Whatever runs the trials, the result is
assembled from per-trial arrays in trial order, so 1 worker, N workers, a Dask cluster and an
interrupted-then-resumed run give identical output.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam._atomic import FolderLock
from lcgp_gtsam._version import __version__
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.consistency import nees_summary
from lcgp_gtsam.estimation.degenerate_settings import check_odometry_sigma_scale
from lcgp_gtsam.estimation.localizer import LocalizationStatus
from lcgp_gtsam.estimation.trajectory_crlb import trajectory_crlb
from lcgp_gtsam.model.constraints import LocalizabilityConstraint
from lcgp_gtsam.model.fingerprint import plan_fingerprint as fingerprint_of_plan
from lcgp_gtsam.model.noise import RangeModel
from lcgp_gtsam.model.scenario import AXES, Scenario
from lcgp_gtsam.montecarlo import metrics
from lcgp_gtsam.montecarlo.executors import (
    auto_chunk_trials,
    dask_client,
    dask_threads,
    plan_chunks,
    run_dask,
    run_processes,
    run_serial,
)
from lcgp_gtsam.montecarlo.files import ChunkStore
from lcgp_gtsam.montecarlo.line_of_sight import obstacle_footprints
from lcgp_gtsam.montecarlo.settings import EvaluationSettings
from lcgp_gtsam.montecarlo.trials import ChunkResult, TrialSetup, make_setup

#: Bumped whenever a change would alter the numbers, so stale chunk files are never resumed.
RESULTS_FORMAT = 1
#: Approximate memory per (trial, timestep, non-anchor) row of the result tables, in bytes:
#: the raw arrays, the ``errors`` frame and its CSV text together.
BYTES_PER_ROW = 400


@dataclass
class EvaluationResult:
    """Outcome of :func:`evaluate`.

    ``errors``: one row per (trial, evaluated timestep, non-anchor). ``timesteps``: one row per
    evaluated timestep (FIM measures, error statistics and availability across trials).
    ``trials``: one row per trial (ALE, MLE, availability, counts). ``summary``: the headline
    numbers and the settings (what ``summary.json`` holds). ``raw``: the per-trial arrays
    everything is computed from.
    ``elapsed`` / ``computed_trials``: wall time and trials actually run (not written to files,
    so that output files do not depend on the machine or on resuming).
    """

    summary: dict[str, Any]
    errors: pd.DataFrame
    timesteps: pd.DataFrame
    trials: pd.DataFrame
    raw: ChunkResult
    elapsed: float = 0.0
    computed_trials: int = 0
    out_dir: Path | None = field(default=None)

    @property
    def ale(self) -> float:
        return float(self.summary["ale"]["mean"])

    @property
    def mle(self) -> float:
        return float(self.summary["mle"]["mean"])

    @property
    def availability(self) -> float:
        """Mean over trials of the fraction of evaluated timesteps localized."""
        return float(self.summary["availability"]["mean"])

    @property
    def ad(self) -> float:
        return float(self.summary["ad"]["mean"])


def _check_trajectories(scenario: Scenario, trajectories: Any, paper_metrics: bool) -> np.ndarray:
    traj = np.asarray(trajectories, dtype=float)
    n, d = len(scenario.robots), scenario.dimension
    if traj.ndim != 3 or traj.shape[0] != n or traj.shape[2] != d:
        raise InputError(
            "trajectories",
            f"expected shape ({n}, T, {d}) for the {n} robots of scenario {scenario.name!r}, "
            f"got {traj.shape}",
        )
    if traj.shape[1] < (2 if paper_metrics else 1):
        raise InputError(
            "trajectories",
            "the paper's variant needs at least two timesteps (the goal is not evaluated)"
            if paper_metrics
            else "has no timesteps",
        )
    if not np.all(np.isfinite(traj)):
        n_bad, t_bad = np.argwhere(~np.isfinite(traj).all(axis=2))[0]
        raise InputError(
            "trajectories",
            f"robot {scenario.robots[n_bad].name} has a NaN or infinite coordinate at t={t_bad}",
        )
    return traj


def _check_memory(trials: int, steps: int, non_anchors: int) -> None:
    """Refuse an evaluation whose result tables would not fit in the machine's memory."""
    need = trials * steps * non_anchors * BYTES_PER_ROW
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    if total > 0 and need > total:
        per_trial = max(1, steps * non_anchors * BYTES_PER_ROW)
        raise InputError(
            "trials",
            f"{trials} trials need about {need / 2**30:.1f} GiB for the result tables "
            f"({steps} timesteps x {non_anchors} robots per trial), more than this machine's "
            f"{total / 2**30:.1f} GiB; use at most {total // per_trial} trials",
        )


def batched_unsupported(scenario: Scenario) -> str | None:
    """Why the batched solver cannot reproduce the GTSAM solves of ``scenario``, or None.

    It solves plain least squares on the ranges with the simulated noise's first-order sigmas
    (Gaussian or log-normal, 2-D or 3-D). An ``estimator:`` with a robust kernel, a range bias
    (known or estimated) or another model or sigma than the noise's is left to GTSAM.
    """
    model = scenario.range_model
    if not model.least_squares:
        return f"the {model.model} range model is not supported"
    if model.robust != "none":
        return f"the estimator's robust kernel ({model.robust}) is not supported"
    if model.estimate_bias != "none":
        return f"estimating range biases ({model.estimate_bias}) is not supported"
    if model.bias != 0.0:
        return "a known range bias is not supported"
    noise = scenario.noise
    if (model.model, model.sigma, model.nu) != (noise.model, noise.sigma, noise.nu):
        return "an estimator model or sigma other than the noise's is not supported"
    return None


def evaluate(
    scenario: Scenario,
    trajectories: np.ndarray,
    settings: EvaluationSettings | None = None,
    *,
    out_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = False,
    dask: Any = None,
    dask_address: str | None = None,
    plan_fingerprint: str | None = None,
    **options: Any,
) -> EvaluationResult:
    """Monte Carlo MAP localization of ``trajectories`` (n, T, d) in ``scenario``.

    What is computed is set by ``settings`` (an ``EvaluationSettings``; every option is
    declared there with its default, limits and help) or by the same options as keywords,
    which build the settings (``evaluate(scn, traj, trials=200)``; with ``settings`` too, they
    replace its fields). ``trials`` independent trials, trial k seeded with
    ``SeedSequence(seed).spawn(trials)[k]``. ``init``: LM start "truth" (the paper's
    setting), "previous" (the previous timestep's estimate, as a robot would; truth at t = 0)
    or "perturbed" (truth + N(0, init_sigma^2) per coordinate, from the trial's generator).
    ``paper_metrics``: the paper's Table I variant (ten solves averaged per timestep, error
    divided by all robots, goal timestep excluded). ``unlocalizable``: how a trial-timestep
    without an estimate enters ALE, MLE and the per-timestep error statistics: "exclude" (left
    out) or ``("penalty", metres)`` (scored at that timestep error); either way
    ``availability`` reports the fraction of trial-timesteps localized. ``solver``: "gtsam"
    (the reference: one GTSAM Levenberg-Marquardt per solve) or "batched" (the same
    Levenberg-Marquardt compiled, one problem after another with no per-solve Python work,
    much faster; see :mod:`lcgp_gtsam.montecarlo.batched`). What the batched solver does not
    model (a robust kernel, a known or estimated range bias, an estimator whose sigmas differ
    from the simulated noise's, a trajectory estimator) runs on GTSAM instead, with a warning;
    the summary records the solver asked for (``solver``) and the one used (``solver_used``).
    ``estimator``: "snapshot" (per-timestep MAP from that timestep's ranges, the paper's
    evaluation), "smoothing" (the whole team trajectory in one GTSAM graph with simulated
    odometry of ``odometry_sigma`` metres per axis per step, batch Levenberg-Marquardt) or
    "isam2" (the same graph solved online with ISAM2; the estimate at t is the filtered one);
    see :mod:`lcgp_gtsam.montecarlo.trajectory_trials`. The trajectory estimators draw the
    same ranges as the snapshot one for the same seed and do not support ``paper_metrics``.
    ``range_model``: what the estimator assumes (robust kernel, known bias, model and sigma),
    instead of the scenario's ``estimator:`` block: e.g. outliers simulated by the scenario's
    noise and a Huber kernel in the estimator. ``workers`` > 1 runs local processes;
    ``chunk_trials``: trials per task and chunk file.

    How and where it runs (not part of the settings: the numbers never depend on it):
    ``dask`` runs on a Dask cluster instead of local processes: a scheduler address such as
    "tcp://host:8786" (connected and closed here) or a ``dask.distributed.Client`` (used and
    left open); ``dask_address`` is the older name of the same argument. ``out_dir``: write
    chunk files while running (one evaluation at a time: a lock file; a second one is refused;
    the result files are written by :func:`lcgp_gtsam.io.evaluation_dir.write_evaluation`, or
    ``evaluate_into`` there, which does both); ``resume`` reuses the chunk files there.
    ``progress``: a progress bar (a widget in a notebook, text on stderr elsewhere).
    ``plan_fingerprint`` identifies the plan scored (plan.json's ``fingerprint``; computed
    from the trajectories and the scenario when not given); it is recorded in the summary and
    the chunk files. Evaluations whose tables would exceed the machine's physical memory are
    refused. Bad arguments raise ``InputError``.
    """
    if not isinstance(scenario, Scenario):
        raise InputError("scenario", f"expected a Scenario, got {type(scenario).__name__}")
    if settings is not None and not isinstance(settings, EvaluationSettings):
        raise InputError("settings", f"expected EvaluationSettings, got {type(settings).__name__}")
    settings = EvaluationSettings.from_options(settings, **options)
    traj = _check_inputs(scenario, trajectories, settings)
    if resume and out_dir is None:
        raise InputError("resume", "needs an output directory (out_dir / --out)")
    if dask_address is not None:
        if dask is not None:
            raise InputError("dask_address", "give dask= or its older name dask_address=, not both")
        dask = dask_address
    if plan_fingerprint is None:
        plan_fingerprint = fingerprint_of_plan(scenario, traj)
    elif not isinstance(plan_fingerprint, str) or not plan_fingerprint:
        raise InputError(
            "plan_fingerprint", f"expected a non-empty string, got {plan_fingerprint!r}"
        )
    model = scenario.range_model if settings.range_model is None else settings.range_model
    if settings.range_model is not None:
        scenario = dataclasses.replace(scenario, estimator=settings.range_model)
    matched = model == RangeModel.matched(scenario.noise)
    solver_used = _solver_used(scenario, settings)

    began = time.perf_counter()
    setup = make_setup(
        traj,
        scenario.anchors,
        scenario.sensing_radius,
        scenario.noise,
        init=settings.init,
        init_sigma=settings.init_sigma,
        paper_metrics=settings.paper_metrics,
        solver=solver_used,
        range_model=None if matched else model,
        obstacles=obstacle_footprints(scenario) if scenario.noise.needs_world else None,
        estimator=settings.estimator,
        odometry_sigma=settings.odometry_sigma,
    )
    if settings.estimator != "snapshot":
        check_odometry_sigma_scale(settings.odometry_sigma, setup.sigmas)
    record = _Record.of(scenario, settings, setup, solver_used, model, matched, plan_fingerprint)
    arrays = _TrialArrays(settings.trials, setup)
    with contextlib.ExitStack() as stack:
        if out_dir is not None:
            stack.enter_context(FolderLock(out_dir, field="out_dir"))
        # connect first: a scheduler that cannot be reached must not cost the earlier chunks
        client, owned = dask_client(dask) if dask is not None else (None, False)
        if owned and client is not None:
            stack.callback(client.close)
        store = None
        if out_dir is not None:
            store = ChunkStore(
                out_dir, plan_fingerprint, record.fingerprint, record.chunk, arrays.shape
            )
            for chunk in store.start(resume):
                arrays.fill(chunk)
        seeds = np.random.SeedSequence(settings.seed).spawn(settings.trials)
        todo = np.flatnonzero(~arrays.done).tolist()
        computed = _run(
            setup, seeds, todo, client, settings, arrays, store, scenario.name, progress
        )
        result = assemble(scenario, traj, setup, arrays.raw(), record.summary)
        _warn_below_crlb(result.summary)
        result.elapsed = time.perf_counter() - began
        result.computed_trials = computed
    return result


def _warn_below_crlb(summary: dict[str, Any]) -> None:
    if summary.get("below_crlb"):
        warnings.warn(
            f"RMS error {summary['rms_error']:.3g} m is {summary['rms_over_crlb']:.2g} x the "
            f"{summary['crlb_kind']} CRLB ({summary['crlb_rms']:.3g} m), far below what any "
            "estimator reaches: the solves did not estimate (they stayed at their start at "
            "the truth); this result is not an accuracy",
            UserWarning,
            stacklevel=3,
        )


def _check_inputs(
    scenario: Scenario, trajectories: Any, settings: EvaluationSettings
) -> np.ndarray:
    """The trajectories as a checked float array; the scenario has non-anchors to localize and
    the result tables fit in memory."""
    try:
        array = np.asarray(trajectories, dtype=float)
    except (TypeError, ValueError, OverflowError):
        kind = type(trajectories).__name__
        raise InputError("trajectories", f"expected an (n, T, d) array, got {kind}") from None
    traj = _check_trajectories(scenario, array, settings.paper_metrics)
    anchors = scenario.anchors
    if anchors.all():
        raise InputError("scenario", f"{scenario.name!r} has no non-anchor robot to localize")
    steps = traj.shape[1] - (1 if settings.paper_metrics else 0)
    _check_memory(settings.trials, steps, int((~anchors).sum()))
    return traj


def _solver_used(scenario: Scenario, settings: EvaluationSettings) -> str:
    """The solver the trials run on: the one asked for, or GTSAM (with a warning) where the
    batched solver does not model the estimator."""
    if settings.solver != "batched":
        return settings.solver
    if settings.estimator != "snapshot":
        why = f"the {settings.estimator} estimator runs on GTSAM"
        warnings.warn(f"solver batched: {why}; solving with GTSAM", UserWarning, stacklevel=3)
        return "gtsam"
    unsupported = batched_unsupported(scenario)
    if unsupported is not None:
        warnings.warn(
            f"solver batched: {unsupported}; solving with GTSAM instead", UserWarning, stacklevel=3
        )
        return "gtsam"
    return "batched"


@dataclass(frozen=True)
class _Record:
    """What an evaluation records of its settings: in its chunk files (``chunk``), as their
    fingerprint (``fingerprint``) and in its summary (``summary``)."""

    chunk: dict[str, Any]
    fingerprint: str
    summary: dict[str, Any]

    @classmethod
    def of(
        cls,
        scenario: Scenario,
        settings: EvaluationSettings,
        setup: TrialSetup,
        solver_used: str,
        model: RangeModel,
        matched: bool,
        plan_fingerprint: str,
    ) -> _Record:
        estimator = settings.estimator
        numbers: dict[str, Any] = {
            "scenario": scenario.name,
            "seed": settings.seed,
            "init": settings.init,
            "init_sigma": settings.init_sigma,
            "paper_metrics": settings.paper_metrics,
            "noise_model": scenario.noise.model,
            "noise_sigma": scenario.noise.sigma,
            "sensing_radius": scenario.sensing_radius,
            "results_format": RESULTS_FORMAT,
        }
        # recorded in the fingerprint only when not the defaults, so that GTSAM snapshot runs
        # keep the fingerprints (and chunk files) they had before these settings existed
        if solver_used != "gtsam":
            numbers["solver"] = solver_used
        if estimator != "snapshot":
            numbers["estimator"] = estimator
            numbers["odometry_sigma"] = settings.odometry_sigma
        if not matched:
            numbers["range_model"] = model.to_dict()
        if not scenario.noise.ideal:
            numbers["noise"] = scenario.noise.as_fields()
        chunk = {**numbers, "trials": settings.trials}
        if estimator != "snapshot":  # chunk files with the NEES of the trajectory estimators
            chunk["trajectory_nees"] = True
        fingerprint = hashlib.sha256(
            json.dumps({**chunk, "setup": setup.token}, sort_keys=True).encode()
        ).hexdigest()
        unlocalizable = settings.unlocalizable
        summary = {
            **numbers,
            "solver": settings.solver,
            "solver_used": solver_used,
            "estimator": estimator,
            "odometry_sigma": settings.odometry_sigma if estimator != "snapshot" else None,
            "range_model": model.to_dict(),
            "unlocalizable_penalty_m": None if unlocalizable == "exclude" else unlocalizable[1],
            "plan_fingerprint": plan_fingerprint,
            "settings_fingerprint": fingerprint,
        }
        return cls(chunk, fingerprint, summary)


class _TrialArrays:
    """The per-trial result arrays of one evaluation, filled chunk by chunk in trial order."""

    def __init__(self, trials: int, setup: TrialSetup) -> None:
        S, m, d = setup.steps.shape[0], setup.nonanchors.shape[0], setup.dimension
        self.shape = (S, m, d)
        self.trials = trials
        self.estimates = np.full((trials, S, m, d), np.nan)
        self.status = np.full((trials, S), LocalizationStatus.UNLOCALIZABLE.code, dtype=np.int8)
        self.iterations = np.zeros((trials, S), dtype=np.int32)
        self.nees = np.full((trials, S, m), np.nan) if setup.trajectory is not None else None
        self.done = np.zeros(trials, dtype=bool)

    def fill(self, chunk: ChunkResult) -> int:
        """Store ``chunk``'s trials; returns how many of them were new."""
        keep = chunk.trials < self.trials
        idx = chunk.trials[keep]
        self.estimates[idx] = chunk.estimates[keep]
        self.status[idx] = chunk.status[keep]
        self.iterations[idx] = chunk.iterations[keep]
        if self.nees is not None and chunk.nees is not None:
            self.nees[idx] = chunk.nees[keep]
        new = int(np.sum(~self.done[idx]))
        self.done[idx] = True
        return new

    def raw(self) -> ChunkResult:
        return ChunkResult(
            np.arange(self.trials), self.estimates, self.status, self.iterations, self.nees
        )


def _run(
    setup: TrialSetup,
    seeds: list[np.random.SeedSequence],
    todo: list[int],
    client: Any,
    settings: EvaluationSettings,
    arrays: _TrialArrays,
    store: ChunkStore | None,
    name: str,
    progress: bool,
) -> int:
    """Run the ``todo`` trials on the chosen executor, saving and filling each chunk."""
    computed = 0
    workers, trials = settings.workers, settings.trials
    parallelism = dask_threads(client) if client is not None else workers
    size = settings.chunk_trials or auto_chunk_trials(trials, parallelism, setup.solver)
    chunks = plan_chunks(todo, seeds, size)
    if not chunks:
        results: Any = iter(())
    elif client is not None:
        results = run_dask(setup, chunks, client)
    elif workers > 1 and len(chunks) > 1:
        results = run_processes(setup, chunks, workers)
    else:
        results = run_serial(setup, chunks)
    from tqdm.auto import tqdm

    with tqdm(
        total=trials,
        initial=int(arrays.done.sum()),
        unit="trial",
        desc=name,
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
        mininterval=0.5,
    ) as bar:
        try:
            for chunk in results:
                if store is not None:
                    store.save(chunk)
                new = arrays.fill(chunk)
                computed += new
                bar.update(new)
        finally:
            close = getattr(results, "close", None)
            if close is not None:
                close()  # stop the executor now (pool shut down, Dask tasks cancelled)
    return computed


def _bound_check(
    scenario: Scenario,
    setup: TrialSetup,
    estimator: str,
    settings: dict[str, Any],
    err: np.ndarray,
    snapshot_bound: np.ndarray,
    rms: float,
) -> dict[str, Any]:
    """The RMS Cramer-Rao bound of the estimator over the localized (trial, timestep, robot)
    errors (snapshot: the snapshot CRLB; smoothing / ISAM2: that of the trajectory problem with
    the odometry, smoothing or filtering), the RMS error's ratio to it and whether that is
    implausibly small (:func:`metrics.below_crlb`). The paper variant's estimate is the mean
    of an ensemble of solves with independent ranges: its bound is the snapshot CRLB divided by
    the square root of the ensemble size."""
    steps = setup.steps
    if estimator == "snapshot":
        kind, per_t = "snapshot", snapshot_bound / math.sqrt(setup.ensemble)
    else:
        kind = "filtering" if estimator == "isam2" else "smoothing"
        tb = trajectory_crlb(
            setup.positions,
            setup.anchors,
            scenario.sensing_radius,
            scenario.noise,
            odometry_sigma=settings.get("odometry_sigma"),
            kind=kind,
        )
        per_t = np.sqrt(tb.trace[steps] / max(int(setup.nonanchors.shape[0]), 1))
    done = np.isfinite(err)
    weights = done.sum(axis=(0, 2)).astype(float)  # localized errors per timestep
    use = np.isfinite(per_t) & (weights > 0)
    count = int(weights[use].sum())
    if count == 0:
        crlb = float("nan")
    else:
        crlb = float(np.sqrt(np.sum(weights[use] * per_t[use] ** 2) / count))
    ratio = rms / crlb if count and crlb > 0 else float("nan")
    flagged = metrics.below_crlb(rms, crlb, count, setup.dimension) if count else False
    return {"crlb_kind": kind, "crlb_rms": crlb, "rms_over_crlb": ratio, "below_crlb": flagged}


def fim_measures(
    lambda_min: np.ndarray,
    trace_inv: np.ndarray,
    non_anchors: int,
    constraints: LocalizabilityConstraint,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """lambda_min, CRLB and LC verdict per timestep from the measures of ``fim_profile``.

    CRLB = sqrt(trace(F^-1) / m), +inf where F is singular (trace +inf), 0 without non-anchors.
    """
    lam = np.asarray(lambda_min, dtype=float)
    trace = np.asarray(trace_inv, dtype=float)
    if non_anchors == 0:
        return lam, np.zeros(lam.shape), np.ones(lam.shape, dtype=bool)
    return lam, np.sqrt(trace / non_anchors), constraints.satisfied_measures(lam, trace)


def assemble(
    scenario: Scenario,
    trajectories: np.ndarray,
    setup: TrialSetup,
    raw: ChunkResult,
    settings: dict[str, Any],
) -> EvaluationResult:
    """Metrics, tables and summary from the raw per-trial arrays (pure, deterministic)."""
    paper = bool(settings["paper_metrics"])
    n = len(scenario.robots)
    d = setup.dimension
    na = setup.nonanchors
    steps = setup.steps
    N, S = raw.status.shape
    truth = setup.positions[steps][:, na]  # (S, m, d)
    err = metrics.robot_errors(raw.estimates, truth[None])  # (N, S, m), NaN if not localized
    localized = np.isin(raw.status, LocalizationStatus.localized_codes())
    e = metrics.timestep_errors(err, n_robots=n if paper else None)
    has_estimate = np.isfinite(e)
    penalty = settings.get("unlocalizable_penalty_m")
    if penalty is not None:
        e = metrics.penalised(e, float(penalty))
    ale, mle, _ = metrics.trial_metrics(e)
    n_loc = has_estimate.sum(axis=1)
    availability = metrics.availability(has_estimate, axis=1)
    ad = metrics.average_distance(trajectories)

    constraints = scenario.constraints
    singular = setup.singular[steps]
    lam, bound, lc_ok = fim_measures(
        setup.lambda_min[steps], setup.trace_inv[steps], na.shape[0], constraints
    )
    n_unloc = (~localized).sum(axis=0)
    estimator = settings.get("estimator", "snapshot")
    if estimator == "snapshot" and setup.ensemble == 1:
        nees = metrics.snapshot_nees(
            raw.estimates,
            setup.positions,
            setup.anchors,
            steps,
            setup.offsets,
            setup.pairs,
            setup.sigmas,
        )
    elif raw.nees is not None:  # the trajectory trials' own marginals
        nees = np.where(np.isfinite(err), raw.nees, np.nan)
    else:  # an ensemble mean has no covariance
        nees = np.full(err.shape, np.nan)

    timesteps = pd.DataFrame(
        {
            "t": steps,
            "lambda_min": lam,
            "crlb": bound,
            "lc_ok": lc_ok,
            "mean_error": metrics.nan_mean(e, axis=0),
            "std_error": metrics.nan_std(e, axis=0),
            "ci95": metrics.ci_half_width(e, axis=0),
            "rms_error": metrics.rms_per_timestep(err),
            "n_localized": localized.sum(axis=0),
            "n_unlocalizable": n_unloc,
            "availability": metrics.availability(has_estimate, axis=0),
            "nees_over_d": metrics.nan_mean(nees.transpose(1, 0, 2).reshape(S, -1), axis=1) / d,
        }
    )

    names = np.array(scenario.robot_names, dtype=object)[na]
    m = na.shape[0]
    errors = pd.DataFrame(
        {
            "trial": np.repeat(np.arange(N), S * m),
            "t": np.tile(np.repeat(steps, m), N),
            "robot": np.tile(names, N * S),
            "error": err.reshape(-1),
        }
    )
    for k in range(d):
        errors[f"est_{AXES[k]}"] = raw.estimates[..., k].reshape(-1)
    for k in range(d):
        errors[f"true_{AXES[k]}"] = np.broadcast_to(truth[None, ..., k], (N, S, m)).reshape(-1)
    errors["status"] = LocalizationStatus.decode(np.repeat(raw.status.reshape(-1), m))
    errors["nees"] = nees.reshape(-1)

    iters = raw.iterations.astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_iters = np.where(localized, iters, 0.0).sum(axis=1) / np.maximum(n_loc, 1)
    trials_df = pd.DataFrame(
        {
            "trial": np.arange(N),
            "ale": ale,
            "mle": mle,
            "localized_timesteps": n_loc,
            "unlocalizable_timesteps": S - n_loc,
            "availability": availability,
            "mean_iterations": np.where(n_loc > 0, mean_iters, np.nan),
        }
    )

    finite_bound = bound[np.isfinite(bound)]
    rms = float(np.sqrt(metrics.nan_mean((err * err).reshape(-1), axis=0)))
    ensemble = setup.ensemble
    c = constraints
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "variant": "paper" if paper else "monte_carlo",
        "robots": n,
        "non_anchors": int(m),
        "dimension": d,
        "timesteps": int(setup.positions.shape[0]),
        "evaluated_timesteps": int(S),
        "trials": int(N),
        "ale": metrics.mean_std_ci(ale),
        "mle": metrics.mean_std_ci(mle),
        "availability": metrics.fraction_ci(availability),
        "unlocalizable": "exclude" if penalty is None else "penalty",
        "unlocalizable_penalty_m": penalty,
        "ad": metrics.mean_std_ci(np.full(N, ad)),
        "crlb_mean": float(finite_bound.mean()) if finite_bound.size else float("nan"),
        "crlb_max": float(finite_bound.max()) if finite_bound.size else float("nan"),
        "rms_error": rms,
        **_bound_check(scenario, setup, estimator, settings, err, bound, rms),
        "nees": nees_summary(nees, d),
        "lc_violating_timesteps": int((~lc_ok).sum()),
        "unlocalizable_timesteps": int(singular.sum()),
        "unlocalizable_solves": int((~localized).sum()),
        "solver_failures": int((~localized & ~singular[None, :]).sum()),
        "max_iterations_solves": int((raw.status == LocalizationStatus.MAX_ITERATIONS.code).sum()),
        "trials_without_estimate": int((n_loc == 0).sum()),
        "mean_iterations": float(iters[localized].sum() / max(1, localized.sum()) / ensemble),
        "seed": settings["seed"],
        "init": settings["init"],
        "init_sigma": settings["init_sigma"],
        "paper_metrics": paper,
        "ensemble": ensemble,
        "noise_model": scenario.noise.model,
        "noise_sigma": scenario.noise.sigma,
        "sensing_radius": scenario.sensing_radius,
        "e_optimality": c.e_bound,
        "a_optimality": c.a_bound,
        "solver": settings.get("solver", "gtsam"),
        "solver_used": settings.get("solver_used", "gtsam"),
        "estimator": settings.get("estimator", "snapshot"),
        "odometry_sigma": settings.get("odometry_sigma"),
        "range_model": settings.get("range_model"),
        "plan_fingerprint": settings.get("plan_fingerprint"),
        "settings_fingerprint": settings.get("settings_fingerprint"),
        "lcgp_gtsam_version": __version__,
    }
    return EvaluationResult(
        summary=summary, errors=errors, timesteps=timesteps, trials=trials_df, raw=raw
    )
