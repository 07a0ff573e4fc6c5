"""Predicted estimation covariance: each robot's block of the Cramer-Rao bound (CRLB).

For the snapshot estimator (one range-only solve per timestep, anchors known) the CRLB of the
non-anchors is the inverse of the FIM F (:mod:`lcgp_gtsam.estimation.fim`); robot i's 2x2 (or
3x3) block of F^-1 bounds the covariance of its position estimate. The planner asks, for a
whole batch of candidate positions x of one more robot, "what would that robot's CRLB block
be if it stood at x, with the planned network as it is?". :class:`CandidateCovariance` answers
that without inverting each candidate's FIM: with the candidate's range vectors
a_j = sqrt(w_j) (x - x_j) / L_j (anchors: A_a, non-anchors: A_n, U the non-anchors' a_j placed
in their own blocks), its marginal information is the Schur complement

    S = A_a A_a^T + A_n (I + G)^-1 A_n^T,   G = U^T F_old^-1 U

(the same identity as the LC check's, docs/localizability.md section 3, at beta = 0), and its
CRLB block is S^-1. F_old^-1 is computed once per planned network. When F_old is singular
(a planned network that is not localizable, e.g. under prioritized A*), the block is taken from
the full F_new of each candidate instead: exact, only slower.

Adding a robot to a network only adds information (F grows by a PSD term), so every robot's
CRLB block can only shrink when robots are added: a block predicted when the robot was planned
is an upper bound on its block in the final network.
"""

from __future__ import annotations

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_numpy
from lcgp_gtsam.estimation.graph import (
    COINCIDENT_TOLERANCE,
    check_anchors,
    check_planned_network,
    check_positions,
    check_radius,
)
from lcgp_gtsam.model.measures import is_singular_spectrum
from lcgp_gtsam.model.noise import RangeNoise

#: Candidates per chunk of the dense stages (bounds the (c, k, k) work arrays).
_CHUNK = 512


def block_sigma(blocks: np.ndarray) -> np.ndarray:
    """sqrt(lambda_max) of each (c, d, d) covariance block: the standard deviation along the
    worst axis (inf for an infinite block)."""
    b = np.asarray(blocks, dtype=float)
    out = np.full(b.shape[0], np.inf)
    finite = np.all(np.isfinite(b), axis=(1, 2))
    if finite.any():
        lam = np.linalg.eigvalsh(b[finite])[:, -1]
        out[finite] = np.sqrt(np.maximum(lam, 0.0))
    return out


def block_rms(blocks: np.ndarray) -> np.ndarray:
    """sqrt(trace) of each (c, d, d) covariance block: the predicted RMS position error."""
    b = np.asarray(blocks, dtype=float)
    tr = np.trace(b, axis1=1, axis2=2)
    return np.sqrt(np.where(np.isfinite(tr), np.maximum(tr, 0.0), np.inf))


def crlb_blocks(
    positions: np.ndarray, anchors: np.ndarray, sensing_radius: float, noise: RangeNoise
) -> np.ndarray:
    """Every robot's CRLB block (n, d, d) of one network: the blocks of F^-1 for the
    non-anchors (inf everywhere when F is singular), zeros for the anchors."""
    pos = check_positions(positions)
    n, d = pos.shape
    anc = check_anchors(anchors, n)
    out = np.zeros((n, d, d))
    na = np.flatnonzero(~anc)
    if not na.size:
        return out
    fim = fim_numpy(pos, anc, sensing_radius, noise)
    lam, vec = np.linalg.eigh(fim)
    if is_singular_spectrum(lam[0], lam[-1]):
        out[na] = np.inf
        return out
    inv = (vec / lam) @ vec.T
    for k, i in enumerate(na):
        out[i] = inv[k * d : (k + 1) * d, k * d : (k + 1) * d]
    return out


