"""``lcgp execute``: closed-loop runs of a plan, the team following it from its own estimates.

    lcgp execute PLAN_DIR --runs N --out DIR [--seed S] [--estimator snapshot|isam2]
                 [--odometry-sigma S] [--isam2-window K|all] [--motion-noise S]
                 [--controller waypoint|tracking] [--gain G] [--workers N] [--dask ADDR]
                 [--resume] [--replan-every K] [--replan-on-deviation D]

Numbers are parsed here, so a bad value is one ``error: ...`` line with exit code 2. Ctrl-C
stops the runs with exit code 130; the chunks finished until then stay in DIR/chunks for
``--resume``. The folder's files are described in :mod:`lcgp_gtsam.io.execution_dir`.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from lcgp_gtsam.cli.main import command
from lcgp_gtsam.errors import InputError

#: execute()'s parameters and the options that set them (to name the option in errors).
_OPTIONS = {
    "runs": "--runs",
    "seed": "--seed",
    "estimator": "--estimator",
    "odometry_sigma": "--odometry-sigma",
    "motion_noise": "--motion-noise",
    "workers": "--workers",
    "dask": "--dask",
    "replan_every": "--replan-every",
    "replan_on_deviation": "--replan-on-deviation",
    "controller": "--controller",
    "gain": "--gain",
    "isam2_window": "--isam2-window",
}


def _execute_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan_dir", metavar="PLAN_DIR", help="plan directory, as `lcgp plan` writes")
    p.add_argument("--out", required=True, metavar="DIR", help="execution folder to write")
    p.add_argument("--runs", default="10", help="closed-loop runs (default 10)")
    p.add_argument("--seed", default="0", help="seed of numpy SeedSequence (default 0)")
    p.add_argument(
        "--estimator",
        default="snapshot",
        metavar="snapshot|isam2",
        help="the team's estimator: snapshot (default: per-timestep MAP from the "
        "dead-reckoned prediction) or isam2 (ISAM2 with simulated odometry)",
    )
    p.add_argument(
        "--odometry-sigma",
        default="0.1",
        metavar="S",
        help="std (m) per axis per step of the odometry of --estimator isam2 (default 0.1)",
    )
    p.add_argument(
        "--motion-noise",
        default="0.05",
        metavar="S",
        help="std (m) per axis per step of every non-anchor's motion (default 0.05)",
    )
    p.add_argument(
        "--controller",
        default="waypoint",
        metavar="waypoint|tracking",
        help="waypoint (default: move from the estimate to the next waypoint) or tracking "
        "(the planned step plus --gain times the estimated deviation from the plan); at most "
        "the roadmap's max_edge per step",
    )
    p.add_argument(
        "--gain",
        metavar="G",
        help="gain in (0, 1] of --controller tracking (default: the gain a --risk plan's "
        "margins assume, else the best gain for the plan's median CRLB sigma with snapshot, "
        "1 with isam2)",
    )
    p.add_argument(
        "--isam2-window",
        metavar="K|all",
        help="timesteps of the past --estimator isam2 keeps (older ones are marginalized; "
        "default 10; all: the whole history)",
    )
    p.add_argument("--workers", default="1", help="local worker processes (default 1)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true", help="keep the runs already in DIR/chunks")
    p.add_argument(
        "--force",
        action="store_true",
        help="write into DIR even when it holds files lcgp execute did not write (they are "
        "left, or replaced where the names match); without it such a folder is refused",
    )
    p.add_argument(
        "--replan-every",
        metavar="K",
        help="replan the remaining motion from the current estimates every K timesteps",
    )
    p.add_argument(
        "--replan-on-deviation",
        metavar="D",
        help="replan when a robot's estimate is more than D m from its planned position",
    )


def _int(text: str, option: str, minimum: int) -> int:
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise InputError(option, f"expected an integer, got {text!r}") from None
    if value < minimum:
        raise InputError(option, f"must be at least {minimum}, got {value}")
    return value


def _float(text: str, option: str, *, positive: bool) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(option, f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        kind = "a positive" if positive else "a non-negative"
        raise InputError(option, f"must be {kind} finite number, got {text!r}")
    return value


def plan_fingerprint_of(plan_dir: Path, scenario: Any, meta: dict[str, Any]) -> str:
    """plan.json's fingerprint when the folder's files reproduce it, else that of the files."""
    from lcgp_gtsam.io.plan_dir import TRAJECTORIES, folder_fingerprint
    from lcgp_gtsam.model.fingerprint import fingerprint_of_text

    stored = meta.get("fingerprint")
    if isinstance(stored, str) and folder_fingerprint(plan_dir, scenario, meta) == stored:
        return stored
    return fingerprint_of_text((plan_dir / TRAJECTORIES).read_bytes(), scenario, None, None)


def replan_settings(meta: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """The planner and options a replan uses: those plan.json records."""
    planner = meta.get("planner")
    options = meta.get("options")
    options = dict(options) if isinstance(options, dict) else {}
    rules = meta.get("rules")
    if isinstance(rules, str) and rules != "default":
        options["rules"] = rules
    release = meta.get("anchor_release_timesteps")
    if options.get("anchor_release") == "auto" and isinstance(release, int):
        options["anchor_release"] = release  # what "auto" gave the plan
    return (planner if isinstance(planner, str) else "lcgp"), options


@command(
    "execute",
    "closed-loop runs of a plan: the team follows it from its own estimates; collisions, "
    "intrusions and the LC measured at the true positions",
    _execute_args,
)
def cmd_execute(args: argparse.Namespace) -> int:
    from lcgp_gtsam.io import folders
    from lcgp_gtsam.io.execution_dir import CHUNK_DIR, execute_into
    from lcgp_gtsam.io.plan_dir import load_plan_dir

    options: dict[str, Any] = {
        "runs": _int(args.runs, "--runs", 1),
        "seed": _int(args.seed, "--seed", 0),
        "workers": _int(args.workers, "--workers", 1),
        "odometry_sigma": _float(args.odometry_sigma, "--odometry-sigma", positive=True),
        "motion_noise": _float(args.motion_noise, "--motion-noise", positive=False),
        "estimator": args.estimator,
        "controller": args.controller,
        "dask": args.dask,
    }
    if args.isam2_window is not None:
        options["isam2_window"] = (
            None if args.isam2_window == "all" else _int(args.isam2_window, "--isam2-window", 1)
        )
    if args.gain is not None:
        options["gain"] = _float(args.gain, "--gain", positive=True)
    if args.replan_every is not None:
        options["replan_every"] = _int(args.replan_every, "--replan-every", 1)
    if args.replan_on_deviation is not None:
        options["replan_on_deviation"] = _float(
            args.replan_on_deviation, "--replan-on-deviation", positive=True
        )
    plan_dir = Path(args.plan_dir)
    folders.require_kind(plan_dir, (folders.PLAN,), "lcgp execute")
    scenario, traj, meta = load_plan_dir(plan_dir)
    if meta.get("success") is False:
        reason = meta.get("reason") or "no reason given"
        raise InputError(str(plan_dir), f"holds a failed plan ({reason}); nothing to execute")
    if "replan_every" in options or "replan_on_deviation" in options:
        options["planner"], options["planner_options"] = replan_settings(meta)
    if args.gain is None and args.controller == "tracking":
        from lcgp_gtsam.execution.tracking_gain import planned_gain

        plan_gain = planned_gain(meta.get("risk"))  # the gain a risk plan's margins assume
        if plan_gain is not None:
            options["gain"] = plan_gain
    out = Path(args.out)
    try:
        result = execute_into(
            out,
            scenario,
            traj,
            resume=args.resume,
            force=args.force,
            progress=args.progress,
            plan_fingerprint=plan_fingerprint_of(plan_dir, scenario, meta),
            **options,
        )
    except InputError as exc:
        if exc.field in _OPTIONS:
            raise InputError(_OPTIONS[exc.field], exc.problem) from None
        raise
    except KeyboardInterrupt:
        chunks = out / CHUNK_DIR
        kept = len(list(chunks.glob("runs-*.npz"))) if chunks.is_dir() else 0
        print(
            f"interrupted: {kept} chunk file(s) of finished runs kept in {chunks}/; "
            "run the same command with --resume to continue",
            file=sys.stderr,
        )
        return 130
    s = result.summary
    st = s["statistics"]

    def ci(name: str, unit: str = "") -> str:
        v = st[name]
        if v["n"] >= 2 and v["ci95_low"] is not None and math.isfinite(v["ci95_low"]):
            return f"{v['mean']:.4g}{unit} (95% CI {v['ci95_low']:.4g} .. {v['ci95_high']:.4g})"
        return f"{v['mean']:.4g}{unit}"

    cfg = s["settings"]
    control = cfg["controller"]
    if cfg.get("gain") is not None:
        control += f" (gain {cfg['gain']:.3g})"
    print(
        f"scenario    {s['scenario']}: {s['runs']} runs, seed {cfg['seed']}, estimator "
        f"{cfg['estimator']}, controller {control}, motion noise {cfg['motion_noise']:g} m"
    )
    print(f"safe runs   {ci('safe')}")
    print(f"collisions  {ci('collisions')} per run")
    print(f"intrusions  {ci('intrusions')} per run")
    print(f"LC          {ci('lc_violating_fraction')} of the true timesteps violate it")
    print(f"ALE         {ci('ale', ' m')}; availability {ci('availability')}")
    print(f"goal error  {ci('goal_error_mean', ' m')}")
    if cfg["replan_every"] is not None or cfg["replan_on_deviation"] is not None:
        print(f"replans     {ci('replans')} per run ({ci('replans_failed')} failed)")
    print(
        f"wrote       {out}/ in {result.elapsed:.2f} s ({result.computed_runs} runs computed now)"
    )
    return 0
