"""``lcgp animate``: an animated GIF of a plan directory, range edges coloured by the LC, or of
one run of an execution folder (planned against executed tracks, events marked)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from lcgp_gtsam.cli.main import command
from lcgp_gtsam.errors import InputError

logger = logging.getLogger(__name__)


def _animate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "plan_dir",
        metavar="PLAN_DIR",
        help="plan directory, as `lcgp plan` writes, or an execution folder (`lcgp execute`)",
    )
    p.add_argument("-o", "--output", required=True, metavar="FILE.gif", help="GIF file to write")
    p.add_argument("--fps", default="8", help="frames (timesteps) per second (default 8)")
    p.add_argument(
        "--hold", default="1", help="seconds the last frame is held before the end (default 1)"
    )
    p.add_argument("--run", metavar="K", help="the run shown from an execution folder (default 0)")


def _number(text: str, option: str, kind: type[int] | type[float], minimum: float) -> float:
    try:
        value = kind(text)
    except ValueError:
        noun = "an integer" if kind is int else "a number"
        raise InputError(option, f"expected {noun}, got {text!r}") from None
    if not value >= minimum:  # also rejects NaN
        raise InputError(option, f"must be at least {minimum:g}, got {text}")
    return value


@command(
    "animate",
    "animated GIF of a plan directory (range edges green while the LC holds, red otherwise)",
    _animate_args,
)
def cmd_animate(args: argparse.Namespace) -> int:
    from lcgp_gtsam.cli.plot import load_plan
    from lcgp_gtsam.report import figures

    out = Path(args.output)
    if out.suffix.lower() != ".gif":
        raise InputError("--output", f"animations are written as .gif, got {out.name!r}")
    if out.is_dir():
        raise InputError("--output", f"{out} is a folder, expected a .gif file name")
    fps = int(_number(args.fps, "--fps", int, 1))
    hold = float(_number(args.hold, "--hold", float, 0))
    from lcgp_gtsam.io.execution_dir import is_execution_dir

    if is_execution_dir(Path(args.plan_dir)):
        return _animate_execution(args, out, fps, hold)
    if args.run is not None:
        raise InputError("--run", "is for an execution folder (`lcgp execute`)")
    scenario, traj, _meta = load_plan(args.plan_dir)
    logger.info("rendering %d frames", traj.shape[1])
    figures.animate(scenario, traj, fps=fps, hold_s=hold, path=out)
    print(f"wrote {out} ({traj.shape[1]} timesteps at {fps} fps)")
    return 0


def _animate_execution(args: argparse.Namespace, out: Path, fps: int, hold: float) -> int:
    from lcgp_gtsam.cli.plot import execution_run
    from lcgp_gtsam.io.execution_dir import read_execution
    from lcgp_gtsam.report.execution_figure import execution_animation

    folder = read_execution(args.plan_dir)
    run = execution_run(folder, args.run)
    execution_animation(
        folder.scenario, folder.executed, folder.events, run, fps=fps, hold_s=hold, path=out
    )
    print(f"wrote {out} (run {run} at {fps} fps)")
    return 0