class CandidateCovariance:
    """CRLB block of one more (non-anchor) robot at each of many candidate positions, against
    a fixed planned network (module docstring). Build one per (timestep, planned set)."""

    def __init__(
        self,
        planned_positions: np.ndarray,
        planned_anchors: np.ndarray,
        sensing_radius: float,
        noise: RangeNoise,
        prior_information: np.ndarray | None = None,
    ) -> None:
        """``prior_information`` (m,): information (1/m^2) added per axis to each planned
        non-anchor's own block (a weak prior keeps a network whose members are only
        assumed, not planned, from being singular); None: none."""
        pos, anc = check_planned_network(planned_positions, planned_anchors)
        d = pos.shape[1]
        self.dimension = d
        self.sensing_radius = check_radius(sensing_radius)
        self.noise = noise
        na, aa = np.flatnonzero(~anc), np.flatnonzero(anc)
        self._n_na = len(na)
        self._planned = pos[np.concatenate([na, aa])]  # non-anchors first, as in F_old
        self._fim = fim_numpy(pos, anc, self.sensing_radius, noise) if len(na) else np.zeros((0, 0))
        if prior_information is not None and len(na):
            extra = np.repeat(np.asarray(prior_information, dtype=float)[na], d)
            self._fim = self._fim + np.diag(extra)
        self._finv: np.ndarray | None = None  # (n_na, d, n_na, d), None: F_old singular
        self.singular = False
        if len(na):
            lam, vec = np.linalg.eigh(self._fim)
            if is_singular_spectrum(lam[0], lam[-1]):
                self.singular = True
            else:
                self._finv = ((vec / lam) @ vec.T).reshape(len(na), d, len(na), d)

    def _vectors(self, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a (c, n, d): sqrt(w) (x - x_j) / L, zero off range; coincident (c,) bool)."""
        diff = cand[:, None, :] - self._planned[None, :, :]
        dist = np.sqrt((diff * diff).sum(axis=2))
        measured = dist < self.sensing_radius
        coincident = np.any(measured & (dist < COINCIDENT_TOLERANCE), axis=1)
        safe = np.where(measured & (dist >= COINCIDENT_TOLERANCE), dist, 1.0)
        scale = np.where(measured, np.sqrt(self.noise.fisher_weight(safe)) / safe, 0.0)
        return diff * scale[..., None], coincident

    def blocks(self, candidates: np.ndarray) -> np.ndarray:
        """The candidate's CRLB block at each of ``candidates`` (c, d): (c, d, d); inf where
        the network with the candidate is singular or the candidate coincides with a robot."""
        cand = np.atleast_2d(np.asarray(candidates, dtype=float))
        if cand.ndim != 2 or cand.shape[1] != self.dimension:
            raise InputError(
                "candidates", f"expected a (c, {self.dimension}) array, got {np.shape(candidates)}"
            )
        d = self.dimension
        out = np.full((cand.shape[0], d, d), np.inf)
        for s in range(0, cand.shape[0], _CHUNK):
            sl = slice(s, s + _CHUNK)
            out[sl] = self._chunk(cand[sl])
        return out

    def _chunk(self, cand: np.ndarray) -> np.ndarray:
        a, coincident = self._vectors(cand)
        c, _, d = a.shape
        n_na = self._n_na
        if self.singular:
            info = self._full_marginal(a)
        else:
            aa = a[:, n_na:]
            info = np.einsum("cjp,cjq->cpq", aa, aa)
            if n_na:
                an = a[:, :n_na]
                cols = np.flatnonzero(np.any(an != 0.0, axis=(0, 2)))
                if cols.size:
                    an = an[:, cols]
                    assert self._finv is not None
                    finv = self._finv[cols][:, :, cols]
                    g = np.einsum("cjp,jplq,clq->cjl", an, finv, an)
                    g[:, np.arange(cols.size), np.arange(cols.size)] += 1.0
                    y = np.linalg.solve(g, an)
                    info = info + np.einsum("cjp,cjq->cpq", an, y)
        out = np.full((c, d, d), np.inf)
        lam = np.linalg.eigvalsh(info)
        good = ~is_singular_spectrum(lam[:, 0], lam[:, -1]) & ~coincident
        if good.any():
            out[good] = np.linalg.inv(info[good])
        return out

    def _full_marginal(self, a: np.ndarray) -> np.ndarray:
        """The candidate's marginal information from each full F_new when F_old is singular:
        the inverse of its block of F_new^-1 (zero information when F_new is singular)."""
        c, _, d = a.shape
        m, n_na = d * self._n_na, self._n_na
        full = np.zeros((c, m + d, m + d))
        full[:, :m, :m] = self._fim
        outer = a[:, :, :, None] * a[:, :, None, :]  # (c, n, d, d)
        full[:, m:, m:] = outer.sum(axis=1)
        for j in range(n_na):
            blk = slice(j * d, (j + 1) * d)
            full[:, blk, blk] += outer[:, j]
            full[:, blk, m:] -= outer[:, j]
            full[:, m:, blk] -= outer[:, j]
        lam, vec = np.linalg.eigh(full)
        singular = is_singular_spectrum(lam[:, 0], lam[:, -1])
        info = np.zeros((c, d, d))
        ok = np.flatnonzero(~singular)
        if ok.size:
            v = vec[ok, m:, :]
            cov = np.einsum("cpk,ck,cqk->cpq", v, 1.0 / lam[ok], v)
            info[ok] = np.linalg.inv(cov)
        return info


def _blocks_of(cov: np.ndarray, na: np.ndarray, n: int, d: int) -> np.ndarray:
    """Every robot's (n, d, d) block of a non-anchor covariance (anchors: zeros)."""
    out = np.zeros((n, d, d))
    for k, i in enumerate(na):
        out[i] = cov[k * d : (k + 1) * d, k * d : (k + 1) * d]
    return out


