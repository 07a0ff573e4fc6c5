"""Which kind of result folder a path is, for commands that accept some kinds and refuse others.

Every folder lcgp writes names its kind in its summary (``kind`` in plan.json or summary.json):

    plan           lcgp plan                 (:mod:`lcgp_gtsam.io.plan_dir`)
    evaluation     lcgp evaluate             (:mod:`lcgp_gtsam.io.evaluation_dir`)
    localization   lcgp localize             (:mod:`lcgp_gtsam.io.localization_dir`; a range
                                              log's or a bundled dataset's estimates)
    range-log      lcgp simulate-ranges      (:mod:`lcgp_gtsam.io.range_log_dir`)
    export         lcgp export               (:mod:`lcgp_gtsam.io.tum`)
    study          lcgp study                (:mod:`lcgp_gtsam.io.study_dir`)
    execution      lcgp execute              (:mod:`lcgp_gtsam.io.execution_dir`)

:func:`folder_kind` reads that, and for folders written before the kinds were recorded tells
the kind from the files the folder holds; :func:`require_kind` turns a kind a command does not
take into one line naming the kinds it does take.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io import (
    evaluation_dir,
    execution_dir,
    localization_dir,
    plan_dir,
    range_log_dir,
    study_dir,
    tum,
)
from lcgp_gtsam.io.output_check import recorded_kind

PLAN = "plan"
EVALUATION = "evaluation"
LOCALIZATION = "localization"
RANGE_LOG = "range-log"
EXPORT = "export"
STUDY = "study"
EXECUTION = "execution"
#: Every folder kind, by the ``kind`` its summary records.
KINDS = {
    plan_dir.KIND: PLAN,
    evaluation_dir.KIND: EVALUATION,
    localization_dir.KIND: LOCALIZATION,
    range_log_dir.KIND: RANGE_LOG,
    tum.KIND: EXPORT,
    study_dir.KIND: STUDY,
    execution_dir.KIND: EXECUTION,
}


def folder_kind(path: str | Path) -> str | None:
    """The kind of result folder ``path`` is (one of the values of :data:`KINDS`), or None
    for a folder that is none of them (or not a folder)."""
    d = Path(path)
    if not d.is_dir():
        return None
    recorded = recorded_kind(d)  # the kind its plan.json or summary.json records
    if recorded in KINDS.values():
        return recorded
    has = {p.name for p in d.iterdir()}
    if plan_dir.TRAJECTORIES in has and localization_dir.ESTIMATES not in has:
        return PLAN
    if localization_dir.ESTIMATES in has and plan_dir.TRAJECTORIES not in has:
        return LOCALIZATION
    if evaluation_dir.is_evaluation_dir(d):
        return EVALUATION
    if study_dir.STUDY_CSV in has or {study_dir.POINTS, study_dir.GRID_YAML} <= has:
        return STUDY
    if range_log_dir.RANGES in has:
        return RANGE_LOG
    return None


def _listing(kinds: Sequence[str]) -> str:
    return kinds[0] if len(kinds) == 1 else ", ".join(kinds[:-1]) + " or " + kinds[-1]


def require_kind(path: str | Path, accepted: Sequence[str], command: str) -> str:
    """The kind of ``path`` if ``command`` accepts it; else ``InputError`` in one line naming
    what the folder is and the kinds ``command`` takes."""
    d = Path(path)
    takes = f"{command} takes a {_listing(accepted)} folder"
    if not d.exists():
        raise InputError(str(d), f"no such folder ({takes})")
    if not d.is_dir():
        raise InputError(str(d), f"is not a folder ({takes})")
    kind = folder_kind(d)
    if kind is None:
        raise InputError(str(d), f"is not a result folder of lcgp ({takes})")
    if kind not in accepted:
        article = "an" if kind[0] in "aeiou" else "a"
        raise InputError(str(d), f"is {article} {kind} folder; {takes}")
    return kind
