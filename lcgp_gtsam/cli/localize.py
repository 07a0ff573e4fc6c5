"""``lcgp localize`` (a range log -> estimates) and ``lcgp simulate-ranges`` (a plan -> a log).

``lcgp localize --scenario S --ranges R.csv [--anchors A.csv] --out DIR ...`` localizes the team
with :func:`lcgp_gtsam.estimation.log_localization.localize_log` and writes the localization
folder (:mod:`lcgp_gtsam.io.localization_dir`: estimates.csv, a copy of the scenario,
summary.json) atomically. ``--truth T.csv`` is only compared with (RMSE and CRLB in
the summary). ``--dataset NAME --out DIR`` runs a bundled real dataset instead
(:func:`lcgp_gtsam.datasets.localize_dataset`).

``lcgp simulate-ranges PLAN_DIR --out DIR [--seed K] [noise options]`` writes the range log a
team following the plan would record: ``ranges.csv``, ``anchors.csv``, ``truth.csv``, a copy
of ``scenario.yaml`` and ``summary.json`` (:mod:`lcgp_gtsam.io.range_log_dir`). Formats:
docs/formats.md, "Range logs".
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from lcgp_gtsam.cli.main import SCENARIO_HELP, command
from lcgp_gtsam.errors import InputError


def _finite(value: float, flag: str, *, positive: bool = False) -> float:
    if not math.isfinite(value) or (positive and value <= 0):
        raise InputError(flag, f"must be a {'positive' if positive else 'finite'} number")
    return value


# -- lcgp localize -----------------------------------------------------------------------------


def _localize_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", help=SCENARIO_HELP)
    p.add_argument("--ranges", help="ranges.csv: t,robot_a,robot_b,range[,sigma]")
    p.add_argument(
        "--anchors",
        help="anchors.csv: robot,t,x,y[,z] (default: static anchors at their scenario starts)",
    )
    p.add_argument("--out", required=True, help="output folder (estimates.csv, summary.json)")
    p.add_argument(
        "--force",
        action="store_true",
        help="write into OUT even when it holds files this command did not write (its own "
        "files are replaced, the others left); without it such a folder is refused",
    )
    p.add_argument(
        "--init",
        default="previous",
        help="LM start: previous (default: the previous timestep's estimate), starts (the "
        "scenario starts) or a trajectory CSV robot,t,x,y[,z]",
    )
    p.add_argument(
        "--robust",
        choices=["none", "huber", "cauchy", "tukey", "gnc"],
        default=None,
        help="robust kernel of the range factors, or gnc: graduated non-convexity from several "
        "hypotheses (snapshot only; the recommended robust snapshot choice)",
    )
    p.add_argument(
        "--gnc-loss",
        choices=["tls", "gm"],
        default="tls",
        help="--robust gnc: truncated least squares (default) or Geman-McClure",
    )
    p.add_argument(
        "--robust-k", type=float, default=None, help="kernel constant in sigmas (default: 95%%)"
    )
    p.add_argument("--bias", type=float, default=None, help="known range bias (m), subtracted")
    p.add_argument("--estimate-bias", choices=["none", "per_anchor", "per_robot"], default=None)
    p.add_argument("--sigma", type=float, default=None, help="range sigma the estimator assumes")
    p.add_argument(
        "--estimator",
        choices=["snapshot", "smoothing", "isam2"],
        default=None,
        help="snapshot (default for a log), smoothing (default for --pyfg and --dataset) or "
        "isam2 (online)",
    )
    p.add_argument(
        "--odometry",
        help="odometry.csv: robot,t,dx,dy[,dz] or robot,t,distance,heading_change "
        "(smoothing/isam2)",
    )
    p.add_argument("--odometry-sigma", type=float, default=0.1, help="odometry std (m/step)")
    p.add_argument(
        "--odometry-heading-sigma",
        type=float,
        default=0.05,
        help="unicycle odometry: heading change std (rad/step, default 0.05)",
    )
    p.add_argument("--truth", help="truth.csv robot,t,x,y[,z]: only compared with")
    p.add_argument(
        "--dataset",
        help="a bundled real data set instead of a log (plaza1, plaza2, goats15, goats16)",
    )
    p.add_argument(
        "--pyfg", help="a PyFactorGraph .pyfg file (poses, odometry, ranges) to localize"
    )
    p.add_argument(
        "--start",
        choices=["auto", "file", "ranges"],
        default="auto",
        help="--pyfg: where each robot starts: its first pose vertex (file), fitted to its "
        "beacon ranges (ranges) or auto (ranges when the vertices are only dead reckoning)",
    )
    p.add_argument(
        "--estimate-scale",
        action="store_true",
        help="--pyfg: estimate one scale shared by every range to a beacon (a mis-set "
        "propagation speed or clock), with --estimate-bias per_anchor the calibration of Plaza",
    )


def _robust_k(value: float) -> float:
    from lcgp_gtsam.model.noise import check_robust_k

    return check_robust_k(value, "--robust-k")


def _range_model(args: argparse.Namespace, scenario: Any) -> Any:
    model = scenario.range_model
    changes: dict[str, Any] = {}
    if args.robust is not None and args.robust != "gnc":
        changes["robust"] = args.robust
    elif args.robust == "gnc":
        changes["robust"] = "none"
    if args.robust_k is not None:
        changes["robust_k"] = _robust_k(args.robust_k)
    if args.bias is not None:
        changes["bias"] = _finite(args.bias, "--bias")
    if args.estimate_bias is not None:
        changes["estimate_bias"] = args.estimate_bias
    if args.sigma is not None:
        changes["sigma"] = _finite(args.sigma, "--sigma", positive=True)
    return replace(model, **changes) if changes else model


def _print_summary(what: str, out: str, summary: dict[str, Any]) -> None:
    print(f"{what}: estimates in {out}")
    for key in (
        "rmse_m",
        "rmse_aligned_m",
        "dead_reckoning_rmse_m",
        "range_residual_rms_m",
        "range_residual_inlier_rms_m",
    ):
        if isinstance(summary.get(key), float):
            print(f"  {key}: {summary[key]:.3f}")
    if isinstance(summary.get("range_outliers"), int):
        print(f"  range_outliers: {summary['range_outliers']} (beyond 3 sigma)")


#: Options of a range log (flag attribute: its default) that a .pyfg file or a data set does
#: not take: given with --pyfg or --dataset they are refused, never silently ignored.
_LOG_ONLY: dict[str, object] = {
    "anchors": None,
    "init": "previous",
    "bias": None,
    "sigma": None,
    "odometry": None,
    "odometry_sigma": 0.1,
    "odometry_heading_sigma": 0.05,
    "truth": None,
    "gnc_loss": "tls",
}
#: Options of --pyfg that a bundled data set does not take (it has its own estimator settings).
_PYFG_ONLY: dict[str, object] = {
    "robust": None,
    "robust_k": None,
    "estimate_bias": None,
    "start": "auto",
    "estimate_scale": False,
}


def _refuse_unused(args: argparse.Namespace, flags: dict[str, object], what: str) -> None:
    for name, default in flags.items():
        if getattr(args, name, default) != default:
            flag = "--" + name.replace("_", "-")
            raise InputError(flag, f"not taken with {what} (it applies to a range log only)")


def _dataset(args: argparse.Namespace) -> int:
    from lcgp_gtsam.datasets.catalog import dataset

    _refuse_unused(args, _LOG_ONLY, "--dataset")
    for name, default in _PYFG_ONLY.items():
        if getattr(args, name, default) != default:
            flag = "--" + name.replace("_", "-")
            raise InputError(flag, "not taken with --dataset (a data set has its own settings)")

    spec = dataset(args.dataset)
    if args.force:
        raise InputError("--force", "not taken with --dataset: give a new or empty --out folder")
    summary = spec.localize(Path(args.out), args.estimator, args.progress)
    _print_summary(f"dataset {spec.name}", args.out, summary)
    return 0


def _pyfg(args: argparse.Namespace) -> int:
    from lcgp_gtsam.datasets.pyfg_localization import localize_pyfg
    from lcgp_gtsam.estimation.pose_range_smoother import PoseRangeSettings

    if args.estimator == "snapshot":
        raise InputError("--estimator", "--pyfg takes smoothing or isam2")
    _refuse_unused(args, _LOG_ONLY, "--pyfg")
    from lcgp_gtsam.io.localization_dir import KIND, check_output

    out = Path(args.out)
    check_output(out, (KIND,), force=args.force)
    robust = "huber" if args.robust is None else args.robust
    k = None if args.robust_k is None else _robust_k(args.robust_k)
    if args.estimate_bias == "per_robot":
        raise InputError("--estimate-bias", "--pyfg estimates per_anchor (per beacon) biases only")
    settings = PoseRangeSettings(
        method="isam2" if args.estimator == "isam2" else "batch",
        robust=robust,
        robust_k=k,
        start=args.start,
        beacon_bias=args.estimate_bias == "per_anchor",
        range_scale=args.estimate_scale,
    )
    _, summary, _ = localize_pyfg(
        args.pyfg, out, settings=settings, progress=args.progress, force=args.force
    )
    records = summary["records"]
    print(
        f"{args.pyfg}: {records['poses']} poses of {len(summary['robots'])} robot(s), "
        f"{records['ranges']} ranges ({summary['estimator']['method']})"
    )
    unused = summary["unused_records"]["relative_positions"]
    if records["relative_positions"]:
        used = records["relative_positions"] - unused
        print(
            f"  {records['relative_positions']} EDGE_SE2_XY/SE3_XYZ records: {used} used, "
            f"{unused} not used"
        )
    _print_summary(str(args.pyfg), args.out, summary)
    return 0


@command("localize", "localize a team from a range log (estimates.csv)", _localize_args)
def cmd_localize(args: argparse.Namespace) -> int:
    if args.dataset is not None or args.pyfg is not None:
        if args.ranges or args.scenario or (args.dataset and args.pyfg):
            raise InputError(
                "--dataset" if args.dataset else "--pyfg",
                "give --dataset or --pyfg alone, or --scenario and --ranges",
            )
        return _dataset(args) if args.dataset is not None else _pyfg(args)
    for name, default in (("start", "auto"), ("estimate_scale", False)):
        if getattr(args, name) != default:
            flag = "--" + name.replace("_", "-")
            raise InputError(flag, "only with --pyfg")
    if not args.scenario:
        raise InputError("--scenario", "required (or --dataset or --pyfg)")
    if not args.ranges:
        raise InputError("--ranges", "required (or --dataset or --pyfg)")
    args.estimator = args.estimator or "snapshot"
    from lcgp_gtsam.cli.plan import scenario_text
    from lcgp_gtsam.estimation.log_localization import localize_log
    from lcgp_gtsam.io.localization_dir import (
        ESTIMATES,
        KIND,
        check_output,
        write_localization,
    )
    from lcgp_gtsam.io.log_csv import read_log_csv
    from lcgp_gtsam.io.provenance import input_files, provenance, text_sha256
    from lcgp_gtsam.model.scenario import load_scenario

    out = Path(args.out)
    check_output(out, (KIND,), force=args.force)
    scenario = load_scenario(args.scenario)
    model = _range_model(args, scenario)
    sigma = _finite(args.odometry_sigma, "--odometry-sigma", positive=True)
    heading_sigma = _finite(args.odometry_heading_sigma, "--odometry-heading-sigma", positive=True)
    inputs: dict[str, Path] = {"ranges": Path(args.ranges)}
    ranges = read_log_csv(args.ranges, ("robot_a", "robot_b"))
    anchors = None
    if args.anchors:
        inputs["anchors"] = Path(args.anchors)
        anchors = read_log_csv(args.anchors)
    odometry = None
    if args.odometry:
        inputs["odometry"] = Path(args.odometry)
        odometry = read_log_csv(args.odometry)
    truth = None
    if args.truth:
        inputs["truth"] = Path(args.truth)
        truth = read_log_csv(args.truth)
    init: Any = args.init
    if init not in ("previous", "starts"):
        inputs["init"] = Path(init)
        init = read_log_csv(init)
    if args.robust == "gnc" and args.estimator != "snapshot":
        raise InputError("--robust", "gnc solves snapshots (use huber with smoothing or isam2)")
    result = localize_log(
        scenario,
        ranges,
        anchors,
        init=init,
        range_model=model,
        estimator=args.estimator,
        odometry=odometry,
        odometry_sigma=sigma,
        odometry_heading_sigma=heading_sigma,
        truth=truth,
        progress=args.progress,
        snapshot_method="gnc" if args.robust == "gnc" else "lm",
        gnc_loss=args.gnc_loss,
    )
    summary = {
        "scenario": scenario.name,
        "scenario_sha256": text_sha256(scenario.to_yaml()),
        **result.summary,
        **provenance(
            inputs=input_files(inputs),
            settings={
                "init": str(args.init),
                "odometry_sigma": sigma,
                "odometry_heading_sigma": heading_sigma,
            },
        ),
    }
    write_localization(
        out,
        estimates=result.estimates,
        scenario_text=scenario_text(args.scenario) or scenario.to_yaml(),
        source="range-log",
        summary=summary,
        force=args.force,
    )
    s = result.summary
    print(
        f"{scenario.name}: {s['timesteps']} timesteps, {s['ranges']} ranges, "
        f"{s['localized']} robot positions localized ({args.estimator}) -> {out / ESTIMATES}"
    )
    if s.get("ranges_rejected_anchor_contradiction"):
        print(
            f"  {s['ranges_rejected_anchor_contradiction']} range(s) between anchors not used "
            "(they contradict the anchors' known positions)"
        )
    if "rmse_m" in s:
        print(
            f"  RMS error {s['rmse_m']:.3f} m, {s['crlb_kind']} CRLB {s['crlb_rms_m']:.3f} m "
            f"(ratio {s['rmse_over_crlb']:.2f}) over {s['errors_compared']} positions"
        )
        if "nees" in s and s["nees"]["n"]:
            ne = s["nees"]
            print(
                f"  NEES / d {ne['over_d']:.2f} (95% CI {ne['ci95_low'] / ne['d']:.2f}-"
                f"{ne['ci95_high'] / ne['d']:.2f}; consistent: 1), {100 * ne['inside_95']:.0f}% "
                f"inside the 95% chi-square bounds"
            )
        if "crlb_snapshot_rms_m" in s:
            print(
                f"  snapshot CRLB {s['crlb_snapshot_rms_m']:.3f} m "
                f"(ratio {s['rmse_over_snapshot_crlb']:.2f}; without the odometry information)"
            )
    if "estimated_bias_m" in s:
        shown = ", ".join(f"{k} {v:+.3f}" for k, v in s["estimated_bias_m"].items())
        print(f"  estimated biases (m): {shown}")
    return 0


# -- lcgp simulate-ranges ----------------------------------------------------------------------


def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan_dir", help="plan directory (scenario.yaml + trajectories.csv)")
    p.add_argument("--out", required=True, help="output folder of the range log")
    p.add_argument(
        "--force",
        action="store_true",
        help="write into OUT even when it holds files this command did not write (its own "
        "files are replaced, the others left); without it such a folder is refused",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.add_argument("--sigma", type=float, default=None, help="range sigma (default: scenario)")
    p.add_argument("--bias", type=float, default=None, help="constant range bias (m)")
    p.add_argument("--outlier-rate", type=float, default=None, help="probability of an outlier")
    p.add_argument("--outlier-low", type=float, default=None, help="outlier jump low (m)")
    p.add_argument("--outlier-high", type=float, default=None, help="outlier jump high (m)")
    p.add_argument("--nlos-bias", type=float, default=None, help="added to ranges through walls")
    p.add_argument("--nlos-sigma-scale", type=float, default=None, help="sigma factor, NLOS")
    p.add_argument(
        "--odometry-sigma",
        type=float,
        default=None,
        help="also write odometry.csv: true displacements + N(0, S^2) per axis",
    )
    p.add_argument(
        "--odometry-form",
        choices=["world", "unicycle"],
        default="world",
        help="odometry.csv as world-frame dx,dy[,dz] (default) or unicycle "
        "distance,heading_change (2-D; distance + N(0, S^2))",
    )
    p.add_argument(
        "--odometry-heading-sigma",
        type=float,
        default=0.05,
        help="unicycle odometry: heading change noise std (rad/step, default 0.05)",
    )


@command("simulate-ranges", "write the range log a plan's team would record", _simulate_args)
def cmd_simulate_ranges(args: argparse.Namespace) -> int:
    import numpy as np

    from lcgp_gtsam.io.plan_dir import SCENARIO, TRAJECTORIES, load_plan_dir
    from lcgp_gtsam.io.provenance import file_sha256, input_files, provenance
    from lcgp_gtsam.io.range_log_dir import check_range_log_target, write_range_log
    from lcgp_gtsam.model.noise import RangeNoise
    from lcgp_gtsam.montecarlo.range_log_simulation import simulate_odometry_log, simulate_range_log

    out = Path(args.out)
    check_range_log_target(out, force=args.force)
    if args.seed < 0:
        raise InputError("--seed", f"must be a non-negative integer, got {args.seed}")
    scenario, traj, _ = load_plan_dir(args.plan_dir)
    fields = {
        "sigma": args.sigma,
        "bias": args.bias,
        "outlier_rate": args.outlier_rate,
        "outlier_low": args.outlier_low,
        "outlier_high": args.outlier_high,
        "nlos_bias": args.nlos_bias,
        "nlos_sigma_scale": args.nlos_sigma_scale,
    }
    changes = {k: v for k, v in fields.items() if v is not None}
    for k, v in changes.items():
        _finite(v, "--" + k.replace("_", "-"))
    noise = replace(scenario.noise, **changes) if changes else scenario.noise
    if not isinstance(noise, RangeNoise):  # pragma: no cover - replace keeps the type
        raise InputError("noise", "not a RangeNoise")
    ranges, anchors, truth = simulate_range_log(
        scenario, np.transpose(traj, (1, 0, 2)), args.seed, noise
    )
    odometry = None
    if args.odometry_sigma is not None:
        odo_sigma = _finite(args.odometry_sigma, "--odometry-sigma")
        if odo_sigma < 0:
            raise InputError("--odometry-sigma", f"must be >= 0, got {odo_sigma:g}")
        heading_sigma = _finite(args.odometry_heading_sigma, "--odometry-heading-sigma")
        if heading_sigma < 0:
            raise InputError("--odometry-heading-sigma", f"must be >= 0, got {heading_sigma:g}")
        odometry = simulate_odometry_log(
            scenario,
            np.transpose(traj, (1, 0, 2)),
            args.seed,
            odo_sigma,
            form=args.odometry_form,
            heading_sigma=heading_sigma,
        )
    plan_dir = Path(args.plan_dir)
    summary = {
        "scenario": scenario.name,
        "plan_dir": str(plan_dir),
        "trajectories_sha256": file_sha256(plan_dir / TRAJECTORIES),
        "seed": args.seed,
        "noise": noise.to_dict(),
        "timesteps": int(traj.shape[1]),
        "ranges": len(ranges),
        "odometry_sigma": args.odometry_sigma,
        "odometry_form": args.odometry_form,
        "odometry_heading_sigma": (
            args.odometry_heading_sigma if args.odometry_form == "unicycle" else None
        ),
        **provenance(
            inputs=input_files(
                {"scenario": plan_dir / SCENARIO, "trajectories": plan_dir / TRAJECTORIES}
            ),
            settings={"seed": args.seed, "noise": noise.to_dict()},
        ),
    }
    write_range_log(
        out,
        ranges=ranges,
        anchors=anchors,
        truth=truth,
        odometry=odometry,
        scenario_text=(plan_dir / SCENARIO).read_text(encoding="utf-8"),
        summary=summary,
        force=args.force,
    )
    print(
        f"{scenario.name}: {len(ranges)} ranges over {traj.shape[1]} timesteps (seed "
        f"{args.seed}) -> {out}"
    )
    return 0
