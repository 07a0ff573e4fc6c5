"""Fingerprints: sha256 digests that identify a plan by what it is, not by where it is stored.

A plan's fingerprint hashes the canonical text of its trajectories (the tidy table
``robot,t,x,y[,z]`` as CSV, floats in their shortest exact form: what ``trajectories.csv``
holds), the scenario's canonical YAML (``Scenario.to_yaml``, so comments or key order of the
user's file do not matter), the planner's name and its settings. The same arrays give the same
fingerprint whether they come from a plan folder, a planner or a user's own array.
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from lcgp_gtsam.model.scenario import AXES, Scenario

if TYPE_CHECKING:
    import pandas as pd

_TAG = b"lcgp-plan-fingerprint-1\0"


def trajectories_table(names: list[str], trajectories: np.ndarray) -> pd.DataFrame:
    """Tidy frame (robot, t, x, y[, z]) of (n, T, d) trajectories: one row per robot and
    timestep, robots in the given order."""
    import pandas as pd

    n, T, d = trajectories.shape
    frame = pd.DataFrame({"robot": np.repeat(names, T), "t": np.tile(np.arange(T), n)})
    for k in range(d):
        frame[AXES[k]] = trajectories[:, :, k].ravel()
    return frame


def trajectories_text(names: list[str], trajectories: np.ndarray) -> str:
    """The canonical CSV text of (n, T, d) trajectories; it reads back to the same floats."""
    return trajectories_table(names, trajectories).to_csv(index=False)


def fingerprint_of_text(
    trajectories_csv: bytes, scenario: Scenario, planner: str | None, settings: Any
) -> str:
    """The plan fingerprint of trajectories given as CSV bytes (a ``trajectories.csv`` file
    as it is on disk), with ``planner`` and its ``settings`` (plan.json ``rules`` and
    ``options``; ``None`` for trajectories of no recorded planner)."""
    h = hashlib.sha256(_TAG)
    h.update(trajectories_csv)
    h.update(b"\0")
    h.update(scenario.to_yaml().encode("utf-8"))
    h.update(b"\0")
    h.update(json.dumps({"planner": planner, "settings": settings}, sort_keys=True).encode())
    return h.hexdigest()


def plan_fingerprint(
    scenario: Scenario,
    trajectories: np.ndarray,
    planner: str | None = None,
    settings: Any = None,
) -> str:
    """The fingerprint of (n, T, d) ``trajectories`` for ``scenario`` (see the module doc)."""
    text = trajectories_text(scenario.robot_names, np.asarray(trajectories, dtype=float))
    return fingerprint_of_text(text.encode("utf-8"), scenario, planner, settings)
