"""``lcgp export``: trajectories of a plan or a localization as TUM files (for evo), a CSV,
timed waypoints for a controller or ROS 2 paths in a rosbag2.

    lcgp export DIR --format tum|csv|waypoints|nav-path --out OUT_DIR [--dt SECONDS]
                    [--turn-in-place] [--storage mcap|sqlite3]
    lcgp export LOG_DIR --format pyfg --out FILE.pyfg

DIR is a plan folder (``lcgp plan``), an evaluation folder inside one (its plan is exported) or
a localization folder (``lcgp localize``, of a range log or a bundled dataset: its estimates);
other folders are refused in one line. The formats are in docs/export.md and
:mod:`lcgp_gtsam.io.tum`. ``pyfg`` writes the problem of a range-log folder
(``lcgp simulate-ranges``) as a PyFactorGraph file (:mod:`lcgp_gtsam.io.pyfg_export`), for
CORA and PyFactorGraph.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from lcgp_gtsam.cli.main import command

logger = logging.getLogger(__name__)


def _export_args(p: argparse.ArgumentParser) -> None:
    from lcgp_gtsam.io.tum import EXPORT_FORMATS

    p.add_argument(
        "source",
        metavar="DIR",
        help="plan folder (lcgp plan), its evaluation folder, or localization folder "
        "(lcgp localize)",
    )
    p.add_argument(
        "--format",
        required=True,
        choices=(*EXPORT_FORMATS, "pyfg"),
        help="tum: one <robot>.tum per robot (timestamp x y z qx qy qz qw, heading as yaw, "
        "for evo); csv: one positions.csv (robot,t,time,x,y,z); waypoints: one <robot>.csv "
        "per robot (time,x,y[,z],heading,speed); nav-path: a rosbag2 'paths' with a ROS 2 "
        "nav_msgs/msg/Path per robot (needs rosbags); pyfg: a range-log folder's problem as "
        "one PyFactorGraph file (--out FILE.pyfg)",
    )
    p.add_argument("--out", required=True, metavar="OUT_DIR", help="folder to write")
    p.add_argument(
        "--force",
        action="store_true",
        help="write into OUT_DIR even when it holds files lcgp export did not write (its own "
        "files are replaced, the others left); without it such a folder is refused",
    )
    p.add_argument(
        "--dt",
        type=float,
        metavar="SECONDS",
        help="seconds per timestep (default: the scenario's dt for a plan, the time column "
        "of estimates.csv for a localization)",
    )
    p.add_argument(
        "--turn-in-place",
        action="store_true",
        help="waypoints, nav-path: unicycle kinematics, a robot stops and turns in place "
        "where its heading changes (an extra row at the same time)",
    )
    p.add_argument(
        "--storage",
        choices=("mcap", "sqlite3"),
        default=None,
        help="nav-path: the rosbag2 storage (default mcap)",
    )


@command(
    "export", "export trajectories of a plan or a localization (TUM for evo, CSV)", _export_args
)
def cmd_export(args: argparse.Namespace) -> int:
    from lcgp_gtsam.errors import InputError
    from lcgp_gtsam.io import folders
    from lcgp_gtsam.io.tum import check_dt, export_positions

    if args.format == "pyfg":
        if args.turn_in_place or args.storage is not None:
            flag = "--turn-in-place" if args.turn_in_place else "--storage"
            raise InputError(flag, "not used by --format pyfg")
        folders.require_kind(args.source, (folders.RANGE_LOG,), "lcgp export --format pyfg")
        return _export_pyfg(args)
    accepted = (folders.PLAN, folders.EVALUATION, folders.LOCALIZATION)
    folders.require_kind(args.source, accepted, "lcgp export")
    dt = None if args.dt is None else check_dt(args.dt, "--dt")
    if args.turn_in_place and args.format not in ("waypoints", "nav-path"):
        raise InputError("--turn-in-place", "applies to --format waypoints and nav-path only")
    if args.storage is not None and args.format != "nav-path":
        raise InputError("--storage", "applies to --format nav-path only")
    try:
        summary = export_positions(
            args.source,
            args.out,
            args.format,
            dt=dt,
            turn_in_place=args.turn_in_place,
            storage=args.storage or "mcap",
            force=args.force,
        )
    except InputError as exc:
        if exc.field == str(Path(args.out)):  # a problem of the output folder: name the option
            named = exc.problem.startswith(exc.field)  # the message names the folder already
            raise InputError(
                "--out", exc.problem if named else f"{args.out}: {exc.problem}"
            ) from None
        raise
    if summary.get("plan_fingerprint_verified") is False:
        logger.warning(
            "%s: plan.json's fingerprint does not match the files; the export records the "
            "fingerprint of the files as they are",
            args.source,
        )
    for robot in summary["robots_without_positions"]:
        logger.warning("%s has no estimated position; nothing exported for it", robot)
    for robot, name in summary["renamed"].items():
        logger.info("robot %r written as %s", robot, name)
    files = sorted(set(summary["files"].values()))
    what = f"{len(files)} file(s)"
    if summary["format"] == "nav-path":
        what = f"a {summary['storage']} rosbag2 '{summary['bag']}' with {len(files)} path(s)"
    print(
        f"wrote {what} ({summary['rows']} positions, {summary['format']}) "
        f"and summary.json to {args.out}"
    )
    return 0


def _export_pyfg(args: argparse.Namespace) -> int:
    from pathlib import Path

    from lcgp_gtsam.errors import InputError
    from lcgp_gtsam.io.pyfg import write_pyfg
    from lcgp_gtsam.io.pyfg_export import range_log_folder_pose_log

    if args.dt is not None:
        raise InputError("--dt", "not used by --format pyfg (times are t * the scenario's dt)")
    out = Path(args.out)
    if out.is_dir():
        raise InputError("--out", f"{out} is a folder: give the .pyfg file to write")
    log = range_log_folder_pose_log(args.source)
    write_pyfg(log, out)
    c = log.counts()
    print(
        f"wrote {out}: {c['poses']} poses of {len(log.robots)} robot(s), {c['beacons']} "
        f"beacons, {c['odometry']} odometry edges, {c['ranges']} ranges"
    )
    return 0
