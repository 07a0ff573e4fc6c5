"""The batched numpy Levenberg-Marquardt solver against GTSAM (the oracle), through evaluate().

Every comparison runs the same evaluation twice, solver="gtsam" and solver="batched", and
demands what the batched solver promises: the same status and the same LM iteration count for
every solve, estimates within 1e-6 m, identical results whatever the chunking or workers.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lcgp_gtsam import cli
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.localizer import LMSettings, Localizer
from lcgp_gtsam.io.evaluation_dir import evaluate_into
from lcgp_gtsam.io.plan_dir import write_trajectories
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.montecarlo import evaluate
from lcgp_gtsam.montecarlo.batched import solve_range_batch

TOL = 1e-6


def scenario(
    *,
    model: str = "gaussian",
    sigma: float = 0.25,
    radius: float = 8.0,
    extra: int = 3,
    estimator: dict | None = None,
) -> Scenario:
    """Three anchors near a corner, ``extra`` robots among them, all moving diagonally."""
    anchor_pts = [[1, 1], [5, 1], [1, 5]]
    free_pts = [[3, 2], [2, 3.5], [4, 4], [3.5, 3]][:extra]
    robots = [
        {"name": f"a{k}", "start": p, "goal": [p[0] + 10, p[1] + 10], "anchor": True}
        for k, p in enumerate(anchor_pts)
    ]
    robots += [
        {"name": f"r{k}", "start": p, "goal": [p[0] + 10, p[1] + 12]}
        for k, p in enumerate(free_pts)
    ]
    spec: dict = {
        "name": "tiny-batched",
        "bounds": {"x": [0, 30], "y": [0, 30]},
        "robots": robots,
        "sensing_radius": radius,
        "noise": {"model": model, "sigma": sigma},
    }
    if estimator is not None:
        spec["estimator"] = estimator
    return Scenario.from_dict(spec)


def straight(scn: Scenario, T: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, T)[None, :, None]
    return scn.starts[:, None, :] * (1 - s) + scn.goals[:, None, :] * s


def assert_agree(a, b) -> None:
    """Same statuses and iteration counts, estimates within TOL, NaN in the same places."""
    np.testing.assert_array_equal(a.raw.status, b.raw.status)
    np.testing.assert_array_equal(a.raw.iterations, b.raw.iterations)
    np.testing.assert_array_equal(np.isnan(a.raw.estimates), np.isnan(b.raw.estimates))
    diff = np.nan_to_num(np.abs(a.raw.estimates - b.raw.estimates))
    assert diff.max() <= TOL, diff.max()


def both(scn: Scenario, traj: np.ndarray, **kw):
    return evaluate(scn, traj, **kw), evaluate(scn, traj, solver="batched", **kw)


# ----------------------------------------------------------------------------- agreement
@pytest.mark.parametrize("init", ["truth", "previous", "perturbed"])
@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_agrees_with_gtsam_on_a_small_network(init, model):
    scn = scenario(model=model, sigma=0.3 if model == "gaussian" else 0.08)
    g, b = both(scn, straight(scn, 6), trials=6, seed=5, init=init, init_sigma=1.5)
    assert_agree(g, b)
    assert b.summary["solver"] == b.summary["solver_used"] == "batched"
    assert g.summary["solver_used"] == "gtsam"
    # the tables follow from the same numbers
    np.testing.assert_allclose(g.trials["ale"], b.trials["ale"], atol=TOL)
    assert (b.raw.iterations > 0).all()


def test_agrees_with_gtsam_in_the_paper_variant_with_previous_starts():
    scn = scenario(sigma=0.5)
    g, b = both(scn, straight(scn, 4), trials=3, seed=2, init="previous", paper_metrics=True)
    assert_agree(g, b)
    assert b.summary["ensemble"] == 10
    # summed over the ensemble: at least one iteration per solve
    assert (b.raw.iterations >= 10).all()


def test_agrees_with_gtsam_in_three_dimensions():
    robots = [
        {"name": f"a{k}", "start": p, "goal": [p[0] + 5, p[1] + 5, p[2]], "anchor": True}
        for k, p in enumerate([[1, 1, 0], [5, 1, 1], [1, 5, 2], [5, 5, 0.5]])
    ]
    robots += [
        {"name": "r0", "start": [3, 3, 1], "goal": [8, 8, 1]},
        {"name": "r1", "start": [2, 4, 2], "goal": [7, 9, 1]},
    ]
    scn = Scenario.from_dict(
        {
            "name": "cube",
            "dimension": 3,
            "bounds": {"x": [0, 12], "y": [0, 12], "z": [0, 3]},
            "robots": robots,
            "sensing_radius": 9.0,
        }
    )
    g, b = both(scn, straight(scn, 3), trials=4, seed=1, init="perturbed")
    assert_agree(g, b)


@pytest.fixture(scope="module")
def case1_plan(case_files):
    from lcgp_gtsam.planning import plan

    scn = load_scenario(case_files[1])
    result = plan(scn, "lcgp")
    assert result.success
    return scn, result.trajectories


def test_agrees_with_gtsam_on_paper_case_1(case1_plan):
    scn, traj = case1_plan
    g, b = both(scn, traj, trials=3, seed=0)
    assert_agree(g, b)
    # previous starts: every trial's chain of timesteps, per solve as GTSAM
    g, b = both(scn, traj, trials=3, seed=1, init="previous")
    assert_agree(g, b)
    g, b = both(scn, traj, trials=1, seed=4, init="previous", paper_metrics=True)
    assert_agree(g, b)


# ----------------------------------------------------------------------------- statuses
def test_singular_timesteps_are_unlocalizable_in_both():
    scn = scenario(extra=2)
    traj = straight(scn, 4)
    traj[:, :, :] = traj[:, :1, :]
    traj[4, 2] = [25.0, 25.0]  # r1 out of everybody's range at t = 2: F_2 singular
    g, b = both(scn, traj, trials=3, seed=0)
    assert_agree(g, b)
    assert (b.errors[b.errors["t"] == 2]["status"] == "unlocalizable").all()
    assert b.summary["unlocalizable_solves"] == 3 and b.summary["solver_failures"] == 0


def _direct(anchors, pos, pairs, z, start, lm):
    """One problem through solve_range_batch and through the GTSAM Localizer."""
    sig = np.full(len(z), 0.25)
    ref = Localizer(anchors, pos[anchors], pairs, sig, lm=lm).solve(z, start)
    sol = solve_range_batch(
        pos[None],
        np.flatnonzero(~anchors),
        pairs[None],
        (1 / sig)[None],
        np.zeros(1, dtype=np.int64),
        z[None],
        start[None],
        max_iterations=lm.max_iterations,
        relative_tolerance=lm.relative_tolerance,
        absolute_tolerance=lm.absolute_tolerance,
    )
    return ref, sol


@pytest.mark.parametrize(
    "pairs",
    [
        [[0, 2], [1, 2], [2, 3]],  # r3 has a single range: F singular, LM damping copes
        [[0, 2], [1, 2]],  # r3 has no range at all
        [[0, 2], [1, 2], [0, 3], [1, 3], [2, 3], [0, 1]],  # well posed, anchor-anchor range
    ],
)
def test_degenerate_networks_match_gtsam_step_for_step(pairs):
    anchors = np.array([True, True, False, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 5.0], [5.0, 9.0]])
    pairs = np.array(pairs)
    rng = np.random.default_rng(7)
    z = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1) + rng.normal(
        0, 0.25, len(pairs)
    )
    start = pos[~anchors] + rng.normal(0, 1.0, (2, 2))
    ref, sol = _direct(anchors, pos, pairs, z, start, LMSettings())
    assert ref.status.value == "converged"
    assert sol.iterations[0] == ref.iterations
    np.testing.assert_allclose(sol.estimates[0], ref.estimates[~anchors], atol=TOL)
    assert sol.final_error[0] == pytest.approx(ref.final_error, rel=1e-9)


@pytest.mark.parametrize("cap", [1, 2, 3])
def test_iteration_cap_stops_where_gtsam_stops(cap):
    """A far start needs many LM steps: both stop after exactly ``cap`` accepted steps."""
    anchors = np.array([True, True, True, False, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [4.0, 3.0], [6.0, 7.0]])
    pairs = np.array([[0, 3], [1, 3], [2, 3], [0, 4], [1, 4], [2, 4], [3, 4]])
    z = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1) + 0.1
    start = np.array([[9.0, 9.0], [1.0, 1.0]])
    lm = LMSettings(max_iterations=cap)
    ref, sol = _direct(anchors, pos, pairs, z, start, lm)
    assert ref.iterations == cap == sol.iterations[0]
    np.testing.assert_allclose(sol.estimates[0], ref.estimates[~anchors], atol=TOL)


def test_failed_factorizations_are_rejected_steps_as_in_gtsam():
    """A robot with a single range of sigma 1e-12: its normal matrix is singular with entries
    of 1e24, so no damping up to lambda's upper bound makes the damped system factorable in
    double precision. Every try is rejected and LM gives up without a step, as GTSAM does:
    0 iterations, the start returned unchanged, the start's error."""
    anchors = np.array([True, True, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 5.0]])
    pairs = np.array([[0, 2]])
    z = np.array([7.0])
    start = np.array([[5.3, 4.1]])
    sig = 1e-12
    ref = Localizer(anchors, pos[anchors], pairs, np.array([sig])).solve(z, start)
    lm = LMSettings()
    sol = solve_range_batch(
        pos[None],
        np.array([2]),
        pairs[None],
        np.array([[1 / sig]]),
        np.zeros(1, dtype=np.int64),
        z[None],
        start[None],
        max_iterations=lm.max_iterations,
        relative_tolerance=lm.relative_tolerance,
        absolute_tolerance=lm.absolute_tolerance,
    )
    assert ref.iterations == 0 == sol.iterations[0]
    assert ref.status.value == "converged"
    assert sol.estimates[0].tobytes() == start.tobytes()
    np.testing.assert_array_equal(ref.estimates[~anchors], start)
    expected = 0.5 * ((np.linalg.norm(start[0] - pos[0]) - z[0]) / sig) ** 2
    assert sol.final_error[0] == pytest.approx(expected, rel=1e-12)


