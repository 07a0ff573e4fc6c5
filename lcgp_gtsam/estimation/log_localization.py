"""Localize a team from a measured range log (no true position needed): ``localize_log``.

The log is pandas frames in the formats of :mod:`lcgp_gtsam.io.log_csv` (docs/formats.md,
"Range logs"). Three estimators:

- ``snapshot``: one :class:`~lcgp_gtsam.estimation.localizer.Localizer` per timestep, from the
  ranges of that timestep only, started from the previous timestep's estimate (the scenario
  starts at the first timestep) or from the scenario starts or a given trajectory. A
  non-anchor whose position the timestep's ranges do not determine (its coordinates touch the
  null space of the information matrix at the estimate) gets NaN and status
  ``unlocalizable``; the others keep theirs. Marginal covariances come from
  ``gtsam.Marginals``; when some robot is undetermined (no marginal exists for the whole
  graph) those of the others are the inverse of the information restricted to them.
- ``smoothing`` / ``isam2``: the whole trajectory at once, with odometry, by
  :func:`lcgp_gtsam.estimation.smoother.smooth_trajectory` (batch LM or one ISAM2 update per
  timestep). The initial guess is the scenario starts (or the given trajectory), carried
  forward by the odometry when there is some. Unicycle odometry
  (``robot,t,distance,heading_change``, 2-D) makes the states ``Pose2``; without a given
  trajectory its initial guess is a first solve without odometry (the robots a timestep does
  not determine keep their previous estimate, the scenario start at first), whose motion gives
  the initial headings. Its bound is not computed: the summary then gives the snapshot bound
  (``crlb_kind: snapshot``).

Each range's sigma is the log's ``sigma`` column, else the estimator's: ``range_model.sigma``
for Gaussian ranges, ``sigma * measured range`` for log-normal ones.

With ``truth`` the summary holds the RMS position error over every localized (non-anchor
robot, timestep) and, beside it, the Cramer-Rao bound of the scenario's measurement model at
the true positions (:func:`lcgp_gtsam.estimation.fim.fim_numpy`: every pair closer than the
sensing radius measured once with the estimator's nominal noise):
``crlb_rms_m = sqrt(mean over timesteps of trace(F_t^-1) / non-anchors)``. That is the
snapshot bound (``crlb_kind: snapshot``). The smoothing estimators use more information (the
odometry links the timesteps), so their bound is that of the trajectory problem
(:func:`lcgp_gtsam.estimation.trajectory_crlb.trajectory_crlb`, the same F_t plus the
odometry information with the estimator's odometry sigma where the log has odometry):
``crlb_kind: smoothing`` for the batch smoother (every measurement of the trajectory) and
``filtering`` for ``isam2``, whose estimate at t uses the measurements up to t only; F_t^-1 is
then the CRLB block of timestep t of that problem. The snapshot bound is kept beside it
(``crlb_snapshot_rms_m``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.anchor_ranges import CONTRADICTION_SIGMAS, contradicting_anchor_ranges
from lcgp_gtsam.estimation.consistency import nees, nees_summary
from lcgp_gtsam.estimation.degenerate_settings import check_odometry_sigma_scale
from lcgp_gtsam.estimation.fim import fim_numpy
from lcgp_gtsam.estimation.localizer import LMSettings, LocalizationStatus
from lcgp_gtsam.estimation.robust_snapshot import GNC_LOSSES, SNAPSHOT_METHODS, solve_snapshot
from lcgp_gtsam.estimation.trajectory_crlb import trajectory_crlb
from lcgp_gtsam.model.measures import SINGULAR_RTOL
from lcgp_gtsam.model.noise import RangeModel
from lcgp_gtsam.model.range_log import (
    ODOMETRY_FORMS,
    RangeLog,
    estimates_frame,
    odometry_timesteps,
    parse_odometry,
    parse_positions,
    parse_range_log,
)
from lcgp_gtsam.model.range_log import odometry_form as frame_odometry_form
from lcgp_gtsam.model.scenario import Scenario

__all__ = ["ESTIMATORS", "INIT_MODES", "LogLocalization", "localize_log"]

ESTIMATORS: tuple[str, ...] = ("snapshot", "smoothing", "isam2")
INIT_MODES: tuple[str, ...] = ("starts", "previous")
EstimatorName = Literal["snapshot", "smoothing", "isam2"]
#: The Cramer-Rao bound each estimator is compared with (module docstring).
CRLB_KINDS: dict[str, str] = {
    "snapshot": "snapshot",
    "smoothing": "smoothing",
    "isam2": "filtering",
}
#: Smallest range (m) a log-normal sigma is scaled by (a zero range would give sigma 0).
MIN_LOGNORMAL_RANGE = 1.0e-3
_ANCHOR = "anchor"


@dataclass
class LogLocalization:
    """What :func:`localize_log` found.

    ``estimates``: the ``estimates.csv`` frame (docs/formats.md). ``summary``: counts,
    statuses, RMSE and CRLB when truth was given, estimated biases. ``times`` (T,),
    ``positions`` (T, n, d) (NaN where not localized), ``status`` (T, n) texts (``anchor`` for
    anchors), ``covariances`` (T, n, d, d) or None, ``biases`` (T, n) total estimated range
    biases per timestep (snapshot with ``estimate_bias``; NaN elsewhere) or None.
    """

    estimates: pd.DataFrame
    summary: dict[str, Any]
    times: np.ndarray
    positions: np.ndarray
    status: np.ndarray
    covariances: np.ndarray | None = None
    biases: np.ndarray | None = None
    truth: np.ndarray | None = field(default=None, repr=False)
    #: (T, n, d) the alternative position of each ``ambiguous`` estimate (NaN where none).
    alternatives: np.ndarray | None = None
    #: (T, n) e^T P^-1 e of each estimate against ``truth`` (NaN without covariance or truth).
    nees: np.ndarray | None = None


def _sigmas(step_sigmas: np.ndarray, ranges: np.ndarray, model: RangeModel) -> np.ndarray:
    """Each range's sigma: the log's where given, else the estimator model's scale of the
    measured range (floored, for a length-scaled law)."""
    own = model.scale(np.maximum(ranges, MIN_LOGNORMAL_RANGE))
    return np.where(np.isfinite(step_sigmas), step_sigmas, own)


def _init_trajectory(
    scenario: Scenario, log: RangeLog, init: object, source: str = "init"
) -> np.ndarray | None:
    """(T, n, d) initial guess given as an array or a frame; None for the named modes."""
    if isinstance(init, str):
        if init not in INIT_MODES:
            raise InputError(
                "init", f"unknown mode {init!r} (use starts, previous or a trajectory)"
            )
        return None
    T, n, d = log.num_timesteps, len(scenario.robots), scenario.dimension
    if isinstance(init, pd.DataFrame):
        every = np.ones(n, dtype=bool)
        return parse_positions(scenario, init, log.times, every, source=source, what="a robot")
    arr = np.asarray(init, dtype=float)
    if arr.shape != (T, n, d) or not np.all(np.isfinite(arr)):
        raise InputError("init", f"expected a finite ({T}, {n}, {d}) trajectory")
    return arr


def _snapshot(
    scenario: Scenario,
    log: RangeLog,
    model: RangeModel,
    init: object,
    lm: LMSettings | None,
    marginals: bool,
    progress: bool,
    method: str = "lm",
    loss: str = "tls",
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, dict[str, int], np.ndarray
]:
    from tqdm.auto import tqdm

    anc = scenario.anchors
    na = np.flatnonzero(~anc)
    T, n, d = log.num_timesteps, len(scenario.robots), scenario.dimension
    given = _init_trajectory(scenario, log, init)
    positions = np.full((T, n, d), np.nan)
    alternatives = np.full((T, n, d), np.nan)
    status = np.full((T, n), LocalizationStatus.UNLOCALIZABLE.value, dtype=object)
    status[:, anc] = _ANCHOR
    cov = np.full((T, n, d, d), np.nan) if marginals else None
    biases = np.full((T, n), np.nan) if model.estimate_bias != "none" else None
    solves = dict.fromkeys((s.value for s in LocalizationStatus), 0)
    last = scenario.starts.copy()
    for k in tqdm(range(T), desc="localize", disable=not progress, leave=False):
        pairs, z, step_sig = log.steps[k]
        apos = log.anchor_positions[k]
        sig = _sigmas(step_sig, z, model)
        if given is not None:
            start = given[k].copy()
        elif init == "previous":
            start = last.copy()
        else:
            start = scenario.starts.copy()
        start[anc] = apos
        res = solve_snapshot(
            anc, apos, pairs, z, sig, start, method=method, loss=loss, range_model=model, lm=lm
        )
        solves[res.solve_status.value] += 1
        positions[k, anc] = apos
        ok = na[np.isfinite(res.estimates[na, 0])]
        positions[k, ok] = res.estimates[ok]
        status[k, na] = [str(s) for s in res.status[na]]
        alternatives[k] = res.alternatives
        last[ok] = res.estimates[ok]
        last[anc] = apos
        if biases is not None and res.biases is not None:
            biases[k] = res.biases
        if cov is not None:
            cov[k, na] = res.covariances[na]
    return positions, status, cov, biases, solves, alternatives


def _smoothed(
    scenario: Scenario,
    log: RangeLog,
    model: RangeModel,
    estimator: str,
    init: object,
    odometry: pd.DataFrame | np.ndarray | None,
    odometry_sigma: float | np.ndarray,
    lm: LMSettings | None,
    marginals: bool,
    odometry_kind: str = "world",
    odometry_heading_sigma: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, dict[str, int]]:
    try:
        from lcgp_gtsam.estimation.smoother import smooth_trajectory
    except ImportError:
        raise InputError(
            "estimator", f"{estimator!r} needs the trajectory smoother, which is not available"
        ) from None
    anc = scenario.anchors
    T, n, d = log.num_timesteps, len(scenario.robots), scenario.dimension
    odo = _odometry_array(scenario, log, odometry)
    given = _init_trajectory(scenario, log, init)
    steps_in = [(p, z, _sigmas(s, z, model)) for p, z, s in log.steps]
    unicycle = odometry_kind == "unicycle" and odo is not None
    if given is None and unicycle:
        start = _snapshot_start(smooth_trajectory, scenario, log, steps_in, model, lm)
    elif given is None:
        start = np.broadcast_to(scenario.starts, (T, n, d)).copy()
        if odo is not None and T > 1:
            steps = np.nan_to_num(odo, nan=0.0)
            start[1:] += np.cumsum(steps, axis=0)
    else:
        start = given
    start[:, anc] = log.anchor_positions
    method = "batch" if estimator == "smoothing" else "isam2"
    out = smooth_trajectory(
        anc,
        log.anchor_positions,
        steps_in,
        start,
        odometry=odo,
        odometry_sigma=odometry_sigma,
        range_model=model,
        method=method,
        lm=lm,
        marginals=marginals,
        odometry_kind=odometry_kind if odo is not None else "world",
        odometry_heading_sigma=odometry_heading_sigma,
    )
    codes = np.asarray(out.status)
    texts = LocalizationStatus.decode(codes)
    status = np.empty((T, n), dtype=object)
    status[:] = texts[:, None]
    status[:, anc] = _ANCHOR
    positions = np.asarray(out.estimates, dtype=float)
    lost = ~np.isfinite(positions[..., 0])
    lost[:, anc] = False
    status[lost] = LocalizationStatus.UNLOCALIZABLE.value
    solves = dict.fromkeys((s.value for s in LocalizationStatus), 0)
    for text in texts.tolist():
        solves[text] += 1
    return positions, status, out.covariances, None, solves


def _snapshot_start(
    smooth: Callable[..., Any],
    scenario: Scenario,
    log: RangeLog,
    steps: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    model: RangeModel,
    lm: LMSettings | None,
) -> np.ndarray:
    """(T, n, d) a start for unicycle smoothing: the trajectory solved without odometry, each
    undetermined robot at its previous estimate (its scenario start at first)."""
    T, n, d = log.num_timesteps, len(scenario.robots), scenario.dimension
    start = np.broadcast_to(scenario.starts, (T, n, d)).copy()
    start[:, scenario.anchors] = log.anchor_positions
    plain = replace(model, estimate_bias="none")
    pre = smooth(
        scenario.anchors,
        log.anchor_positions,
        steps,
        start,
        range_model=plain,
        method="batch",
        lm=lm,
    )
    est = np.asarray(pre.estimates, dtype=float)
    for t in range(T):
        lost = ~np.isfinite(est[t, :, 0])
        est[t, lost] = est[t - 1, lost] if t > 0 else start[0, lost]
    return est


def odometry_form_of(odometry: object, given: str) -> str:
    """The odometry's form: a frame's own (:func:`~lcgp_gtsam.model.range_log.odometry_form`),
    else ``given`` (for an array)."""
    if given not in ODOMETRY_FORMS:
        raise InputError("odometry_form", f"unknown form {given!r} (use world or unicycle)")
    if isinstance(odometry, pd.DataFrame):
        return frame_odometry_form(odometry)
    return given


def _odometry_array(
    scenario: Scenario, log: RangeLog, odometry: pd.DataFrame | np.ndarray | None
) -> np.ndarray | None:
    """(T-1, n, d) odometry displacements (NaN rows: none) from a frame or an array."""
    if isinstance(odometry, pd.DataFrame):
        return parse_odometry(scenario, odometry, log.times)
    if odometry is None:
        return None
    shape = (max(log.num_timesteps - 1, 0), len(scenario.robots), scenario.dimension)
    try:
        arr = np.asarray(odometry, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            "odometry",
            f"expected a frame or a {shape} array of numbers, got {type(odometry).__name__}",
        ) from None
    if arr.shape != shape:
        raise InputError("odometry", f"expected shape {shape}, got {arr.shape}")
    return arr


def _odometry_sigma(value: object) -> float | np.ndarray:
    """The odometry sigma as a number or an array of numbers (shapes are checked later)."""
    try:
        out = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError("odometry_sigma", f"expected a positive number, got {value!r}") from None
    return float(out) if out.ndim == 0 else out


def _trajectory_crlb(
    scenario: Scenario,
    truth: np.ndarray,
    model: RangeModel,
    estimator: str,
    odometry: np.ndarray | None,
    odometry_sigma: float | np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(T, n) per-robot sqrt(trace) CRLB blocks and (T,) traces of the trajectory problem the
    smoothing estimators solve (module docstring), at the true positions."""
    nominal = model.nominal()
    has = None if odometry is None else np.isfinite(odometry).all(axis=-1)
    bound = trajectory_crlb(
        truth,
        scenario.anchors,
        scenario.sensing_radius,
        nominal,
        odometry_sigma=None if odometry is None else odometry_sigma,
        has_odometry=has,
        kind="filtering" if estimator == "isam2" else "smoothing",
    )
    return bound.per_robot, bound.trace


