"""Adversarial inputs for the LC checker: the compiled E test and the M^-1 updated as robots join.

The oracle is the FIM by definition (``fim_gtsam``) and its eigenvalues: a decision may differ
from ``lambda_min(F_new) >= beta`` only within 1e-9 (relative) of beta, plus eigvalsh's own
rounding level (1e-12 of the largest entry of that F_new). Most tests place beta 1e-8 away from
each candidate's lambda_min, on both sides, so that they test the arithmetic, not the luck of a
random candidate set.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lcgp_gtsam._blas_threads import single_threaded_blas
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation import (
    IncrementalLCChecker,
    LocalizabilityConstraint,
    RangeNoise,
    a_optimality,
    e_optimality,
    fim_gtsam,
    fim_numpy,
)
from lcgp_gtsam.estimation.lc import MAX_UPDATES
from lcgp_gtsam.planning.roadmap_search.validity import CheckerChain

REL = 1e-9  # decisions may differ only this close (relative) to the bound
DELTA = 1e-8  # distance (relative) of the per-candidate bounds from lambda_min


def truth(planned, anchors, radius, noise, cands):
    """lambda_min, -trace(F^-1) and max |F| of each candidate's F_new by definition (GTSAM);
    NaN where the candidate coincides with a planned robot."""
    lam, aval, scale = [], [], []
    with single_threaded_blas():
        for x in np.asarray(cands, dtype=float):
            pos = np.vstack([planned, x[None]])
            try:
                f = fim_gtsam(pos, np.r_[anchors, False], radius, noise)
            except InputError:
                lam.append(np.nan)
                aval.append(np.nan)
                scale.append(np.nan)
                continue
            lam.append(e_optimality(f))
            aval.append(a_optimality(f))
            scale.append(float(np.abs(f).max(initial=0.0)))
    return np.array(lam), np.array(aval), np.array(scale)


def expected(lam, aval, scale, con):
    """The definition's decision and where it is too close to a bound to be required."""
    ok = ~np.isnan(lam)
    exempt = np.zeros(lam.shape, bool)
    with np.errstate(invalid="ignore"):
        if con.e_active:
            beta = float(con.e_bound)
            ok &= lam >= beta
            exempt |= np.abs(lam - beta) <= REL * beta + 1e-12 * scale
        if con.a_active:
            alpha = float(con.a_bound)
            ok &= aval >= alpha
            # -trace(F^-1) is accurate to eps * cond(F) (cond >= |a| lambda_max), with margin
            tol = REL + 1e-13 * np.abs(aval) * scale
            exempt |= np.isfinite(aval) & (np.abs(aval - alpha) <= tol * abs(alpha))
    return ok, exempt


def assert_matches(checker, cands, lam, aval, scale):
    got = checker.check(cands)
    want, exempt = expected(lam, aval, scale, checker.constraint)
    bad = np.flatnonzero((got != want) & ~exempt)
    assert bad.size == 0, (
        f"{bad.size} wrong decisions, e.g. candidate {cands[bad[0]]}: got {got[bad[0]]}, "
        f"lambda_min {lam[bad[0]]!r}, a {aval[bad[0]]!r}"
    )
    return got


