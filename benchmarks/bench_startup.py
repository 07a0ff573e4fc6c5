"""Start-up time of the command line: `lcgp --help`, `lcgp scenarios` and a command's --help.

Each command runs in a fresh interpreter: the wall time of the whole process (best and median
of ``--repeats`` runs) and its CPU time (which depends less on the load), beside the floor of
a bare ``python -c pass`` and of importing the package, measured in the same run. Then the
first `lcgp plan` after an install (an empty kernel cache) against later ones. Prints the
machine and its load, before and after.

Run:  python benchmarks/bench_startup.py [--repeats 15] [--plans 2]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The installed console script beside this interpreter (what a user runs), else ``-m``.
_SCRIPT = Path(sys.executable).with_name("lcgp")
LCGP = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "lcgp_gtsam"]
COMMANDS: dict[str, list[str]] = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "import lcgp_gtsam": [sys.executable, "-c", "import lcgp_gtsam"],
    "lcgp --help": [*LCGP, "--help"],
    "lcgp --version": [*LCGP, "--version"],
    "lcgp plot --help": [*LCGP, "plot", "--help"],
    "lcgp scenarios": [*LCGP, "scenarios"],
}


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_once(argv: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one run of ``argv`` in a new process."""
    cpu, start = _children_cpu(), time.perf_counter()
    done = subprocess.run(argv, capture_output=True, check=False)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed: {done.stderr.decode()[-400:]}")
    return wall, _children_cpu() - cpu


def first_plan(repeats: int) -> None:
    """`lcgp plan case1` with an empty kernel cache (the first plan after an install), then
    with the cache it filled; whether each printed the compile line."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
        rows = []
        for k in range(1 + repeats):
            out = Path(tmp) / f"plan{k}"
            argv = [*LCGP, "plan", "case1", "--out", str(out)]
            cpu, start = _children_cpu(), time.perf_counter()
            done = subprocess.run(argv, capture_output=True, text=True, env=env, check=False)
            wall = time.perf_counter() - start
            if done.returncode != 0:
                raise SystemExit(f"lcgp plan failed: {done.stderr[-400:]}")
            said = "compiling" in done.stderr
            rows.append(
                ("cold cache" if k == 0 else "warm cache", wall, _children_cpu() - cpu, said)
            )
    print(f"{'lcgp plan case1':<20} {'wall s':>7} {'CPU s':>7}  compile line")
    for name, wall, cpu, said in rows:
        print(f"{name:<20} {wall:>7.2f} {cpu:>7.2f}  {'yes' if said else 'no'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument(
        "--plans", type=int, default=2, help="warm plans after the cold one (0: no plans)"
    )
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"
    )
    print(f"lcgp: {' '.join(LCGP)}")
    print(f"load before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for argv in COMMANDS.values():  # warm the file cache and the bytecode
        run_once(argv)
    walls: dict[str, list[float]] = {name: [] for name in COMMANDS}
    cpus: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(args.repeats):  # interleaved, so load changes hit every command alike
        for name, argv in COMMANDS.items():
            wall, cpu = run_once(argv)
            walls[name].append(wall)
            cpus[name].append(cpu)
    print(f"{'command':<20} {'wall best s':>11} {'wall median s':>13} {'CPU median s':>12}")
    for name in COMMANDS:
        wall, cpu = walls[name], cpus[name]
        print(
            f"{name:<20} {min(wall):>11.3f} {statistics.median(wall):>13.3f} "
            f"{statistics.median(cpu):>12.3f}"
        )
    if args.plans:
        first_plan(args.plans)
    print(f"load after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
