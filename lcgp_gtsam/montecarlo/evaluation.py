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
from lcgp_gtsam.estimation.localizer import LocalizationStatus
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
from lcgp_gtsam.montecarlo.odometry import DEFAULT_ODOMETRY_SIGMA, check_odometry_sigma
from lcgp_gtsam.montecarlo.trajectory_trials import check_estimator
from lcgp_gtsam.montecarlo.trials import INITS, SOLVERS, ChunkResult, TrialSetup, make_setup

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


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(name, f"expected an integer, got {value!r}")
    if value < minimum:
        raise InputError(name, f"must be at least {minimum}, got {value}")
    return int(value)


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


def _check_unlocalizable(value: Any) -> float | None:
    """None for "exclude", the penalty in metres for ("penalty", metres)."""
    if isinstance(value, str) and value == "exclude":
        return None
    if (
        isinstance(value, tuple | list)
        and len(value) == 2
        and value[0] == "penalty"
        and isinstance(value[1], int | float)
        and not isinstance(value[1], bool)
        and math.isfinite(value[1])
        and value[1] >= 0
    ):
        return float(value[1])
    raise InputError(
        "unlocalizable",
        f'expected "exclude" or ("penalty", metres >= 0), got {value!r}',
    )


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
    *,
    trials: int = 100,
    seed: int = 0,
    init: str = "truth",
    workers: int = 1,
    dask: Any = None,
    paper_metrics: bool = False,
    out_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = False,
    init_sigma: float = 0.5,
    chunk_trials: int | None = None,
    dask_address: str | None = None,
    unlocalizable: str | tuple[str, float] = "exclude",
    plan_fingerprint: str | None = None,
    solver: str = "gtsam",
    estimator: str = "snapshot",
    odometry_sigma: float = DEFAULT_ODOMETRY_SIGMA,
    range_model: RangeModel | None = None,
) -> EvaluationResult:
    """Monte Carlo MAP localization of ``trajectories`` (n, T, d) in ``scenario``.

    ``trials`` independent trials, trial k seeded with ``SeedSequence(seed).spawn(trials)[k]``.
    ``init``: LM start "truth" (the paper's setting), "previous" (the previous timestep's
    estimate, as a robot would; truth at t = 0) or "perturbed" (truth + N(0, init_sigma^2) per
    coordinate, from the trial's generator). ``paper_metrics``: the paper's Table I variant
    (ten solves averaged per timestep, error divided by all robots, goal timestep excluded).
    ``workers`` > 1 runs local processes; ``dask`` runs on a Dask cluster instead (``workers``
    is then ignored): a scheduler address such as "tcp://host:8786" (connected and closed
    here) or a ``dask.distributed.Client`` (used and left open); ``dask_address`` is the older
    name of the same argument. ``out_dir``: write chunk files while running (the result files
    are written by :func:`lcgp_gtsam.io.evaluation_dir.write_evaluation`, or
    ``evaluate_into`` there, which does both); ``resume`` reuses the chunk files there.
    ``chunk_trials``: trials per task and
    chunk file (default: about four chunks per worker, at most 10; with the batched solver one
    chunk per worker, at most 200: its per-chunk costs are what remains). ``progress``: a
    progress bar
    (a widget in a notebook, text on stderr elsewhere). ``unlocalizable``: how a trial-timestep
    without an estimate enters ALE, MLE and the per-timestep error statistics: "exclude" (left
    out; the default) or ``("penalty", metres)`` (scored at that timestep error). ``solver``:
    "gtsam" (the default and the reference: one GTSAM Levenberg-Marquardt per solve) or
    "batched" (the same Levenberg-Marquardt compiled, one problem after another with no
    per-solve Python work, much faster; see :mod:`lcgp_gtsam.montecarlo.batched`). What the
    batched solver does not model (a robust kernel, a known or estimated range bias, an
    estimator whose sigmas differ from the simulated noise's) runs on GTSAM instead, with a
    warning; the summary records the solver
    asked for (``solver``) and the one used (``solver_used``). Either way
    ``availability`` reports the fraction of trial-timesteps localized. ``plan_fingerprint``
    identifies the plan scored (plan.json's ``fingerprint``; computed from the trajectories and
    the scenario when not given); it is recorded in the summary and the chunk files. One
    ``out_dir`` is written by one evaluation at a time (a lock file; a second one is refused).
    Evaluations whose tables would exceed the machine's physical memory are refused. Bad
    arguments raise ``InputError``.

    ``estimator``: "snapshot" (the default: per-timestep MAP from that timestep's ranges, the
    paper's evaluation), "smoothing" (the whole team trajectory in one GTSAM graph with
    simulated odometry, batch Levenberg-Marquardt) or "isam2" (the same graph solved online
    with ISAM2; the estimate at t is the filtered one); see
    :mod:`lcgp_gtsam.montecarlo.trajectory_trials`. ``odometry_sigma``: the simulated
    odometry's std in metres per axis per step (trajectory estimators only). The trajectory
    estimators draw the same ranges as the snapshot one for the same seed, run on GTSAM (with
    ``solver="batched"`` a warning says so) and do not support ``paper_metrics``.
    ``range_model``: what the estimator assumes (robust kernel, known bias, model and sigma),
    instead of the scenario's ``estimator:`` block (default; matched to the simulated noise
    when there is none): e.g. outliers simulated by the scenario's noise and a Huber kernel in
    the estimator. Estimator, odometry sigma and range model are recorded in the summary.
    """
    if not isinstance(scenario, Scenario):
        raise InputError("scenario", f"expected a Scenario, got {type(scenario).__name__}")
    try:
        trajectories = np.asarray(trajectories, dtype=float)
    except (TypeError, ValueError, OverflowError):
        kind = type(trajectories).__name__
        raise InputError("trajectories", f"expected an (n, T, d) array, got {kind}") from None
    trials = _check_int(trials, "trials", 1)
    seed = _check_int(seed, "seed", 0)
    workers = _check_int(workers, "workers", 1)
    if init not in INITS:
        raise InputError("init", f"unknown init {init!r} (use {', '.join(INITS)})")
    if not isinstance(solver, str) or solver not in SOLVERS:
        raise InputError("solver", f"unknown solver {solver!r} (use {' or '.join(SOLVERS)})")
    estimator = check_estimator(estimator)
    odometry_sigma = check_odometry_sigma(odometry_sigma)
    if range_model is not None and not isinstance(range_model, RangeModel):
        raise InputError("range_model", f"expected a RangeModel, got {type(range_model).__name__}")
    if estimator != "snapshot" and paper_metrics:
        raise InputError(
            "estimator",
            f"{estimator} estimates whole trajectories; the paper's variant (paper_metrics) "
            "averages snapshot solves: use estimator snapshot",
        )
    if (
        isinstance(init_sigma, bool)
        or not isinstance(init_sigma, int | float)
        or not (math.isfinite(init_sigma) and init_sigma > 0)
    ):
        raise InputError("init_sigma", f"must be a positive number, got {init_sigma!r}")
    if chunk_trials is not None:
        chunk_trials = _check_int(chunk_trials, "chunk_trials", 1)
    if resume and out_dir is None:
        raise InputError("resume", "needs an output directory (out_dir / --out)")
    if dask_address is not None:
        if dask is not None:
            raise InputError("dask_address", "give dask= or its older name dask_address=, not both")
        dask = dask_address
    penalty = _check_unlocalizable(unlocalizable)
    traj = _check_trajectories(scenario, trajectories, paper_metrics)
    anchors = scenario.anchors
    if anchors.all():
        raise InputError("scenario", f"{scenario.name!r} has no non-anchor robot to localize")
    _check_memory(trials, traj.shape[1] - (1 if paper_metrics else 0), int((~anchors).sum()))
    if plan_fingerprint is None:
        plan_fingerprint = fingerprint_of_plan(scenario, traj)
    elif not isinstance(plan_fingerprint, str) or not plan_fingerprint:
        raise InputError(
            "plan_fingerprint", f"expected a non-empty string, got {plan_fingerprint!r}"
        )

    model = scenario.range_model if range_model is None else range_model
    if range_model is not None:
        scenario = dataclasses.replace(scenario, estimator=range_model)
    matched = model == RangeModel.matched(scenario.noise)
    solver_used = solver
    if solver == "batched" and estimator != "snapshot":
        solver_used = "gtsam"
        warnings.warn(
            f"solver batched: the {estimator} estimator runs on GTSAM; solving with GTSAM",
            UserWarning,
            stacklevel=2,
        )
    elif solver == "batched":
        reason = batched_unsupported(scenario)
        if reason is not None:
            solver_used = "gtsam"
            warnings.warn(
                f"solver batched: {reason}; solving with GTSAM instead", UserWarning, stacklevel=2
            )

    began = time.perf_counter()
    setup = make_setup(
        traj,
        anchors,
        scenario.sensing_radius,
        scenario.noise,
        init=init,
        init_sigma=float(init_sigma),
        paper_metrics=paper_metrics,
        solver=solver_used,
        range_model=None if matched else model,
        obstacles=obstacle_footprints(scenario) if scenario.noise.needs_world else None,
        estimator=estimator,
        odometry_sigma=odometry_sigma,
    )
    S, m, d = setup.steps.shape[0], setup.nonanchors.shape[0], setup.dimension
    estimates = np.full((trials, S, m, d), np.nan)
    status = np.full((trials, S), LocalizationStatus.UNLOCALIZABLE.code, dtype=np.int8)
    iterations = np.zeros((trials, S), dtype=np.int32)
    done = np.zeros(trials, dtype=bool)

    def fill(chunk: ChunkResult) -> int:
        keep = chunk.trials < trials
        idx = chunk.trials[keep]
        estimates[idx] = chunk.estimates[keep]
        status[idx] = chunk.status[keep]
        iterations[idx] = chunk.iterations[keep]
        new = int(np.sum(~done[idx]))
        done[idx] = True
        return new

    settings = {
        "scenario": scenario.name,
        "seed": seed,
        "init": init,
        "init_sigma": float(init_sigma),
        "paper_metrics": bool(paper_metrics),
        "noise_model": scenario.noise.model,
        "noise_sigma": scenario.noise.sigma,
        "sensing_radius": scenario.sensing_radius,
        "results_format": RESULTS_FORMAT,
    }
    if solver_used != "gtsam":  # GTSAM runs keep the fingerprints (and chunk files) they had
        settings["solver"] = solver_used
    # the same for the estimator settings: recorded in the fingerprint when not the defaults
    if estimator != "snapshot":
        settings["estimator"] = estimator
        settings["odometry_sigma"] = odometry_sigma
    if not matched:
        settings["range_model"] = model.to_dict()
    if not scenario.noise.ideal:
        settings["noise"] = scenario.noise.as_fields()
    chunk_settings = {**settings, "trials": trials}
    settings_fp = hashlib.sha256(
        json.dumps({**chunk_settings, "setup": setup.token}, sort_keys=True).encode()
    ).hexdigest()
    settings = {
        **settings,
        "solver": solver,
        "solver_used": solver_used,
        "estimator": estimator,
        "odometry_sigma": odometry_sigma if estimator != "snapshot" else None,
        "range_model": model.to_dict(),
        "unlocalizable_penalty_m": penalty,
        "plan_fingerprint": plan_fingerprint,
        "settings_fingerprint": settings_fp,
    }

    with contextlib.ExitStack() as stack:
        if out_dir is not None:
            stack.enter_context(FolderLock(out_dir, field="out_dir"))
        # connect first: a scheduler that cannot be reached must not cost the earlier chunks
        client, owned = dask_client(dask) if dask is not None else (None, False)
        if owned and client is not None:
            stack.callback(client.close)
        store = None
        if out_dir is not None:
            store = ChunkStore(out_dir, plan_fingerprint, settings_fp, chunk_settings, (S, m, d))
            for chunk in store.start(resume):
                fill(chunk)
        seeds = np.random.SeedSequence(seed).spawn(trials)
        todo = np.flatnonzero(~done).tolist()
        computed = _run(
            setup,
            seeds,
            todo,
            client,
            workers,
            chunk_trials,
            trials,
            done,
            store,
            fill,
            scenario.name,
            progress,
        )
        raw = ChunkResult(np.arange(trials), estimates, status, iterations)
        result = assemble(scenario, traj, setup, raw, settings)
        result.elapsed = time.perf_counter() - began
        result.computed_trials = computed
    return result


