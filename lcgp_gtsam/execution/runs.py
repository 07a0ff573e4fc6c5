"""``execute``: closed-loop runs of a plan, serial, multi-process or on Dask, and their tables.

The runs come from :mod:`lcgp_gtsam.execution.closed_loop`, their measures from
:mod:`lcgp_gtsam.execution.run_measures`; they run on the Monte Carlo's executors
(:mod:`lcgp_gtsam.montecarlo.executors`). Run k's numbers depend only on (seed, k), and the
tables are assembled in run order, so 1 worker, N workers, Dask and an interrupted-then-resumed
execution give identical tables (the replans' planning times aside: they are measured).

Files are not this package's business: a caller that wants resumable chunk files passes a
``store`` (:class:`RunStore`; :mod:`lcgp_gtsam.io.execution_dir` provides the folder's).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import platform
import sys
import time
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.execution.closed_loop import (
    CONTROLLERS,
    ESTIMATORS,
    ExecutionSetup,
    RunRecord,
    run_chunk,
)
from lcgp_gtsam.execution.online_isam2 import DEFAULT_ISAM2_WINDOW
from lcgp_gtsam.execution.planned_team import planned_team, warn_team_departures
from lcgp_gtsam.execution.replanning import ReplanPolicy, executing_team_options
from lcgp_gtsam.execution.run_measures import EVENT_COLUMNS, RunMeasures, measure_run
from lcgp_gtsam.execution.tracking_gain import default_gain, planned_gain
from lcgp_gtsam.model.motion_limits import step_limits
from lcgp_gtsam.model.noise import RangeModel
from lcgp_gtsam.model.scenario import AXES, Scenario, trajectory_array
from lcgp_gtsam.montecarlo import metrics
from lcgp_gtsam.montecarlo.executors import (
    dask_client,
    dask_threads,
    plan_chunks,
    run_dask,
    run_processes,
    run_serial,
)
from lcgp_gtsam.montecarlo.line_of_sight import obstacle_footprints
from lcgp_gtsam.montecarlo.odometry import DEFAULT_ODOMETRY_SIGMA, check_odometry_sigma

#: Bumped whenever a change alters the numbers, so stale chunk files are never resumed.
RESULTS_FORMAT = 3
#: The per-run figures of runs.csv summarised as mean and 95% CI in summary.json.
SUMMARY_FIGURES: tuple[str, ...] = (
    "lc_violating_fraction",
    "collisions",
    "intrusions",
    "bounds_exits",
    "safe",
    "min_lambda",
    "min_separation",
    "min_clearance",
    "goal_error_mean",
    "goal_error_max",
    "ale",
    "mle",
    "availability",
    "path_length",
    "replans",
    "replans_failed",
)
#: The figures that are fractions in [0, 1]: their CI is the Wilson score interval.
FRACTION_FIGURES: frozenset[str] = frozenset({"safe", "lc_violating_fraction", "availability"})
#: The figures that count events per run: their CI stops at 0 (:func:`metrics.nonnegative_ci`).
COUNT_FIGURES: frozenset[str] = frozenset(
    {"collisions", "intrusions", "bounds_exits", "replans", "replans_failed"}
)
REPLAN_COLUMNS = ["run", "t", "trigger", "planning_time_s", "success", "reason", "timesteps"]
#: Runs per chunk at most: the compiled solver's lockstep wants many, resuming wants few.
MAX_CHUNK_RUNS = {True: 50, False: 10}


class RunStore(Protocol):
    """Where finished runs are kept while an execution runs (e.g. chunk files of a folder).

    ``start`` returns the runs already finished by an earlier, identical execution (the
    fingerprints name it); ``save`` keeps the records of one finished chunk.
    """

    def start(
        self, plan_fingerprint: str, settings_fingerprint: str, settings: dict[str, Any]
    ) -> list[RunRecord]: ...

    def save(self, records: list[RunRecord]) -> None: ...


@dataclass
class ExecutionResult:
    """Outcome of :func:`execute`.

    ``runs``: one row per run; ``timesteps``: one row per run and timestep; ``events``: one
    row per collision, intrusion, bounds exit and LC-violating timestep (run, t, kind, robots,
    depth); ``replans``: one row per replan; ``executed``: the tracks (run, robot, t, true
    position, estimate, planned position, localized). ``summary``: settings, fingerprints,
    versions and every figure of ``runs`` as mean with its 95% CI over runs (what summary.json
    holds). ``records``: the raw runs. ``elapsed`` / ``computed_runs``: wall time and runs
    simulated here (not in any file).
    """

    summary: dict[str, Any]
    runs: pd.DataFrame
    timesteps: pd.DataFrame
    events: pd.DataFrame
    replans: pd.DataFrame
    executed: pd.DataFrame
    records: list[RunRecord] = field(repr=False, default_factory=list)
    elapsed: float = 0.0
    computed_runs: int = 0

    @property
    def safe_fraction(self) -> float:
        """Fraction of runs without collision, intrusion or bounds exit."""
        return float(self.summary["safe_runs"])


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(name, f"expected an integer, got {value!r}")
    if value < minimum:
        raise InputError(name, f"must be at least {minimum}, got {value}")
    return int(value)


def _check_number(value: Any, name: str, *, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(name, f"must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        kind = "a positive" if positive else "a non-negative"
        raise InputError(name, f"must be {kind} finite number, got {value!r}")
    return v


def _check_gain(value: Any) -> float:
    g = _check_number(value, "gain", positive=True)
    if g > 1.0:
        raise InputError("gain", f"must be in (0, 1], got {value!r}")
    return g


def _check_choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise InputError(name, f"unknown {name} {value!r} (use {' or '.join(choices)})")
    return value


def _check_plan(scenario: Scenario, trajectories: Any) -> np.ndarray:
    traj_in = getattr(trajectories, "trajectories", trajectories)  # a PlanResult too
    return np.ascontiguousarray(trajectory_array(scenario, traj_in))


def arrays_fingerprint(scenario: Scenario, trajectories: np.ndarray) -> str:
    """The plan fingerprint of trajectories given as an array (no plan folder, no planner)."""
    from lcgp_gtsam.model.fingerprint import plan_fingerprint

    return plan_fingerprint(scenario, trajectories)


def _plan_settings(trajectories: Any) -> tuple[str | None, dict[str, Any] | None]:
    """The planner and options a ``PlanResult`` was planned with (None, None for arrays)."""
    name = getattr(trajectories, "planner", None)
    info = getattr(trajectories, "info", None)
    if not isinstance(name, str) or not isinstance(info, dict):
        return None, None
    options = dict(info.get("options") or {})
    rules = info.get("rules")
    if isinstance(rules, str) and rules != "default":
        options["rules"] = rules
    return name, options


def _anchor_release(scenario: Scenario, trajectories: Any, value: Any) -> int:
    """The original plan's anchor release time in timesteps: ``value`` when it is a number,
    else (``"auto"``) the one the plan recorded (a ``PlanResult``'s ``info``) or the one the
    planner resolves for the scenario's roadmap."""
    if not isinstance(value, str):
        return int(value)
    info = getattr(trajectories, "info", None)
    if isinstance(info, dict) and isinstance(info.get("anchor_release_timesteps"), int):
        return int(info["anchor_release_timesteps"])
    from lcgp_gtsam.planning.roadmap_search.planner import (
        RoadmapContext,
        resolve_anchor_release,
    )

    return resolve_anchor_release(scenario, RoadmapContext.shared(scenario).roadmap, value)


def _estimator_model(scenario: Scenario) -> tuple[RangeModel | None, bool]:
    """(the Localizer's range model, None when plain least squares on the noise's sigmas;
    whether the compiled solver reproduces it)."""
    model = scenario.range_model
    noise = scenario.noise
    if model.estimate_bias != "none":
        raise InputError(
            "estimator.estimate_bias",
            f"{model.estimate_bias}: estimated range biases are not supported in closed-loop "
            "execution",
        )
    if model.plain and (model.model, model.sigma, model.nu) == (noise.model, noise.sigma, noise.nu):
        return None, True
    return model, False


def versions() -> dict[str, str]:
    """Versions of what produced an execution (recorded in its summary)."""
    import gtsam

    from lcgp_gtsam._version import __version__

    return {
        "lcgp_gtsam": __version__,
        "gtsam": str(getattr(gtsam, "__version__", "unknown")),
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "python": platform.python_version(),
    }


def _figure_ci(name: str, values: np.ndarray) -> dict[str, Any]:
    """Mean, std and 95% CI over runs of one summary figure: the Wilson interval for a
    fraction, a t-interval cut at 0 for a count, the t-interval otherwise."""
    if name in FRACTION_FIGURES:
        return metrics.fraction_ci(values)
    if name in COUNT_FIGURES:
        return metrics.nonnegative_ci(values)
    return metrics.mean_std_ci(values)


def execute(
    scenario: Scenario,
    trajectories: Any,
    *,
    runs: int = 10,
    seed: int = 0,
    estimator: str | None = None,
    odometry_sigma: float | None = None,
    motion_noise: float | None = None,
    controller: str | None = None,
    gain: float | None = None,
    isam2_window: int | None = DEFAULT_ISAM2_WINDOW,
    workers: int = 1,
    dask: Any = None,
    progress: bool = False,
    replan_every: int | None = None,
    replan_on_deviation: float | None = None,
    planner: str | None = None,
    planner_options: dict[str, Any] | None = None,
    plan_fingerprint: str | None = None,
    chunk_runs: int | None = None,
    store: RunStore | None = None,
) -> ExecutionResult:
    """Closed-loop execution of a plan: ``runs`` runs of the team following ``trajectories``
    ((n, T, d), or a ``PlanResult``) in ``scenario`` from its own estimates.

    Run k is seeded with ``SeedSequence(seed).spawn(runs)[k]`` (see
    :mod:`lcgp_gtsam.execution.closed_loop` for what a run does and draws). ``estimator``:
    "snapshot" (per-timestep MAP from the dead-reckoned prediction, the scenario's
    ``estimator:`` range model; compiled where the model is plain least squares) or "isam2"
    (ISAM2 with simulated odometry of ``odometry_sigma`` m per axis per step, keeping the
    last ``isam2_window`` timesteps and marginalizing older ones; None keeps the whole history,
    :mod:`lcgp_gtsam.execution.online_isam2`).
    ``motion_noise``: Gaussian std (m) per axis per step of every non-anchor's motion;
    ``controller``: "waypoint" (command the displacement from the estimate to the next
    waypoint) or "tracking" (the planned displacement plus ``gain`` times the estimated
    deviation from the plan, :mod:`lcgp_gtsam.model.tracking`), at most the roadmap's
    ``max_edge`` and the slowest robot's step limit
    (:func:`lcgp_gtsam.model.motion_limits.step_limits`); ``gain`` in (0, 1], by default the
    best gain of the plan's typical CRLB sigma for the snapshot estimator and 1 for isam2
    (:mod:`lcgp_gtsam.execution.tracking_gain`); the gain used is in ``summary["settings"]``.
    ``workers`` > 1: local processes; ``dask``: a scheduler address or a
    ``dask.distributed.Client`` instead. ``progress``: a tqdm bar.

    Replanning: ``replan_every`` (timesteps) and/or ``replan_on_deviation`` (metres: some
    non-anchor's estimate that far from its planned position) replan the rest of the motion
    from the current estimates with ``planner`` and ``planner_options``; when neither is given,
    those a ``PlanResult`` was planned with (its risk and accuracy options too), else "lcgp"
    with its defaults. With a risk bound, the options describing the executing team (the
    planner's estimator, odometry, controller, gain and motion noise, where it declares them)
    are set to this execution's (see :mod:`lcgp_gtsam.execution.replanning`); the replans'
    options are in ``summary["settings"]["planner_options"]``.

    The team: ``estimator``, ``odometry_sigma``, ``motion_noise``, ``controller`` and ``gain``
    left None take the values a risk-bounded ``PlanResult``'s certificate assumes
    (:mod:`lcgp_gtsam.execution.planned_team`), else "snapshot", 0.1 m, 0.05 m, "waypoint"
    and the default gain; set otherwise for a risk plan, a warning says that its certificate
    does not cover this execution.

    ``plan_fingerprint``: the plan's (plan.json ``fingerprint``; computed from the arrays when
    not given); ``chunk_runs``: runs per task and chunk; ``store``: keeps finished chunks and
    gives back those of an earlier identical execution (resume). Bad arguments raise
    ``InputError``.
    """
    if not isinstance(scenario, Scenario):
        raise InputError("scenario", f"expected a Scenario, got {type(scenario).__name__}")
    traj = _check_plan(scenario, trajectories)
    info = getattr(trajectories, "info", None)
    team = planned_team(info.get("risk") if isinstance(info, dict) else None)
    chosen: dict[str, Any] = {
        "estimator": estimator,
        "odometry_sigma": odometry_sigma,
        "controller": controller,
        "gain": gain,
        "motion_noise": motion_noise,
    }
    warn_team_departures(team, chosen)
    estimator = team.get("estimator", "snapshot") if estimator is None else estimator
    controller = team.get("controller", "waypoint") if controller is None else controller
    if odometry_sigma is None:
        odometry_sigma = team.get("odometry_sigma", DEFAULT_ODOMETRY_SIGMA)
    if motion_noise is None:
        motion_noise = team.get("motion_noise", 0.05)
    runs = _check_int(runs, "runs", 1)
    seed = _check_int(seed, "seed", 0)
    workers = _check_int(workers, "workers", 1)
    estimator = _check_choice(estimator, "estimator", ESTIMATORS)
    controller = _check_choice(controller, "controller", CONTROLLERS)
    odometry_sigma = check_odometry_sigma(odometry_sigma)
    motion_noise = _check_number(motion_noise, "motion_noise", positive=False)
    if chunk_runs is not None:
        chunk_runs = _check_int(chunk_runs, "chunk_runs", 1)
    if isam2_window is not None:
        isam2_window = _check_int(isam2_window, "isam2_window", 1)
    if gain is not None:
        gain = _check_gain(gain)
        if controller != "tracking":
            raise InputError("gain", "is the tracking controller's (use controller 'tracking')")
    if scenario.anchors.all():
        raise InputError("scenario", f"{scenario.name!r} has no non-anchor robot to execute")
    range_model, plain = _estimator_model(scenario)
    policy = None
    if replan_every is not None or replan_on_deviation is not None:
        every = None if replan_every is None else _check_int(replan_every, "replan_every", 1)
        deviation = None
        if replan_on_deviation is not None:
            deviation = _check_number(replan_on_deviation, "replan_on_deviation", positive=True)
        name, given = planner, planner_options
        if name is None and given is None:
            name, given = _plan_settings(trajectories)
        name = "lcgp" if name is None else name
        if not isinstance(name, str) or not name:
            raise InputError("planner", f"expected a planner name, got {planner!r}")
        options = dict(given or {})
        if not all(isinstance(k, str) for k in options):
            raise InputError("planner_options", "expected a dict of option names to values")
        from lcgp_gtsam.planning.registry import get_planner

        spec = get_planner(name)
        resolved = spec.resolve(dict(options))  # an unknown planner or option fails now
        release = None
        if spec.has_option("anchor_release"):
            release = _anchor_release(scenario, trajectories, resolved["anchor_release"])
        policy = ReplanPolicy(
            every, deviation, name, options, release, spec.has_option("start_sigma")
        )
        declared = spec.has_option
    if plan_fingerprint is None:
        plan_fingerprint = arrays_fingerprint(scenario, traj)
    elif not isinstance(plan_fingerprint, str) or not plan_fingerprint:
        raise InputError(
            "plan_fingerprint", f"expected a non-empty string, got {plan_fingerprint!r}"
        )

    gain_sigma: float | None = None
    if controller == "waypoint":
        gain = 1.0
    elif gain is None:
        info = getattr(trajectories, "info", None)
        gain = planned_gain(info.get("risk") if isinstance(info, dict) else None)
        if gain is None:
            gain, gain_sigma = default_gain(scenario, traj, estimator, motion_noise)
    if policy is not None:  # a risk-bounded plan's replans get the executing team's margins
        team = {
            "estimator": estimator,
            "odometry_sigma": odometry_sigma,
            "controller": controller,
            "gain": float(gain),
            "motion_noise": motion_noise,
        }
        options = executing_team_options(declared, policy.options, team)
        changed = [
            f"{k} {policy.options[k]!r} -> {v!r}"
            for k, v in options.items()
            # an option left to the planner (None, e.g. its gain) assumed nothing
            if policy.options.get(k) is not None and policy.options[k] != v
        ]
        if changed:
            warnings.warn(
                "the plan's risk margins assume another executing team than this one; "
                f"replans plan for this one ({', '.join(changed)})",
                UserWarning,
                stacklevel=2,
            )
        policy = dataclasses.replace(policy, options=options)

    began = time.perf_counter()
    batched = plain and estimator == "snapshot"
    setup = ExecutionSetup(
        scenario=scenario,
        plan=traj,
        estimator=estimator,
        odometry_sigma=odometry_sigma,
        motion_noise=motion_noise,
        controller=controller,
        range_model=range_model,
        batched=batched,
        obstacles=obstacle_footprints(scenario) if scenario.noise.needs_world else None,
        # the controller's longest step: the roadmap's, or the slowest robot's step limit
        max_step=float(min(scenario.roadmap.max_edge, step_limits(scenario).min())),
        replanning=policy,
        gain=float(gain),
        isam2_window=isam2_window,
    )
    settings: dict[str, Any] = {
        "scenario": scenario.name,
        "runs": runs,
        "seed": seed,
        "estimator": estimator,
        "odometry_sigma": odometry_sigma if estimator == "isam2" else None,
        "isam2_window": isam2_window if estimator == "isam2" else None,
        "motion_noise": motion_noise,
        "controller": controller,
        "gain": setup.gain if controller == "tracking" else None,
        "gain_sigma": gain_sigma,
        "max_step": setup.max_step,
        "solver": "batched" if batched else "gtsam",
        "noise": dataclasses.asdict(scenario.noise),
        "range_model": scenario.range_model.to_dict(),
        "replan_every": None if policy is None else policy.every,
        "replan_on_deviation": None if policy is None else policy.on_deviation,
        "planner": None if policy is None else policy.planner,
        "planner_options": None if policy is None else policy.options,
        "anchor_release": None if policy is None else policy.anchor_release,
        "results_format": RESULTS_FORMAT,
    }
    settings_fp = hashlib.sha256(
        json.dumps(
            {**settings, "scenario_yaml": scenario.to_yaml()}, sort_keys=True, default=str
        ).encode()
    ).hexdigest()

    records: dict[int, RunRecord] = {}
    with _Client(dask) as client:
        if store is not None:
            for rec in store.start(plan_fingerprint, settings_fp, settings):
                if rec.run < runs:
                    records[rec.run] = rec
        seeds = np.random.SeedSequence(seed).spawn(runs)
        todo = [k for k in range(runs) if k not in records]
        computed = _run(
            setup,
            seeds,
            todo,
            client,
            workers,
            chunk_runs,
            runs,
            records,
            store,
            scenario.name,
            progress,
        )
    ordered = [records[k] for k in range(runs)]
    result = assemble(scenario, ordered, settings)
    result.summary.update(
        plan_fingerprint=plan_fingerprint,
        settings_fingerprint=settings_fp,
        versions=versions(),
    )
    result.elapsed = time.perf_counter() - began
    result.computed_runs = computed
    return result


class _Client:
    """The Dask client of ``dask`` for the duration of an execution (closed if made here)."""

    def __init__(self, dask: Any) -> None:
        self.dask = dask
        self.client: Any = None
        self.owned = False

    def __enter__(self) -> Any:
        if self.dask is not None:
            self.client, self.owned = dask_client(self.dask)
        return self.client

    def __exit__(self, *exc: object) -> None:
        if self.owned and self.client is not None:
            self.client.close()


def execute_chunk(
    setup: ExecutionSetup, runs: Sequence[int], seeds: Sequence[np.random.SeedSequence]
) -> list[RunRecord]:
    """The executors' unit of work: simulate the runs and measure them (in the worker)."""
    records = run_chunk(setup, runs, seeds)
    for rec in records:
        rec.measures = measure_run(setup.scenario, rec)
    return records


def _chunk_size(runs: int, parallelism: int, batched: bool) -> int:
    share = math.ceil(runs / ((2 if batched else 4) * max(1, parallelism)))
    return max(1, min(MAX_CHUNK_RUNS[batched], share))


def _run(
    setup: ExecutionSetup,
    seeds: list[np.random.SeedSequence],
    todo: list[int],
    client: Any,
    workers: int,
    chunk_runs: int | None,
    runs: int,
    records: dict[int, RunRecord],
    store: RunStore | None,
    name: str,
    progress: bool,
) -> int:
    """Simulate the ``todo`` runs on the chosen executor, keeping each finished chunk."""
    parallelism = dask_threads(client) if client is not None else workers
    size = chunk_runs or _chunk_size(runs, parallelism, setup.batched)
    chunks = plan_chunks(todo, seeds, size)
    results: Iterable[list[RunRecord]]
    if not chunks:
        results = iter(())
    elif client is not None:
        results = run_dask(setup, chunks, client, run=execute_chunk)
    elif workers > 1 and len(chunks) > 1:
        results = run_processes(setup, chunks, workers, run=execute_chunk)
    else:
        results = run_serial(setup, chunks, run=execute_chunk)
    from tqdm.auto import tqdm

    computed = 0
    with tqdm(
        total=runs,
        initial=len(records),
        unit="run",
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
                for rec in chunk:
                    records[rec.run] = rec
                computed += len(chunk)
                bar.update(len(chunk))
        finally:
            close = getattr(results, "close", None)
            if close is not None:
                close()  # stop the executor now (pool shut down, Dask tasks cancelled)
    return computed


def _executed_frame(scenario: Scenario, records: list[RunRecord]) -> pd.DataFrame:
    names = np.array(scenario.robot_names, dtype=object)
    d = scenario.dimension
    parts = []
    for rec in records:
        T, n, _ = rec.true.shape
        frame: dict[str, Any] = {
            "run": rec.run,
            "robot": np.tile(names, T),
            "t": np.repeat(np.arange(T), n),
        }
        for k in range(d):
            frame[AXES[k]] = rec.true[:, :, k].ravel()
        for k in range(d):
            frame[f"est_{AXES[k]}"] = rec.belief[:, :, k].ravel()
        for k in range(d):
            frame[f"plan_{AXES[k]}"] = rec.planned[:, :, k].ravel()
        frame["localized"] = np.repeat(rec.localized, n)
        parts.append(pd.DataFrame(frame))
    out = pd.concat(parts, ignore_index=True)
    order = {name: i for i, name in enumerate(scenario.robot_names)}
    key = out["robot"].map(order)
    return (
        out.assign(_k=key)
        .sort_values(["run", "_k", "t"], kind="stable")
        .drop(columns="_k")
        .reset_index(drop=True)
    )


def assemble(
    scenario: Scenario, records: list[RunRecord], settings: dict[str, Any]
) -> ExecutionResult:
    """The tables and the summary of finished runs (in run order)."""
    measures: list[RunMeasures] = []
    for rec in records:
        if rec.measures is None:  # a run read back from a chunk file
            rec.measures = measure_run(scenario, rec)
        measures.append(rec.measures)
    runs = pd.DataFrame([m.row for m in measures])
    timesteps = pd.concat([m.timesteps for m in measures], ignore_index=True)
    event_parts = [m.events for m in measures if len(m.events)]
    events = (
        pd.concat(event_parts, ignore_index=True)
        if event_parts
        else pd.DataFrame({c: [] for c in EVENT_COLUMNS})
    )
    replans = pd.DataFrame(
        [
            (rec.run, r.t, r.trigger, r.seconds, r.success, r.reason, r.timesteps)
            for rec in records
            for r in rec.replans
        ],
        columns=REPLAN_COLUMNS,
    )
    stats = {name: _figure_ci(name, runs[name].to_numpy(dtype=float)) for name in SUMMARY_FIGURES}
    summary: dict[str, Any] = {
        "kind": "lcgp-execution",
        "scenario": scenario.name,
        "runs": len(records),
        "safe_runs": float(runs["safe"].mean()),
        "collisions_per_run": float(runs["collisions"].mean()),
        "intrusions_per_run": float(runs["intrusions"].mean()),
        "lc_violating_fraction": float(runs["lc_violating_fraction"].mean()),
        "ale": stats["ale"]["mean"],
        "settings": settings,
        "statistics": stats,
    }
    return ExecutionResult(
        summary=summary,
        runs=runs,
        timesteps=timesteps,
        events=events,
        replans=replans,
        executed=_executed_frame(scenario, records),
        records=records,
    )
