"""Localizability constraint and the incremental checker against brute-force full FIMs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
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

REL = 1e-9  # decisions may differ only this close (relative) to the bound


def brute(planned, anchors, radius, noise, cands):
    """lambda_min and -trace(F^-1) of every candidate's full FIM (NaN where coincident).

    One BLAS thread: hundreds of eigendecompositions of a few hundred rows each are slow with
    multithreaded OpenBLAS when the other cores are busy.
    """
    with single_threaded_blas():
        return _brute(planned, anchors, radius, noise, cands)


def _brute(planned, anchors, radius, noise, cands):
    lam, aval = [], []
    for x in cands:
        pos = np.vstack([planned, x[None]])
        try:
            f = fim_numpy(pos, np.r_[anchors, False], radius, noise)
        except InputError:
            lam.append(np.nan)
            aval.append(np.nan)
            continue
        lam.append(e_optimality(f))
        aval.append(a_optimality(f))
    return np.array(lam), np.array(aval)


def a_tol(aval, scale):
    """Relative accuracy of -trace(F^-1) itself: REL, or eps * cond(F) (cond >= |a| lambda_max)
    with a safety factor of 1000 when F is so ill-conditioned that no method does better."""
    return REL + 1e-13 * np.abs(aval) * scale


def expected_and_exempt(lam, aval, con, scale=1.0):
    """Brute-force decision, and where it is too close to a bound to be required to match.

    Close means within REL (relative) of the bound, plus eigvalsh's own rounding level
    (1e-12 of the matrix scale) for bounds that sit at a singular matrix's rounding noise.
    """
    ok = ~np.isnan(lam)
    exempt = np.zeros(lam.shape, bool)
    if con.e_active:
        beta = con.e_bound
        with np.errstate(invalid="ignore"):
            ok &= lam >= beta
            exempt |= np.abs(lam - beta) <= REL * abs(beta) + 1e-12 * scale
    if con.a_active:
        alpha = con.a_bound
        with np.errstate(invalid="ignore"):
            ok &= aval >= alpha
            exempt |= np.isfinite(aval) & (np.abs(aval - alpha) <= a_tol(aval, scale) * abs(alpha))
    return ok, exempt


def grid_network(d: int = 2):
    """A 5 x 4 grid (2.5 m spacing, slightly jittered), 3 anchors: the benchmark layout."""
    rng = np.random.default_rng(11)
    gx, gy = np.meshgrid(np.arange(5) * 2.5, np.arange(4) * 2.5)
    pos = np.stack([gx.ravel(), gy.ravel()], 1) + rng.normal(0, 0.2, (20, 2))
    if d == 3:
        pos = np.hstack([pos, rng.uniform(0, 3, (20, 1))])
    anchors = np.zeros(20, bool)
    anchors[[0, 4, 17]] = True
    return pos, anchors


# ----------------------------------------------------------------------------- the constraint
def test_constraint_semantics():
    f = np.diag([2.0, 4.0])  # lambda_min 2, a = -0.75
    assert LocalizabilityConstraint().is_trivial
    assert LocalizabilityConstraint(e_bound=0.0).is_trivial
    assert not LocalizabilityConstraint(a_bound=-1.0).is_trivial
    assert LocalizabilityConstraint(e_bound=2.0).satisfied(f)
    assert not LocalizabilityConstraint(e_bound=2.0 + 1e-9).satisfied(f)
    assert LocalizabilityConstraint(a_bound=-0.75).satisfied(f)
    assert not LocalizabilityConstraint(a_bound=-0.7).satisfied(f)
    both = LocalizabilityConstraint(e_bound=1.0, a_bound=-0.7)
    assert not both.satisfied(f)
    assert both.margin(f) == pytest.approx(-0.05)
    assert both.values(f) == {"lambda_min": pytest.approx(2.0), "a_opt": pytest.approx(-0.75)}
    assert LocalizabilityConstraint().margin(f) == np.inf
    singular = np.diag([1.0, 0.0])
    assert not LocalizabilityConstraint(a_bound=-1e9).satisfied(singular)
    assert LocalizabilityConstraint(e_bound=1.0, a_bound=0.0).satisfied(np.zeros((0, 0)))
    with pytest.raises(InputError):
        LocalizabilityConstraint(e_bound=float("nan"))


# ----------------------------------------------------------------------------- fixed cases
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_grid_network_matches_brute_force(d, model):
    pos, anchors = grid_network(d)
    noise = RangeNoise(model, 0.25)
    rng = np.random.default_rng(5)
    lo, hi = pos.min(0) - 6, pos.max(0) + 6
    cands = rng.uniform(lo, hi, (300, d))
    cands[:5] = pos[:5] + 1e-12  # coincident with planned robots
    lam, aval = brute(pos, anchors, 8.0, noise, cands)
    f_old = fim_numpy(pos, anchors, 8.0, noise)
    lam_old = e_optimality(f_old)
    finite = np.isfinite(aval)
    for con in [
        LocalizabilityConstraint(e_bound=0.25 * lam_old),
        LocalizabilityConstraint(e_bound=float(np.nanmedian(lam))),
        LocalizabilityConstraint(e_bound=lam_old * (1 - 1e-12)),  # tight: fallback
        LocalizabilityConstraint(e_bound=lam_old * (1 - 1e-6)),  # tight but Schur route
        LocalizabilityConstraint(a_bound=float(np.median(aval[finite]))),
        LocalizabilityConstraint(
            e_bound=0.5 * lam_old, a_bound=float(np.quantile(aval[finite], 0.3))
        ),
    ]:
        checker = IncrementalLCChecker(pos, anchors, 8.0, noise, con)
        got = checker.check(cands)
        want, exempt = expected_and_exempt(lam, aval, con)
        assert not got[:5].any()
        np.testing.assert_array_equal(got[~exempt], want[~exempt])
        assert 0 < want.sum() < len(want)  # the case discriminates
    checker = IncrementalLCChecker(pos, anchors, 8.0, noise, LocalizabilityConstraint(1.0))
    got_lam = checker.lambda_min(cands)
    scale = max(1.0, np.abs(f_old).max())
    np.testing.assert_allclose(got_lam[5:], lam[5:], rtol=0, atol=REL * scale)
    assert np.isnan(got_lam[:5]).all()
    got_a = checker.a_optimality(cands[5:])
    np.testing.assert_array_equal(np.isfinite(got_a), np.isfinite(aval[5:]))
    np.testing.assert_allclose(got_a[finite[5:]], aval[5:][finite[5:]], rtol=1e-9)
    np.testing.assert_array_equal(
        checker.neighbor_counts(cands),
        (np.linalg.norm(cands[:, None] - pos[None], axis=2) < 8.0).sum(1),
    )


def test_tight_network_uses_fallback_and_stays_exact():
    pos, anchors = grid_network()
    noise = RangeNoise("gaussian", 0.25)
    lam_old = e_optimality(fim_numpy(pos, anchors, 8.0, noise))
    for beta, fallback in [
        (lam_old * (1 - 1e-13), True),
        (lam_old * 1.01, True),
        (lam_old * 0.5, False),
    ]:
        checker = IncrementalLCChecker(
            pos, anchors, 8.0, noise, LocalizabilityConstraint(e_bound=beta)
        )
        assert checker.e_fallback is fallback


def test_violating_planned_network_can_still_accept():
    # F_old violates the bound (lambda_min(F_old) < beta); a well-placed new robot can raise
    # lambda_min above it, so the checker must not reject everything.
    # Two anchors and a non-anchor just above their baseline: weak in y (lambda_min 8/17).
    pos = np.array([[0.0, 0.0], [4.0, 0.0], [2.0, 0.5]])
    anchors = np.array([True, True, False])
    noise = RangeNoise("gaussian", 0.5)
    lam_old = e_optimality(fim_numpy(pos, anchors, 5.0, noise))
    assert lam_old == pytest.approx(4 * 2 * 0.25 / 4.25)
    con = LocalizabilityConstraint(e_bound=lam_old * 1.5)
    cands = np.random.default_rng(2).uniform(-3, 7, (400, 2))
    lam, aval = brute(pos, anchors, 5.0, noise, cands)
    want, exempt = expected_and_exempt(lam, aval, con)
    assert want.any()
    checker = IncrementalLCChecker(pos, anchors, 5.0, noise, con)
    assert checker.e_fallback
    np.testing.assert_array_equal(checker.check(cands)[~exempt], want[~exempt])


@pytest.mark.parametrize("d", [2, 3])
def test_anchors_only_planned_set(d):
    rng = np.random.default_rng(7)
    pos = rng.uniform(0, 6, (4, d))
    anchors = np.ones(4, bool)
    noise = RangeNoise("lognormal", 0.2)
    cands = rng.uniform(-2, 8, (200, d))
    lam, aval = brute(pos, anchors, 6.0, noise, cands)
    for con in [
        LocalizabilityConstraint(e_bound=float(np.median(lam[lam > 1e-6]))),
        LocalizabilityConstraint(a_bound=float(np.median(aval[np.isfinite(aval)]))),
    ]:
        checker = IncrementalLCChecker(pos, anchors, 6.0, noise, con)
        want, exempt = expected_and_exempt(lam, aval, con)
        np.testing.assert_array_equal(checker.check(cands)[~exempt], want[~exempt])
    checker = IncrementalLCChecker(pos, anchors, 6.0, noise, LocalizabilityConstraint(1.0))
    np.testing.assert_allclose(checker.lambda_min(cands), lam, rtol=0, atol=1e-9)


def test_empty_planned_set_and_trivial_constraint():
    noise = RangeNoise()
    cands = np.array([[0.0, 0.0], [1.0, 1.0]])
    empty = IncrementalLCChecker(
        np.zeros((0, 2)), np.zeros(0, bool), 5.0, noise, LocalizabilityConstraint(e_bound=0.1)
    )
    assert not empty.check(cands).any()  # no neighbors at all
    pos = np.array([[0.0, 0.0], [3.0, 0.0]])
    trivial = IncrementalLCChecker(
        pos, np.array([True, True]), 5.0, noise, LocalizabilityConstraint()
    )
    np.testing.assert_array_equal(trivial.check([[0.0, 0.0], [9.0, 9.0]]), [False, True])


def test_lemma1_prefilter_rejects_fewer_than_d_neighbors():
    pos = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    checker = IncrementalLCChecker(
        pos, np.ones(3, bool), 2.0, RangeNoise(), LocalizabilityConstraint(e_bound=1e-6)
    )
    cands = np.array([[-1.0, 0.0], [1.5, 1.5], [1.5, 0.0]])  # 1, 0... and 2 neighbors
    np.testing.assert_array_equal(checker.neighbor_counts(cands), [1, 0, 2])
    # [1.5, 0] sees two anchors on a line through it: singular too, caught by the exact test.
    assert not checker.check(cands).any()


def test_bad_candidate_shapes():
    pos, anchors = grid_network()
    checker = IncrementalLCChecker(pos, anchors, 8.0, RangeNoise(), LocalizabilityConstraint(1.0))
    with pytest.raises(InputError):
        checker.check(np.zeros((3, 3)))
    with pytest.raises(InputError):
        checker.check([[np.nan, 0.0]])
    assert checker.check(np.array([5.0, 3.0])).shape == (1,)


def test_screening_off_gives_same_answers():
    pos, anchors = grid_network()
    noise = RangeNoise()
    cands = np.random.default_rng(9).uniform(-5, 15, (500, 2))
    lam, _ = brute(pos, anchors, 8.0, noise, cands)
    for beta in (0.25, float(np.median(lam))):
        con = LocalizabilityConstraint(e_bound=beta)
        a = IncrementalLCChecker(pos, anchors, 8.0, noise, con).check(cands)
        b = IncrementalLCChecker(pos, anchors, 8.0, noise, con, screen=False).check(cands)
        np.testing.assert_array_equal(a, b)


# ----------------------------------------------------------------------------- hypothesis
def jittered_grid(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """n robots in distinct cells of a 2.5 m grid (5 x 5, or 4 x 4 x 3), jittered by < 0.8 m:
    well separated (> 0.9 m) yet irregular, and any n up to the cell count."""
    shape = (5, 5) if d == 2 else (4, 4, 3)
    cells = np.array(np.unravel_index(rng.choice(np.prod(shape), n, replace=False), shape)).T
    return cells.reshape(n, d) * 2.5 + rng.uniform(-0.8, 0.8, (n, d))


@st.composite
def scenarios(draw):
    d = draw(st.sampled_from([2, 3]))
    dense = draw(st.booleans())
    n = draw(st.integers(4, 12) if dense else st.integers(0, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    pos = jittered_grid(rng, n, d)
    anchors = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    if not dense:
        # sparse, often singular planned networks (fallback routes)
        radius = draw(st.floats(2.5, 12.0))
    else:
        # well-connected planned networks with 3 anchors: the Schur / Woodbury routes
        radius = draw(st.floats(8.0, 14.0))
        anchors[: min(n, 3)] = True
    noise = RangeNoise(draw(st.sampled_from(["gaussian", "lognormal"])), draw(st.floats(0.1, 1)))
    cands = rng.uniform(-3.0, 13.0, (40, d))
    if n:
        cands[:4] = pos[rng.integers(0, n, 4)] + rng.normal(0, 0.3, (4, d))
        cands[4] = pos[0]  # coincident
        dist = np.linalg.norm(cands[:, None] - pos[None], axis=2)
        # keep away from the radius, where the neighbor set is a matter of rounding
        cands = cands[np.all(np.abs(dist - radius) > 1e-6, axis=1)]
    mode = draw(st.sampled_from(["E-old", "E-quantile", "A", "both"]))
    factor = draw(st.sampled_from([0.3, 0.9, 1 - 1e-5, 1 - 1e-8, 1 - 1e-12, 1 + 1e-9, 1.3]))
    quantile = draw(st.floats(0.05, 0.95))
    return pos, anchors, radius, noise, cands, mode, factor, quantile


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(scenarios())
def test_checker_equals_brute_force(scn):
    pos, anchors, radius, noise, cands, mode, factor, quantile = scn
    assume(len(cands) > 0)
    lam, aval = brute(pos, anchors, radius, noise, cands)
    f_old = fim_numpy(pos, anchors, radius, noise) if len(pos) else np.zeros((0, 0))
    lam_old = e_optimality(f_old)
    valid = ~np.isnan(lam)
    finite_a = aval[np.isfinite(aval)]
    beta: float | None = None
    alpha: float | None = None
    if mode == "E-old":
        beta = factor * lam_old if np.isfinite(lam_old) and lam_old > 1e-9 else None
    nonsingular = valid & (lam > 1e-9 * max(1.0, np.nanmax(lam, initial=0.0)))
    if mode in ("E-quantile", "both") and nonsingular.any():
        beta = float(np.quantile(lam[nonsingular], quantile)) * factor
    if mode in ("A", "both") and finite_a.size:
        alpha = float(np.quantile(finite_a, quantile)) * factor
    con = LocalizabilityConstraint(e_bound=beta, a_bound=alpha)
    checker = IncrementalLCChecker(pos, anchors, radius, noise, con)
    got = checker.check(cands)
    scale = max(1.0, np.abs(f_old).max(initial=0.0), float(np.nanmax(np.abs(lam), initial=0.0)))
    want, exempt = expected_and_exempt(lam, aval, con, scale)
    if con.is_trivial:
        want = valid
    np.testing.assert_array_equal(got[~exempt], want[~exempt])

    lam_chk = checker.lambda_min(cands)
    np.testing.assert_array_equal(np.isnan(lam_chk), ~valid)
    np.testing.assert_allclose(lam_chk[valid], lam[valid], rtol=0, atol=REL * scale)

    a_chk = checker.a_optimality(cands)
    both_finite = np.isfinite(a_chk) & np.isfinite(aval)
    err = np.abs(a_chk[both_finite] - aval[both_finite])
    assert np.all(err <= a_tol(aval[both_finite], scale) * np.abs(aval[both_finite]))
    # where only one side calls F singular the matrix is within rounding of singular: the
    # finite side must then be enormous
    one = valid & (np.isfinite(a_chk) != np.isfinite(aval))
    assert np.all(
        np.fmax(
            np.abs(np.nan_to_num(a_chk[one], neginf=0)), np.abs(np.nan_to_num(aval[one], neginf=0))
        )
        > 1e8
    )


@pytest.mark.parametrize("screen", [True, False])
def test_large_spread_network_matches_brute_force(screen):
    """A 12 x 10 grid network, 2.5 m spacing, radius 4 m: each candidate sees a handful of
    robots while a batch spread over the whole network sees them all, so the exact stage builds
    systems over each candidate's own neighbors from scattered blocks of M^-1 (checked below).
    Decisions must still equal the full FIM's lambda_min."""
    rng = np.random.default_rng(3)
    gx, gy = np.meshgrid(np.arange(12) * 2.5, np.arange(10) * 2.5)
    pos = np.stack([gx.ravel(), gy.ravel()], 1) + rng.normal(0, 0.3, (120, 2))
    anchors = np.zeros(120, bool)
    anchors[::9] = True
    noise = RangeNoise("gaussian", 0.25)
    cands = rng.uniform(pos.min(0) - 3, pos.max(0) + 3, (400, 2))
    lam, _ = brute(pos, anchors, 4.0, noise, cands)
    # below lambda_min(F_old), so that the Schur route (not the full-FIM fallback) decides
    lam_old = e_optimality(fim_numpy(pos, anchors, 4.0, noise))
    con = LocalizabilityConstraint(e_bound=0.99 * lam_old)
    checker = IncrementalLCChecker(pos, anchors, 4.0, noise, con, screen=screen)
    assert not checker.e_fallback
    # the batch's union of non-anchor neighbors far exceeds each candidate's own
    own = (np.linalg.norm(cands[:, None] - pos[None, ~anchors], axis=2) < 4.0).sum(1)
    union = int(((np.linalg.norm(cands[:, None] - pos[None, ~anchors], axis=2) < 4.0).any(0)).sum())
    assert union > 5 * own.mean()
    got = checker.check(cands)
    want, exempt = expected_and_exempt(lam, np.full_like(lam, np.nan), con)
    np.testing.assert_array_equal(got[~exempt], want[~exempt])
    assert 0.5 < want.mean() < 0.95


