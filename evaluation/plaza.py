"""Real-data validation: localize GTSAM's Plaza 1 / Plaza 2 UWB datasets, batch and ISAM2.

Runs :func:`lcgp_gtsam.datasets.localize_dataset` for every dataset and method given, writes one
result folder per run (``OUT/<dataset>-<method>/``: estimates.csv, summary.json,
trajectory.png) and prints a markdown table of the RMSE against the ground truth, the
dead-reckoning RMSE, the estimated range scale and beacon offsets, and the run time with the
machine's load average.

    python evaluation/plaza.py --out results/plaza
    python evaluation/plaza.py --out results/plaza --datasets plaza1 --methods batch
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from lcgp_gtsam.datasets import PLAZA_DATASETS, localize_dataset
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.range_slam import SLAM_METHODS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="parent folder of the result folders")
    p.add_argument("--datasets", nargs="+", default=list(PLAZA_DATASETS), choices=PLAZA_DATASETS)
    p.add_argument("--methods", nargs="+", default=list(SLAM_METHODS), choices=SLAM_METHODS)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    rows = []
    try:
        for name in args.datasets:
            for method in args.methods:
                s = localize_dataset(
                    name, args.out / f"{name}-{method}", progress=not args.quiet, method=method
                )
                load = os.getloadavg()[0]
                biases = ", ".join(f"{k}: {v:+.2f}" for k, v in s["beacon_bias_m"].items())
                rows.append(
                    f"| {name} | {method} | {s['rmse_m']:.3f} | {s['filtered_rmse_m']:.3f} "
                    f"| {s['dead_reckoning_rmse_m']:.3f} | {s['range_scale']:.4f} | {biases} "
                    f"| {s['range_sigma_m']:.3f} | {s['seconds']:.1f} | {load:.1f} |"
                )
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(
        "| dataset | method | RMSE m | filtered RMSE m | dead reckoning RMSE m | range scale "
        "| beacon offsets m | range sigma m | seconds | load |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
