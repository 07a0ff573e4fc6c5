"""``lcgp localize`` (a range log -> estimates) and ``lcgp simulate-ranges`` (a plan -> a log).

``lcgp localize --scenario S --ranges R.csv [--anchors A.csv] --out DIR ...`` localizes the team
with :func:`lcgp_gtsam.estimation.log_localization.localize_log` and writes ``DIR/estimates.csv``
and ``DIR/summary.json`` atomically. ``--truth T.csv`` is only compared with (RMSE and CRLB in
the summary). ``--dataset NAME --out DIR`` runs a bundled real dataset instead
(:func:`lcgp_gtsam.datasets.localize_dataset`).

``lcgp simulate-ranges PLAN_DIR --out DIR [--seed K] [noise options]`` writes the range log a
team following the plan would record: ``ranges.csv``, ``anchors.csv``, ``truth.csv``, a copy
of ``scenario.yaml`` and ``summary.json``. Formats: docs/formats.md, "Range logs".
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import platform
from dataclasses import replace
from importlib import metadata
from pathlib import Path
from typing import Any

from lcgp_gtsam.cli.main import SCENARIO_HELP, command
from lcgp_gtsam.errors import InputError

LOCALIZE_KIND = "lcgp-localize"
RANGE_LOG_KIND = "lcgp-range-log"
SUMMARY = "summary.json"
ESTIMATES = "estimates.csv"


def _versions() -> dict[str, str | None]:
    from lcgp_gtsam._version import __version__

    out: dict[str, str | None] = {"python": platform.python_version(), "lcgp_gtsam": __version__}
    for name in ("gtsam", "numpy", "scipy", "pandas"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _strict(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    return value


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_out(out: Path, kind: str, flag: str = "--out") -> None:
    """Refuse an output folder that exists, is not empty and was not written by ``kind``."""
    if not out.exists():
        return
    if not out.is_dir():
        raise InputError(flag, f"{out} exists and is not a folder")
    names = {p.name for p in out.iterdir()}
    if not names:
        return
    try:
        prev = json.loads((out / SUMMARY).read_text())
    except (OSError, ValueError):
        prev = None
    if not (isinstance(prev, dict) and prev.get("kind") == kind):
        raise InputError(
            flag,
            f"{out} exists and was not written by this command (no {SUMMARY} of kind "
            f"{kind!r}); give a new or empty folder, so that nothing unrelated is replaced",
        )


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
    p.add_argument("--estimator", choices=["snapshot", "smoothing", "isam2"], default="snapshot")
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
    p.add_argument("--dataset", help="a bundled real dataset instead of a log (plaza1, plaza2)")


def _range_model(args: argparse.Namespace, scenario: Any) -> Any:
    model = scenario.range_model
    changes: dict[str, Any] = {}
    if args.robust is not None and args.robust != "gnc":
        changes["robust"] = args.robust
    elif args.robust == "gnc":
        changes["robust"] = "none"
    if args.robust_k is not None:
        changes["robust_k"] = _finite(args.robust_k, "--robust-k", positive=True)
    if args.bias is not None:
        changes["bias"] = _finite(args.bias, "--bias")
    if args.estimate_bias is not None:
        changes["estimate_bias"] = args.estimate_bias
    if args.sigma is not None:
        changes["sigma"] = _finite(args.sigma, "--sigma", positive=True)
    return replace(model, **changes) if changes else model


def _dataset(args: argparse.Namespace) -> int:
    try:
        from lcgp_gtsam.datasets import localize_dataset
    except ImportError:
        raise InputError("--dataset", "the bundled datasets are not installed") from None
    summary = localize_dataset(args.dataset, Path(args.out), progress=args.progress)
    print(f"dataset {args.dataset}: estimates in {args.out}")
    for key in ("rmse_m", "dead_reckoning_rmse_m"):
        if key in summary:
            print(f"  {key}: {summary[key]:.3f}")
    return 0


@command("localize", "localize a team from a range log (estimates.csv)", _localize_args)
def cmd_localize(args: argparse.Namespace) -> int:
    if args.dataset is not None:
        if args.ranges or args.scenario:
            raise InputError("--dataset", "give --dataset alone, or --scenario and --ranges")
        return _dataset(args)
    if not args.scenario:
        raise InputError("--scenario", "required (or --dataset)")
    if not args.ranges:
        raise InputError("--ranges", "required (or --dataset)")
    from lcgp_gtsam._atomic import replace_dir
    from lcgp_gtsam.estimation.log_localization import localize_log
    from lcgp_gtsam.io.log_csv import read_log_csv
    from lcgp_gtsam.model.scenario import load_scenario

    out = Path(args.out)
    _check_out(out, LOCALIZE_KIND)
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
        "kind": LOCALIZE_KIND,
        "scenario": scenario.name,
        "scenario_sha256": hashlib.sha256(scenario.to_yaml().encode()).hexdigest(),
        "inputs": {k: {"path": str(p), "sha256": _sha256(p)} for k, p in inputs.items()},
        "settings": {
            "init": str(args.init),
            "odometry_sigma": sigma,
            "odometry_heading_sigma": heading_sigma,
        },
        **result.summary,
        "versions": _versions(),
    }
    text = result.estimates.to_csv(index=False)

    def build(tmp: Path) -> None:
        (tmp / ESTIMATES).write_text(text)
        (tmp / SUMMARY).write_text(json.dumps(_strict(summary), indent=2, allow_nan=False) + "\n")

    replace_dir(out, build)
    s = result.summary
    print(
        f"{scenario.name}: {s['timesteps']} timesteps, {s['ranges']} ranges, "
        f"{s['localized']} robot positions localized ({args.estimator}) -> {out / ESTIMATES}"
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

    from lcgp_gtsam._atomic import replace_dir
    from lcgp_gtsam.io.plan_dir import load_plan_dir
    from lcgp_gtsam.model.noise import RangeNoise
    from lcgp_gtsam.model.scenario import noise_to_dict
    from lcgp_gtsam.montecarlo.range_log_simulation import simulate_odometry_log, simulate_range_log

    out = Path(args.out)
    _check_out(out, RANGE_LOG_KIND)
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
        "kind": RANGE_LOG_KIND,
        "scenario": scenario.name,
        "plan_dir": str(plan_dir),
        "trajectories_sha256": _sha256(plan_dir / "trajectories.csv"),
        "seed": args.seed,
        "noise": noise_to_dict(noise),
        "timesteps": int(traj.shape[1]),
        "ranges": len(ranges),
        "odometry_sigma": args.odometry_sigma,
        "odometry_form": args.odometry_form,
        "odometry_heading_sigma": (
            args.odometry_heading_sigma if args.odometry_form == "unicycle" else None
        ),
        "versions": _versions(),
    }
    scenario_text = (plan_dir / "scenario.yaml").read_text()

    def build(tmp: Path) -> None:
        ranges.to_csv(tmp / "ranges.csv", index=False)
        anchors.to_csv(tmp / "anchors.csv", index=False)
        truth.to_csv(tmp / "truth.csv", index=False)
        if odometry is not None:
            odometry.to_csv(tmp / "odometry.csv", index=False)
        (tmp / "scenario.yaml").write_text(scenario_text)
        (tmp / SUMMARY).write_text(json.dumps(_strict(summary), indent=2, allow_nan=False) + "\n")

    replace_dir(out, build)
    print(
        f"{scenario.name}: {len(ranges)} ranges over {traj.shape[1]} timesteps (seed "
        f"{args.seed}) -> {out}"
    )
    return 0
