"""Ranges between two anchors that contradict the anchors' known positions.

The distance between two anchors is known at every timestep, so a range measured between them
can be checked without estimating anything: a measured range off the known distance by more
than :data:`CONTRADICTION_SIGMAS` of its sigma (plus what estimated biases could explain) is
impossible under the noise model. Such a range carries no information about the non-anchors;
kept, it only drags the anchors off their priors and the robots with them. The localizers
drop it and count it (:func:`contradicting_anchor_ranges`).
"""

from __future__ import annotations

import numpy as np

from lcgp_gtsam.model.noise import RangeModel

__all__ = ["CONTRADICTION_SIGMAS", "contradicting_anchor_ranges"]

#: A range between anchors this many of its sigmas off their known distance is rejected (a
#: Gaussian range is that far off with probability below 1e-22).
CONTRADICTION_SIGMAS = 10.0
#: Smallest distance (m) a length-scaled sigma is scaled by.
MIN_SCALED_LENGTH = 1.0e-3
#: Estimated biases may explain up to this many of their prior sigmas per end of the range.
BIAS_SIGMAS = 5.0


def contradicting_anchor_ranges(
    anchors: np.ndarray,
    anchor_positions: np.ndarray,
    pairs: np.ndarray,
    ranges: np.ndarray,
    sigmas: np.ndarray,
    model: RangeModel,
) -> np.ndarray:
    """(k,) which of one timestep's ranges join two anchors and contradict their positions.

    ``anchors`` (n,) bool; ``anchor_positions`` (a, d) in index order; ``pairs`` (k, 2) robot
    indices, ``ranges`` (k,) measured, ``sigmas`` (k,) each range's sigma from the log (NaN
    where none: the model's scale of the known distance); ``model``: its known bias is
    subtracted, and with estimated biases their prior allows a larger offset.
    """
    anc = np.asarray(anchors, dtype=bool)
    p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    z = np.asarray(ranges, dtype=float).reshape(-1)
    if p.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    both = anc[p[:, 0]] & anc[p[:, 1]]
    if not both.any():
        return np.zeros(p.shape[0], dtype=bool)
    row = np.cumsum(anc) - 1  # robot index -> row of anchor_positions
    apos = np.asarray(anchor_positions, dtype=float)
    a, b = row[p[both, 0]], row[p[both, 1]]
    known = np.linalg.norm(apos[a] - apos[b], axis=1)
    given = np.broadcast_to(np.asarray(sigmas, dtype=float), z.shape)[both]
    own = model.scale(np.maximum(known, MIN_SCALED_LENGTH))
    allowed = CONTRADICTION_SIGMAS * np.where(np.isfinite(given), given, own)
    if model.estimate_bias != "none":
        allowed = allowed + 2.0 * BIAS_SIGMAS * model.bias_prior_sigma
    off = np.abs(z[both] - float(model.bias) - known)
    out = np.zeros(p.shape[0], dtype=bool)
    # NaN or infinite offsets (an infinite range) are contradictions too
    out[both] = ~(off <= allowed)
    return out
