"""``lcgp show``: draw a scenario to an image file (top view; 3-D adds the side view)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from lcgp_gtsam.cli.main import SCENARIO_HELP, command
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.report.canvas import IMAGE_FORMATS

logger = logging.getLogger(__name__)


def output_path(output: str, fmt: str | None, option: str = "--output") -> Path:
    """The image file to write: ``output`` with its format from ``--format`` or its suffix.

    Without ``--format`` the suffix decides (and must be an image type). With it, a file name
    without an image suffix gets one; a different image suffix is a contradiction.
    """
    from lcgp_gtsam.report.canvas import image_format

    out = Path(output)
    if fmt is None:
        image_format(out, option)
        return out
    suffix = out.suffix.lower().removeprefix(".")
    suffix = "jpg" if suffix == "jpeg" else suffix
    if suffix in IMAGE_FORMATS:
        if suffix != fmt:
            raise InputError("--format", f"{fmt} contradicts the suffix of {option} {out.name!r}")
        return out
    return out.with_name(f"{out.name}.{fmt}")


def check_writable_file(path: Path, option: str) -> None:
    """``InputError`` naming ``option`` if ``path`` is a directory or lies below a non-directory."""
    if path.is_dir():
        raise InputError(option, f"{path}: is a directory, expected an image file name")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(option, f"{path}: {parent} is not a directory")
            break


def _show_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument(
        "-o",
        "--output",
        required=True,
        help="image file to write (.png, .pdf, .svg or .jpg; the suffix gives the format)",
    )
    p.add_argument(
        "--format",
        choices=IMAGE_FORMATS,
        help="image format (default: from the suffix of --output; added when it has none)",
    )
    p.add_argument("--roadmap", action="store_true", help="draw the roadmap too")


@command(
    "show",
    "draw a scenario (bounds, obstacles, starts, goals, anchors; 3-D: top and side views)",
    _show_args,
)
def cmd_show(args: argparse.Namespace) -> int:
    from lcgp_gtsam.model.roadmap import build_roadmap
    from lcgp_gtsam.model.scenario import load_scenario
    from lcgp_gtsam.report.drawing import scenario_figure

    out = output_path(args.output, args.format)
    check_writable_file(out, "--output")
    scn = load_scenario(args.scenario)
    roadmap = None
    if args.roadmap:
        logger.info("building the roadmap of %s", scn.name)
        roadmap = build_roadmap(scn)
    scenario_figure(scn, roadmap, path=out)
    print(f"wrote {out}")
    return 0
