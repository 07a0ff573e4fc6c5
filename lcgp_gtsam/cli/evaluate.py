"""``lcgp evaluate``: Monte Carlo localization statistics of a plan.

    lcgp evaluate PLAN_DIR [options]                      # writes PLAN_DIR/evaluation/
    lcgp evaluate --scenario S.yaml --trajectories T.csv  # writes T.csv's folder/evaluation/

The settings' flags are those of ``EvaluationSettings`` (their help, defaults, limits and
choices are read from its declaration); values are parsed with its ``OptionSpec`` rather than
by argparse ``type=``/``choices=``, so that a bad value is reported like every other input
mistake: one ``error: --flag: ...`` line and exit code 2. Ctrl-C stops
the run with exit code 130; the trials finished until then stay in OUT/chunks for ``--resume``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from lcgp_gtsam.cli.main import command
from lcgp_gtsam.errors import InputError


def _evaluate_args(p: argparse.ArgumentParser) -> None:
    p.formatter_class = _EvaluateHelpFormatter
    p.add_argument(
        "plan_dir",
        nargs="?",
        metavar="DIR",
        help="plan directory (scenario.yaml + trajectories.csv, as `lcgp plan` writes)",
    )
    p.add_argument(
        "--scenario",
        metavar="S.yaml",
        help="scenario YAML file or bundled name (see `lcgp scenarios`), instead of DIR",
    )
    p.add_argument(
        "--trajectories", metavar="T.csv", help="trajectories CSV robot,t,x,y[,z] (with --scenario)"
    )
    for name in EVALUATION_FLAGS:
        # no argparse default: a flag left out is the setting's default (EvaluationSettings)
        flag = flag_of(name)
        if name in _SWITCHES:
            action = p.add_argument(flag, dest=name, action="store_true", default=None)
        else:
            action = p.add_argument(flag, dest=name, metavar=_METAVARS.get(name))
        action.help = "(from EvaluationSettings)"
        action.evaluation_setting = name  # type: ignore[attr-defined]
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run on a Dask cluster, e.g. tcp://host:8786 (needs dask[distributed]); "
        "--workers is then ignored",
    )
    p.add_argument("--out", metavar="OUT", help="output directory (default DIR/evaluation)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the trials already in OUT/chunks and run only the missing ones",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into OUT even when it holds files lcgp evaluate did not write (they are "
        "replaced where the names match); without it such a folder is refused",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


#: The evaluation settings with a flag of their own, ``--`` + the name with dashes (every
#: setting with a text form; ``range_model`` is the Python API's only).
EVALUATION_FLAGS = (
    "trials",
    "seed",
    "init",
    "init_sigma",
    "solver",
    "workers",
    "chunk_trials",
    "paper_metrics",
    "unlocalizable",
    "estimator",
    "odometry_sigma",
)
#: Settings given as a bare switch (true when given).
_SWITCHES = frozenset({"paper_metrics"})
_METAVARS = {"unlocalizable": "exclude|penalty=M"}


def flag_of(name: str) -> str:
    """The flag of evaluation setting ``name``."""
    return "--" + name.replace("_", "-")


def setting_help(name: str) -> str:
    """A flag's help, from the setting's declaration: its help, what it takes, its default."""
    from lcgp_gtsam.montecarlo.settings import EvaluationSettings

    spec = EvaluationSettings.option(name)
    if name in _SWITCHES:
        return f"{spec.help} (default: off)"
    return f"{spec.help} ({spec.kind()}; default {spec.default!r})"


def setting_metavar(name: str) -> str:
    """What the flag of setting ``name`` takes, from its declaration."""
    from lcgp_gtsam.montecarlo.settings import EvaluationSettings

    spec = EvaluationSettings.option(name)
    if spec.choices is not None:
        return "|".join(map(str, spec.choices))
    return {int: "N", float: "X"}.get(spec.type, "VALUE")


class _EvaluateHelpFormatter(argparse.HelpFormatter):
    """Reads the settings' help and metavars from ``EvaluationSettings`` when the help is
    printed (not when the parser is built: that would import the Monte Carlo code)."""

    def _expand_help(self, action: argparse.Action) -> str:
        name = getattr(action, "evaluation_setting", None)
        return setting_help(name) if name is not None else super()._expand_help(action)

    def _metavar_formatter(self, action: argparse.Action, default_metavar: str) -> Any:
        name = getattr(action, "evaluation_setting", None)
        if name is not None and action.metavar is None and action.nargs != 0:
            metavar = setting_metavar(name)
            return lambda size: (metavar,) * size if isinstance(size, int) else (metavar,)
        return super()._metavar_formatter(action, default_metavar)


def evaluation_settings(args: argparse.Namespace) -> Any:
    """The ``EvaluationSettings`` of parsed ``lcgp evaluate`` arguments; errors name the flag."""
    from lcgp_gtsam.montecarlo.settings import EvaluationSettings

    values: dict[str, Any] = {}
    for name in EVALUATION_FLAGS:
        given = getattr(args, name, None)
        if given is None:
            continue
        spec = EvaluationSettings.option(name)
        values[name] = given if name in _SWITCHES else spec.parse(given, flag_of(name))
    try:
        return EvaluationSettings(**values)
    except InputError as exc:
        if exc.field in EVALUATION_FLAGS:  # a check across settings: name the flag
            raise InputError(flag_of(exc.field), exc.problem) from None
        raise


def _plan_fingerprint(args: argparse.Namespace, scenario: Any) -> tuple[str, str | None]:
    """The fingerprint of the plan scored, from the files read (see docs/formats.md).

    A plan directory whose plan.json carries a fingerprint that its files reproduce is
    identified by it; otherwise (no fingerprint, a hand-edited folder, --trajectories) the
    fingerprint of the trajectories file and the scenario alone, and a warning (printed once
    the evaluation has run, so that an input error stays one line) when plan.json named
    another plan.
    """
    import json

    from lcgp_gtsam.io.plan_dir import PLAN, TRAJECTORIES, folder_fingerprint
    from lcgp_gtsam.model.fingerprint import fingerprint_of_text

    if args.plan_dir is None:
        return fingerprint_of_text(Path(args.trajectories).read_bytes(), scenario, None, None), None
    d = Path(args.plan_dir)
    meta = json.loads((d / PLAN).read_text()) if (d / PLAN).is_file() else {}
    stored = meta.get("fingerprint") if isinstance(meta, dict) else None
    warning = None
    if stored is not None:
        if folder_fingerprint(d, scenario, meta) == stored:
            return str(stored), None
        warning = (
            f"warning: {d}: {TRAJECTORIES} or scenario.yaml is not the plan {PLAN} describes "
            "(its fingerprint differs); scored the files as they are"
        )
    return fingerprint_of_text((d / TRAJECTORIES).read_bytes(), scenario, None, None), warning


def _inputs(args: argparse.Namespace) -> dict[str, Any]:
    """The input files of the evaluation, for its provenance."""
    from lcgp_gtsam.io.plan_dir import SCENARIO, TRAJECTORIES
    from lcgp_gtsam.io.provenance import input_files

    if args.plan_dir is not None:
        d = Path(args.plan_dir)
        return input_files({"scenario": d / SCENARIO, "trajectories": d / TRAJECTORIES})
    files = {"trajectories": Path(args.trajectories)}
    if Path(args.scenario).is_file():
        files["scenario"] = Path(args.scenario)
    return input_files(files)


def _load(args: argparse.Namespace) -> tuple[Any, Any, Path]:
    """(scenario, trajectories, default output directory) from DIR or --scenario/--trajectories."""
    from lcgp_gtsam.io.evaluation_dir import EVALUATION
    from lcgp_gtsam.io.plan_dir import load_plan_dir, plan_lock, read_trajectories
    from lcgp_gtsam.model.scenario import load_scenario

    if args.plan_dir is not None:
        if args.scenario or args.trajectories:
            raise InputError(
                "evaluate", "give a plan directory or --scenario/--trajectories, not both"
            )
        holder = plan_lock(args.plan_dir).holder()
        if holder is not None:
            raise InputError(
                str(args.plan_dir),
                f"is being planned by another process (pid {holder[0]} on {holder[1]}); "
                "evaluate it once that plan is written",
            )
        scenario, traj, meta = load_plan_dir(args.plan_dir)
        if meta.get("success") is False:
            reason = meta.get("reason") or "no reason given"
            raise InputError(
                f"{args.plan_dir}", f"holds a failed plan ({reason}); nothing to evaluate"
            )
        return scenario, traj, Path(args.plan_dir) / EVALUATION
    if not (args.scenario and args.trajectories):
        missing = "--trajectories" if args.scenario else "--scenario" if args.trajectories else None
        if missing:
            raise InputError(missing, "is needed too (or give a plan directory instead)")
        raise InputError("evaluate", "give a plan directory DIR, or --scenario and --trajectories")
    scenario = load_scenario(args.scenario)
    traj = read_trajectories(args.trajectories, scenario)
    return scenario, traj, Path(args.trajectories).resolve().parent / EVALUATION


def _stat(s: dict[str, Any]) -> str:
    def f(v: Any) -> str:
        return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4f}"

    ci = f"[{f(s['ci95_low'])}, {f(s['ci95_high'])}]"
    return f"{f(s['mean'])} m  (std {f(s['std'])}, 95% CI {ci})"


@command(
    "evaluate", "Monte Carlo localization errors (ALE, MLE, AD, CRLB) of a plan", _evaluate_args
)
def cmd_evaluate(args: argparse.Namespace) -> int:
    from lcgp_gtsam.io import folders
    from lcgp_gtsam.io.evaluation_dir import check_evaluation_target, evaluate_into
    from lcgp_gtsam.montecarlo.files import CHUNK_DIR

    settings = evaluation_settings(args)
    scenario, traj, default_out = _load(args)
    out = Path(args.out) if args.out else default_out
    check_evaluation_target(out, force=args.force, field="--out", kind_of=folders.folder_kind)
    if not args.out and args.plan_dir is None:  # say where, before the trials run
        print(f"note: writing to {out}/ (next to --trajectories; --out to choose)", file=sys.stderr)
    fingerprint, mismatch = _plan_fingerprint(args, scenario)
    try:
        result = evaluate_into(
            out,
            scenario,
            traj,
            inputs=_inputs(args),
            settings=settings,
            dask=args.dask,
            resume=args.resume,
            progress=not args.quiet,
            plan_fingerprint=fingerprint,
            force=args.force,
        )
    except InputError as exc:
        if exc.field in EVALUATION_FLAGS or exc.field in ("resume", "dask"):
            raise InputError(flag_of(exc.field), exc.problem) from None  # the flag typed
        if exc.field == "out_dir":
            raise InputError("--out", exc.problem) from None
        raise
    except KeyboardInterrupt:
        chunks = out / CHUNK_DIR
        kept = len(list(chunks.glob("trials-*.npz"))) if chunks.is_dir() else 0
        print(
            f"interrupted: {kept} chunk file(s) of finished trials kept in {chunks}/; "
            "run the same command with --resume to continue",
            file=sys.stderr,
        )
        return 130
    if mismatch:
        print(mismatch, file=sys.stderr)
    s = result.summary
    variant = (
        "paper variant (10-solve ensembles, all robots, goal excluded)"
        if s["paper_metrics"]
        else "Monte Carlo (non-anchors, every timestep)"
    )
    print(
        f"scenario   {s['scenario']}: {s['robots']} robots ({s['non_anchors']} non-anchors), "
        f"{s['evaluated_timesteps']} timesteps evaluated, {s['trials']} trials, "
        f"init {s['init']}, seed {s['seed']}, solver {s['solver_used']}"
    )
    if s["estimator"] != "snapshot":
        print(
            f"estimator  {s['estimator']} with odometry (sigma {s['odometry_sigma']:g} m "
            "per axis per step)"
        )
    print(f"variant    {variant}")
    print(f"ALE        {_stat(s['ale'])}")
    print(f"MLE        {_stat(s['mle'])}")
    av = s["availability"]
    scored = (
        "excluded from ALE/MLE"
        if s["unlocalizable_penalty_m"] is None
        else f"scored at {s['unlocalizable_penalty_m']:g} m in ALE/MLE"
    )
    print(
        f"avail.     {_stat(av).replace(' m  (', '  (')} of trial-timesteps localized; "
        f"the others {scored}"
    )
    print(f"AD         {s['ad']['mean']:.3f} m")
    crlb = s["crlb_mean"]
    crlb_txt = "n/a" if not math.isfinite(crlb) else f"{crlb:.4f} m"
    print(f"CRLB       mean {crlb_txt} (per-robot RMS bound); RMS error {s['rms_error']:.4f} m")
    ratio = s.get("rms_over_crlb")
    if isinstance(ratio, float) and math.isfinite(ratio):
        flag = "  FAR BELOW THE BOUND: not an accuracy" if s.get("below_crlb") else ""
        print(
            f"           RMS error / {s['crlb_kind']} CRLB ({s['crlb_rms']:.4f} m) "
            f"{ratio:.2f}{flag}"
        )
    ne = s.get("nees") or {}
    if ne.get("n"):
        print(
            f"NEES / d   {ne['over_d']:.3f}  (95% CI {ne['ci95_low'] / ne['d']:.3f}-"
            f"{ne['ci95_high'] / ne['d']:.3f}; 1 when the covariances are honest), "
            f"{100 * ne['inside_95']:.1f}% inside the 95% chi-square bounds"
        )
    print(f"LC         {s['lc_violating_timesteps']} timestep(s) violate the constraint")
    undetermined = (
        "with singular F"
        if s["estimator"] == "snapshot"
        else f"left undetermined by the {s['estimator']} graph"
    )
    print(
        f"unlocal.   {s['unlocalizable_timesteps']} timestep(s) {undetermined}; "
        f"{s['unlocalizable_solves']} trial-timestep(s) without an estimate "
        f"({s['solver_failures']} solver failure(s))"
    )
    print(
        f"wrote      {out}/ in {result.elapsed:.2f} s "
        f"({result.computed_trials} of {s['trials']} trials computed now)"
    )
    return 0
