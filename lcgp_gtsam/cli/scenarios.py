"""``lcgp scenarios``: the scenarios that ship with the package, usable by name everywhere."""

from __future__ import annotations

import argparse
import logging

from lcgp_gtsam.cli.main import command

logger = logging.getLogger(__name__)


def _scenarios_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--paths", action="store_true", help="print where each scenario file is instead")


@command(
    "scenarios",
    "list the bundled scenarios (each name works wherever a scenario file does)",
    _scenarios_args,
)
def cmd_scenarios(args: argparse.Namespace) -> int:
    from lcgp_gtsam.model.bundled import bundled_scenarios, scenario_aliases
    from lcgp_gtsam.model.scenario import load_scenario

    files = bundled_scenarios()
    alias_of = {full: short for short, full in scenario_aliases().items()}
    width = max((len(name) for name in files), default=4)
    if args.paths:
        for name, file in files.items():
            print(f"{name:<{width}}  {file}")
        return 0
    print(f"{'name':<{width}}  alias  robots  anchors  dim  description")
    for name, file in files.items():
        logger.debug("loading %s from %s", name, file)
        scn = load_scenario(name)
        anchors = int(scn.anchors.sum())
        lines = scn.description.strip().splitlines()
        first = lines[0] if lines else ""
        print(
            f"{name:<{width}}  {alias_of.get(name, '-'):<5}  {len(scn.robots):>6}  "
            f"{anchors:>7}  {scn.dimension:>3}  {first}".rstrip()
        )
    return 0
