"""Provenance and safety of result folders: plan fingerprints, stale evaluations, chunk
fingerprints, locks, atomic plan folders, file modes; availability of an evaluation."""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_evaluation import make_scenario, straight_trajectories

from lcgp_gtsam import cli
from lcgp_gtsam._atomic import LOCK_NAME
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.evaluation_dir import evaluate_into
from lcgp_gtsam.io.plan_dir import load_plan_dir, write_plan
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.montecarlo import evaluate
from lcgp_gtsam.planning import plan
from lcgp_gtsam.planning.trajectory_check import check_trajectories

RESULT_FILES = ("errors.csv", "timesteps.csv", "trials.csv", "summary.json", "summary.csv")


def results(directory: Path) -> dict[str, bytes]:
    return {f: (directory / f).read_bytes() for f in RESULT_FILES}


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture()
def hand_plan(tmp_path) -> Path:
    """A plan directory written by write_plan from a hand-made PlanResult."""
    from lcgp_gtsam.planning.result import PlanResult

    scn = make_scenario()
    traj = straight_trajectories(scn, 5)
    res = PlanResult(
        planner="hand",
        scenario=scn,
        success=True,
        trajectories=traj,
        planned=np.ones(len(scn.robots), dtype=bool),
        attempts=[],
        timing={"total": 0.0},
        info={"rules": "default", "options": {"seed": 1}},
    )
    return write_plan(tmp_path / "plan", res)


# ------------------------------------------------------------------ provenance


def test_plan_fingerprint_is_sha256_of_trajectories_scenario_and_planner(hand_plan):
    meta = json.loads((hand_plan / "plan.json").read_text())
    scn, _, _ = load_plan_dir(hand_plan)
    h = hashlib.sha256(b"lcgp-plan-fingerprint-1\0")
    h.update((hand_plan / "trajectories.csv").read_bytes())
    h.update(b"\0" + scn.to_yaml().encode() + b"\0")
    h.update(
        json.dumps(
            {"planner": "hand", "settings": {"rules": "default", "options": {"seed": 1}}},
            sort_keys=True,
        ).encode()
    )
    assert meta["fingerprint"] == h.hexdigest()


def test_evaluation_records_the_fingerprint_of_what_it_scored(hand_plan, capsys):
    code, _, err = run(["evaluate", str(hand_plan), "--trials", "2", "--quiet"], capsys)
    assert code == 0, err
    fp = json.loads((hand_plan / "plan.json").read_text())["fingerprint"]
    ev = hand_plan / "evaluation"
    summary = json.loads((ev / "summary.json").read_text())
    assert summary["plan_fingerprint"] == fp
    manifest = json.loads((ev / "chunks" / "manifest.json").read_text())
    assert manifest["plan_fingerprint"] == fp
    assert manifest["settings_fingerprint"] == summary["settings_fingerprint"]
    assert manifest["settings"]["seed"] == 0 and manifest["settings"]["trials"] == 2
    for chunk in (ev / "chunks").glob("trials-*.npz"):
        with np.load(chunk) as data:
            assert str(data["plan_fingerprint"]) == fp
            assert str(data["settings_fingerprint"]) == summary["settings_fingerprint"]
    # a hand-edited trajectories file is scored as it is, with a warning, under its own print
    csv = hand_plan / "trajectories.csv"
    csv.write_text(csv.read_text().replace("1.0,1.0", "1.5,1.0", 1))
    code, _, err = run(["evaluate", str(hand_plan), "--trials", "2", "--quiet"], capsys)
    assert code == 0 and "fingerprint differs" in err
    assert json.loads((ev / "summary.json").read_text())["plan_fingerprint"] != fp


def test_replan_then_resume_scores_the_new_plan(tmp_path, capsys):
    d = tmp_path / "D"
    assert run(["plan", "case1", "--planner", "lcgp", "--out", str(d)], capsys)[0] == 0
    assert run(["evaluate", str(d), "--trials", "3", "--quiet"], capsys)[0] == 0
    code, _, err = run(["plan", "case1", "--planner", "astar", "--out", str(d)], capsys)
    assert code == 0
    assert "removed evaluation/" in err
    assert not (d / "evaluation").exists()
    code, out, err = run(["evaluate", str(d), "--trials", "3", "--resume", "--quiet"], capsys)
    assert code == 0, err
    assert "3 of 3 trials computed now" in out
    summary = json.loads((d / "evaluation" / "summary.json").read_text())
    scn, traj, meta = load_plan_dir(d)
    assert meta["planner"] == "astar"
    expected = check_trajectories(scn, traj).lc_violating_timesteps
    assert expected > 0  # A* ignores localizability on case 1
    assert summary["lc_violating_timesteps"] == expected
    assert summary["plan_fingerprint"] == meta["fingerprint"]
    assert summary["evaluated_timesteps"] == traj.shape[1]


