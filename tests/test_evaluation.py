"""Monte Carlo evaluation: reproducibility, parallel equality, statistics, resume, paper variant."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation import localize, measured_pairs
from lcgp_gtsam.io.evaluation_dir import evaluate_into
from lcgp_gtsam.model.scenario import Scenario
from lcgp_gtsam.montecarlo import PAPER_ENSEMBLE, evaluate
from lcgp_gtsam.montecarlo import files as export_mod
from lcgp_gtsam.montecarlo.metrics import mean_std_ci, path_lengths

FILES = ("errors.csv", "timesteps.csv", "trials.csv", "summary.json", "summary.csv")


def make_scenario(
    *,
    sigma: float = 0.25,
    radius: float = 8.0,
    anchors: int = 3,
    extra: int = 2,
    model: str = "gaussian",
) -> Scenario:
    """Anchors on a 4 m grid corner, non-anchors nearby; no obstacles (evaluation ignores them)."""
    anchor_pts = [[1, 1], [5, 1], [1, 5], [5, 5]][:anchors]
    free_pts = [[3, 2], [2, 3.5], [4, 4], [3.5, 3]][:extra]
    robots = [
        {"name": f"a{k}", "start": p, "goal": [p[0] + 10, p[1] + 10], "anchor": True}
        for k, p in enumerate(anchor_pts)
    ]
    robots += [
        {"name": f"r{k}", "start": p, "goal": [p[0] + 10, p[1] + 10]}
        for k, p in enumerate(free_pts)
    ]
    return Scenario.from_dict(
        {
            "name": "tiny-eval",
            "bounds": {"x": [0, 30], "y": [0, 30]},
            "robots": robots,
            "sensing_radius": radius,
            "noise": {"model": model, "sigma": sigma},
        }
    )


def straight_trajectories(scn: Scenario, T: int) -> np.ndarray:
    """Every robot moves on a straight line from start to goal in T timesteps."""
    s = np.linspace(0.0, 1.0, T)[None, :, None]
    return scn.starts[:, None, :] * (1 - s) + scn.goals[:, None, :] * s


def read_all(directory: Path) -> dict[str, bytes]:
    return {f: (directory / f).read_bytes() for f in FILES}


@pytest.fixture(scope="module")
def tiny():
    scn = make_scenario()
    return scn, straight_trajectories(scn, 5)


# ----------------------------------------------------------------------------- reproducibility
def test_same_seed_gives_byte_identical_files_other_seed_differs(tiny, tmp_path):
    scn, traj = tiny
    evaluate_into(tmp_path / "a", scn, traj, trials=4, seed=3)
    evaluate_into(tmp_path / "b", scn, traj, trials=4, seed=3)
    evaluate_into(tmp_path / "c", scn, traj, trials=4, seed=4)
    a, b, c = (read_all(tmp_path / x) for x in "abc")
    assert a == b
    assert a["errors.csv"] != c["errors.csv"]
    header = a["errors.csv"].decode().splitlines()[0]
    assert header == "trial,t,robot,error,est_x,est_y,true_x,true_y,status,nees"
    # 4 trials x 5 timesteps x 2 non-anchors
    assert len(a["errors.csv"].decode().splitlines()) == 1 + 4 * 5 * 2


def test_trial_results_do_not_depend_on_the_number_of_trials(tiny):
    scn, traj = tiny
    r3 = evaluate(scn, traj, trials=3, seed=9)
    r5 = evaluate(scn, traj, trials=5, seed=9)
    np.testing.assert_array_equal(r3.raw.estimates, r5.raw.estimates[:3])


def test_workers_1_and_2_identical(tiny, tmp_path):
    scn, traj = tiny
    r1 = evaluate_into(tmp_path / "w1", scn, traj, trials=6, seed=1, init="perturbed", workers=1)
    r2 = evaluate_into(
        tmp_path / "w2", scn, traj, trials=6, seed=1, init="perturbed", workers=2, chunk_trials=2
    )
    assert r2.computed_trials == 6
    assert read_all(tmp_path / "w1") == read_all(tmp_path / "w2")
    assert r1.raw.estimates.tobytes() == r2.raw.estimates.tobytes()


def test_dask_local_cluster_identical_to_serial(tiny, tmp_path):
    """By address (the old keyword too) and with a Client object, which is left open."""
    distributed = pytest.importorskip("dask.distributed")
    scn, traj = tiny
    kw = {"trials": 4, "seed": 2, "init": "previous", "chunk_trials": 1}
    evaluate_into(tmp_path / "serial", scn, traj, **kw)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        evaluate_into(tmp_path / "addr", scn, traj, dask=cluster.scheduler_address, **kw)
        evaluate_into(tmp_path / "old", scn, traj, dask_address=cluster.scheduler_address, **kw)
        with distributed.Client(cluster) as client:
            evaluate_into(tmp_path / "client", scn, traj, dask=client, **kw)
            assert client.status == "running"  # the caller's client is not closed
        with pytest.raises(InputError, match="not both"):
            evaluate(scn, traj, dask="tcp://a:1", dask_address="tcp://a:1")
    reference = read_all(tmp_path / "serial")
    for run in ("addr", "old", "client"):
        assert read_all(tmp_path / run) == reference, run
    with pytest.raises(InputError, match="dask"):
        evaluate(scn, traj, dask=42)


# ----------------------------------------------------------------------------- the solver path
@pytest.mark.parametrize("model", ["gaussian", "lognormal"])
def test_fast_solver_path_equals_localize(model):
    """Trial 0 re-solved with estimation.snapshot from the documented noise draws."""
    scn = make_scenario(model=model, sigma=0.25 if model == "gaussian" else 0.05)
    traj = straight_trajectories(scn, 5)
    res = evaluate(scn, traj, trials=2, seed=5)
    rng = np.random.default_rng(np.random.SeedSequence(5).spawn(2)[0])
    pos_t = [traj[:, t] for t in range(traj.shape[1])]
    pairs = [measured_pairs(p, scn.sensing_radius) for p in pos_t]
    lengths = np.concatenate(
        [np.linalg.norm(p[q[:, 0]] - p[q[:, 1]], axis=1) for p, q in zip(pos_t, pairs, strict=True)]
    )
    z = scn.noise.sample(lengths[None, :], rng)[0]
    off = 0
    for t, (p, q) in enumerate(zip(pos_t, pairs, strict=True)):
        ref = localize(p, scn.anchors, scn.sensing_radius, scn.noise, ranges=z[off : off + len(q)])
        off += len(q)
        np.testing.assert_allclose(
            res.raw.estimates[0, t], ref.estimates[~scn.anchors], rtol=0, atol=1e-12
        )


def test_three_dimensional_scenario_has_z_columns(tmp_path):
    robots = [
        {"name": f"a{k}", "start": p, "goal": [p[0] + 5, p[1] + 5, p[2]], "anchor": True}
        for k, p in enumerate([[1, 1, 0], [5, 1, 1], [1, 5, 2], [5, 5, 0.5]])
    ]
    robots += [{"name": "r0", "start": [3, 3, 1], "goal": [8, 8, 1]}]
    scn = Scenario.from_dict(
        {
            "name": "cube",
            "dimension": 3,
            "bounds": {"x": [0, 12], "y": [0, 12], "z": [0, 3]},
            "robots": robots,
        }
    )
    res = evaluate_into(tmp_path, scn, straight_trajectories(scn, 3), trials=3)
    header = (tmp_path / "errors.csv").read_text().splitlines()[0]
    assert header == "trial,t,robot,error,est_x,est_y,est_z,true_x,true_y,true_z,status,nees"
    assert res.summary["dimension"] == 3 and np.isfinite(res.summary["ale"]["mean"])


def test_previous_init_starts_from_truth_at_t0(tiny):
    scn, traj = tiny
    truth = evaluate(scn, traj, trials=3, seed=11, init="truth")
    prev = evaluate(scn, traj, trials=3, seed=11, init="previous")
    # same noise draws; at t = 0 both start at the truth, later the starts differ
    np.testing.assert_array_equal(truth.raw.estimates[:, 0], prev.raw.estimates[:, 0])
    assert prev.summary["init"] == "previous"
    assert np.isfinite(prev.summary["ale"]["mean"])


# ----------------------------------------------------------------------------- statistics
def test_errors_scale_with_sigma():
    traj = straight_trajectories(make_scenario(), 4)
    ale = {}
    for sigma in (0.01, 0.02):
        res = evaluate(make_scenario(sigma=sigma), traj, trials=30, seed=0)
        ale[sigma] = res.summary["ale"]["mean"]
    assert ale[0.02] / ale[0.01] == pytest.approx(2.0, rel=0.05)


def test_rms_error_tracks_the_crlb_on_a_well_conditioned_network():
    scn = make_scenario(sigma=0.05, radius=20.0, anchors=4, extra=2)
    traj = straight_trajectories(scn, 3)
    res = evaluate(scn, traj, trials=300, seed=1)
    ts = res.timesteps
    assert (ts["n_localized"] == 300).all()
    ratio = ts["rms_error"] / ts["crlb"]
    assert ratio.between(0.9, 1.1).all(), ratio.tolist()


def test_unlocalizable_timestep_is_counted_and_excluded():
    scn = make_scenario()
    traj = straight_trajectories(scn, 5)
    traj[:, :, :] = traj[:, :1, :]  # everybody stays at the start...
    traj[4, 2] = [25.0, 25.0]  # ...except r0, out of everybody's range at t = 2
    res = evaluate(scn, traj, trials=5, seed=0)
    ts = res.timesteps.set_index("t")
    assert ts.loc[2, "n_unlocalizable"] == 5
    assert not ts.loc[2, "lc_ok"]
    assert np.isinf(ts.loc[2, "crlb"])
    assert np.isnan(ts.loc[2, "mean_error"])
    assert (ts.drop(index=2)["n_unlocalizable"] == 0).all()
    s = res.summary
    assert s["unlocalizable_timesteps"] == 1
    assert s["unlocalizable_solves"] == 5
    assert s["solver_failures"] == 0
    assert s["lc_violating_timesteps"] >= 1
    rows = res.errors[res.errors["t"] == 2]
    assert (rows["status"] == "unlocalizable").all() and rows["error"].isna().all()
    # ALE/MLE: over the four localized timesteps only, computed by hand from the rows
    e = res.errors[res.errors["t"] != 2].groupby(["trial", "t"])["error"].mean()
    by_trial = e.groupby("trial")
    np.testing.assert_allclose(res.trials["ale"], by_trial.mean(), rtol=1e-12)
    np.testing.assert_allclose(res.trials["mle"], by_trial.max(), rtol=1e-12)
    assert (res.trials["unlocalizable_timesteps"] == 1).all()
    assert s["ale"]["mean"] < 1.0  # not averaged in as a huge number


def test_timestep_fim_columns_equal_the_gtsam_measures():
    """lambda_min, CRLB and the LC verdict of timesteps.csv agree with the GTSAM FIM's."""
    from lcgp_gtsam.estimation import crlb, e_optimality, fim_gtsam
    from lcgp_gtsam.model.constraints import LocalizabilityConstraint

    base = make_scenario()
    traj = straight_trajectories(base, 5)
    traj[4, 2] = [25.0, 25.0]  # one singular timestep
    traj[3, 3] = [3.0, 9.0]  # one weakly determined timestep
    fims = [fim_gtsam(traj[:, t], base.anchors, base.sensing_radius, base.noise) for t in range(5)]
    for lc in (
        LocalizabilityConstraint(e_bound=0.25),
        LocalizabilityConstraint(e_bound=None, a_bound=-0.3),
        LocalizabilityConstraint(e_bound=5.0, a_bound=-0.5),
        LocalizabilityConstraint(),
    ):
        bounds = {"e_bound": lc.e_bound, "a_bound": lc.a_bound}
        ts = evaluate(base.with_changes(constraints=bounds), traj, trials=1).timesteps
        np.testing.assert_allclose(
            ts["lambda_min"], [e_optimality(f) for f in fims], rtol=1e-9, atol=1e-12
        )
        np.testing.assert_allclose(ts["crlb"], [crlb(f, 2) for f in fims], rtol=1e-9)
        assert np.isinf(ts["crlb"][2])
        assert ts["lc_ok"].tolist() == [lc.satisfied(f) for f in fims]


