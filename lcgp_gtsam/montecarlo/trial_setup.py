"""The data a Monte Carlo worker runs trials from and returns: plain numpy, cheap to pickle.

:class:`TrialSetup` is built by :func:`lcgp_gtsam.montecarlo.trials.make_setup`; snapshot
trials run in :mod:`~lcgp_gtsam.montecarlo.trials`, trajectory trials (smoothing, ISAM2) in
:mod:`~lcgp_gtsam.montecarlo.trajectory_trials`, both from this one setup.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lcgp_gtsam.model.noise import RangeModel, RangeNoise

#: The smoother method of each trajectory estimator.
SMOOTHER_METHOD = {"smoothing": "batch", "isam2": "isam2"}


@dataclass(frozen=True)
class TrialSetup:
    """Everything a worker needs to run trials: plain numpy data, cheap to pickle once.

    ``positions`` (T, n, d) true positions; ``pairs``/``lengths``/``sigmas`` the measured pairs
    of all timesteps concatenated, timestep t at ``offsets[t]:offsets[t+1]``; ``lambda_min`` and
    ``trace_inv`` (T,) the FIM measures of every timestep (:func:`fim_profile`); ``singular[t]``
    whether F_t is singular (no solve then); ``steps`` the evaluated timesteps. ``token`` is a
    content hash, the key of the per-process cache of GTSAM objects. ``solver`` one of
    :data:`SOLVERS`.
    """

    token: str
    positions: np.ndarray
    anchors: np.ndarray
    offsets: np.ndarray
    pairs: np.ndarray
    lengths: np.ndarray
    sigmas: np.ndarray
    noise: RangeNoise
    lambda_min: np.ndarray
    trace_inv: np.ndarray
    singular: np.ndarray
    steps: np.ndarray
    init: str
    init_sigma: float
    ensemble: int
    solver: str = "gtsam"
    #: The estimator's range model when it is not the one matched to ``noise`` (else None).
    range_model: RangeModel | None = None
    #: (sum_t E_t,) NLOS mask of the measured pairs, when the noise has NLOS effects.
    blocked: np.ndarray | None = None
    #: The trajectory estimator's options (None: snapshot, the per-timestep Localizer).
    trajectory: TrajectoryOptions | None = None

    @property
    def nonanchors(self) -> np.ndarray:
        return np.flatnonzero(~self.anchors)

    @property
    def dimension(self) -> int:
        return int(self.positions.shape[2])


@dataclass
class ChunkResult:
    """Raw output of some trials: what a chunk file stores and what the metrics are made from.

    ``estimates`` (k, S, m, d): non-anchor estimates at the S evaluated timesteps (NaN when not
    localized); ``status`` (k, S) int8 :attr:`LocalizationStatus.code` values; ``iterations``
    (k, S) LM iterations (summed over the ensemble). ``nees`` (k, S, m): the NEES of each
    estimate with the estimator's own marginal covariance, kept by the trajectory trials
    (None for the snapshot trials, whose NEES is computed from the estimates).
    """

    trials: np.ndarray
    estimates: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    nees: np.ndarray | None = None


@dataclass(frozen=True)
class TrajectoryOptions:
    """What a trajectory setup adds to a :class:`TrialSetup`: the estimator, the odometry
    noise sigma and, from the true positions, the smoother's (T, n) ``first_determined``."""

    estimator: str
    odometry_sigma: float
    determined_from: np.ndarray

    @property
    def method(self) -> str:
        return SMOOTHER_METHOD[self.estimator]