def _crlb(
    scenario: Scenario, truth: np.ndarray, model: RangeModel
) -> tuple[np.ndarray, np.ndarray]:
    """(T, n) per-robot sqrt(trace) CRLB blocks and (T,) trace(F^-1) per timestep, at the true
    positions under the scenario's measurement model (inf where F is singular)."""
    anc = scenario.anchors
    na = np.flatnonzero(~anc)
    d = scenario.dimension
    nominal = model.nominal()
    T, n = truth.shape[0], truth.shape[1]
    per_robot = np.full((T, n), np.nan)
    trace = np.full(T, np.inf)
    for k in range(T):
        try:
            fim = fim_numpy(truth[k], anc, scenario.sensing_radius, nominal)
        except InputError:  # coincident robots: no bound
            continue
        if fim.shape[0] == 0:
            trace[k] = 0.0
            continue
        lam = np.linalg.eigvalsh(fim)
        if lam[0] <= SINGULAR_RTOL * max(1.0, float(lam[-1])):
            per_robot[k, na] = np.inf
            continue
        inv = np.linalg.inv(fim)
        diag = np.diag(inv).reshape(na.size, d).sum(axis=1)
        per_robot[k, na] = np.sqrt(diag)
        trace[k] = float(diag.sum())
    return per_robot, trace


