"""Cramer-Rao bound of the team trajectory problem (ranges of every timestep plus odometry).

The unknowns are the non-anchor positions of every timestep, ``x[t, i]`` (anchors are known,
as in the snapshot FIM of :mod:`lcgp_gtsam.estimation.fim`). The Fisher information of the
whole trajectory is block tridiagonal in time:

* diagonal block t: the range FIM ``F_t`` of timestep t (the grounded weighted rigidity
  Laplacian that :func:`~lcgp_gtsam.estimation.fim.fim_batch` assembles), plus, for each robot
  with odometry into or out of t, ``1 / sigma_odo^2`` on its coordinates;
* off-diagonal block (t, t+1): ``-1 / sigma_odo^2`` on the coordinates of each robot with
  odometry from t to t+1 (a world-frame displacement with isotropic noise per axis, as the
  smoother's ``BetweenFactor``).

:func:`trajectory_information` builds it as a ``scipy.sparse`` matrix (what the tests compare
with GTSAM's Hessian of the smoother's graph). The bound itself needs only the diagonal blocks
of its inverse; :func:`trajectory_crlb` gets them exactly, without forming the inverse, by one
forward and one backward pass of Schur complements over time (Gaussian message passing on the
chain). With ``W_t`` the odometry weights of step t -> t+1 (diagonal):

    forward  P_0 = F_0,       P_t = F_t + W - W (P_{t-1} + W)^+ W        (W = W_{t-1})
    backward Q_{T-1} = F_{T-1}, Q_t = F_t + W - W (Q_{t+1} + W)^+ W      (W = W_t)
    marginal information of x_t:  L_t = P_t + Q_t - F_t

``P_t`` is the information on x_t from the measurements up to t (the *filtering* bound
``P_t^-1``: what an online estimator such as ISAM2 can reach at t), ``L_t`` the information
from the whole trajectory (the *smoothing* bound ``L_t^-1``). The pseudo-inverse (eigenvalues
below the package's singularity rule dropped) is exact here: a null vector of ``P + W`` has no
component where ``W`` is non-zero, so it does not couple to the next timestep. A robot whose
coordinates touch the null space of ``L_t`` (or ``P_t``) is not determined: its bound is
infinite. The cost is a few small eigendecompositions per timestep, linear in T (run on one
BLAS thread, as planning does).

Without odometry (or with an infinite sigma) the messages vanish and the bound is the snapshot
CRLB of each timestep; as the odometry sigma goes to zero each robot's positions become one
unknown shifted by known displacements, and every timestep's bound tends to that of the summed
information ``sum_t F_t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from lcgp_gtsam._blas_threads import single_threaded_blas
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_batch
from lcgp_gtsam.estimation.graph import COINCIDENT_TOLERANCE, check_anchors, norm_last
from lcgp_gtsam.model.measures import SINGULAR_RTOL
from lcgp_gtsam.model.noise import RangeNoise

__all__ = [
    "TrajectoryCRLB",
    "crlb_from_information",
    "odometry_weights",
    "range_fims",
    "trajectory_crlb",
    "trajectory_information",
]

#: A robot whose coordinates have more than this weight in a null space is not determined.
NULL_SPACE_TOLERANCE = 1.0e-6


@dataclass
class TrajectoryCRLB:
    """The bound of one trajectory problem.

    ``covariances`` (T, n, d, d): the CRLB block of every (timestep, robot) (NaN for anchors,
    inf for a robot that is not determined). ``per_robot`` (T, n): sqrt(trace) of each block
    (NaN for anchors). ``trace`` (T,): the sum of the non-anchor traces (inf when a robot of
    the timestep is not determined; 0 without non-anchors). ``kind``: "smoothing" or
    "filtering". ``nonanchors``: how many robots are not anchors.
    """

    covariances: np.ndarray
    per_robot: np.ndarray
    trace: np.ndarray
    kind: str
    nonanchors: int

    @property
    def singular_timesteps(self) -> int:
        """How many timesteps have a robot that is not determined."""
        return int((~np.isfinite(self.trace)).sum())

    def rms(self) -> float:
        """``sqrt(mean over timesteps of trace / non-anchors)`` over the determined timesteps
        (the units of the snapshot summary); NaN when none is."""
        finite = np.isfinite(self.trace)
        if not finite.any() or self.nonanchors == 0:
            return float("nan")
        return float(np.sqrt(np.mean(self.trace[finite]) / self.nonanchors))


def range_fims(
    positions: np.ndarray, anchors: np.ndarray, sensing_radius: float, noise: RangeNoise
) -> np.ndarray:
    """(T, D, D) range FIMs of the (T, n, d) positions (D = d * non-anchors), as
    :func:`~lcgp_gtsam.estimation.fim.fim_batch` assembles them. A timestep where two robots
    coincide has no defined range FIM; it is given no range information (zero block)."""
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3:
        raise InputError("positions", f"expected a (T, n, d) array, got shape {pos.shape}")
    T, n, d = pos.shape
    if d not in (2, 3):
        raise InputError("positions", f"dimension must be 2 or 3, got {d}")
    if not np.all(np.isfinite(pos)):
        raise InputError("positions", "contains NaN or infinite coordinates")
    anc = check_anchors(anchors, n)
    k = int((~anc).sum()) * d
    out = np.zeros((T, k, k))
    i, j = np.triu_indices(n, k=1)
    measured = ~(anc[i] & anc[j])  # a pair of anchors carries no information
    gaps = norm_last(pos[:, i[measured]] - pos[:, j[measured]])
    good = ~np.any(gaps < COINCIDENT_TOLERANCE, axis=1)
    if good.any():
        out[good] = fim_batch(pos[good], anc, sensing_radius, noise)
    return out


def odometry_weights(
    anchors: np.ndarray,
    T: int,
    odometry_sigma: float | np.ndarray | None,
    has_odometry: np.ndarray | None = None,
) -> np.ndarray:
    """(T-1, m) odometry information ``1 / sigma^2`` per step and non-anchor (0 where there is
    no odometry: ``odometry_sigma`` None or inf, or ``has_odometry`` (T-1, n) False)."""
    anc = np.asarray(anchors, dtype=bool)
    n = anc.shape[0]
    steps = max(T - 1, 0)
    if odometry_sigma is None:
        return np.zeros((steps, int((~anc).sum())))
    sig = np.asarray(odometry_sigma, dtype=float)
    if sig.ndim == 0:
        sig = np.full((steps, n), float(sig))
    if sig.shape != (steps, n):
        raise InputError("odometry_sigma", f"expected a number or shape ({steps}, {n})")
    if np.any(~(sig > 0)):
        raise InputError("odometry_sigma", "must be positive (inf: no odometry)")
    w = 1.0 / sig**2
    if has_odometry is not None:
        has = np.asarray(has_odometry, dtype=bool)
        if has.shape != (steps, n):
            raise InputError("has_odometry", f"expected shape ({steps}, {n})")
        w = np.where(has, w, 0.0)
    return np.asarray(w[:, ~anc], dtype=float)


def trajectory_information(fims: np.ndarray, weights: np.ndarray, d: int) -> sp.csr_matrix:
    """The (T D, T D) sparse information of the trajectory, time-major then robot then axis:
    ``fims`` (T, D, D) on the diagonal blocks, the odometry ``weights`` (T-1, m) linking the
    same coordinates of consecutive timesteps."""
    T, D, _ = fims.shape
    m = D // d
    w = np.repeat(np.asarray(weights, dtype=float).reshape(max(T - 1, 0), m), d, axis=1)
    blocks = sp.block_diag(list(fims), format="csr") if T else sp.csr_matrix((0, 0))
    if T < 2:
        return sp.csr_matrix(blocks)
    flat = w.reshape(-1)
    diag = np.zeros(T * D)
    diag[: (T - 1) * D] += flat
    diag[D:] += flat
    odo = sp.diags([diag, -flat, -flat], [0, D, -D], shape=(T * D, T * D), format="csr")
    return sp.csr_matrix(blocks + odo)


def _pinv(a: np.ndarray) -> np.ndarray:
    """Pseudo-inverse of a symmetric PSD matrix by the package's singularity rule."""
    lam, vec = np.linalg.eigh(a)
    keep = lam > SINGULAR_RTOL * max(1.0, float(lam[-1]) if lam.size else 0.0)
    return np.asarray((vec[:, keep] / lam[keep]) @ vec[:, keep].T)