def test_mean_std_ci_matches_scipy_and_edge_cases():
    v = np.array([0.1, 0.3, 0.2, 0.5, np.nan])
    st = mean_std_ci(v)
    lo, hi = scipy.stats.t.interval(0.95, 3, loc=np.mean(v[:4]), scale=scipy.stats.sem(v[:4]))
    assert st["n"] == 4
    assert st["std"] == pytest.approx(np.std(v[:4], ddof=1))
    assert (st["ci95_low"], st["ci95_high"]) == pytest.approx((lo, hi))
    one = mean_std_ci(np.array([2.0]))
    assert one["mean"] == 2.0 and np.isnan(one["std"]) and np.isnan(one["ci95_low"])
    const = mean_std_ci(np.full(7, 36.1))
    assert const["std"] == 0.0 and const["ci95_low"] == const["ci95_high"] == 36.1
    assert np.isnan(mean_std_ci(np.array([np.nan]))["mean"])


def test_average_distance_from_the_trajectories(tiny):
    scn, traj = tiny
    res = evaluate(scn, traj, trials=2)
    expected = np.mean([np.hypot(10, 10)] * len(scn.robots))
    assert res.summary["ad"]["mean"] == pytest.approx(expected)
    assert path_lengths(traj) == pytest.approx(np.full(len(scn.robots), np.hypot(10, 10)))