def grid_network(d: int, seed: int = 11):
    """5 x 4 grid, 2.5 m spacing, jittered; 3 anchors (the layout of the unit tests)."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(5) * 2.5, np.arange(4) * 2.5)
    pos = np.stack([gx.ravel(), gy.ravel()], 1) + rng.normal(0, 0.2, (20, 2))
    if d == 3:
        pos = np.hstack([pos, rng.uniform(0, 3, (20, 1))])
    anchors = np.zeros(20, bool)
    anchors[[0, 4, 17]] = True
    return pos, anchors


def near_bound_cases(pos, anchors, radius, noise, d, count, seed=5):
    """Candidates inside the network whose lambda_min is below lambda_min(F_old), so that a
    bound at it is decided by the Schur route, with their lambda_min by definition."""
    rng = np.random.default_rng(seed)
    lam_old = e_optimality(fim_gtsam(pos, anchors, radius, noise))
    cands = rng.uniform(pos.min(0) - 1, pos.max(0) + 1, (200, d))
    lam, _, _ = truth(pos, anchors, radius, noise, cands)
    keep = np.flatnonzero((lam < 0.99 * lam_old) & (lam > 1e-3 * lam_old))[:count]
    assert keep.size == count
    return cands[keep], lam[keep]


def decide_at(pos, anchors, radius, noise, x, beta, **kw):
    con = LocalizabilityConstraint(e_bound=beta)
    checker = IncrementalLCChecker(pos, anchors, radius, noise, con, **kw)
    assert not checker.e_fallback  # the Schur route, not the full-matrix fallback
    return bool(checker.check(x)[0])


# ----------------------------------------------------------------------------- near the bound
@pytest.mark.parametrize("screen", [True, False])
@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
@pytest.mark.parametrize("d", [2, 3])
def test_decisions_just_beside_each_candidates_lambda_min(d, model, screen):
    pos, anchors = grid_network(d)
    noise = RangeNoise(model, 0.3)
    cands, lam = near_bound_cases(pos, anchors, 8.0, noise, d, 8)
    for x, lam_x in zip(cands, lam, strict=True):
        assert decide_at(pos, anchors, 8.0, noise, x, lam_x * (1 - DELTA), screen=screen)
        assert not decide_at(pos, anchors, 8.0, noise, x, lam_x * (1 + DELTA), screen=screen)


@pytest.mark.parametrize(
    ("model", "d", "exponent"),
    [
        ("lognormal", 2, -8),
        ("lognormal", 3, -8),
        ("gaussian", 3, -8),
        ("gaussian", 3, 4),
        ("lognormal", 2, 16),
        ("lognormal", 3, 12),
        ("gaussian", 3, 16),
    ],
)
def test_decisions_do_not_depend_on_units(model, d, exponent):
    """The same network in other units. Log-normal: positions and radius times s = 2^e, so
    every weight 1 / (sigma L)^2 and F_new scale by exactly s^-2; Gaussian: sigma times s, the
    same scaling. lambda_min scales by exactly s^-2, so the decision at beta s^-2 must be the
    one at beta (a 2^12 log-normal scale is a 5 x 4 network with 10 km spacing)."""
    pos, anchors = grid_network(d)
    noise = RangeNoise(model, 0.3)
    cands, lam = near_bound_cases(pos, anchors, 8.0, noise, d, 8)
    s = 2.0**exponent
    if model == "lognormal":
        pos_s, cands_s, radius_s, noise_s = pos * s, cands * s, 8.0 * s, noise
    else:
        pos_s, cands_s, radius_s, noise_s = pos, cands, 8.0, RangeNoise(model, 0.3 * s)
    lam_s, _, _ = truth(pos_s, anchors, radius_s, noise_s, cands_s)
    np.testing.assert_allclose(lam_s, lam / s**2, rtol=1e-12)  # the oracle scales exactly
    wrong = []
    for x, lam_x in zip(cands_s, lam / s**2, strict=True):
        for sign in (-1, 1):
            got = decide_at(pos_s, anchors, radius_s, noise_s, x, lam_x * (1 + sign * DELTA))
            if got != (sign < 0):
                wrong.append((x, sign))
    assert not wrong, f"{len(wrong)} of {2 * len(cands)} decisions wrong"


@pytest.mark.parametrize(
    "exponent",
    [
        -100,
        100,
        -172,
        180,
    ],
)
def test_anchor_network_decisions_at_extreme_noise_scales(exponent):
    """Planned anchors only, 3-D, sigma times 2^e: F_new and lambda_min scale by exactly 4^-e,
    so the decisions at beta 4^-e are those at beta."""
    rng = np.random.default_rng(7)
    pos = rng.uniform(0, 6, (5, 3))
    anchors = np.ones(5, bool)
    cands = rng.uniform(-2, 8, (150, 3))
    lam, aval, scale = truth(pos, anchors, 6.0, RangeNoise("gaussian", 0.25), cands)
    beta = float(np.median(lam[lam > 1e-6]))
    s = 2.0**exponent
    con = LocalizabilityConstraint(e_bound=beta / s**2)
    checker = IncrementalLCChecker(pos, anchors, 6.0, RangeNoise("gaussian", 0.25 * s), con)
    assert_matches(checker, cands, lam / s**2, aval * s**2, scale / s**2)


@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_fim_numpy_equals_fim_gtsam_for_a_float32_sigma(model):
    pos, anchors = grid_network(2)
    noise = RangeNoise(model, np.float32(0.3))
    f_gtsam = fim_gtsam(pos, anchors, 8.0, noise)
    np.testing.assert_allclose(
        fim_numpy(pos, anchors, 8.0, noise), f_gtsam, rtol=0, atol=REL * np.abs(f_gtsam).max()
    )


def test_decisions_and_updates_for_a_float32_sigma():
    pos, anchors = grid_network(2)
    noise = RangeNoise("gaussian", np.float32(0.3))
    cands, lam = near_bound_cases(pos, anchors, 8.0, noise, 2, 6)
    wrong = 0
    for x, lam_x in zip(cands, lam, strict=True):
        wrong += not decide_at(pos, anchors, 8.0, noise, x, lam_x * (1 - DELTA))
        wrong += decide_at(pos, anchors, 8.0, noise, x, lam_x * (1 + DELTA))
    con = LocalizabilityConstraint(e_bound=0.3 * float(lam.min()))
    prev = IncrementalLCChecker(pos[:-1], anchors[:-1], 8.0, noise, con)
    chk = IncrementalLCChecker(pos, anchors, 8.0, noise, con, previous=prev)
    assert (wrong, chk.updates) == (0, 1)


def test_a_planned_network_with_very_many_anchors():
    rng = np.random.default_rng(0)
    n = 200_000
    pos = rng.uniform(0.0, 2000.0, (n, 2))
    anchors = np.ones(n, bool)
    pos[:3] = [[10.0, 10.0], [12.0, 10.0], [10.0, 12.5]]
    anchors[:3] = False
    noise = RangeNoise("gaussian", 0.25)
    con = LocalizabilityConstraint(e_bound=0.5)
    cands = np.array([[11.0, 11.0], [500.0, 500.0], [1500.0, 700.0]])
    checker = IncrementalLCChecker(pos, anchors, 8.0, noise, con)
    lam = [
        e_optimality(fim_numpy(np.vstack([pos, x]), np.r_[anchors, False], 8.0, noise))
        for x in cands
    ]
    np.testing.assert_array_equal(checker.check(cands), np.array(lam) >= 0.5)


# ----------------------------------------------------------------------------- inputs
@pytest.mark.parametrize("d", [2, 3])
def test_input_layouts_and_dtypes_do_not_change_decisions(d):
    pos, anchors = grid_network(d)
    noise = RangeNoise("lognormal", 0.3)
    rng = np.random.default_rng(1)
    cands = np.round(rng.uniform(-3, 13, (300, d)) * 4) / 4  # exact in float32 and as int/4
    lam, aval, scale = truth(pos, anchors, 8.0, noise, cands)
    lam_old = e_optimality(fim_gtsam(pos, anchors, 8.0, noise))
    con = LocalizabilityConstraint(
        e_bound=0.5 * lam_old, a_bound=float(np.quantile(aval[np.isfinite(aval)], 0.4))
    )
    ref = assert_matches(
        IncrementalLCChecker(pos, anchors, 8.0, noise, con), cands, lam, aval, scale
    )
    assert 0 < ref.sum() < len(ref)
    variants = [
        cands.astype(np.float32),
        np.asfortranarray(cands),
        np.repeat(cands, 2, axis=0)[::2],
        np.repeat(cands, 2, axis=1)[:, ::2],
        cands[::-1].copy()[::-1],
        cands.astype(">f8"),
        np.frombuffer(cands.tobytes(), dtype=float).reshape(cands.shape),  # read-only
        cands.tolist(),
    ]
    for v in variants:
        got = IncrementalLCChecker(pos, anchors, 8.0, noise, con).check(v)
        np.testing.assert_array_equal(got, ref)
    planned_variants = [
        (np.asfortranarray(pos), anchors),
        (pos.astype(">f8"), anchors.astype(int)),
        (np.repeat(pos, 2, axis=0)[::2], anchors.tolist()),
    ]
    for p, a in planned_variants:
        np.testing.assert_array_equal(IncrementalLCChecker(p, a, 8.0, noise, con).check(cands), ref)
    prev = IncrementalLCChecker(np.asfortranarray(pos[:-1]), anchors[:-1], 8.0, noise, con)
    chained = IncrementalLCChecker(
        pos.astype(">f8"), anchors.astype(int), np.float32(8.0), noise, con, previous=prev
    )
    assert chained.updates == 1
    np.testing.assert_array_equal(chained.check(cands), ref)


def test_non_finite_inputs_are_input_errors():
    pos, anchors = grid_network(2)
    con = LocalizabilityConstraint(e_bound=0.1)
    checker = IncrementalLCChecker(pos, anchors, 8.0, RangeNoise(), con)
    for bad in ([[np.nan, 1.0]], [[np.inf, 1.0]], [[1.0, -np.inf]]):
        with pytest.raises(InputError):
            checker.check(bad)
    bad_pos = pos.copy()
    bad_pos[3, 1] = np.nan
    with pytest.raises(InputError):
        IncrementalLCChecker(bad_pos, anchors, 8.0, RangeNoise(), con)
    with pytest.raises(InputError):
        LocalizabilityConstraint(e_bound=np.nan)
    assert checker.check(np.zeros((0, 2))).shape == (0,)


# ----------------------------------------------------------------------------- geometry edges
@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
@pytest.mark.parametrize("d", [2, 3])
def test_candidates_at_the_radius_and_at_the_coincidence_tolerance(d, model):
    """Candidates a few ulps inside / outside the sensing radius of a planned robot, and a few
    ulps around 1e-9 from one: the neighbour sets and decisions are the definition's."""
    pos, anchors = grid_network(d)
    noise = RangeNoise(model, 0.3)
    radius = 4.0
    rng = np.random.default_rng(2)
    dirs = rng.normal(size=(260, d))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ulps = rng.integers(-3, 4, 260) * np.finfo(float).eps
    dist = np.where(np.arange(260) < 200, radius, 1e-9) * (1 + ulps)
    cands = pos[rng.integers(0, len(pos), 260)] + dirs * dist[:, None]
    diff = cands[:, None, :] - pos[None]
    sq = diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1]
    if d == 3:
        sq = sq + diff[..., 2] * diff[..., 2]
    lam, aval, scale = truth(pos, anchors, radius, noise, cands)
    lam_old = e_optimality(fim_gtsam(pos, anchors, radius, noise))
    for con in [
        LocalizabilityConstraint(e_bound=0.3 * lam_old),
        LocalizabilityConstraint(e_bound=float(np.nanmedian(lam))),
        LocalizabilityConstraint(
            e_bound=0.3 * lam_old, a_bound=float(np.quantile(aval[np.isfinite(aval)], 0.5))
        ),
    ]:
        checker = IncrementalLCChecker(pos, anchors, radius, noise, con)
        got = assert_matches(checker, cands, lam, aval, scale)
        assert not got[np.isnan(lam)].any()
    np.testing.assert_array_equal(checker.neighbor_counts(cands), (np.sqrt(sq) < radius).sum(1))
    assert np.isnan(lam).sum() > 20  # some candidates do coincide


