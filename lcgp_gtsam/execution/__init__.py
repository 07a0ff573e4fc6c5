"""Closed-loop execution: a team that follows its plan from its own estimates.

``execute`` simulates runs of a plan (:mod:`~lcgp_gtsam.execution.closed_loop`), measures what
happened at the true positions (:mod:`~lcgp_gtsam.execution.run_measures`) and returns the tables
(:class:`ExecutionResult`); :mod:`~lcgp_gtsam.execution.replanning` replans during a run.
This package sits above planning and the Monte Carlo evaluation and below the file and
report layers: it writes no files.
"""

from lcgp_gtsam.execution.runs import ExecutionResult, RunStore, execute

__all__ = ["ExecutionResult", "RunStore", "execute"]