# ----------------------------------------------------------------------------- paper variant
def test_paper_metrics_match_a_computation_by_hand():
    """Ten localize() solves per timestep averaged; mean over all 4 robots; goal excluded."""
    scn = make_scenario(anchors=3, extra=1)
    traj = straight_trajectories(scn, 4)
    res = evaluate(scn, traj, trials=2, seed=7, paper_metrics=True)
    assert res.timesteps["t"].tolist() == [0, 1, 2]  # the goal t = 3 is not evaluated
    n = len(scn.robots)
    seeds = np.random.SeedSequence(7).spawn(2)
    for k in range(2):
        rng = np.random.default_rng(seeds[k])
        pos_t = [traj[:, t] for t in range(traj.shape[1])]
        pairs = [measured_pairs(p, scn.sensing_radius) for p in pos_t]
        lengths = np.concatenate(
            [
                np.linalg.norm(p[q[:, 0]] - p[q[:, 1]], axis=1)
                for p, q in zip(pos_t, pairs, strict=True)
            ]
        )
        z = scn.noise.sample(np.broadcast_to(lengths, (PAPER_ENSEMBLE, lengths.size)), rng)
        offsets = np.concatenate([[0], np.cumsum([len(q) for q in pairs])])
        e_t = []
        for t in range(traj.shape[1] - 1):
            ests = [
                localize(
                    pos_t[t],
                    scn.anchors,
                    scn.sensing_radius,
                    scn.noise,
                    ranges=z[s, offsets[t] : offsets[t + 1]],
                ).estimates
                for s in range(PAPER_ENSEMBLE)
            ]
            mean_est = np.mean(ests, axis=0)
            err = np.linalg.norm(mean_est - pos_t[t], axis=1)
            np.testing.assert_allclose(err[scn.anchors], 0.0, atol=1e-12)  # anchors count 0
            e_t.append(err.sum() / n)
        assert res.trials["ale"][k] == pytest.approx(np.mean(e_t), rel=1e-9)
        assert res.trials["mle"][k] == pytest.approx(np.max(e_t), rel=1e-9)
    assert res.summary["variant"] == "paper" and res.summary["ensemble"] == PAPER_ENSEMBLE