def _run(
    setup: TrialSetup,
    seeds: list[np.random.SeedSequence],
    todo: list[int],
    client: Any,
    workers: int,
    chunk_trials: int | None,
    trials: int,
    done: np.ndarray,
    store: ChunkStore | None,
    fill: Any,
    name: str,
    progress: bool,
) -> int:
    """Run the ``todo`` trials on the chosen executor, saving and filling each chunk."""
    computed = 0
    parallelism = dask_threads(client) if client is not None else workers
    size = chunk_trials or auto_chunk_trials(trials, parallelism, setup.solver)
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
        initial=int(done.sum()),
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
                new = fill(chunk)
                computed += new
                bar.update(new)
        finally:
            close = getattr(results, "close", None)
            if close is not None:
                close()  # stop the executor now (pool shut down, Dask tasks cancelled)
    return computed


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
    else:  # the trajectory trials keep no covariances; an ensemble mean has none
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
        "availability": metrics.mean_std_ci(availability),
        "unlocalizable": "exclude" if penalty is None else "penalty",
        "unlocalizable_penalty_m": penalty,
        "ad": metrics.mean_std_ci(np.full(N, ad)),
        "crlb_mean": float(finite_bound.mean()) if finite_bound.size else float("nan"),
        "crlb_max": float(finite_bound.max()) if finite_bound.size else float("nan"),
        "rms_error": float(np.sqrt(metrics.nan_mean((err * err).reshape(-1), axis=0))),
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