@pytest.mark.parametrize("d", [2, 3])
def test_degenerate_planned_networks(d):
    """Anchors only; one non-anchor; no measured pairs at all; nothing planned: each fresh and
    built from the network minus its last robot, with E and E + A bounds."""
    rng = np.random.default_rng(3)
    noise = RangeNoise("lognormal", 0.3)
    base = rng.uniform(0, 6, (5, d))
    far = np.zeros((4, d))
    far[:, 0] = np.arange(4) * 20.0  # 20 m apart, radius 6
    networks = {
        "anchors": (base, np.ones(5, bool)),
        "one non-anchor": (base, np.r_[np.ones(4, bool), False]),
        "non-anchor first": (base, np.r_[False, np.ones(4, bool)]),
        "no pairs": (far, np.array([True, False, True, False])),
        "nothing": (np.zeros((0, d)), np.zeros(0, bool)),
    }
    cands = np.vstack([rng.uniform(-2, 8, (120, d)), far + rng.normal(0, 2, (4, d))])
    for pos, anchors in networks.values():
        lam, aval, scale = truth(pos, anchors, 6.0, noise, cands)
        finite = np.isfinite(aval)
        positive = lam[lam > 1e-9]
        betas = [1e-3] + ([float(np.median(positive))] if positive.size else [])
        for beta in betas:
            for alpha in (None, float(np.quantile(aval[finite], 0.5)) if finite.any() else None):
                con = LocalizabilityConstraint(e_bound=beta, a_bound=alpha)
                prev = None
                if len(pos):
                    prev = IncrementalLCChecker(pos[:-1], anchors[:-1], 6.0, noise, con)
                for previous in (None, prev):
                    checker = IncrementalLCChecker(pos, anchors, 6.0, noise, con, previous=previous)
                    assert_matches(checker, cands, lam, aval, scale)