# ----------------------------------------------------------------------------- resume
def test_resume_after_deleted_chunks_reproduces_identical_files(tiny, tmp_path):
    scn, traj = tiny
    out = tmp_path / "run"
    first = evaluate_into(out, scn, traj, trials=6, seed=4, chunk_trials=2)
    assert first.computed_trials == 6
    reference = read_all(out)
    chunks = sorted((out / "chunks").glob("trials-*.npz"))
    assert [c.name for c in chunks] == [
        "trials-000000-000001.npz",
        "trials-000002-000003.npz",
        "trials-000004-000005.npz",
    ]
    chunks[1].unlink()
    for f in FILES:
        (out / f).unlink()
    kept = chunks[0].stat().st_mtime_ns
    again = evaluate_into(out, scn, traj, trials=6, seed=4, chunk_trials=2, resume=True)
    assert again.computed_trials == 2
    assert chunks[0].stat().st_mtime_ns == kept
    assert read_all(out) == reference


def test_interrupted_run_keeps_chunks_and_resume_completes(tiny, tmp_path, monkeypatch):
    scn, traj = tiny
    reference = tmp_path / "ref"
    evaluate_into(reference, scn, traj, trials=5, seed=8, chunk_trials=1)
    out = tmp_path / "run"
    original = export_mod.ChunkStore.save
    calls = {"n": 0}

    def save_then_interrupt(self, chunk):
        original(self, chunk)
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(export_mod.ChunkStore, "save", save_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        evaluate_into(out, scn, traj, trials=5, seed=8, chunk_trials=1)
    monkeypatch.setattr(export_mod.ChunkStore, "save", original)
    assert len(list((out / "chunks").glob("trials-*.npz"))) == 2
    assert not (out / "errors.csv").exists()
    done = evaluate_into(out, scn, traj, trials=5, seed=8, chunk_trials=1, resume=True)
    assert done.computed_trials == 3
    assert read_all(out) == read_all(reference)


def test_resume_refuses_chunks_of_another_run(tiny, tmp_path):
    scn, traj = tiny
    evaluate_into(tmp_path, scn, traj, trials=2, seed=1)
    with pytest.raises(InputError, match="seed"):
        evaluate_into(tmp_path, scn, traj, trials=2, seed=2, resume=True)
    # without --resume a new run simply replaces the old chunks
    evaluate_into(tmp_path, scn, traj, trials=2, seed=2)


# ----------------------------------------------------------------------------- API input errors
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"trials": 0}, "trials"),
        ({"init": "zero"}, "init: must be one of"),
        ({"workers": 0}, "workers"),
        ({"seed": -1}, "seed"),
        ({"resume": True}, "resume"),
        ({"init_sigma": 0.0}, "init_sigma"),
    ],
)
def test_bad_arguments_raise_input_error(tiny, kwargs, match):
    scn, traj = tiny
    with pytest.raises(InputError, match=match):
        evaluate(scn, traj, **kwargs)


def test_bad_trajectories_raise_input_error(tiny):
    scn, traj = tiny
    with pytest.raises(InputError, match="expected shape"):
        evaluate(scn, traj[:-1])
    bad = traj.copy()
    bad[3, 2, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        evaluate(scn, bad)
    with pytest.raises(InputError, match="two timesteps"):
        evaluate(scn, traj[:, :1], paper_metrics=True)


def test_progress_bar_goes_to_stderr(tiny, capsys):
    scn, traj = tiny
    evaluate(scn, traj, trials=2, progress=True)
    out = capsys.readouterr()
    assert out.out == ""
    assert "2/2" in out.err and scn.name in out.err


def test_solves_report_converged_status(tiny):
    """A well-posed network converges in a few LM iterations: no solve may be labelled
    max_iterations (guards the LM iteration cap against being mistaken for a status code)."""
    scn, traj = tiny
    res = evaluate(scn, traj, trials=3, seed=0)
    assert res.summary["max_iterations_solves"] == 0
    assert set(res.errors["status"]) == {"converged"}
    assert 0 < res.summary["mean_iterations"] < 20