def localize_log(
    scenario: Scenario,
    ranges: pd.DataFrame,
    anchors: pd.DataFrame | None = None,
    *,
    init: str | np.ndarray | pd.DataFrame = "previous",
    range_model: RangeModel | None = None,
    estimator: str = "snapshot",
    odometry: pd.DataFrame | np.ndarray | None = None,
    odometry_sigma: float | np.ndarray = 0.1,
    odometry_form: str = "world",
    odometry_heading_sigma: float = 0.05,
    truth: pd.DataFrame | None = None,
    marginals: bool = True,
    lm: LMSettings | None = None,
    progress: bool = False,
    snapshot_method: str = "lm",
    gnc_loss: str = "tls",
) -> LogLocalization:
    """Localize the team of ``scenario`` from a range log (module docstring).

    ``ranges``/``anchors``/``odometry``/``truth``: frames in the formats of docs/formats.md
    (``anchors`` None: static anchors at their scenario starts; ``odometry`` also as a
    (T-1, n, d) array, for ``smoothing``/``isam2`` only). ``init``: "previous" (default: the
    previous timestep's estimate, the scenario starts at the first), "starts", or a (T, n, d)
    array / ``robot,t,x,y[,z]`` frame. ``range_model``: the estimator's model (default
    ``scenario.range_model``). ``estimator``: snapshot, smoothing or isam2. ``marginals``:
    marginal std/cov columns. ``truth`` is only compared with, never used to estimate.
    ``odometry_form``: "world" or "unicycle" for an odometry array (a frame's columns say
    which it is); ``odometry_heading_sigma``: the unicycle heading change's sigma (rad/step).
    ``snapshot_method``: how the snapshot estimator solves each timestep
    (:func:`~lcgp_gtsam.estimation.robust_snapshot.solve_snapshot`): ``"lm"`` (the range
    model's kernel) or ``"gnc"`` (graduated non-convexity with ``gnc_loss`` ``"tls"`` or
    ``"gm"``; the range model's kernel is then not used).
    """
    if not isinstance(scenario, Scenario):
        raise InputError("scenario", f"expected a Scenario, got {type(scenario).__name__}")
    if estimator not in ESTIMATORS:
        raise InputError(
            "estimator", f"unknown estimator {estimator!r} (use {', '.join(ESTIMATORS)})"
        )
    model = scenario.range_model if range_model is None else range_model
    if not isinstance(model, RangeModel):
        raise InputError("range_model", "expected a RangeModel or None")
    if snapshot_method not in SNAPSHOT_METHODS:
        raise InputError(
            "snapshot_method",
            f"unknown method {snapshot_method!r} (use {' or '.join(SNAPSHOT_METHODS)})",
        )
    if gnc_loss not in GNC_LOSSES:
        raise InputError("gnc_loss", f"unknown loss {gnc_loss!r} (use {' or '.join(GNC_LOSSES)})")
    if snapshot_method == "gnc" and estimator != "snapshot":
        raise InputError("snapshot_method", "gnc solves snapshots (use --estimator snapshot)")
    if isinstance(odometry, pd.DataFrame):
        parsed = parse_range_log(scenario, ranges, anchors, also=odometry_timesteps(odometry))
    else:
        parsed = parse_range_log(scenario, ranges, anchors, span=odometry is not None)
    log, rejected = _reject_anchor_contradictions(scenario, parsed, model)
    odometry_sigma = _odometry_sigma(odometry_sigma)
    if isinstance(init, str) and init not in INIT_MODES:
        raise InputError("init", f"unknown mode {init!r} (use starts, previous or a trajectory)")
    true_pos = None
    if truth is not None:
        every = np.ones(len(scenario.robots), dtype=bool)
        true_pos = parse_positions(
            scenario, truth, log.times, every, source="truth.csv", what="a robot"
        )
    if estimator == "snapshot":
        if odometry is not None:
            raise InputError("odometry", "the snapshot estimator uses no odometry (use smoothing)")
        positions, status, cov, biases, solves, alternatives = _snapshot(
            scenario, log, model, init, lm, marginals, progress, snapshot_method, gnc_loss
        )
    else:
        form = odometry_form_of(odometry, odometry_form)
        if odometry is not None:
            used = [_sigmas(sig, z, model) for _, z, sig in log.steps]
            check_odometry_sigma_scale(odometry_sigma, np.concatenate([np.zeros(0), *used]))
        positions, status, cov, biases, solves = _smoothed(
            scenario,
            log,
            model,
            estimator,
            init,
            odometry,
            odometry_sigma,
            lm,
            marginals,
            form,
            odometry_heading_sigma,
        )
        alternatives = np.full_like(positions, np.nan)
    unicycle = odometry is not None and odometry_form_of(odometry, odometry_form) == "unicycle"
    crlb_rows = crlb_trace = None
    if true_pos is not None:
        crlb_rows, crlb_trace = _crlb(scenario, true_pos, model)
        snapshot_trace = crlb_trace
        if estimator != "snapshot" and not unicycle:
            odo = _odometry_array(scenario, log, odometry)
            crlb_rows, crlb_trace = _trajectory_crlb(
                scenario, true_pos, model, estimator, odo, odometry_sigma
            )
    frame = estimates_frame(scenario, log.times, positions, status, cov, true_pos, crlb_rows)
    for k in range(scenario.dimension):
        frame[f"alt_{'xyz'[k]}"] = alternatives[:, :, k].T.ravel()
    summary = _summary(scenario, log, model, estimator, status, positions, solves, biases)
    summary["ranges_rejected_anchor_contradiction"] = rejected
    summary["snapshot_method"] = snapshot_method if estimator == "snapshot" else None
    if snapshot_method == "gnc" and estimator == "snapshot":
        summary["gnc_loss"] = gnc_loss
    values = None
    if true_pos is not None:
        values = _nees(scenario, positions, true_pos, cov)
        if cov is not None:
            frame["nees"] = values.T.ravel()
            summary["nees"] = _nees_report(scenario, values)
    if true_pos is not None and crlb_trace is not None:
        summary.update(_accuracy(scenario, positions, true_pos, crlb_trace))
        summary["crlb_kind"] = "snapshot" if unicycle else CRLB_KINDS[estimator]
        if estimator != "snapshot":
            snap = _accuracy(scenario, positions, true_pos, snapshot_trace)
            summary["crlb_snapshot_rms_m"] = snap["crlb_rms_m"]
            summary["rmse_over_snapshot_crlb"] = snap["rmse_over_crlb"]
    return LogLocalization(
        frame, summary, log.times, positions, status, cov, biases, true_pos, alternatives, values
    )


