"""Mutation check: do the tests notice when a safety threshold or a safety check is weakened?

Run by hand (not in CI), from the repository root:

    python benchmarks/mutation_check.py            # every mutant
    python benchmarks/mutation_check.py -k verify  # the mutants whose name contains "verify"
    python benchmarks/mutation_check.py --list     # list them

The repository's working tree is copied to a temporary folder (``.git``, caches and build
output left out) and every mutant is applied to that copy only, one at a time: the line is
replaced, the mutant's tests run there with ``pytest -x -q`` (the copy's ``lcgp_gtsam`` is
imported, not the installed one), and the original file is restored in a ``finally`` block.
A mutant whose tests still pass "survived": no test pins that threshold or check. The
machine and its load are printed first. The exit code is the
number of survivors (0: every mutant killed).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str  # file, relative to the repository
    old: str  # text that must occur exactly once in the file
    new: str
    tests: tuple[str, ...]  # test files (or node ids) that should kill it


THRESHOLD_TESTS = ("tests/test_thresholds.py",)
HONEST_CHECKS = "tests/test_honest_checks.py"
FOLDER_LOCKS = "tests/test_folder_locks.py"
VERIFIED = "tests/test_verified_folders.py"
MUTANTS = (
    Mutant(
        "planner-separation-halved",
        "lcgp_gtsam/planning/roadmap_search/planner.py",
        "    min_sep = 2.0 * scenario.robot_radius\n",
        "    min_sep = 1.0 * scenario.robot_radius\n",
        (*THRESHOLD_TESTS, "tests/test_planner.py"),
    ),
    Mutant(
        "verify-separation-halved",
        "lcgp_gtsam/planning/trajectory_check.py",
        "    min_sep = 2 * radius\n",
        "    min_sep = 1 * radius\n",
        (*THRESHOLD_TESTS, "tests/test_planner.py"),
    ),
    Mutant(
        "verify-obstacle-clearance-halved",
        "lcgp_gtsam/planning/trajectory_check.py",
        "clearance < radius - CLEARANCE_TOL",
        "clearance < 0.5 * radius - CLEARANCE_TOL",
        (*THRESHOLD_TESTS, "tests/test_planner.py"),
    ),
    Mutant(
        "verify-obstacle-clearance-zero",
        "lcgp_gtsam/planning/trajectory_check.py",
        "clearance < radius - CLEARANCE_TOL",
        "clearance < 0.0 - CLEARANCE_TOL",
        (*THRESHOLD_TESTS, "tests/test_planner.py"),
    ),
    Mutant(
        "verify-position-tolerance-loose",
        "lcgp_gtsam/planning/trajectory_check.py",
        "POSITION_TOL = 1e-6\n",
        "POSITION_TOL = 0.5\n",
        (*THRESHOLD_TESTS, "tests/test_planner.py"),
    ),
    Mutant(
        "schema-separation-halved",
        "lcgp_gtsam/model/schema.py",
        "            min_sep = 2 * scn.robot_radius\n",
        "            min_sep = 1 * scn.robot_radius\n",
        (*THRESHOLD_TESTS, "tests/test_scenario.py", "tests/test_hostile_inputs.py"),
    ),
    Mutant(
        "world-inscribed-discs",
        "lcgp_gtsam/model/world.py",
        "_CIRCUMSCRIBE = 1.0 / math.cos(math.pi / (4 * QUAD_SEGS))\n",
        "_CIRCUMSCRIBE = 1.0\n",
        (*THRESHOLD_TESTS, "tests/test_world_roadmap.py"),
    ),
    Mutant(
        "constraint-strict-e-bound",
        "lcgp_gtsam/model/constraints.py",
        "            ok &= np.asarray(lambda_min) >= beta\n",
        "            ok &= np.asarray(lambda_min) > beta + 1e-3\n",
        (*THRESHOLD_TESTS, "tests/test_estimation_lc.py"),
    ),
    Mutant(
        "lc-bound-margin-negative",
        "lcgp_gtsam/estimation/lc_kernel.py",
        "        margin = margin_rtol * (big + beta)\n",
        "        margin = -0.01 * (big + beta)\n",
        ("tests/test_lc_adversarial.py", "tests/test_estimation_lc.py"),
    ),
    Mutant(
        "lc-bound-mu-dropped",
        "lcgp_gtsam/estimation/lc_kernel.py",
        "                mu_near = max(mu_near, mu[nb[q]])\n",
        "                mu_near = min(mu_near, mu[nb[q]])\n",
        ("tests/test_estimation_lc.py", "tests/test_lc_adversarial.py"),
    ),
    Mutant(
        "grid-cells-narrower-than-the-radius",
        "lcgp_gtsam/estimation/cell_grid.py",
        "    cell = radius * (1.0 + CELL_RTOL)\n",
        "    cell = 0.5 * radius\n",
        ("tests/test_cell_grid.py", "tests/test_estimation_lc.py"),
    ),
    Mutant(
        "lc-update-residual-unchecked",
        "lcgp_gtsam/estimation/lc.py",
        "UPDATE_RTOL = 1e-12\n",
        "UPDATE_RTOL = 1.0\n",
        ("tests/test_lc_adversarial.py", "tests/test_estimation_lc.py"),
    ),
    Mutant(
        "constraint-e-bound-ignored",
        "lcgp_gtsam/model/constraints.py",
        "            ok &= np.asarray(lambda_min) >= beta\n",
        "            ok &= np.asarray(lambda_min) >= 0.5 * beta\n",
        (*THRESHOLD_TESTS, "tests/test_estimation_lc.py", "tests/test_planner.py"),
    ),
    # -- checks that cannot be talked round, verified folders, locks, the compiled LM
    Mutant(
        "verify-roadmap-last-move-skipped",
        "lcgp_gtsam/planning/trajectory_check.py",
        "        for t in range(T - 1):\n            u, v = node[i, t], node[i, t + 1]\n",
        "        for t in range(T - 2):\n            u, v = node[i, t], node[i, t + 1]\n",
        (HONEST_CHECKS,),
    ),
    Mutant(
        "verify-step-bound-tenfold",
        "lcgp_gtsam/planning/trajectory_check.py",
        "    too_long = (length > max_step + POSITION_TOL) & sel[:, None]\n",
        "    too_long = (length > 10 * max_step + POSITION_TOL) & sel[:, None]\n",
        (HONEST_CHECKS,),
    ),
    Mutant(
        "check-trusts-the-planner-field",
        "lcgp_gtsam/planning/trajectory_check.py",
        "    if verified and spec is not None:\n",
        "    if spec is not None:\n",
        (HONEST_CHECKS,),
    ),
    Mutant(
        "lock-of-another-host-taken-over",
        "lcgp_gtsam/_atomic.py",
        "        if host == socket.gethostname() and not _pid_alive(pid):\n",
        "        if not _pid_alive(pid):\n",
        (FOLDER_LOCKS,),
    ),
    Mutant(
        "lock-inside-and-beside-independent",
        "lcgp_gtsam/_atomic.py",
        "        if other is not None:  # a writer of the other kind has the folder\n",
        "        if False:  # a writer of the other kind has the folder\n",
        (FOLDER_LOCKS, f"{VERIFIED}::test_every_writer_honours_both_locks_of_its_folder"),
    ),
    Mutant(
        "output-check-foreign-files-ignored",
        "lcgp_gtsam/io/output_check.py",
        "    if foreign:\n",
        "    if False:\n",
        (f"{VERIFIED}::test_every_writer_refuses_a_folder_holding_a_users_file",),
    ),
    Mutant(
        "study-point-columns-unchecked",
        "lcgp_gtsam/study/runner.py",
        "    if missing or set(row) - {*identity, *METRIC_COLUMNS}:\n",
        "    if False:\n",
        (f"{VERIFIED}::test_a_point_file_that_lost_its_columns_is_computed_again",),
    ),
    Mutant(
        "batched-lm-relative-decrease-of-the-new-error",
        "lcgp_gtsam/montecarlo/batched_kernel.py",
        "        relative = decrease / E_before\n",
        "        relative = decrease / E\n",
        ("tests/test_batched_tolerances.py",),
    ),
)


def copy_repository(dest: Path) -> Path:
    """The working tree (uncommitted edits included) without .git, a venv, caches and build
    output."""
    ignore = shutil.ignore_patterns(
        ".git",
        ".venv",
        "__pycache__",
        "*.egg-info",
        ".hypothesis",
        ".pytest_cache",
        ".mypy_cache",
        ".ruff_cache",
        "build",
        "dist",
    )
    target = dest / "repo"
    shutil.copytree(REPO, target, ignore=ignore)
    return target


def run_tests(
    repo: Path,
    tests: tuple[str, ...],
    timeout: float,
    *,
    deselect: frozenset[str] = frozenset(),
    first_failure: bool = True,
) -> tuple[bool, str, set[str]]:
    """Run ``tests`` in ``repo`` (importing its ``lcgp_gtsam``).

    Returns whether they passed, pytest's last line and the ids of the failed tests.
    """
    present = sorted({t for t in tests if (repo / t.split("::")[0]).exists()})
    if not present:
        return True, "no test file present", set()
    env = {**os.environ, "PYTHONPATH": str(repo), "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = [sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", *present]
    if first_failure:
        cmd.insert(3, "-x")
    for node in sorted(deselect):
        cmd += ["--deselect", node]
    try:
        proc = subprocess.run(
            cmd, cwd=repo, env=env, capture_output=True, text=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        return False, f"timed out after {timeout:g} s (counted as killed)", set()
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    failed = {ln.split()[1] for ln in lines if ln.startswith("FAILED ") and len(ln.split()) > 1}
    tail = next(
        (ln for ln in reversed(lines) if ln.startswith("FAILED ")), lines[-1] if lines else ""
    )
    return proc.returncode == 0, tail, failed


def check_mutant(
    repo: Path, mutant: Mutant, timeout: float, known: frozenset[str] = frozenset()
) -> tuple[str, str]:
    """Apply ``mutant`` to the copy, run its tests, restore the file: (verdict, detail)."""
    path = repo / mutant.path
    original = path.read_text(encoding="utf-8")
    if original.count(mutant.old) != 1:
        return "stale", f"{mutant.old.strip()!r} occurs {original.count(mutant.old)} times"
    try:
        path.write_text(original.replace(mutant.old, mutant.new), encoding="utf-8")
        passed, tail, _ = run_tests(repo, mutant.tests, timeout, deselect=known)
    finally:
        path.write_text(original, encoding="utf-8")
    return ("SURVIVED" if passed else "killed"), tail


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-k", default="", help="only mutants whose name contains this")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per mutant")
    args = parser.parse_args(argv)
    mutants = [m for m in MUTANTS if args.k in m.name]
    if args.list:
        for m in mutants:
            print(f"{m.name}: {m.path}: {m.old.strip()!r} -> {m.new.strip()!r}")
        return 0
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"machine {platform.node()} ({os.cpu_count()} CPUs), load average {load}")
    survivors = []
    with tempfile.TemporaryDirectory(prefix="lcgp-mutation-") as tmp:
        repo = copy_repository(Path(tmp))
        every = tuple({t for m in mutants for t in m.tests})
        _, tail, known = run_tests(repo, every, 3600, first_failure=False)
        print(f"baseline (unmutated copy): {tail}")
        for node in sorted(known):  # these fail without a mutant: left out below
            print(f"  fails without a mutant, deselected: {node}")
        for m in mutants:
            t0 = time.perf_counter()
            verdict, detail = check_mutant(repo, m, args.timeout, frozenset(known))
            print(f"{verdict:8s} {m.name} ({time.perf_counter() - t0:.0f} s): {detail}")
            if verdict != "killed":
                survivors.append(m.name)
    print(f"{len(mutants) - len(survivors)} of {len(mutants)} mutants killed")
    if survivors:
        print("survived: " + ", ".join(survivors))
    return len(survivors)


if __name__ == "__main__":
    sys.exit(main())
