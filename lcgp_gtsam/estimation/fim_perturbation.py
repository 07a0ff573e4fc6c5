"""How far lambda_min of the FIM can drop when the robots are not where the plan puts them.

Every measured pair (i, j) adds W_ij = w(L) u u^T (u the unit vector, L the distance) to the
blocks of the grounded rigidity Laplacian: to the diagonal blocks of its non-anchor ends, and
-W_ij to the off-diagonal blocks when both are non-anchors. When robot i is anywhere within
rho_i of its planned position (anchors: rho = 0), the pair's length changes by at most
delta = rho_i + rho_j, its direction by an angle theta with sin(theta) <= delta / L, so

    ||W'_ij - W_ij||_2 <= |w(L') - w(L)| + w(L) min(1, delta / L) =: b_ij

(||u u^T - u' u'^T||_2 = sin(theta)); a pair with L + delta >= R may leave sensing range (it
is then lost: ||W_ij|| = w(L)), so b_ij = max(b_ij, w(L)) there, and a pair with
L <= delta may coincide (b_ij = inf). Pairs that come into range only add PSD terms and can
only raise lambda_min. The block version of Gershgorin's bound on the difference gives

    ||F_true - F_plan||_2 <= D = max_i ( sum_(j in N(i)) b_ij + sum_(j in N(i), non-anchor) b_ij )

over the non-anchors i, and by Weyl's inequality lambda_min(F_true) >= lambda_min(F_plan) - D.
The weight w(L) is non-increasing in L (1 / sigma^2 or 1 / (sigma L)^2), so
|w(L') - w(L)| <= w(L - delta) - w(L).
"""

from __future__ import annotations

import numpy as np

from lcgp_gtsam.estimation.graph import check_anchors, check_positions
from lcgp_gtsam.model.noise import RangeNoise


def pair_bounds(
    length: np.ndarray, delta: np.ndarray, sensing_radius: float, noise: RangeNoise
) -> np.ndarray:
    """b_ij of the module docstring for pairs of planned ``length`` whose ends move by at most
    ``delta`` together (arrays of the same shape)."""
    length = np.asarray(length, dtype=float)
    delta = np.asarray(delta, dtype=float)
    w = noise.fisher_weight(length)
    near = np.maximum(length - delta, 1e-300)
    bound = (noise.fisher_weight(near) - w) + w * np.minimum(1.0, delta / length)
    bound = np.where(length + delta >= sensing_radius, np.maximum(bound, w), bound)
    return np.where(length <= delta, np.inf, bound)


def lambda_min_drop(
    positions: np.ndarray,
    anchors: np.ndarray,
    radii: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
) -> float:
    """D of the module docstring: lambda_min(F) at any positions within ``radii`` (n,) of
    ``positions`` (n, d) is at least lambda_min(F at ``positions``) - D."""
    pos = check_positions(positions)
    n = pos.shape[0]
    anc = check_anchors(anchors, n)
    rho = np.asarray(radii, dtype=float)
    rows = row_sums(pos, anc, rho, sensing_radius, noise)
    return float(rows[~anc].max()) if (~anc).any() else 0.0


def row_sums(
    positions: np.ndarray,
    anchors: np.ndarray,
    radii: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
) -> np.ndarray:
    """Each robot's Gershgorin row sum (n,) of the module docstring (anchors: 0)."""
    n = positions.shape[0]
    out = np.zeros(n)
    if n < 2:
        return out
    diff = positions[:, None, :] - positions[None, :, :]
    dist = np.sqrt((diff * diff).sum(axis=2))
    i, j = np.nonzero(np.triu(dist < sensing_radius, 1))
    if not len(i):
        return out
    b = pair_bounds(dist[i, j], radii[i] + radii[j], sensing_radius, noise)
    both = ~anchors[i] & ~anchors[j]
    # an end's row gets b once for its diagonal block, once more for the off-diagonal block
    # when the other end is a non-anchor too
    np.add.at(out, i, np.where(both, 2.0 * b, b))
    np.add.at(out, j, np.where(both, 2.0 * b, b))
    out[anchors] = 0.0
    return out
