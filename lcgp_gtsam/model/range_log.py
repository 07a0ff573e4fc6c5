"""Measured range logs as data: ranges, anchors, odometry, truth and estimates, as frames.

The formats (docs/formats.md, "Range logs") are tidy tables, one measurement per row:

    ranges.csv     t,robot_a,robot_b,range[,sigma]   t integer timestep, several rows per pair
    anchors.csv    robot,t,x,y[,z]                   every anchor at every timestep of the log
    odometry.csv   robot,t,dx,dy[,dz]                world-frame displacement from t to t+1
                   robot,t,distance,heading_change   or a unicycle's step (2-D only)
    truth.csv      robot,t,x,y[,z]                   every robot at every timestep (optional)
    estimates.csv  robot,t,time,x,y[,z],status,std_*,cov_* [,true_*,error,crlb]

The timesteps of a log are the ``t`` values of ``ranges.csv`` and, with odometry, the
timesteps its rows link (``t`` and ``t + 1``) between the first and the last ``t`` of
``ranges.csv``: a ``t`` that no file mentions is no timestep (no estimate, no cost), so the
work is proportional to the data, not to the span of ``t``. Without ``anchors.csv`` the
anchors are static, at their scenario starts. Every check raises ``InputError`` whose field
names the file and line
(``ranges.csv line 7: range``) and whose problem is one line.

The parsers take pandas frames (so the Python API works on frames built in memory) and return
numpy arrays in the scenario's robot order. Files are read by
:func:`lcgp_gtsam.io.log_csv.read_log_csv`; logs are simulated from trajectories by
:mod:`lcgp_gtsam.montecarlo.range_log_simulation`.
"""

from __future__ import annotations

import difflib
import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import AXES, Scenario
from lcgp_gtsam.model.schema import show

__all__ = [
    "MAX_LOG_TIMESTEPS",
    "ODOMETRY_FORMS",
    "RangeLog",
    "estimates_frame",
    "log_timesteps",
    "odometry_form",
    "odometry_timesteps",
    "parse_odometry",
    "parse_positions",
    "parse_range_log",
    "parse_ranges",
    "positions_frame",
]

#: Most timesteps one log may span (last t - first t + 1): arrays grow with it.
MAX_LOG_TIMESTEPS = 1_000_000
#: Columns of an odometry file in the unicycle form.
UNICYCLE_COLUMNS = ("distance", "heading_change")
#: The forms of odometry: world-frame displacements or a unicycle's (distance, heading change).
ODOMETRY_FORMS = ("world", "unicycle")

Step = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class RangeLog:
    """A validated range log in the scenario's robot order.

    ``times`` (T,) the integer timesteps, increasing (not always consecutive);
    ``anchor_positions`` (T, a, d) the anchors' known positions per timestep (index order);
    ``steps[k] = (pairs (m, 2) int, ranges (m,), sigmas (m,))`` the ranges of timestep
    ``times[k]`` in file order (sigmas NaN where ``ranges.csv`` has no sigma column);
    ``has_sigma`` whether it had one.
    """

    times: np.ndarray
    anchor_positions: np.ndarray
    steps: list[Step]
    has_sigma: bool

    @property
    def num_timesteps(self) -> int:
        return int(self.times.shape[0])

    @property
    def num_ranges(self) -> int:
        return int(sum(s[1].shape[0] for s in self.steps))


# ---------------------------------------------------------------------------------------------
# The checks shared by every file


def _where(source: str, row: int, column: str) -> str:
    """Field of an error in data row ``row`` (0-based) of a file: its line number (header 1)."""
    return f"{source} line {row + 2}: {column}"


def _frame(frame: object, source: str) -> pd.DataFrame:
    """``frame`` if it is a pandas DataFrame whose column names are unique."""
    if not isinstance(frame, pd.DataFrame):
        raise InputError(source, f"expected a pandas DataFrame, got {type(frame).__name__}")
    twice = frame.columns[frame.columns.duplicated()]
    if len(twice):
        raise InputError(source, f"has the column {show(twice[0])} twice")
    return frame