def _reject_anchor_contradictions(
    scenario: Scenario, log: RangeLog, model: RangeModel
) -> tuple[RangeLog, int]:
    """The log without the ranges between anchors that contradict their known positions
    (:mod:`~lcgp_gtsam.estimation.anchor_ranges`), and how many there were (a warning names
    the count and the first)."""
    anc = scenario.anchors
    steps = []
    rejected = 0
    first = None
    for k, (pairs, z, sig) in enumerate(log.steps):
        bad = contradicting_anchor_ranges(anc, log.anchor_positions[k], pairs, z, sig, model)
        if bad.any():
            if first is None:
                i, j = pairs[np.flatnonzero(bad)[0]].tolist()
                names = scenario.robot_names
                first = (int(log.times[k]), names[i], names[j], float(z[bad][0]))
            rejected += int(bad.sum())
            keep = ~bad
            steps.append((pairs[keep], z[keep], sig[keep]))
        else:
            steps.append((pairs, z, sig))
    if first is None:
        return log, 0
    t, a, b, value = first
    warnings.warn(
        f"{rejected} range(s) between anchors contradict their known positions by more than "
        f"{CONTRADICTION_SIGMAS:g} sigma and were not used (first: t={t}, {a}-{b}, "
        f"range {value:g} m)",
        UserWarning,
        stacklevel=3,
    )
    return replace(log, steps=steps), rejected


