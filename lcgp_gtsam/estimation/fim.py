"""Fisher information matrix of a range-only network and its optimality measures.

``fim_gtsam`` is the project's *definition* of the FIM (docs/localizability.md, section 2, the
GTSAM form): the non-anchor block of the Hessian of the range-factor graph linearized at the
true positions. ``fim_numpy``/``fim_batch`` assemble the same matrix (the grounded, weighted
rigidity Laplacian of section 1) directly with numpy, because the planner needs thousands of
FIMs per second; the tests hold the two to 1e-9 relative agreement. ``fim_profile`` gives the
two measures that the planner, the evaluation and the verifier report per timestep, lambda_min
and trace(F^-1).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim_kernel import assemble_fim
from lcgp_gtsam.estimation.graph import (
    COINCIDENT_TOLERANCE,
    build_range_graph,
    check_anchors,
    check_positions,
    check_radius,
    norm_last,
)
from lcgp_gtsam.model.measures import (
    SINGULAR_RTOL,
    a_optimality,
    crlb,
    e_optimality,
    is_singular_spectrum,
    spectral_measures,
)
from lcgp_gtsam.model.noise import RangeNoise

#: Target size of one chunk of ``fim_profile``'s per-pair work arrays (bytes).
PROFILE_CHUNK_BYTES = 32 * 2**20

__all__ = [
    "SINGULAR_RTOL",
    "a_optimality",
    "crlb",
    "e_optimality",
    "fim_batch",
    "fim_gtsam",
    "fim_numpy",
    "fim_profile",
    "is_singular_spectrum",
    "spectral_measures",
]


def fim_gtsam(
    positions: np.ndarray, anchors: np.ndarray, sensing_radius: float, noise: RangeNoise
) -> np.ndarray:
    """The FIM by definition: GTSAM Hessian of the range factors at the true positions.

    The graph holds range factors only (no anchor priors), so the Hessian carries no prior
    terms at all; anchors are known, so their rows and columns are dropped (not marginalized).
    Returns the (d * n_nonanchor)-square block of the non-anchors, in robot index order.

    GTSAM's ``hessian(ordering)`` silently skips keys that no factor touches, so the ordering
    lists (in index order) every robot that has a factor, and robots without any measurement
    get zero rows and columns, which is their exact (zero) information.
    """
    pos = check_positions(positions)
    n, d = pos.shape
    anc = check_anchors(anchors, n)
    rg = build_range_graph(pos, anc, sensing_radius, noise, anchor_sigma=None)
    na = np.flatnonzero(~anc)
    full = np.zeros((n * d, n * d))
    if rg.pairs.shape[0]:
        linear = rg.graph.linearize(rg.values(pos))
        present = np.unique(rg.pairs)
        hessian, _ = linear.hessian(rg.ordering(present))
        cols = (present[:, None] * d + np.arange(d)[None, :]).reshape(-1)
        full[np.ix_(cols, cols)] = hessian
    keep = (na[:, None] * d + np.arange(d)[None, :]).reshape(-1)
    return full[np.ix_(keep, keep)]


def fim_batch(
    positions_batch: np.ndarray,
    anchors: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
    *,
    network_offset: int | None = None,
) -> np.ndarray:
    """FIMs of B networks that share the anchor set: (B, n, d) positions -> (B, D, D).

    Vectorized assembly of the grounded weighted rigidity Laplacian (doc section 1): every
    measured pair adds w u u^T to the diagonal block of each non-anchor end and -w u u^T to the
    off-diagonal blocks between two non-anchors. Raises ``InputError`` for coincident robots,
    naming the network when B > 1 (or, given ``network_offset``, always, as its index plus the
    offset: the batch is then part of a larger one).
    """
    pb = np.asarray(positions_batch, dtype=float)
    if pb.ndim != 3:
        raise InputError("positions_batch", f"expected a (B, n, d) array, got shape {pb.shape}")
    b, n, d = pb.shape
    if d not in (2, 3):
        raise InputError("positions_batch", f"dimension must be 2 or 3, got {d}")
    if not np.all(np.isfinite(pb)):
        raise InputError("positions_batch", "contains NaN or infinite coordinates")
    anc = check_anchors(anchors, n)
    r = check_radius(sensing_radius)
    na = np.flatnonzero(~anc)
    k = na.shape[0]
    if k == 0 or b == 0:
        return np.zeros((b, k * d, k * d))
    # Rows: the non-anchors; columns: all robots (their neighbors).
    diff = pb[:, na, None, :] - pb[:, None, :, :]  # (B, k, n, d)
    dist = norm_last(diff)  # (B, k, n)
    self_mask = na[:, None] == np.arange(n)[None, :]  # (k, n)
    measured = (dist < r) & ~self_mask[None]
    if np.any(measured & (dist < COINCIDENT_TOLERANCE)):
        bb, ii, jj = np.argwhere(measured & (dist < COINCIDENT_TOLERANCE))[0]
        raise InputError(
            "positions",
            f"robots {int(na[ii])} and {int(jj)} coincide"
            + (
                f" in network {int(bb) + (network_offset or 0)}"
                if b > 1 or network_offset is not None
                else ""
            )
            + "; a range between them has no defined direction",
        )
    safe = np.where(measured, dist, 1.0)
    scale = np.where(measured, np.sqrt(noise.fisher_weight(safe)) / safe, 0.0)  # sqrt(w) / L
    a = diff * scale[..., None]  # (B, k, n, d): sqrt(w) u, zero for unmeasured pairs
    outer = a[..., :, None] * a[..., None, :]  # (B, k, n, d, d) = w u u^T
    diag = outer.sum(axis=2)  # (B, k, d, d): sum over all neighbors, anchors included
    blocks = -outer[:, :, na]  # (B, k, k, d, d): off-diagonal blocks between non-anchors
    idx = np.arange(k)
    blocks[:, idx, idx] = diag  # the (i, i) entry of `outer[:, :, na]` is zero (self pair)
    return blocks.transpose(0, 1, 3, 2, 4).reshape(b, k * d, k * d)


def fim_numpy(
    positions: np.ndarray, anchors: np.ndarray, sensing_radius: float, noise: RangeNoise
) -> np.ndarray:
    """The FIM of one network assembled directly (equal to :func:`fim_gtsam`).

    Only the measured pairs are assembled (one w u u^T per pair into its blocks), in compiled
    code (:mod:`lcgp_gtsam.estimation.fim_kernel`), not the dense (k, n, d, d) outer products
    of :func:`fim_batch`. The neighbor test uses the same distances, so both give the same
    measured pairs bit for bit.
    """
    pos = check_positions(positions)
    n, _ = pos.shape
    anc = check_anchors(anchors, n)
    r = check_radius(sensing_radius)
    na = np.flatnonzero(~anc)
    if na.shape[0] == 0:
        return np.zeros((0, 0))
    col = np.full(n, -1, dtype=np.int64)
    col[na] = np.arange(na.shape[0])
    fim, i, j = assemble_fim(pos, col, r, *noise.fisher_args, COINCIDENT_TOLERANCE)
    if i >= 0:
        raise InputError(
            "positions",
            f"robots {i} and {j} coincide; a range between them has no defined direction",
        )
    return fim


def _coincident_timesteps(positions: np.ndarray) -> np.ndarray:
    """(T,) whether any two robots of the (T, n, d) configurations are closer than 1e-9."""
    T, n, _ = positions.shape
    if n < 2:
        return np.zeros(T, dtype=bool)
    i, j = np.triu_indices(n, k=1)
    close = norm_last(positions[:, i] - positions[:, j]) < COINCIDENT_TOLERANCE
    return np.asarray(close.any(axis=1), dtype=bool)


def fim_profile(
    trajectories: np.ndarray,
    anchors: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
    *,
    method: Literal["numpy", "gtsam"] = "numpy",
    coincident: Literal["raise", "singular"] = "raise",
) -> tuple[np.ndarray, np.ndarray]:
    """lambda_min(F_t) and trace(F_t^-1) at every timestep of (n, T, d) trajectories.

    Returns two (T,) arrays, as :func:`spectral_measures` defines them: trace(F^-1) is +inf
    where F_t is singular by the shared rule, and without non-anchors lambda_min is +inf and
    the trace 0. ``method="numpy"`` assembles all FIMs at once with :func:`fim_batch`;
    ``method="gtsam"`` takes each from :func:`fim_gtsam`, the definition (what an independent
    check wants). A timestep where two robots coincide has no defined FIM: ``coincident=
    "raise"`` raises ``InputError``, ``"singular"`` reports it as singular (lambda_min 0,
    trace +inf).
    """
    traj = np.asarray(trajectories, dtype=float)
    if traj.ndim != 3:
        raise InputError("trajectories", f"expected an (n, T, d) array, got shape {traj.shape}")
    if method not in ("numpy", "gtsam"):
        raise InputError("method", f"expected 'numpy' or 'gtsam', got {method!r}")
    if coincident not in ("raise", "singular"):
        raise InputError("coincident", f"expected 'raise' or 'singular', got {coincident!r}")
    positions = np.ascontiguousarray(np.transpose(traj, (1, 0, 2)))  # (T, n, d)
    T, n, _ = positions.shape
    anc = check_anchors(anchors, n)
    lam = np.zeros(T)
    trace_inv = np.full(T, np.inf)
    good = np.ones(T, dtype=bool)
    if coincident == "singular":
        good = ~_coincident_timesteps(positions)
    idx = np.flatnonzero(good)
    if idx.size == 0:
        return lam, trace_inv
    if method == "numpy":
        # in chunks of timesteps, so that fim_batch's (B, k, n, d, d) work arrays stay near
        # PROFILE_CHUNK_BYTES however large the team (each FIM's measures do not depend on
        # which others share its batch)
        d = positions.shape[2]
        per_step = 8 * max(1, int(np.count_nonzero(~anc))) * max(1, n) * d * d
        step = max(1, PROFILE_CHUNK_BYTES // per_step)
        for s in range(0, idx.size, step):
            part = idx[s : s + step]
            offset = s if idx.size > 1 else None
            fims = fim_batch(positions[part], anc, sensing_radius, noise, network_offset=offset)
            lam[part], trace_inv[part] = spectral_measures(fims)
        return lam, trace_inv
    fims = np.stack([fim_gtsam(positions[t], anc, sensing_radius, noise) for t in idx])
    lam[idx], trace_inv[idx] = spectral_measures(fims)
    return lam, trace_inv