@pytest.mark.parametrize("d", [2, 3])
def test_bounds_from_tiny_to_huge_and_at_the_fallback_boundary(d):
    pos, anchors = grid_network(d)
    noise = RangeNoise("gaussian", 0.3)
    radius = 8.0
    lam_old = e_optimality(fim_gtsam(pos, anchors, radius, noise))
    cands = np.random.default_rng(4).uniform(pos.min(0) - 3, pos.max(0) + 3, (200, d))
    lam, aval, scale = truth(pos, anchors, radius, noise, cands)
    routes = set()
    for beta in [5e-324, 1e-300, 1e-12, 1e300]:
        con = LocalizabilityConstraint(e_bound=beta)
        assert_matches(
            IncrementalLCChecker(pos, anchors, radius, noise, con), cands, lam, aval, scale
        )
    for rel in [1e-5, 1e-7, 1e-8, 3e-9, 1e-9, 1e-10, 0.0, -1e-10, -1e-6]:
        con = LocalizabilityConstraint(e_bound=lam_old * (1 - rel))
        checker = IncrementalLCChecker(pos, anchors, radius, noise, con)
        routes.add(checker.e_fallback)
        assert_matches(checker, cands, lam, aval, scale)
    assert routes == {True, False}


# ----------------------------------------------------------------------------- updated M^-1
def grown_grid(seed: int = 4):
    """A 9 x 9 jittered grid (2.5 m), 7 anchors first, then the non-anchors outwards from the
    centre: the order in which a prioritized planner adds robots to a timestep's network."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(9), np.arange(9)), -1).reshape(-1, 2) * 2.5
    pos = g + rng.uniform(-0.5, 0.5, g.shape)
    anchors = np.zeros(81, bool)
    anchors[[0, 8, 20, 40, 60, 72, 80]] = True
    rest = np.flatnonzero(~anchors)
    rest = rest[np.argsort(np.linalg.norm(pos[rest] - pos[40], axis=1), kind="stable")]
    order = np.r_[np.flatnonzero(anchors), rest]
    return pos[order], anchors[order]


def chain_checker(pos, anchors, radius, noise, con, upto=None):
    prev = None
    for m in range(2, (len(pos) if upto is None else upto) + 1):
        prev = IncrementalLCChecker(pos[:m], anchors[:m], radius, noise, con, previous=prev)
    return prev


def test_a_long_chain_decides_just_beside_each_candidates_lambda_min():
    """The checker at the end of a 79-step chain (some of them with M^-1 updated MAX_UPDATES
    times in a row, the most drift allowed) decides bounds 1e-8 from each candidate's
    lambda_min as the definition does."""
    pos, anchors = grown_grid()
    pos, anchors = pos[:80], anchors[:80]
    noise = RangeNoise("lognormal", 0.3)
    radius = 6.0
    rng = np.random.default_rng(8)
    cands = rng.uniform(-5.5, 25.5, (80, 2))  # some just outside: few neighbours, low lambda
    lam, _, _ = truth(pos, anchors, radius, noise, cands)
    picked = np.flatnonzero((lam > 0.02) & (lam < 0.15))[:5]  # below lambda_min(F_old) at the end
    assert picked.size == 5
    updates = set()
    for i in picked:
        for sign in (-1, 1):
            con = LocalizabilityConstraint(e_bound=lam[i] * (1 + sign * DELTA))
            checker = chain_checker(pos, anchors, radius, noise, con)
            assert checker.updates > 0 and not checker.e_fallback
            assert bool(checker.check(cands[i])[0]) == (sign < 0)
            updates.add(checker.updates)
    assert MAX_UPDATES in updates


def test_chains_with_far_and_overlapping_robots_match_fresh_checkers():
    """Robots joining far from everyone (no neighbours: an anchor keeps M, a non-anchor makes
    F_old singular), an anchor on top of a planned anchor, and a robot just inside the radius
    of another: at every step the chained checker decides as a fresh one and, at the end, as
    the definition."""
    pos, anchors = grown_grid()
    pos, anchors = pos[:30], anchors[:30]
    extra = np.array([[100.0, 100.0], [9.7, 10.1], [-50.0, 3.0], [10.0, 10.0]])
    extra[3] = pos[3]  # coincides with a planned anchor
    extra_anchor = np.array([True, False, False, True])
    pos = np.vstack([pos[:20], extra[:2], pos[20:25], extra[2:], pos[25:]])
    anchors = np.r_[anchors[:20], extra_anchor[:2], anchors[20:25], extra_anchor[2:], anchors[25:]]
    noise = RangeNoise("gaussian", 0.25)
    con = LocalizabilityConstraint(e_bound=0.5)
    cands = np.random.default_rng(9).uniform(-3, 20, (150, 2))
    prev = None
    routes = set()
    for m in range(2, len(pos) + 1):
        chk = IncrementalLCChecker(pos[:m], anchors[:m], 6.0, noise, con, previous=prev)
        fresh = IncrementalLCChecker(pos[:m], anchors[:m], 6.0, noise, con)
        assert chk.e_fallback == fresh.e_fallback
        routes.add((chk.e_fallback, chk.updates > 0))
        np.testing.assert_array_equal(chk.check(cands), fresh.check(cands))
        prev = chk
    assert routes >= {(True, False), (False, True)}
    lam, aval, scale = truth(pos, anchors, 6.0, noise, cands)
    assert_matches(prev, cands, lam, aval, scale)


def test_a_chain_from_a_nearly_singular_previous_network():
    """beta just below lambda_min(F_old) (M nearly singular, still on the Schur route); the
    next robots, an anchor next to the weakest robot and then a non-anchor, lift the weak mode,
    so the Woodbury update cancels the large part of M^-1: decisions stay the definition's."""
    pos, anchors = grown_grid()
    pos, anchors = pos[:25], anchors[:25]
    noise = RangeNoise("gaussian", 0.25)
    f_old = fim_gtsam(pos, anchors, 6.0, noise)
    lam_all, vec = np.linalg.eigh(f_old)
    weakest = np.flatnonzero(~anchors)[np.argmax(np.abs(vec[:, 0]).reshape(-1, 2).sum(1))]
    cands = np.random.default_rng(10).uniform(0, 15, (150, 2))
    woodbury = set()
    for rel in (1e-5, 1e-6):
        con = LocalizabilityConstraint(e_bound=lam_all[0] * (1 - rel))
        first = IncrementalLCChecker(pos, anchors, 6.0, noise, con)
        assert not first.e_fallback
        new = np.vstack([pos[weakest] + [0.7, 0.4], pos[weakest] + [-0.6, 0.8]])
        grown, grown_anchors = np.vstack([pos, new[:1]]), np.r_[anchors, True]
        second = IncrementalLCChecker(grown, grown_anchors, 6.0, noise, con, previous=first)
        grown2, grown_anchors2 = np.vstack([grown, new[1:]]), np.r_[grown_anchors, False]
        third = IncrementalLCChecker(grown2, grown_anchors2, 6.0, noise, con, previous=second)
        assert third.updates == second.updates + 1
        woodbury.add(second.updates)
        for chk, p, a in [(second, grown, grown_anchors), (third, grown2, grown_anchors2)]:
            lam, aval, scale = truth(p, a, 6.0, noise, cands)
            assert_matches(chk, cands, lam, aval, scale)
    assert 1 in woodbury  # the cancelling update was used at least once


