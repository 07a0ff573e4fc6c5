"""The range-only factor graph of a robot network (docs/localizability.md, sections 2 and 4).

Linearized at the true positions with true ranges, the graph's Hessian is the Fisher
information matrix (the project's definition of the FIM, see ``fim.fim_gtsam``); with noisy
ranges the same factors make the MAP localization problem (``localizer.Localizer``). Both use
the helpers here, so they see the same measured pairs, the same noise sigmas and the same
robot <-> key mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np
from scipy.spatial import cKDTree

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.noise import RangeNoise

#: Two robots closer than this have no defined bearing; the FIM is undefined (doc section 1).
COINCIDENT_TOLERANCE = 1e-9

#: Below this many robots a dense numpy distance matrix beats building a KD-tree.
_KDTREE_MIN_ROBOTS = 64

_ROBOT_SYMBOL = "x"


def robot_key(i: int) -> int:
    """GTSAM key of robot ``i``: ``gtsam.symbol('x', i)``, so graphs print readably (x0, x1)."""
    return int(gtsam.symbol(_ROBOT_SYMBOL, int(i)))


def robot_of_key(key: int) -> int:
    """Inverse of :func:`robot_key`; raises ``InputError`` for a key that is not a robot key."""
    if chr(gtsam.symbolChr(int(key))) != _ROBOT_SYMBOL:
        raise InputError("key", f"{key} is not a robot key (symbol {_ROBOT_SYMBOL!r})")
    return int(gtsam.symbolIndex(int(key)))


def check_positions(positions: object, name: str = "positions") -> np.ndarray:
    """Validate an (n, d) position array with d in {2, 3}; returns it as a float array.

    Every public entry point calls this so that a wrong shape fails with one clear line instead
    of a broadcasting error deep inside numpy or a GTSAM type error.
    """
    arr = np.asarray(positions, dtype=float)
    if arr.ndim != 2:
        raise InputError(name, f"expected an (n, d) array, got shape {arr.shape}")
    if arr.shape[1] not in (2, 3):
        raise InputError(name, f"dimension must be 2 or 3, got {arr.shape[1]}")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, "contains NaN or infinite coordinates")
    return arr


def check_anchors(anchors: object, n: int, name: str = "anchors") -> np.ndarray:
    """Validate the anchor mask: a bool array of shape (n,)."""
    arr = np.asarray(anchors)
    if arr.shape != (n,):
        raise InputError(name, f"expected a bool array of shape ({n},), got shape {arr.shape}")
    if arr.dtype != bool:
        if not np.all(np.isin(arr, (0, 1))):
            raise InputError(name, "must be boolean (True = anchor)")
        arr = arr.astype(bool)
    return arr


def check_planned_network(positions: object, anchors: object) -> tuple[np.ndarray, np.ndarray]:
    """Validate a planned network that may still be empty: (n, d) positions (n >= 0) and their
    anchor mask, errors naming ``planned_positions`` / ``planned_anchors``."""
    pos = np.asarray(positions, dtype=float)
    if pos.ndim == 2 and pos.shape[0] == 0:
        if pos.shape[1] not in (2, 3):
            raise InputError("planned_positions", "dimension must be 2 or 3")
    else:
        pos = check_positions(pos, "planned_positions")
    return pos, check_anchors(anchors, pos.shape[0], "planned_anchors")


def check_radius(sensing_radius: float) -> float:
    """Validate the sensing radius (a positive finite number)."""
    r = float(sensing_radius)
    if not (np.isfinite(r) and r > 0):
        raise InputError("sensing_radius", f"must be a positive number, got {sensing_radius!r}")
    return r


def norm_last(diff: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis (size 2 or 3), summed component by component.

    Every distance in the package goes through this one formula, so that the strict
    ``< sensing_radius`` test gives bit-identical neighbor sets in the GTSAM, numpy and
    incremental paths even for a pair right at the radius. (An explicit component sum is also
    much faster than ``np.sum(..., axis=-1)`` over an axis of length 2: benchmarks/README.md.)
    """
    sq = diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1]
    if diff.shape[-1] == 3:
        sq = sq + diff[..., 2] * diff[..., 2]
    return np.sqrt(sq)