def _inverse_or_inf(info: np.ndarray) -> np.ndarray:
    lam, vec = np.linalg.eigh(info)
    if is_singular_spectrum(lam[0], lam[-1]):
        return np.full_like(info, np.inf)
    return (vec / lam) @ vec.T


def snapshot_blocks_along(
    trajectories: np.ndarray, anchors: np.ndarray, sensing_radius: float, noise: RangeNoise
) -> np.ndarray:
    """Every robot's snapshot CRLB block at every timestep of a planned team, (n, T, d, d):
    :func:`crlb_blocks` of each configuration (inf where it is singular, zeros for anchors)."""
    traj = np.asarray(trajectories, dtype=float)
    if traj.ndim != 3:
        raise InputError("trajectories", f"expected an (n, T, d) array, got {traj.shape}")
    n, T, d = traj.shape
    out = np.zeros((n, T, d, d))
    for t in range(T):
        try:
            out[:, t] = crlb_blocks(traj[:, t], anchors, sensing_radius, noise)
        except InputError:  # two robots coincide: no defined direction, no bound
            out[~np.asarray(anchors, dtype=bool), t] = np.inf
    return out


def filter_covariance_profile(
    fims: np.ndarray,
    process_variance: float,
    prior_information: np.ndarray | None = None,
) -> np.ndarray:
    """Predicted covariance of a recursive estimator (Kalman filter, the latest marginal of an
    iSAM2 smoother) fusing random-walk odometry with each timestep's ranges, (T, M, M).

    The team's information on its current positions follows

        Lambda_0 = prior + FIM_0,   Lambda_t = (Lambda_(t-1)^-1 + Q)^-1 + FIM_t,   Q = q I,

    with FIM_t the ranges' FIM of timestep t (linearized at the planned positions) and q the
    odometry variance per axis per step; ``(Lambda^-1 + Q)^-1`` is evaluated as
    ``Q^-1 - Q^-1 (Lambda + Q^-1)^-1 Q^-1``, which needs no inverse of a singular Lambda.
    The result is Lambda_t^-1 (inf everywhere at a t where Lambda_t is singular). ``prior``:
    the information on the starts (zeros by default: a conservative choice, more information
    only shrinks the covariance).
    """
    f = np.asarray(fims, dtype=float)
    if f.ndim != 3 or f.shape[1] != f.shape[2]:
        raise InputError("fims", f"expected a (T, M, M) array, got {f.shape}")
    q = float(process_variance)
    if not np.isfinite(q) or q <= 0.0:
        raise InputError("odometry_sigma", f"must be > 0, got {process_variance!r}")
    T, M, _ = f.shape
    lam = np.zeros((M, M)) if prior_information is None else np.array(prior_information, float)
    if lam.shape != (M, M):
        raise InputError("prior_information", f"expected an ({M}, {M}) array, got {lam.shape}")
    eye = np.eye(M)
    out = np.empty((T, M, M))
    for t in range(T):
        if t > 0:
            lam = eye / q - np.linalg.inv(lam + eye / q) / (q * q)
            lam = 0.5 * (lam + lam.T)
        lam = lam + f[t]
        out[t] = _inverse_or_inf(lam) if M else lam
    return out


def filter_blocks_along(
    trajectories: np.ndarray,
    anchors: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
    odometry_sigma: float,
) -> np.ndarray:
    """Every robot's block of :func:`filter_covariance_profile` along a planned team,
    (n, T, d, d) (zeros for anchors, which know their positions)."""
    traj = np.asarray(trajectories, dtype=float)
    if traj.ndim != 3:
        raise InputError("trajectories", f"expected an (n, T, d) array, got {traj.shape}")
    n, T, d = traj.shape
    anc = check_anchors(anchors, n)
    na = np.flatnonzero(~anc)
    M = len(na) * d
    fims = np.zeros((T, M, M))
    for t in range(T):
        try:
            fims[t] = fim_numpy(traj[:, t], anc, sensing_radius, noise)
        except InputError:  # coincident robots: the range carries no usable direction
            fims[t] = 0.0
    cov = filter_covariance_profile(fims, float(odometry_sigma) ** 2)
    out = np.zeros((n, T, d, d))
    for t in range(T):
        out[:, t] = _blocks_of(cov[t], na, n, d)
    return out