def _require(frame: object, source: str, columns: Sequence[str], optional: Sequence[str]) -> None:
    checked = _frame(frame, source)
    missing = [c for c in columns if c not in checked.columns]
    if missing:
        layout = ",".join(columns) + "".join(f"[,{c}]" for c in optional)
        raise InputError(source, f"missing column(s) {', '.join(missing)} (expected {layout})")
    if checked.empty:
        raise InputError(source, "has no rows")


def _numbers(frame: pd.DataFrame, column: str, source: str) -> np.ndarray:
    """A numeric column as floats; a non-number is an error naming its line."""
    raw = frame[column]
    try:
        values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    except OverflowError:  # an integer beyond every float
        row = next((r for r, v in enumerate(raw.tolist()) if _overflows(v)), 0)
        raise InputError(_where(source, row, column), f"too large: {show(raw.iloc[row])}") from None
    text = raw.astype(str).str.strip().str.lower()
    written_nan = raw.isna().to_numpy() | text.isin(["nan", "-nan", "+nan"]).to_numpy()
    bad = np.isnan(values) & ~written_nan
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise InputError(_where(source, row, column), f"not a number: {show(raw.iloc[row])}")
    return values


def _overflows(value: object) -> bool:
    """Whether ``value`` (a cell of a CSV column) is a number too large for a float."""
    try:
        float(value)  # type: ignore[arg-type]
    except OverflowError:
        return True
    except (TypeError, ValueError):
        return False
    return False