def test_resume_without_manifest_recomputes_chunks_of_other_settings(tmp_path, capfd):
    scn = make_scenario()
    traj = straight_trajectories(scn, 5)
    out, ref = tmp_path / "out", tmp_path / "ref"
    evaluate_into(out, scn, traj, trials=6, seed=7, chunk_trials=2)
    (out / "chunks" / "manifest.json").unlink()
    again = evaluate_into(out, scn, traj, trials=6, seed=8, chunk_trials=2, resume=True)
    assert again.computed_trials == 6
    assert capfd.readouterr().err.count("computed with other evaluation settings") == 3
    evaluate_into(ref, scn, traj, trials=6, seed=8, chunk_trials=2)
    assert results(out) == results(ref)
    # a chunk of another plan is recomputed too (manifest gone again)
    (out / "chunks" / "manifest.json").unlink()
    moved = traj.copy()
    moved[3, :, 0] += 0.5
    evaluate_into(out, scn, moved, trials=6, seed=8, chunk_trials=2, resume=True)
    assert capfd.readouterr().err.count("computed for another plan") == 3


def test_resume_with_manifest_of_another_plan_is_refused(tmp_path):
    scn = make_scenario()
    traj = straight_trajectories(scn, 5)
    evaluate_into(tmp_path, scn, traj, trials=2, seed=1)
    with pytest.raises(InputError, match="the plan scored"):
        evaluate_into(tmp_path, scn, traj, trials=2, seed=1, resume=True, plan_fingerprint="x")