def pair_distances(positions: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Distances ||x_i - x_j|| of the given (k, 2) pairs (see :func:`norm_last`)."""
    return norm_last(positions[pairs[:, 0]] - positions[pairs[:, 1]])


def measured_pairs(positions: np.ndarray, sensing_radius: float) -> np.ndarray:
    """All pairs (i, j), i < j, with ||x_i - x_j|| < sensing_radius, in lexicographic order.

    Returns a (k, 2) int64 array. Small networks use a dense vectorized distance matrix;
    large ones a KD-tree (whose ``query_pairs`` is inclusive, so the strict test is re-applied).
    """
    pos = check_positions(positions)
    r = check_radius(sensing_radius)
    n = pos.shape[0]
    if n < _KDTREE_MIN_ROBOTS:
        i, j = np.triu_indices(n, k=1)
        cand = np.stack([i, j], axis=1).astype(np.int64)
    else:
        cand = cKDTree(pos).query_pairs(r, output_type="ndarray").astype(np.int64)
        cand.sort(axis=1)
    if cand.shape[0] == 0:
        return np.zeros((0, 2), dtype=np.int64)
    keep = pair_distances(pos, cand) < r
    out = cand[keep]
    if n >= _KDTREE_MIN_ROBOTS and out.shape[0]:
        out = out[np.lexsort((out[:, 1], out[:, 0]))]
    return np.ascontiguousarray(out)


def check_not_coincident(positions: np.ndarray, pairs: np.ndarray, lengths: np.ndarray) -> None:
    """Raise ``InputError`` if any measured pair is (numerically) at the same point."""
    bad = lengths < COINCIDENT_TOLERANCE
    if np.any(bad):
        i, j = pairs[np.argmax(bad)]
        raise InputError(
            "positions",
            f"robots {int(i)} and {int(j)} coincide (distance {lengths[np.argmax(bad)]:.3g} "
            f"< {COINCIDENT_TOLERANCE:g}); a range between them has no defined direction",
        )


@dataclass
class RangeGraph:
    """A range-only factor graph plus the bookkeeping needed to read its matrices back.

    ``keys[i]`` is the GTSAM key of robot ``i``; ``pairs[e]`` are the robots of range factor
    ``e`` (factor index ``e`` in ``graph``), ``ranges[e]`` its measured range and ``sigmas[e]``
    its noise sigma. Anchor prior factors, if any, follow the range factors in ``graph``.
    """

    graph: gtsam.NonlinearFactorGraph
    keys: np.ndarray
    pairs: np.ndarray
    ranges: np.ndarray
    anchors: np.ndarray
    dimension: int
    sigmas: np.ndarray = field(default_factory=lambda: np.zeros(0))
    has_anchor_priors: bool = True
    _robot_of: dict[int, int] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self._robot_of = {int(k): i for i, k in enumerate(self.keys)}

    @property
    def num_robots(self) -> int:
        """Number of robots (variables) in the network."""
        return int(self.keys.shape[0])

    def key(self, i: int) -> int:
        """GTSAM key of robot ``i``."""
        return int(self.keys[i])

    def robot(self, key: int) -> int:
        """Robot index of a GTSAM key of this graph (``KeyError`` for a foreign key)."""
        return self._robot_of[int(key)]

    def ordering(self, robots: np.ndarray | None = None) -> gtsam.Ordering:
        """An explicit ``gtsam.Ordering`` of the given robots (default: all, in index order)."""
        idx = np.arange(self.num_robots) if robots is None else np.asarray(robots)
        order = gtsam.Ordering()
        for i in idx:
            order.push_back(int(self.keys[i]))
        return order

    def values(self, positions: np.ndarray) -> gtsam.Values:
        """``gtsam.Values`` holding ``positions[i]`` at robot ``i``'s key."""
        pos = np.asarray(positions, dtype=float)
        vals = gtsam.Values()
        insert = vals.insert
        for i, k in enumerate(self.keys):
            insert(int(k), pos[i].copy())
        return vals

    def positions_from(self, values: gtsam.Values) -> np.ndarray:
        """Read all robot positions back from ``values`` into an (n, d) array."""
        at = values.atPoint2 if self.dimension == 2 else values.atPoint3
        return np.array([at(int(k)) for k in self.keys], dtype=float).reshape(-1, self.dimension)


def build_range_graph(
    positions: np.ndarray,
    anchors: np.ndarray,
    sensing_radius: float,
    noise: RangeNoise,
    ranges: np.ndarray | None = None,
    pairs: np.ndarray | None = None,
    anchor_sigma: float | None = 1e-6,
) -> RangeGraph:
    """Build the range-only factor graph of the network at its true ``positions``.

    One ``RangeFactor2``/``RangeFactor3`` per measured pair (also anchor-anchor pairs: they carry
    no information about non-anchors but keep ``pairs`` equal to :func:`measured_pairs`), with
    measured range = true distance when ``ranges`` is None, else ``ranges`` (aligned with
    ``pairs``). The noise is ``Isotropic.Sigma(1, noise.fisher_sigma(L))`` with L the *true*
    length: the Gaussian range with the range's Fisher information w(L), so that the graph's
    information at the true positions is the FIM (for a least-squares law it is the range's
    own noise; for log-normal ranges the first-order sigma is sigma * L). The weight comes
    from the true length, because a weight computed from the noisy range would correlate the
    weight with the noise; the planner knows the planned geometry anyway.

    Each anchor gets a ``PriorFactorPoint2/3`` with sigma ``anchor_sigma``; pass ``None`` to omit
    them (the FIM is then the plain Hessian of the range factors).

    ``pairs`` may be given to skip the neighbor search (it must be what
    :func:`measured_pairs` returns). Raises ``InputError`` on wrong shapes, a dimension other
    than 2 or 3, or coincident robots among the measured pairs.
    """
    pos = check_positions(positions)
    n, d = pos.shape
    anc = check_anchors(anchors, n)
    r = check_radius(sensing_radius)
    if pairs is None:
        pairs_arr = measured_pairs(pos, r)
    else:
        pairs_arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        if pairs_arr.size and (pairs_arr.min() < 0 or pairs_arr.max() >= n):
            raise InputError("pairs", f"robot indices must be in [0, {n})")
    lengths = pair_distances(pos, pairs_arr)
    check_not_coincident(pos, pairs_arr, lengths)
    if ranges is None:
        meas = lengths
    else:
        meas = np.asarray(ranges, dtype=float).reshape(-1)
        if meas.shape != lengths.shape:
            raise InputError(
                "ranges",
                f"expected {lengths.shape[0]} ranges aligned with the measured pairs, "
                f"got {meas.shape[0]}",
            )
        if not np.all(np.isfinite(meas)):
            raise InputError("ranges", "contains NaN or infinite values")
    sigmas = np.asarray(noise.fisher_sigma(lengths), dtype=float).reshape(-1)

    keys = np.array([robot_key(i) for i in range(n)], dtype=np.int64)
    graph = gtsam.NonlinearFactorGraph()
    factor = gtsam.RangeFactor2 if d == 2 else gtsam.RangeFactor3
    prior = gtsam.PriorFactorPoint2 if d == 2 else gtsam.PriorFactorPoint3
    isotropic = gtsam.noiseModel.Isotropic.Sigma
    add = graph.add
    if not noise.length_scaled and sigmas.size:
        shared = isotropic(1, float(sigmas[0]))
        for (i, j), z in zip(pairs_arr.tolist(), meas.tolist(), strict=True):
            add(factor(int(keys[i]), int(keys[j]), z, shared))
    else:
        for (i, j), z, s in zip(pairs_arr.tolist(), meas.tolist(), sigmas.tolist(), strict=True):
            add(factor(int(keys[i]), int(keys[j]), z, isotropic(1, s)))
    if anchor_sigma is not None:
        if not (np.isfinite(anchor_sigma) and anchor_sigma > 0):
            raise InputError("anchor_sigma", f"must be a positive number, got {anchor_sigma!r}")
        anchor_noise = gtsam.noiseModel.Isotropic.Sigma(d, float(anchor_sigma))
        for i in np.flatnonzero(anc).tolist():
            add(prior(int(keys[i]), pos[i].copy(), anchor_noise))
    return RangeGraph(
        graph=graph,
        keys=keys,
        pairs=pairs_arr,
        ranges=meas,
        anchors=anc,
        dimension=d,
        sigmas=sigmas,
        has_anchor_priors=anchor_sigma is not None,
    )