def _finite(values: np.ndarray, column: str, source: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise InputError(_where(source, row, column), f"must be finite, got {float(values[row])!r}")


def _timesteps(frame: pd.DataFrame, source: str) -> np.ndarray:
    t = _numbers(frame, "t", source)
    _finite(t, "t", source)
    bad = (t != np.round(t)) | (t < 0) | (t > np.iinfo(np.int32).max)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise InputError(
            _where(source, row, "t"), f"must be a non-negative integer timestep, got {t[row]:g}"
        )
    return t.astype(np.int64)


def _robots(frame: pd.DataFrame, column: str, scenario: Scenario, source: str) -> np.ndarray:
    """Robot names of a column as scenario indices, matched exactly as written (spaces
    included); unknown names are errors (did you mean)."""
    index = {name: i for i, name in enumerate(scenario.robot_names)}
    raw = frame[column]
    empty = np.flatnonzero(raw.isna().to_numpy())
    if empty.size:
        raise InputError(_where(source, int(empty[0]), column), "no robot name")
    names = raw.astype(str)
    idx = names.map(index)
    if idx.isna().any():
        row = int(np.flatnonzero(idx.isna().to_numpy())[0])
        name = names.iloc[row]
        close = difflib.get_close_matches(name, list(index), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise InputError(
            _where(source, row, column),
            f"robot {show(name)} is not in scenario {scenario.name!r}{hint}",
        )
    return idx.to_numpy(dtype=np.int64)


def _span(t: np.ndarray, source: str) -> np.ndarray:
    first, last = int(t.min()), int(t.max())
    if last - first + 1 > MAX_LOG_TIMESTEPS:
        raise InputError(
            source,
            f"spans {last - first + 1:,} timesteps ({first} to {last}), "
            f"more than the limit {MAX_LOG_TIMESTEPS:,}",
        )
    return np.arange(first, last + 1, dtype=np.int64)


def log_timesteps(
    t: np.ndarray, also: np.ndarray | None = None, *, span: bool = False, source: str = "ranges"
) -> np.ndarray:
    """The timesteps of a log whose ranges are at ``t``: each ``t`` once, with the timesteps
    ``also`` (those odometry links) between the first and the last ``t``; ``span=True``: every
    integer from the first to the last ``t`` (at most :data:`MAX_LOG_TIMESTEPS`)."""
    if span:
        return _span(t, source)
    times = np.unique(np.asarray(t, dtype=np.int64))
    if also is not None and len(also):
        extra = np.asarray(also, dtype=np.int64)
        times = np.union1d(times, extra[(extra >= times[0]) & (extra <= times[-1])])
    return times


def _index(times: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k, found): the index in ``times`` (sorted) of every ``t`` and whether it is there."""
    k = np.searchsorted(times, t)
    found = k < times.shape[0]
    found[found] = times[k[found]] == t[found]
    return k, found


def _axes(frame: pd.DataFrame, scenario: Scenario, prefix: str, source: str) -> list[str]:
    d = scenario.dimension
    axes = [f"{prefix}{a}" for a in AXES[:d]]
    extra = f"{prefix}z"
    if d == 2 and extra in frame.columns:
        raise InputError(source, f"has a {extra} column but the scenario is 2-D")
    return axes


# ---------------------------------------------------------------------------------------------
# The files


def parse_ranges(
    scenario: Scenario, frame: pd.DataFrame, *, source: str = "ranges.csv"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Validate a ranges frame: (t (k,), pairs (k, 2) robot indices, ranges (k,), sigmas (k,)
    or None without a sigma column), in file order."""
    _require(frame, source, ("t", "robot_a", "robot_b", "range"), ("sigma",))
    t = _timesteps(frame, source)
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        row = int(back[0]) + 1
        raise InputError(
            _where(source, row, "t"),
            f"timestep {t[row]} after {t[row - 1]}: rows must be in non-decreasing t",
        )
    a = _robots(frame, "robot_a", scenario, source)
    b = _robots(frame, "robot_b", scenario, source)
    same = np.flatnonzero(a == b)
    if same.size:
        row = int(same[0])
        raise InputError(
            _where(source, row, "robot_b"),
            f"robot {scenario.robot_names[a[row]]!r} measured against itself",
        )
    z = _numbers(frame, "range", source)
    bad = ~(np.isfinite(z) & (z >= 0))
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise InputError(
            _where(source, row, "range"), f"must be a finite number >= 0, got {float(z[row])!r}"
        )
    sigma: np.ndarray | None = None
    if "sigma" in frame.columns:
        sigma = _numbers(frame, "sigma", source)
        bad = ~(np.isfinite(sigma) & (sigma > 0))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise InputError(
                _where(source, row, "sigma"),
                f"must be a positive number, got {float(sigma[row])!r}",
            )
    return t, np.stack([a, b], axis=1), z, sigma


def parse_positions(
    scenario: Scenario,
    frame: pd.DataFrame,
    times: np.ndarray,
    robots: np.ndarray,
    *,
    source: str,
    what: str,
) -> np.ndarray:
    """Validate a ``robot,t,x,y[,z]`` frame (anchors.csv, truth.csv): (T, n, d) positions at
    ``times`` with a row required for every robot of the bool mask ``robots`` at every time
    (NaN for the others). Rows of other robots are errors (``what`` names the allowed ones);
    rows at timesteps outside ``times`` are ignored."""
    d = scenario.dimension
    axes = _axes(_frame(frame, source), scenario, "", source)
    _require(frame, source, ("robot", "t", *axes[:2]), axes[2:])
    idx = _robots(frame, "robot", scenario, source)
    outside = np.flatnonzero(~robots[idx])
    if outside.size:
        row = int(outside[0])
        raise InputError(
            _where(source, row, "robot"),
            f"{scenario.robot_names[idx[row]]!r} is not {what}",
        )
    t = _timesteps(frame, source)
    coords = np.stack([_numbers(frame, a, source) for a in axes], axis=1)
    for k, a in enumerate(axes):
        _finite(coords[:, k], a, source)
    n = len(scenario.robots)
    keys = idx * (np.iinfo(np.int32).max + 1) + t
    order = np.argsort(keys, kind="stable")
    dup = np.flatnonzero(np.diff(keys[order]) == 0)
    if dup.size:
        row = int(max(order[dup[0]], order[dup[0] + 1]))
        raise InputError(
            _where(source, row, "t"),
            f"a second row for {scenario.robot_names[idx[row]]!r} at t = {t[row]}",
        )
    for r in np.unique(idx).tolist():
        rows = np.flatnonzero(idx == r)
        back = np.flatnonzero(np.diff(t[rows]) < 0)
        if back.size:
            row = int(rows[back[0] + 1])
            raise InputError(
                _where(source, row, "t"),
                f"timestep {t[row]} of {scenario.robot_names[r]!r} after "
                f"{t[rows[back[0]]]}: each robot's rows must be in increasing t",
            )
    T = times.shape[0]
    out = np.full((T, n, d), np.nan)
    at, inside = _index(times, t)
    out[at[inside], idx[inside]] = coords[inside]
    have = np.isfinite(out[..., 0])
    missing = np.argwhere(~have & robots[None, :])
    if missing.size:
        k, r = (int(v) for v in missing[0])
        raise InputError(
            source, f"no row for {scenario.robot_names[r]!r} at timestep t = {int(times[k])}"
        )
    return out


def odometry_form(frame: pd.DataFrame, *, source: str = "odometry.csv") -> str:
    """Which form an odometry frame is in: "unicycle" when it has a ``distance`` or
    ``heading_change`` column, else "world" (``dx,dy[,dz]``); both at once is an error."""
    _frame(frame, source)
    unicycle = any(c in frame.columns for c in UNICYCLE_COLUMNS)
    if unicycle and any(f"d{a}" in frame.columns for a in AXES):
        raise InputError(
            source, "has both world-frame (dx, dy) and unicycle (distance, heading_change) columns"
        )
    return "unicycle" if unicycle else "world"


def parse_odometry(
    scenario: Scenario, frame: pd.DataFrame, times: np.ndarray, *, source: str = "odometry.csv"
) -> np.ndarray:
    """Validate an odometry frame: ``robot,t,dx,dy[,dz]`` gives (T-1, n, d) world-frame
    displacements from ``times[k]`` to ``times[k + 1]`` (NaN unless ``times[k + 1]`` is
    ``times[k] + 1``); the unicycle form
    ``robot,t,distance,heading_change`` (2-D scenarios, :func:`odometry_form` tells which) gives
    (T-1, n, 2) ``(distance, heading_change)`` per step. NaN where a robot has none. Rows at
    the last timestep or outside ``times`` are ignored; anchors' rows are kept (the estimators
    ignore them)."""
    d = scenario.dimension
    if odometry_form(frame, source=source) == "unicycle":
        if d != 2:
            raise InputError(
                source,
                "unicycle odometry (distance, heading_change) needs a 2-D scenario: "
                "give world-frame displacements robot,t,dx,dy,dz",
            )
        axes = list(UNICYCLE_COLUMNS)
        _require(frame, source, ("robot", "t", *axes), ())
    else:
        axes = _axes(frame, scenario, "d", source)
        _require(frame, source, ("robot", "t", *axes[:2]), axes[2:])
    idx = _robots(frame, "robot", scenario, source)
    t = _timesteps(frame, source)
    disp = np.stack([_numbers(frame, a, source) for a in axes], axis=1)
    for k, a in enumerate(axes):
        _finite(disp[:, k], a, source)
    keys = idx * (np.iinfo(np.int32).max + 1) + t
    order = np.argsort(keys, kind="stable")
    dup = np.flatnonzero(np.diff(keys[order]) == 0)
    if dup.size:
        row = int(max(order[dup[0]], order[dup[0] + 1]))
        raise InputError(
            _where(source, row, "t"),
            f"a second row for {scenario.robot_names[idx[row]]!r} at t = {t[row]}",
        )
    T = times.shape[0]
    out = np.full((max(T - 1, 0), len(scenario.robots), d), np.nan)
    at, inside = _index(times, t)
    inside &= at < T - 1
    inside[inside] = times[at[inside] + 1] == t[inside] + 1
    out[at[inside], idx[inside]] = disp[inside]
    return out


def odometry_timesteps(frame: pd.DataFrame, *, source: str = "odometry.csv") -> np.ndarray:
    """The timesteps an odometry frame links: ``t`` and ``t + 1`` of every row."""
    _require(frame, source, ("robot", "t"), ())
    t = _timesteps(frame, source)
    return np.unique(np.concatenate([t, t + 1]))


def parse_range_log(
    scenario: Scenario,
    ranges: pd.DataFrame,
    anchors: pd.DataFrame | None = None,
    *,
    ranges_source: str = "ranges.csv",
    anchors_source: str = "anchors.csv",
    also: np.ndarray | None = None,
    span: bool = False,
) -> RangeLog:
    """Validate a ranges frame and (optional) anchors frame into a :class:`RangeLog`.

    Without ``anchors`` every anchor stands still at its scenario start. The log's timesteps
    are :func:`log_timesteps` of the ranges' ``t`` (with ``also``, or the whole ``span``): a
    timestep no file mentions costs nothing.
    """
    t, pairs, z, sigma = parse_ranges(scenario, ranges, source=ranges_source)
    times = log_timesteps(t, also, span=span, source=ranges_source)
    anc = scenario.anchors
    if anchors is None:
        apos = np.broadcast_to(
            scenario.starts[anc], (times.shape[0], int(anc.sum()), scenario.dimension)
        )
        anchor_positions = np.array(apos, dtype=float)
    else:
        full = parse_positions(
            scenario, anchors, times, anc, source=anchors_source, what="an anchor"
        )
        anchor_positions = full[:, anc]
    sig = np.full(z.shape, np.nan) if sigma is None else sigma
    cuts = np.searchsorted(t, times, side="left").tolist() + [t.shape[0]]
    steps: list[Step] = [(pairs[a:b], z[a:b], sig[a:b]) for a, b in itertools.pairwise(cuts)]
    return RangeLog(times, anchor_positions, steps, sigma is not None)


# ---------------------------------------------------------------------------------------------
# Writing frames


def positions_frame(
    scenario: Scenario, positions: np.ndarray, times: np.ndarray, robots: np.ndarray | None = None
) -> pd.DataFrame:
    """``robot,t,x,y[,z]`` rows of (T, n, d) ``positions`` at ``times`` (robot-major order),
    for the robots of the bool mask ``robots`` (default all)."""
    T, n, d = positions.shape
    keep = np.ones(n, dtype=bool) if robots is None else np.asarray(robots, dtype=bool)
    idx = np.flatnonzero(keep)
    names = np.array(scenario.robot_names, dtype=object)
    frame = pd.DataFrame(
        {
            "robot": np.repeat(names[idx], T),
            "t": np.tile(np.asarray(times, dtype=np.int64), idx.size),
        }
    )
    for k in range(d):
        frame[AXES[k]] = positions[:, idx, k].T.ravel()
    return frame


def estimates_frame(
    scenario: Scenario,
    times: np.ndarray,
    estimates: np.ndarray,
    status: np.ndarray,
    covariances: np.ndarray | None,
    truth: np.ndarray | None = None,
    crlb: np.ndarray | None = None,
) -> pd.DataFrame:
    """The ``estimates.csv`` layout: one row per robot and timestep (robot-major).

    ``estimates`` (T, n, d); ``status`` (T, n) status texts; ``covariances`` (T, n, d, d) or
    None (std/cov columns NaN); with ``truth`` (T, n, d) also ``true_*`` and ``error``, and with
    ``crlb`` (T, n) the per-robot CRLB sqrt(trace) column. ``time = t * scenario.dt``.
    """
    T, n, d = estimates.shape
    frame = positions_frame(scenario, estimates, times)
    dt = float(getattr(scenario, "dt", 1.0))
    frame.insert(2, "time", frame["t"].to_numpy(dtype=float) * dt)
    frame["status"] = np.asarray(status, dtype=object).T.ravel()
    cov = np.full((T, n, d, d), np.nan) if covariances is None else covariances
    for k in range(d):
        frame[f"std_{AXES[k]}"] = np.sqrt(cov[:, :, k, k]).T.ravel()
    for p in range(d):
        for q in range(p + 1, d):
            frame[f"cov_{AXES[p]}{AXES[q]}"] = cov[:, :, p, q].T.ravel()
    if truth is not None:
        for k in range(d):
            frame[f"true_{AXES[k]}"] = truth[:, :, k].T.ravel()
        frame["error"] = np.linalg.norm(estimates - truth, axis=-1).T.ravel()
        if crlb is not None:
            frame["crlb"] = np.asarray(crlb, dtype=float).T.ravel()
    return frame


# ---------------------------------------------------------------------------------------------
# Simulation
