"""The ``lcgp`` command line: a thin layer over the public Python API.

Every user mistake surfaces as an ``InputError`` and is printed as one line with exit code 2;
a planning failure exits 1; success exits 0. Subcommands register themselves in ``COMMANDS``.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from lcgp_gtsam.errors import InputError, LCGPError

Handler = Callable[[argparse.Namespace], int]
COMMANDS: dict[str, tuple[Callable[[argparse.ArgumentParser], None], Handler, str]] = {}


def command(name: str, help_: str, add_arguments: Callable[[argparse.ArgumentParser], None]):
    """Register the decorated handler as subcommand ``name`` with its argument builder."""

    def wrap(handler: Handler) -> Handler:
        COMMANDS[name] = (add_arguments, handler, help_)
        return handler

    return wrap


# -- validate ---------------------------------------------------------------------------------


def _validate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")


@command("validate", "load and check a scenario, print a summary", _validate_args)
def cmd_validate(args: argparse.Namespace) -> int:
    import networkx as nx

    from lcgp_gtsam.model.roadmap import build_roadmap
    from lcgp_gtsam.model.schema import load_scenario

    scn = load_scenario(args.scenario)
    rm = build_roadmap(scn)
    anchors = [r.name for r in scn.robots if r.anchor]
    n_disc = len(scn.circle_obstacles())
    n_poly = sum(len(ob.polygons()) for ob in scn.obstacles)
    c = scn.constraints
    bounds = " x ".join(f"[{lo:g}, {hi:g}]" for lo, hi in scn.bounds)
    print(f"scenario   {scn.name}  ({scn.dimension}-D, bounds {bounds})")
    if scn.description:
        print(f"           {scn.description}")
    print(f"robots     {len(scn.robots)} ({len(anchors)} anchors: {', '.join(anchors)})")
    print(f"obstacles  {len(scn.obstacles)} entries: {n_disc} discs, {n_poly} polygons")
    print(
        f"sensing    rho = {scn.sensing_radius:g} m, noise {scn.noise.model} "
        f"sigma = {scn.noise.sigma:g}, robot radius {scn.robot_radius:g} m"
    )
    print(f"LC         E-optimality >= {c.e_bound}, A-optimality >= {c.a_bound}")
    print(
        f"roadmap    {rm.num_nodes} nodes, {rm.num_edges} edges "
        f"({scn.roadmap.samples} Halton samples, edges < {scn.roadmap.max_edge:g} m, "
        f"up to {scn.roadmap.neighbors} neighbours)"
    )
    print("robot      anchor  start -> goal                 roadmap path")
    unreachable = 0
    for i, r in enumerate(scn.robots):
        s, g = rm.start_nodes[i], rm.goal_nodes[i]
        try:
            length = nx.dijkstra_path_length(rm.graph, s, g, weight="length")
            status = f"{length:7.2f} m"
        except nx.NetworkXNoPath:
            status = "  NO PATH"
            unreachable += 1
        se = f"{_pt(r.start)} -> {_pt(r.goal)}"
        print(f"{r.name:<10} {'yes' if r.anchor else 'no':<7} {se:<29} {status}")
    if unreachable:
        print(
            f"warning: {unreachable} robot(s) cannot reach their goal on the roadmap "
            "(raise roadmap.samples or max_edge)"
        )
    return 0


def _pt(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:g}" for v in p) + ")"


# -- show -------------------------------------------------------------------------------------


def _show_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("-o", "--output", required=True, help="image file to write (.png, .pdf, .svg)")
    p.add_argument("--roadmap", action="store_true", help="draw the roadmap too")


@command("show", "draw a scenario (bounds, obstacles, starts, goals, anchors)", _show_args)
def cmd_show(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lcgp_gtsam.model.roadmap import build_roadmap
    from lcgp_gtsam.model.schema import load_scenario
    from lcgp_gtsam.report.drawing import draw_scenario

    scn = load_scenario(args.scenario)
    out = Path(args.output)
    if out.suffix.lower() not in {".png", ".pdf", ".svg", ".jpg"}:
        raise InputError(
            "--output", f"unsupported image type {out.suffix!r} (use .png, .pdf, .svg)"
        )
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_scenario(ax, scn, build_roadmap(scn) if args.roadmap else None)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {out}")
    return 0


# -- entry point ------------------------------------------------------------------------------


def _load_plugins() -> None:
    """Import the modules that add further subcommands (plan, check, evaluate, ...)."""
    import importlib

    for mod in ("lcgp_gtsam.cli.plan", "lcgp_gtsam.cli.evaluate", "lcgp_gtsam.cli.reproduce"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def build_parser() -> argparse.ArgumentParser:
    _load_plugins()
    parser = argparse.ArgumentParser(
        prog="lcgp",
        description="Localizability-constrained planning for range-only robot networks.",
    )
    from lcgp_gtsam import __version__

    parser.add_argument("--version", action="version", version=f"lcgp-gtsam {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (add_arguments, handler, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        add_arguments(p)
        p.set_defaults(handler=handler)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)

    def show_warning(message, category, filename, lineno, file=None, line=None):
        print(f"warning: {message}", file=sys.stderr)

    warnings.showwarning = show_warning
    try:
        return int(args.handler(args))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except LCGPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    # Run through the package module so plugins register into the same COMMANDS table.
    from lcgp_gtsam.cli.main import main as _main

    sys.exit(_main())