def _nees(
    scenario: Scenario, positions: np.ndarray, truth: np.ndarray, cov: np.ndarray | None
) -> np.ndarray:
    """(T, n) NEES of every non-anchor estimate (NaN for anchors and without covariance)."""
    out = np.full(positions.shape[:2], np.nan)
    if cov is None:
        return out
    na = ~scenario.anchors
    out[:, na] = nees(positions[:, na] - truth[:, na], cov[:, na])
    return out


def _nees_report(scenario: Scenario, values: np.ndarray) -> dict[str, Any]:
    """The NEES summary overall, per timestep (mean / d) and per status."""
    d = scenario.dimension
    na = ~scenario.anchors
    v = values[:, na]
    report = nees_summary(v, d)
    with np.errstate(invalid="ignore"):
        per_t = [float(np.nanmean(row)) / d if np.isfinite(row).any() else None for row in v]
    report["per_timestep_over_d"] = per_t
    return report


def _summary(
    scenario: Scenario,
    log: RangeLog,
    model: RangeModel,
    estimator: str,
    status: np.ndarray,
    positions: np.ndarray,
    solves: dict[str, int],
    biases: np.ndarray | None,
) -> dict[str, Any]:
    anc = scenario.anchors
    texts, counts = np.unique(status[:, ~anc].astype(str), return_counts=True)
    out: dict[str, Any] = {
        "estimator": estimator,
        # the model's block, with the kernel constant it used and its bias prior spelt out
        "range_model": {
            **model.to_dict(),
            "robust_k": model.kernel_k,
            "bias_prior_sigma": model.bias_prior_sigma,
        },
        "timesteps": log.num_timesteps,
        "first_t": int(log.times[0]),
        "last_t": int(log.times[-1]),
        "ranges": log.num_ranges,
        "robots": len(scenario.robots),
        "anchors": int(anc.sum()),
        "localized": int(np.isfinite(positions[:, ~anc, 0]).sum()),
        "robot_statuses": {str(t): int(c) for t, c in zip(texts, counts, strict=True)},
        "timestep_statuses": {k: v for k, v in solves.items() if v},
    }
    if biases is not None:
        names = scenario.robot_names
        mean = {}
        for i in range(len(names)):
            col = biases[:, i]
            if np.isfinite(col).any():
                mean[names[i]] = float(np.nanmean(col))
        out["estimated_bias_m"] = mean
    return out


def _accuracy(
    scenario: Scenario, positions: np.ndarray, truth: np.ndarray, trace: np.ndarray
) -> dict[str, Any]:
    na = ~scenario.anchors
    err = np.linalg.norm(positions[:, na] - truth[:, na], axis=-1)
    done = np.isfinite(err)
    m = int(na.sum())
    rmse = float(np.sqrt(np.mean(err[done] ** 2))) if done.any() else float("nan")
    finite = np.isfinite(trace)
    crlb_rms = float(np.sqrt(np.mean(trace[finite]) / m)) if finite.any() and m else float("nan")
    ratio = rmse / crlb_rms if crlb_rms > 0 and math.isfinite(crlb_rms) else float("nan")
    return {
        "rmse_m": rmse,
        "crlb_rms_m": crlb_rms,
        "rmse_over_crlb": ratio,
        "errors_compared": int(done.sum()),
        "max_error_m": float(err[done].max()) if done.any() else float("nan"),
        "crlb_singular_timesteps": int((~finite).sum()),
    }