# ----------------------------------------------------------------------------- determinism
def _solve_stack(known, unknown, pairs, weights, group, ranges, start):
    lm = LMSettings()
    return solve_range_batch(
        known,
        unknown,
        pairs,
        weights,
        group,
        ranges,
        start,
        max_iterations=lm.max_iterations,
        relative_tolerance=lm.relative_tolerance,
        absolute_tolerance=lm.absolute_tolerance,
    )


@pytest.mark.parametrize("order", [[0, 2, 1, 3], [3, 0, 2, 1]])
def test_a_problem_does_not_depend_on_its_padding_or_its_stack(order):
    """Two structures with different numbers of ranges and a problem that cannot converge
    (a NaN range, no step is ever valid): solved alone without padding and together, padded
    with weight-0 ranges and in any order, every good problem gives the same bytes, and
    GTSAM's numbers; the NaN problem fails."""
    anchors = np.array([True, True, True, False, False])
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [4.0, 3.0], [6.0, 7.0]])
    unknown = np.flatnonzero(~anchors)
    full = np.array([[0, 3], [1, 3], [2, 3], [0, 4], [1, 4], [2, 4], [3, 4]])
    part = full[[0, 1, 3, 4, 6]]  # fewer ranges
    rng = np.random.default_rng(3)
    problems = []  # (pairs, ranges, start)
    for pairs in (full, part, full, part):
        z = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1)
        problems.append(
            (pairs, z + rng.normal(0, 0.25, len(z)), pos[unknown] + rng.normal(0, 1, (2, 2)))
        )
    bad = problems[2][1].copy()
    bad[1] = np.nan
    problems[2] = (problems[2][0], bad, problems[2][2])
    alone = []
    for pairs, z, start in problems:
        sig = np.full(len(z), 0.25)
        alone.append(
            _solve_stack(
                pos[None],
                unknown,
                pairs[None],
                (1 / sig)[None],
                np.zeros(1, dtype=np.int64),
                z[None],
                start[None],
            )
        )
    K = len(full) + 3  # padding beyond the longest structure
    structure = [0, 1, 0, 1]  # of problem k: full, part, full, part
    pairs_p = np.tile([0, 3], (2, K, 1))  # padding: a real pair, but weight 0 and range 0
    weights_p = np.zeros((2, K))
    ranges_p = np.zeros((4, K))
    for g, pairs in enumerate((full, part)):
        pairs_p[g, : len(pairs)] = pairs
        weights_p[g, : len(pairs)] = 4.0
    for row, k in enumerate(order):
        ranges_p[row, : len(problems[k][1])] = problems[k][1]
    together = _solve_stack(
        np.stack([pos, pos]),
        unknown,
        pairs_p,
        weights_p,
        np.array([structure[k] for k in order]),
        ranges_p,
        np.stack([problems[k][2] for k in order]),
    )
    for row, k in enumerate(order):
        one = alone[k]
        if k == 2:
            assert not one.finite[0] and not together.finite[row]
            continue
        assert together.estimates[row].tobytes() == one.estimates[0].tobytes()
        assert together.iterations[row] == one.iterations[0]
        assert together.final_error[row] == one.final_error[0]
        pairs, z, start = problems[k]
        ref = Localizer(anchors, pos[anchors], pairs, np.full(len(z), 0.25)).solve(z, start)
        assert ref.iterations == one.iterations[0]
        np.testing.assert_allclose(one.estimates[0], ref.estimates[~anchors], atol=TOL)