# ----------------------------------------------------------------------------- updated M^-1
@pytest.mark.parametrize("d", [2, 3])
def test_checkers_built_by_updates_match_fresh_ones_and_brute_force(d):
    """A chain of checkers, each made from the previous one by adding a robot (anchor or
    not; IncrementalLCChecker(previous=...)), decides every candidate as a fresh checker does
    and as the brute-force full FIM does."""
    pos, anchors = grid_network(d)
    order = np.r_[np.flatnonzero(anchors), np.flatnonzero(~anchors)]
    pos, anchors = pos[order], anchors[order]
    pos = pos[:, :d]
    noise = RangeNoise("gaussian", 0.25)
    cands = np.random.default_rng(5).uniform(pos.min(0) - 2, pos.max(0) + 2, (200, d))
    con = LocalizabilityConstraint(e_bound=0.25)
    prev = None
    updated = 0
    for n in range(2, len(pos) + 1):
        chk = IncrementalLCChecker(pos[:n], anchors[:n], 8.0, noise, con, previous=prev)
        fresh = IncrementalLCChecker(pos[:n], anchors[:n], 8.0, noise, con)
        assert chk.e_fallback == fresh.e_fallback
        if prev is not None and not prev.e_fallback and prev._m and not chk.e_fallback:
            assert chk.updates == prev.updates + 1
            updated += 1
        np.testing.assert_array_equal(chk.check(cands), fresh.check(cands))
        prev = chk
    assert updated >= 10
    lam, _ = brute(pos, anchors, 8.0, noise, cands)
    want, exempt = expected_and_exempt(lam, np.full_like(lam, np.nan), con)
    np.testing.assert_array_equal(prev.check(cands)[~exempt], want[~exempt])


