"""Folder locks: every writer takes one, ``lcgp plan`` too (two concurrent plans into one
folder: exactly one is refused), and a lock of another host is never taken over."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_evaluation import make_scenario, straight_trajectories

from lcgp_gtsam._atomic import LOCK_NAME, FolderLock
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.io.evaluation_dir import evaluate_into
from lcgp_gtsam.io.plan_dir import load_plan_result, plan_lock, write_trajectories


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_lock_of_another_host_is_never_taken_over(tmp_path):
    scn = make_scenario()
    traj = straight_trajectories(scn, 4)
    out = tmp_path / "out"
    out.mkdir()
    pid = dead_pid()  # no such process here; on the other host it may well run
    (out / LOCK_NAME).write_text(f"{pid} another-host.example 0\n")
    with pytest.raises(InputError, match=r"another host, another-host\.example") as info:
        evaluate_into(out, scn, traj, trials=2)
    assert "never taken over" in info.value.problem and "\n" not in str(info.value)
    assert (out / LOCK_NAME).read_text() == f"{pid} another-host.example 0\n"
    assert not (out / "summary.json").exists()
    assert FolderLock(out).holder() == (pid, "another-host.example")
    # the same dead pid on this host: stale, taken over
    (out / LOCK_NAME).write_text(f"{pid} {socket.gethostname()} 0\n")
    evaluate_into(out, scn, traj, trials=2)
    assert (out / "summary.json").is_file() and not (out / LOCK_NAME).exists()


def test_a_lock_nests_in_its_thread_and_is_released_by_the_outermost_block(tmp_path):
    lock = FolderLock(tmp_path)
    with lock:
        with FolderLock(tmp_path):
            assert (tmp_path / LOCK_NAME).is_file()
        assert (tmp_path / LOCK_NAME).is_file()  # the outer block still holds it
        assert FolderLock(tmp_path).holder() is None  # held by this thread
    assert not (tmp_path / LOCK_NAME).exists()


def wait_for(path: Path, proc: subprocess.Popen, limit: float = 120.0) -> None:
    """Until ``path`` exists and holds its line (a lock file is created, then written)."""
    began = time.monotonic()
    while not (path.exists() and path.read_text().endswith("\n")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - began < limit, f"{path} never appeared"
        time.sleep(0.05)


def test_two_concurrent_plans_into_one_folder_exactly_one_is_refused(tmp_path):
    out = tmp_path / "cc"
    lock = plan_lock(out).path
    argv = [sys.executable, "-m", "lcgp_gtsam", "plan", "case1", "--planner", "astar"]
    first = subprocess.Popen(
        [*argv, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        wait_for(lock, first)
        os.kill(first.pid, signal.SIGSTOP)  # holds the lock, planning: the second comes now
        second = subprocess.run(
            [*argv, "--seed", "1", "--out", str(out)], capture_output=True, text=True, check=False
        )
        os.kill(first.pid, signal.SIGCONT)
        out1, err1 = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            os.kill(first.pid, signal.SIGCONT)
            first.kill()
            first.wait()
    assert second.returncode == 2, second.stderr
    line = second.stderr.strip()
    assert line.count("\n") == 0 and line.startswith("error: --out:")
    assert f"pid {first.pid}" in line and "Traceback" not in second.stderr
    assert first.returncode == 0, err1
    assert f"wrote {out}/" in out1
    assert load_plan_result(out).planner == "astar" and not lock.exists()


def test_a_writer_into_a_folder_and_one_replacing_it_exclude_each_other(tmp_path):
    """``lcgp evaluate --out DIR`` (its lock inside DIR) is stopped while it holds DIR;
    ``lcgp simulate-ranges --out DIR --force`` (which replaces DIR, its lock beside it; no
    folder check with --force, only the lock) is refused and the evaluation is whole
    afterwards."""
    scn = make_scenario()
    plan_dir = tmp_path / "plan"
    plan_dir.mkdir()
    (plan_dir / "scenario.yaml").write_text(scn.to_yaml())
    write_trajectories(
        plan_dir / "trajectories.csv", scn.robot_names, straight_trajectories(scn, 6)
    )
    out = tmp_path / "shared"
    cli = [sys.executable, "-m", "lcgp_gtsam"]
    first = subprocess.Popen(
        [*cli, "evaluate", str(plan_dir), "--trials", "50", "-q", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_for(FolderLock(out).path, first)
        os.kill(first.pid, signal.SIGSTOP)
        second = subprocess.run(
            [*cli, "simulate-ranges", str(plan_dir), "--out", str(out), "--force"],
            capture_output=True,
            text=True,
            check=False,
        )
        os.kill(first.pid, signal.SIGCONT)
        _, err1 = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            os.kill(first.pid, signal.SIGCONT)
            first.kill()
            first.wait()
    assert second.returncode == 2, second.stderr
    line = second.stderr.strip()
    assert line.count("\n") == 0 and line.startswith(f"error: --out: {out} is being written"), line
    assert f"pid {first.pid}" in line and "Traceback" not in second.stderr
    assert first.returncode == 0, err1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kind"] == "lcgp-evaluation" and summary["trials"] == 50
    assert not (out / "ranges.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan", "shared"]