def test_checker_chain_returns_the_same_checker_or_extends_it():
    pos, anchors = grown_grid()
    noise = RangeNoise("gaussian", 0.25)
    con = LocalizabilityConstraint(e_bound=0.5)
    chain = CheckerChain()
    cands = np.random.default_rng(11).uniform(0, 20, (100, 2))
    for m in range(10, 40):
        chk = chain.get(3, pos[:m], anchors[:m], 6.0, noise, con)
        assert chain.get(3, pos[:m].copy(), anchors[:m].copy(), 6.0, noise, con) is chk
        fresh = IncrementalLCChecker(pos[:m], anchors[:m], 6.0, noise, con)
        np.testing.assert_array_equal(chk.check(cands), fresh.check(cands))
    assert chk.updates > 0
    other = chain.get(4, pos[:39], anchors[:39], 6.0, noise, con)  # another timestep
    assert other is not chk and other.updates == 0


@st.composite
def chains(draw):
    d = draw(st.sampled_from([2, 3]))
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(3, 11))
    rng = np.random.default_rng(seed)
    shape = (4, 4) if d == 2 else (3, 3, 2)
    cells = np.array(np.unravel_index(rng.choice(np.prod(shape), n, replace=False), shape)).T
    pos = cells.reshape(n, d) * 2.5 + rng.uniform(-0.8, 0.8, (n, d))
    anchors = rng.random(n) < draw(st.floats(0.0, 0.6))
    # beta at a quantile of the candidates' lambda_min (sparse networks: mostly the fallback),
    # or below the planned networks' own lambda_min from robot 4 on (dense networks: the
    # chain runs on updated inverses)
    updating = draw(st.booleans())
    if updating:
        anchors[:3] = True
        radius = draw(st.floats(6.0, 12.0))
    else:
        anchors[: draw(st.integers(0, 3))] = True
        radius = draw(st.floats(3.0, 12.0))
    far = draw(st.booleans())
    if far:  # a robot far from everyone joins somewhere (an anchor when updating)
        k = int(rng.integers(1, n))
        pos[k] = 40.0
        anchors[k] |= updating
    noise = RangeNoise(draw(st.sampled_from(["gaussian", "lognormal"])), draw(st.floats(0.1, 1)))
    cands = rng.uniform(-2.0, 10.0, (30, d))
    cands[:3] = pos[rng.integers(0, n, 3)] + rng.normal(0, 0.3, (3, d))
    cands[3] = pos[rng.integers(0, n)]  # coincident
    quantile = draw(st.floats(0.05, 0.95))
    factor = draw(st.sampled_from([0.3, 0.9, 1 - 1e-6]) if updating else st.just(1.0))
    with_a = draw(st.booleans())
    return pos, anchors, radius, noise, cands, quantile, updating, factor, with_a