def test_a_previous_checker_of_another_network_is_ignored():
    pos, anchors = grid_network()
    noise = RangeNoise("gaussian", 0.25)
    con = LocalizabilityConstraint(e_bound=0.25)
    other = IncrementalLCChecker(pos[:-1] + 0.5, anchors[:-1], 8.0, noise, con)
    tighter = IncrementalLCChecker(
        pos[:-1], anchors[:-1], 8.0, noise, LocalizabilityConstraint(1.0)
    )
    for prev in (other, tighter):
        chk = IncrementalLCChecker(pos, anchors, 8.0, noise, con, previous=prev)
        assert chk.updates == 0


def test_updates_are_refactored_after_max_updates():
    """Along a chain longer than MAX_UPDATES the inverse is factored afresh once the limit is
    reached, and the decisions stay those of fresh checkers."""
    from lcgp_gtsam.estimation import lc

    rng = np.random.default_rng(2)
    gx, gy = np.meshgrid(np.arange(9) * 2.5, np.arange(9) * 2.5)
    pos = np.stack([gx.ravel(), gy.ravel()], 1) + rng.normal(0, 0.2, (81, 2))
    anchors = np.zeros(81, bool)
    anchors[[0, 8, 40]] = True
    order = np.r_[np.flatnonzero(anchors), np.flatnonzero(~anchors)]
    pos, anchors = pos[order], anchors[order]
    noise = RangeNoise("gaussian", 0.25)
    con = LocalizabilityConstraint(e_bound=0.25)
    cands = rng.uniform(-2, 22, (100, 2))
    prev = IncrementalLCChecker(pos[:4], anchors[:4], 8.0, noise, con)
    seen = []
    for n in range(5, 81):
        chk = IncrementalLCChecker(pos[:n], anchors[:n], 8.0, noise, con, previous=prev)
        seen.append(chk.updates)
        prev = chk
    assert max(seen) == lc.MAX_UPDATES
    assert seen[seen.index(lc.MAX_UPDATES) + 1] == 0
    fresh = IncrementalLCChecker(pos, anchors[:80].tolist() + [False], 8.0, noise, con)
    last = IncrementalLCChecker(pos, fresh.anchors, 8.0, noise, con, previous=prev)
    np.testing.assert_array_equal(last.check(cands), fresh.check(cands))