def _message(info: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Information passed along odometry links of weights ``w`` (D,) from a timestep of
    information ``info``: ``W - W (info + W)^+ W``."""
    if not np.any(w):
        return np.zeros_like(info)
    inv = _pinv(info + np.diag(w))
    return np.diag(w) - w[:, None] * inv * w[None, :]


def _blocks(info: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    """(m, d, d) covariance blocks of ``info`` (inf for undetermined robots) and their
    (m,) determined mask."""
    m = info.shape[0] // d
    out = np.full((m, d, d), np.inf)
    if m == 0:
        return out, np.ones(0, dtype=bool)
    lam, vec = np.linalg.eigh(info)
    null = lam <= SINGULAR_RTOL * max(1.0, float(lam[-1]))
    weight = (vec[:, null] ** 2).sum(axis=1).reshape(m, d).sum(axis=1)
    ok = weight <= NULL_SPACE_TOLERANCE
    inv = (vec[:, ~null] / lam[~null]) @ vec[:, ~null].T
    for i in np.flatnonzero(ok).tolist():
        out[i] = inv[i * d : (i + 1) * d, i * d : (i + 1) * d]
    return out, ok


def crlb_from_information(
    fims: np.ndarray, weights: np.ndarray, anchors: np.ndarray, d: int, kind: str = "smoothing"
) -> TrajectoryCRLB:
    """The bound of :func:`trajectory_crlb` from the range FIMs (T, D, D) and the odometry
    weights (T-1, m) (module docstring)."""
    if kind not in ("smoothing", "filtering"):
        raise InputError("kind", f"expected 'smoothing' or 'filtering', got {kind!r}")
    anc = np.asarray(anchors, dtype=bool)
    n = anc.shape[0]
    na = np.flatnonzero(~anc)
    T = fims.shape[0]
    w = np.repeat(np.asarray(weights, dtype=float).reshape(max(T - 1, 0), na.size), d, axis=1)
    forward = np.empty_like(fims)  # information from the past only (incl. F_t)
    for t in range(T):
        forward[t] = fims[t] if t == 0 else fims[t] + _message(forward[t - 1], w[t - 1])
    if kind == "smoothing":
        marginal = forward.copy()
        backward = fims[T - 1]
        for t in range(T - 2, -1, -1):
            into = _message(backward, w[t])  # information from t+1..T-1 on x_t
            marginal[t] = forward[t] + into
            backward = fims[t] + into
    else:
        marginal = forward
    cov = np.full((T, n, d, d), np.nan)
    per_robot = np.full((T, n), np.nan)
    trace = np.zeros(T)
    for t in range(T):
        blocks, ok = _blocks(marginal[t], d)
        cov[t, na] = blocks
        tr = np.trace(blocks, axis1=1, axis2=2)
        per_robot[t, na] = np.sqrt(tr)
        trace[t] = float(tr.sum()) if ok.all() else np.inf
    return TrajectoryCRLB(cov, per_robot, trace, kind, int(na.size))


def trajectory_crlb(
    positions: np.ndarray,
    anchors: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
    *,
    odometry_sigma: float | np.ndarray | None = None,
    has_odometry: np.ndarray | None = None,
    kind: str = "smoothing",
) -> TrajectoryCRLB:
    """CRLB of the team trajectory at the true ``positions`` (T, n, d).

    Ranges: every pair closer than ``sensing_radius`` at each timestep, measured once with
    ``noise`` (the snapshot FIM's measurement model). Odometry: each non-anchor's world-frame
    displacement from t to t+1 with ``odometry_sigma`` per axis (a number or (T-1, n); None or
    inf: none), where ``has_odometry`` (T-1, n) is True (default everywhere). ``kind``:
    "smoothing" (every measurement of the trajectory; the batch smoother's bound) or
    "filtering" (measurements up to t; the bound of an online estimate at t).
    """
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3 or pos.shape[0] == 0:
        raise InputError("positions", f"expected a (T, n, d) array, got shape {pos.shape}")
    T, n, d = pos.shape
    anc = check_anchors(anchors, n)
    weights = odometry_weights(anc, T, odometry_sigma, has_odometry)
    with single_threaded_blas():  # many small eigendecompositions: threads only wait
        fims = range_fims(pos, anc, sensing_radius, noise)
        return crlb_from_information(fims, weights, anc, d, kind)