@settings(max_examples=40, deadline=None, derandomize=True)
@given(chains())
def test_random_chains_match_the_definition(case):
    pos, anchors, radius, noise, cands, quantile, updating, factor, with_a = case
    lam, aval, scale = truth(pos, anchors, radius, noise, cands)
    good = np.isfinite(lam) & (lam > 1e-9 * np.nan_to_num(scale))
    beta = float(np.quantile(lam[good], quantile)) if good.any() else 0.5
    if updating:
        own = [
            e_optimality(fim_gtsam(pos[:m], anchors[:m], radius, noise)) for m in range(4, len(pos))
        ]
        own = np.array([v for v in own if np.isfinite(v) and v > 1e-6])
        if own.size:
            beta = float(own.min()) * factor
    finite = np.isfinite(aval)
    alpha = float(np.quantile(aval[finite], quantile)) if with_a and finite.any() else None
    con = LocalizabilityConstraint(e_bound=beta, a_bound=alpha)
    prev = None
    for m in range(1, len(pos) + 1):
        chk = IncrementalLCChecker(pos[:m], anchors[:m], radius, noise, con, previous=prev)
        fresh = IncrementalLCChecker(pos[:m], anchors[:m], radius, noise, con)
        assert chk.e_fallback == fresh.e_fallback
        if m < len(pos):
            lam_m, aval_m, scale_m = truth(pos[:m], anchors[:m], radius, noise, cands)
            assert_matches(chk, cands, lam_m, aval_m, scale_m)
        prev = chk
    assert_matches(prev, cands, lam, aval, scale)


