"""The executing team a risk-bounded plan was certified for, and how an execution departs from it.

A plan made with ``risk`` (or ``crlb_max``) records in its ``risk`` block (``PlanResult.info``,
plan.json) the team its margins assume: the estimator, the odometry of an iSAM2 team, the
controller, the tracking gain and the motion noise. Its certificate holds for that team only;
an execution that leaves these settings unset takes them from the plan, and one that sets
them otherwise is told that the certificate does not cover it.
"""

from __future__ import annotations

import warnings
from typing import Any

#: The settings of an execution that a risk plan's certificate assumes.
TEAM_SETTINGS: tuple[str, ...] = (
    "estimator",
    "odometry_sigma",
    "controller",
    "gain",
    "motion_noise",
)


def planned_team(risk: Any) -> dict[str, Any]:
    """The settings of the team a plan's ``risk`` block assumes (a subset of
    :data:`TEAM_SETTINGS`; empty for a plan made without a risk bound). The odometry counts
    for an iSAM2 team only and the gain for the tracking controller only."""
    if not isinstance(risk, dict):
        return {}
    team: dict[str, Any] = {}
    if risk.get("estimator") in ("snapshot", "isam2"):
        team["estimator"] = risk["estimator"]
    if risk.get("controller") in ("waypoint", "tracking"):
        team["controller"] = risk["controller"]
    for key in ("odometry_sigma", "gain", "motion_noise"):
        value = risk.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool):
            team[key] = float(value)
    if team.get("estimator") != "isam2":
        team.pop("odometry_sigma", None)
    if team.get("controller") != "tracking":
        team.pop("gain", None)
    return team


def team_departures(team: dict[str, Any], settings: dict[str, Any]) -> list[str]:
    """The settings of an execution that differ from those of the planned ``team``, as
    ``name planned -> executed`` (empty when the execution is the team the plan assumes)."""
    out = []
    for key in TEAM_SETTINGS:
        if key not in team or settings.get(key) is None:
            continue
        planned, actual = team[key], settings[key]
        same = (
            abs(float(planned) - float(actual)) <= 1e-9 * max(1.0, abs(float(planned)))
            if isinstance(planned, float)
            else planned == actual
        )
        if not same:
            out.append(f"{key} {planned!r} -> {actual!r}")
    return out


def warn_team_departures(team: dict[str, Any], settings: dict[str, Any]) -> None:
    """Warn (``UserWarning``) when an execution's ``settings`` depart from the planned
    ``team`` (:func:`team_departures`): the plan's certificate does not cover such a run."""
    departures = team_departures(team, settings)
    if departures:
        warnings.warn(
            "the plan's risk certificate assumes another executing team "
            f"({', '.join(departures)}); it does not cover this execution",
            UserWarning,
            stacklevel=3,
        )