@pytest.mark.parametrize(
    ("init", "paper"), [("perturbed", False), ("previous", False), ("previous", True)]
)
def test_results_do_not_depend_on_chunks_or_workers(init, paper):
    scn = scenario()
    traj = straight(scn, 5)
    kw = dict(seed=9, solver="batched", init=init, paper_metrics=paper)
    base = evaluate(scn, traj, trials=6, **kw)
    one = evaluate(scn, traj, trials=6, chunk_trials=1, **kw)
    two = evaluate(scn, traj, trials=6, workers=2, **kw)
    for other in (one, two):
        assert other.raw.estimates.tobytes() == base.raw.estimates.tobytes()
        np.testing.assert_array_equal(other.raw.iterations, base.raw.iterations)
        np.testing.assert_array_equal(other.raw.status, base.raw.status)
    # a trial's numbers depend on its seed only, not on the number of trials
    fewer = evaluate(scn, traj, trials=2, **kw)
    assert fewer.raw.estimates.tobytes() == base.raw.estimates[:2].tobytes()


def test_dask_runs_the_batched_solver():
    from dask.distributed import Client, LocalCluster

    scn = scenario()
    traj = straight(scn, 3)
    serial = evaluate(scn, traj, trials=4, seed=3, solver="batched")
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        res = evaluate(scn, traj, trials=4, seed=3, solver="batched", dask=client, chunk_trials=1)
    assert res.raw.estimates.tobytes() == serial.raw.estimates.tobytes()