def test_an_update_that_cancels_too_much_is_refactored():
    """The Woodbury update of a nearly singular M cancels most of M^-1; below some margin its
    residual exceeds the bound (UPDATE_RTOL) and the checker factors M afresh (updates == 0),
    above it the update is used. Either way the decisions are the definition's."""
    pos, anchors = grown_grid()
    pos, anchors = pos[:25], anchors[:25]
    noise = RangeNoise("gaussian", 0.25)
    lam_all, vec = np.linalg.eigh(fim_gtsam(pos, anchors, 6.0, noise))
    weakest = np.flatnonzero(~anchors)[np.argmax(np.abs(vec[:, 0]).reshape(-1, 2).sum(1))]
    grown, grown_anchors = np.vstack([pos, pos[weakest] + [0.7, 0.4]]), np.r_[anchors, True]
    cands = np.random.default_rng(12).uniform(0, 15, (100, 2))
    lam, aval, scale = truth(grown, grown_anchors, 6.0, noise, cands)
    used = {}
    for rel in (1e-5, 1e-7):
        con = LocalizabilityConstraint(e_bound=lam_all[0] * (1 - rel))
        first = IncrementalLCChecker(pos, anchors, 6.0, noise, con)
        assert not first.e_fallback
        second = IncrementalLCChecker(grown, grown_anchors, 6.0, noise, con, previous=first)
        used[rel] = second.updates
        assert_matches(second, cands, lam, aval, scale)
    assert used == {1e-5: 1, 1e-7: 0}
