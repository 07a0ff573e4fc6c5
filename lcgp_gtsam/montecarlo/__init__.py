"""Monte Carlo evaluation of a plan's localization accuracy.

``evaluate(scenario, trajectories, ...)`` runs independent noisy-range MAP localization trials
over every timestep and returns an :class:`EvaluationResult` (tables, summary, ``.write``);
its options are declared once, in :class:`EvaluationSettings`.
Metric definitions are in :mod:`lcgp_gtsam.montecarlo.metrics`, the trial maths in
:mod:`lcgp_gtsam.montecarlo.trials`, where the trials run in :mod:`lcgp_gtsam.montecarlo.executors`.
"""

from lcgp_gtsam.montecarlo.evaluation import EvaluationResult, assemble, evaluate
from lcgp_gtsam.montecarlo.settings import EvaluationSettings
from lcgp_gtsam.montecarlo.trials import (
    INITS,
    PAPER_ENSEMBLE,
    ChunkResult,
    TrialSetup,
    make_setup,
    run_trial,
)

__all__ = [
    "INITS",
    "PAPER_ENSEMBLE",
    "ChunkResult",
    "EvaluationResult",
    "EvaluationSettings",
    "TrialSetup",
    "assemble",
    "evaluate",
    "make_setup",
    "run_trial",
]
