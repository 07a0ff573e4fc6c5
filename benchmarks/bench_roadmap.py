"""Benchmark: time to build the world and the Halton roadmap for every bundled scenario.

Target: the case-5 roadmap in under 0.2 s on a 2-core machine.
Run: python evaluation/bench_roadmap.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from lcgp_gtsam.model.roadmap import build_roadmap
from lcgp_gtsam.model.scenario import load_scenario
from lcgp_gtsam.model.world import World

DATA = Path(__file__).resolve().parent.parent / "data" / "scenarios"
TARGET_S = 0.2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print(
        f"{'scenario':<34} {'nodes':>6} {'edges':>6} {'world s':>8} {'roadmap s':>9} "
        f"{'vs target':>9}"
    )
    for path in sorted(DATA.glob("*.yaml")):
        scn = load_scenario(path)
        best_w = best_r = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            world = World.from_scenario(scn)
            t1 = time.perf_counter()
            rm = build_roadmap(scn, world)
            t2 = time.perf_counter()
            best_w, best_r = min(best_w, t1 - t0), min(best_r, t2 - t1)
        total = best_w + best_r
        print(
            f"{scn.name:<34} {rm.num_nodes:>6} {rm.num_edges:>6} {best_w:>8.3f} "
            f"{best_r:>9.3f} {total / TARGET_S:>8.2f}x"
        )
    print(f"(best of {args.repeat}; 'vs target' = (world + roadmap) / {TARGET_S} s)")


if __name__ == "__main__":
    main()