@pytest.mark.parametrize("damage", ["truncate", "empty", "garbage"])
def test_unreadable_chunk_is_recomputed_with_a_warning(tmp_path, capfd, damage):
    scn = make_scenario()
    traj = straight_trajectories(scn, 5)
    out, ref = tmp_path / "out", tmp_path / "ref"
    evaluate_into(ref, scn, traj, trials=4, seed=2, chunk_trials=2)
    evaluate_into(out, scn, traj, trials=4, seed=2, chunk_trials=2)
    chunk = sorted((out / "chunks").glob("trials-*.npz"))[0]
    data = chunk.read_bytes()
    chunk.write_bytes(
        {"truncate": data[: len(data) // 2], "empty": b"", "garbage": b"not a zip"}[damage]
    )
    again = evaluate_into(out, scn, traj, trials=4, seed=2, chunk_trials=2, resume=True)
    assert again.computed_trials == 2
    assert "unreadable chunk file" in capfd.readouterr().err
    assert results(out) == results(ref)


# ------------------------------------------------------------------ locks, dask, limits


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_second_writer_of_an_output_folder_is_refused_and_stale_lock_taken_over(tmp_path):
    scn = make_scenario()
    traj = straight_trajectories(scn, 4)
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        import socket

        (out / LOCK_NAME).write_text(f"{holder.pid} {socket.gethostname()} 0\n")
        with pytest.raises(InputError, match=f"pid {holder.pid}") as info:
            evaluate_into(out, scn, traj, trials=2)
        assert info.value.field == "out_dir" and str(out) in info.value.problem
        assert "\n" not in str(info.value)
        assert not (out / "summary.json").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale and taken over, and released at the end
    (out / LOCK_NAME).write_text(f"{_dead_pid()} {socket.gethostname()} 0\n")
    evaluate_into(out, scn, traj, trials=2)
    assert (out / "summary.json").is_file()
    assert not (out / LOCK_NAME).exists()


def test_cli_names_the_out_folder_when_locked(hand_plan, capsys):
    import socket

    ev = hand_plan / "evaluation"
    ev.mkdir()
    (ev / LOCK_NAME).write_text(f"{os.getpid()} {socket.gethostname()} 0\n")
    code, _, err = run(["evaluate", str(hand_plan), "--trials", "2", "--quiet"], capsys)
    assert code == 2
    assert err.startswith("error: --out:") and err.count("\n") == 1
    assert f"pid {os.getpid()}" in err


def test_bad_dask_address_leaves_earlier_chunks_alone(tmp_path):
    scn = make_scenario()
    traj = straight_trajectories(scn, 4)
    evaluate_into(tmp_path, scn, traj, trials=3, seed=1, chunk_trials=1)
    before = sorted(p.name for p in (tmp_path / "chunks").iterdir())
    with pytest.raises(InputError, match="dask"):
        evaluate_into(tmp_path, scn, traj, trials=3, seed=2, dask="  ")
    assert sorted(p.name for p in (tmp_path / "chunks").iterdir()) == before


def test_too_many_trials_for_the_memory_is_one_input_error(hand_plan, capsys):
    code, _, err = run(["evaluate", str(hand_plan), "--trials", "1000000000", "--quiet"], capsys)
    assert code == 2
    assert err.startswith("error: --trials:") and err.count("\n") == 1
    assert "GiB" in err and not (hand_plan / "evaluation" / "chunks").exists()


def test_result_files_have_the_mode_of_new_files(tmp_path):
    scn = make_scenario()
    old = os.umask(0o027)
    try:
        evaluate_into(tmp_path / "ev", scn, straight_trajectories(scn, 4), trials=2)
    finally:
        os.umask(old)
    files = [*(tmp_path / "ev").iterdir(), *(tmp_path / "ev" / "chunks").iterdir()]
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in files if p.is_file()}
    assert len(modes) >= 6 and set(modes.values()) == {0o640}, modes


def test_plan_folder_has_the_modes_of_new_files(hand_plan, tmp_path):
    from lcgp_gtsam.io.plan_dir import load_plan_result

    res = load_plan_result(hand_plan)
    old = os.umask(0o027)
    try:
        d = write_plan(tmp_path / "fresh", res)
    finally:
        os.umask(old)
    assert stat.S_IMODE(d.stat().st_mode) == 0o750
    assert {stat.S_IMODE(p.stat().st_mode) for p in d.iterdir()} == {0o640}


# ------------------------------------------------------------------ atomic plan folders


def test_interrupted_plan_write_leaves_the_old_plan_whole(hand_plan, monkeypatch):
    (hand_plan / "evaluation").mkdir()
    (hand_plan / "evaluation" / "summary.json").write_text('{"kind": "lcgp-evaluation"}')
    before = {p.name: p.read_bytes() for p in hand_plan.iterdir() if p.is_file()}
    scn = load_scenario("case1")
    new = plan(scn, "astar")

    write_text = Path.write_text

    def interrupt(self, *args, **kwargs):
        if self.name == "plan.json":  # the new scenario and trajectories are written by now
            raise KeyboardInterrupt
        return write_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_plan(hand_plan, new)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in hand_plan.iterdir() if p.is_file()} == before
    assert (hand_plan / "evaluation" / "summary.json").is_file()
    assert sorted(p.name for p in hand_plan.parent.iterdir()) == ["plan"]  # no leftovers
    # the same write, not interrupted: the new plan only, the old evaluation gone
    write_plan(hand_plan, new)
    assert sorted(p.name for p in hand_plan.iterdir()) == [
        "plan.json",
        "scenario.yaml",
        "trajectories.csv",
    ]
    assert json.loads((hand_plan / "plan.json").read_text())["planner"] == "astar"
    assert sorted(p.name for p in hand_plan.parent.iterdir()) == ["plan"]