# ----------------------------------------------------------------------------- fallback, records
def test_robust_estimator_falls_back_to_gtsam_with_a_warning():
    scn = scenario(estimator={"robust": "huber"})
    traj = straight(scn, 3)
    with pytest.warns(UserWarning, match="robust kernel"):
        res = evaluate(scn, traj, trials=2, seed=1, solver="batched")
    ref = evaluate(scn, traj, trials=2, seed=1)
    assert res.summary["solver"] == "batched" and res.summary["solver_used"] == "gtsam"
    assert res.raw.estimates.tobytes() == ref.raw.estimates.tobytes()
    assert res.summary["settings_fingerprint"] == ref.summary["settings_fingerprint"]


def test_solver_is_in_the_fingerprint_and_resume_does_not_mix_solvers(tmp_path):
    scn = scenario()
    traj = straight(scn, 3)
    g = evaluate_into(tmp_path, scn, traj, trials=2, seed=1)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["solver"] == summary["solver_used"] == "gtsam"
    with pytest.raises(InputError):
        evaluate_into(tmp_path, scn, traj, trials=2, seed=1, resume=True, solver="batched")
    b = evaluate_into(tmp_path, scn, traj, trials=2, seed=1, solver="batched")
    assert b.summary["settings_fingerprint"] != g.summary["settings_fingerprint"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["solver_used"] == "batched"


def test_unknown_solver_is_an_input_error():
    scn = scenario()
    with pytest.raises(InputError, match="solver: must be one of"):
        evaluate(scn, straight(scn, 2), trials=1, solver="numpy")


def test_cli_solver_option(tmp_path, capsys):
    scn = scenario()
    d = tmp_path / "plan"
    d.mkdir()
    (d / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(d / "trajectories.csv", scn.robot_names, straight(scn, 3))
    (d / "plan.json").write_text(json.dumps({"planner": "hand", "success": True}))
    code = cli.main(["evaluate", str(d), "--trials", "2", "--quiet", "--solver", "batched"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "solver batched" in out.out
    summary = json.loads((d / "evaluation" / "summary.json").read_text())
    assert summary["solver_used"] == "batched"
    code = cli.main(["evaluate", str(d), "--trials", "2", "--quiet", "--solver", "fast"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines()[-1].startswith("error: --solver: must be one of")
