"""The column names of the result tables, one scheme for all of them.

summary.csv (an evaluation), study.csv (a study), table1.csv and tradeoff.csv (``lcgp
reproduce``) and the tables of the evaluation scripts name the same quantity the same way:

* ``<metric>_mean``, ``<metric>_ci95_low``, ``<metric>_ci95_high``: the mean of a metric over
  the Monte Carlo trials (or runs) and its 95% confidence interval (summary.csv adds
  ``<metric>_std`` and ``<metric>_n``); distances in metres, the unit is not in the name;
* ``<metric>`` alone: one trial's or one run's value (trials.csv, runs.csv);
* ``success``: whether the planner returned a plan (as ``PlanResult.success``).

Tables written before this scheme used other names (``mle_m``, ``mle_ci_low``, ``planned``,
...). :func:`with_current_names` renames them where this package reads such a table, for one
release, with a ``FutureWarning``.
"""

from __future__ import annotations

import re
import warnings

import pandas as pd

#: Old column name -> current name (apart from the ``_ci_low``/``_ci_high`` pattern below).
RENAMED: dict[str, str] = {
    "ale_m": "ale_mean",
    "mle_m": "mle_mean",
    "ad_m": "ad_mean",
    "variant_ale_m": "variant_ale_mean",
    "variant_mle_m": "variant_mle_mean",
    "crlb_mean_m": "crlb_mean",
    "paper_ale_m": "paper_ale_mean",
    "paper_mle_m": "paper_mle_mean",
    "paper_ad_m": "paper_ad_mean",
    "planned": "success",
}
#: Old names of study.csv / table1.csv only (in runs.csv ``availability`` is one run's value).
RENAMED_IN_STUDY: dict[str, str] = {"availability": "availability_mean"}

_OLD_CI = re.compile(r"^(?P<metric>.+)_ci_(?P<side>low|high)$")


def current_name(name: str, *, study: bool = False) -> str:
    """The current name of column ``name`` (itself if it is not an old name)."""
    if name in RENAMED:
        return RENAMED[name]
    if study and name in RENAMED_IN_STUDY:
        return RENAMED_IN_STUDY[name]
    match = _OLD_CI.match(name)
    if match:
        return f"{match['metric']}_ci95_{match['side']}"
    return name


def with_current_names(frame: pd.DataFrame, what: str, *, study: bool = False) -> pd.DataFrame:
    """``frame`` with its old column names replaced by the current ones (a ``FutureWarning``
    names them; ``what`` says which table). A column whose current name is also present is
    left as it is. ``study``: the frame is a study.csv / table1.csv table."""
    present = set(frame.columns)
    renames = {}
    for name in frame.columns:
        new = current_name(str(name), study=study)
        if new != name and new not in present:
            renames[name] = new
    if not renames:
        return frame
    shown = ", ".join(f"{old} -> {new}" for old, new in renames.items())
    warnings.warn(
        f"{what} uses old column names ({shown}); they are read for one more release",
        FutureWarning,
        stacklevel=2,
    )
    return frame.rename(columns=renames)