@pytest.mark.parametrize("d", [2, 3])
def test_coincident_planned_robots_are_refused_as_by_the_fim_assembly(d):
    """Planned robots closer than the coincidence tolerance have no defined FIM: the checker
    refuses them with the assembly's message (pairs with an anchor, in either index order,
    and between non-anchors)."""
    pos, anchors = grid_network(d)
    noise = RangeNoise("gaussian", 0.25)
    con = LocalizabilityConstraint(e_bound=0.25)
    na = np.flatnonzero(~anchors)
    for i, j in ((int(np.flatnonzero(anchors)[0]), int(na[-1])), (int(na[2]), int(na[5]))):
        bad = pos.copy()
        bad[j] = bad[i] + 1e-12
        with pytest.raises(InputError) as want:
            fim_numpy(bad, anchors, 8.0, noise)
        with pytest.raises(InputError) as got:
            IncrementalLCChecker(bad, anchors, 8.0, noise, con)
        assert str(got.value) == str(want.value)
        assert str(got.value).startswith(f"positions: robots {j if anchors[i] else i} and ")


def test_fim_old_is_the_planned_networks_fim_on_every_route():
    """E-only checkers rebuild F_old on demand; A and fallback checkers keep it: either way it
    is the planned network's FIM, and lambda_min (which needs it) matches the brute force."""
    pos, anchors = grid_network()
    noise = RangeNoise("gaussian", 0.25)
    want = fim_gtsam(pos, anchors, 8.0, noise)
    lam_old = float(np.linalg.eigvalsh(want)[0])
    cands = np.random.default_rng(3).uniform(0, 10, (20, 2))
    lam, _ = brute(pos, anchors, 8.0, noise, cands)
    for con, fallback in (
        (LocalizabilityConstraint(e_bound=0.25), False),
        (LocalizabilityConstraint(e_bound=0.25, a_bound=-50.0), False),
        (LocalizabilityConstraint(e_bound=2.0 * lam_old), True),  # the full-matrix fallback
    ):
        chk = IncrementalLCChecker(pos, anchors, 8.0, noise, con)
        assert chk.e_fallback == fallback
        np.testing.assert_allclose(chk.fim_old, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
        np.testing.assert_allclose(chk.lambda_min(cands), lam, rtol=1e-9, atol=1e-9)