def test_plan_into_a_folder_without_a_plan_is_refused(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    code, _, err = run(["plan", "case1", "--planner", "astar", "--out", str(tmp_path)], capsys)
    assert (
        code == 2 and "'notes.txt', which lcgp plan did not write" in err and err.count("\n") == 1
    )
    assert (tmp_path / "notes.txt").read_text() == "mine"


# ------------------------------------------------------------------ availability


def _out_of_range_case():
    """The tiny network standing still, robot r0 out of everybody's range at t = 3, 4, 5."""
    scn = make_scenario()
    traj = straight_trajectories(scn, 8)
    traj[:, :, :] = traj[:, :1, :]
    traj[3, 3:6] = [25.0, 25.0]
    return scn, traj


def test_availability_on_a_hand_made_case():
    scn, traj = _out_of_range_case()
    T = traj.shape[1]
    res = evaluate(scn, traj, trials=4, seed=3)
    np.testing.assert_array_equal(res.trials["availability"], np.full(4, 1 - 3 / T))
    expected_t = np.where(np.isin(np.arange(T), [3, 4, 5]), 0.0, 1.0)
    np.testing.assert_array_equal(res.timesteps["availability"], expected_t)
    s = res.summary["availability"]
    assert s["mean"] == 1 - 3 / T and s["std"] == 0.0 and s["n"] == 4
    assert res.summary["unlocalizable"] == "exclude"
    assert res.summary["unlocalizable_penalty_m"] is None

    # the penalised variant: lost timesteps scored at 2 m, from the same estimates
    pen = evaluate(scn, traj, trials=4, seed=3, unlocalizable=("penalty", 2.0))
    ale_ex, mle_ex = res.trials["ale"].to_numpy(), res.trials["mle"].to_numpy()
    np.testing.assert_allclose(pen.trials["ale"], (ale_ex * (T - 3) + 3 * 2.0) / T, rtol=1e-12)
    np.testing.assert_allclose(pen.trials["mle"], np.maximum(mle_ex, 2.0), rtol=1e-12)
    np.testing.assert_array_equal(pen.trials["availability"], res.trials["availability"])
    assert (pen.timesteps.set_index("t").loc[[3, 4, 5], "mean_error"] == 2.0).all()
    assert pen.summary["unlocalizable"] == "penalty"
    assert pen.summary["unlocalizable_penalty_m"] == 2.0
    assert pen.errors.equals(res.errors)


@pytest.mark.parametrize("bad", ["drop", ("penalty", -1.0), ("penalty", float("nan")), 3.0])
def test_bad_unlocalizable_raises_input_error(bad):
    scn, traj = _out_of_range_case()
    with pytest.raises(InputError, match="unlocalizable"):
        evaluate(scn, traj, trials=1, unlocalizable=bad)


def test_cli_unlocalizable_option_and_availability_line(tmp_path, capsys):
    from lcgp_gtsam.io.plan_dir import write_trajectories

    scn, traj = _out_of_range_case()
    (tmp_path / "s.yaml").write_text(scn.to_yaml())
    write_trajectories(tmp_path / "t.csv", scn.robot_names, traj)
    base = ["evaluate", "--scenario", str(tmp_path / "s.yaml")]
    base += ["--trajectories", str(tmp_path / "t.csv"), "--trials", "2", "--quiet"]
    code, out, err = run([*base, "--unlocalizable", "penalty=3"], capsys)
    assert code == 0, err
    assert "avail.     0.6250" in out and "scored at 3 m" in out
    summary = json.loads((tmp_path / "evaluation" / "summary.json").read_text())
    assert summary["unlocalizable_penalty_m"] == 3.0
    assert summary["availability"]["mean"] == 0.625
    code, _, err = run([*base, "--unlocalizable", "penalty=abc"], capsys)
    assert code == 2 and err.startswith("error: --unlocalizable:") and err.count("\n") == 1


def test_rrt_plan_of_case2_loses_localization():
    scn = load_scenario("case2")
    res = plan(scn, "rrt")
    assert res.success
    ev = evaluate(scn, res.trajectories, trials=2, seed=0)
    s = ev.summary
    assert s["availability"]["mean"] < 1.0
    # every lost timestep here is a singular FIM (no solver failure): availability is exact
    assert s["solver_failures"] == 0
    assert s["availability"]["mean"] == 1 - s["unlocalizable_timesteps"] / s["evaluated_timesteps"]


def test_plan_into_a_folder_being_evaluated_is_refused(hand_plan, capsys):
    import socket

    ev = hand_plan / "evaluation"
    ev.mkdir()
    (ev / LOCK_NAME).write_text(f"{os.getpid()} {socket.gethostname()} 0\n")
    before = (hand_plan / "trajectories.csv").read_bytes()
    argv = ["plan", "case1", "--planner", "astar", "--out", str(hand_plan)]
    code, _, err = run(argv, capsys)
    assert code == 2 and "being written by another process" in err and err.count("\n") == 1
    assert (hand_plan / "trajectories.csv").read_bytes() == before


def test_reproduce_table_shows_availability_beside_ale_and_mle(tmp_path, capsys):
    import pandas as pd

    out = tmp_path / "R"
    argv = ["reproduce", "--out", str(out), "--cases", "2", "--planners", "rrt"]
    argv += ["--trials", "2", "--paper-trials", "0", "--tradeoff-bounds", "", "--no-figures"]
    code, _, err = run(argv, capsys)
    assert code == 0, err
    row = pd.read_csv(out / "table1.csv").iloc[0]
    summary = json.loads((out / "case2" / "rrt" / "evaluation" / "summary.json").read_text())
    assert row["availability_mean"] == summary["availability"]["mean"] < 1.0
    assert row["availability_ci95_low"] == summary["availability"]["ci95_low"]
    head, _, first = (out / "table1.md").read_text().splitlines()
    cells = [c.strip() for c in head.split("|")]
    col = cells.index("avail.")
    assert cells[col - 1].startswith("MLE")
    assert first.split("|")[col].strip() == f"{row['availability_mean']:.3f}"
