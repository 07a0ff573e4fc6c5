"""The ``lcgp`` command line: a thin layer over the public Python API.

Each subcommand lives in its own module (listed in :data:`COMMAND_MODULES`) and registers
itself in :data:`COMMANDS` with the :func:`command` decorator when that module is imported,
which happens only for the command being run. This module holds the parser, the options every
command shares and :func:`main`.

Every user mistake surfaces as an ``InputError`` and is printed as one line ``error: ...`` with
exit code 2 (argparse's own complaints too); a planning failure exits 1; success exits 0.
Results go to stdout; messages (``lcgp: ...``), warnings and progress bars to stderr.
``-v``/``-vv`` show the library's INFO/DEBUG log records, ``-q`` keeps warnings and errors
only and turns progress bars off (``args.quiet`` / ``args.progress`` for the commands).
Library modules only log through ``logging.getLogger(__name__)``; the handler is installed
here for the duration of one :func:`main` call.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import NoReturn

from lcgp_gtsam.errors import InputError, LCGPError

Handler = Callable[[argparse.Namespace], int]
COMMANDS: dict[str, tuple[Callable[[argparse.ArgumentParser], None], Handler, str]] = {}

#: Every subcommand, in the order ``lcgp --help`` lists them: the module that defines it and
#: the one line that lists it. ``lcgp --help`` imports none of the modules and ``lcgp CMD``
#: imports only CMD's, so starting the command line costs only what the command needs. The
#: line is the one the module registers with :func:`command` (a test keeps them equal).
COMMAND_MODULES: dict[str, tuple[str, str]] = {
    "scenarios": (
        "lcgp_gtsam.cli.scenarios",
        "list the bundled scenarios (each name works wherever a scenario file does)",
    ),
    "validate": ("lcgp_gtsam.cli.validate", "load and check a scenario, print a summary"),
    "show": (
        "lcgp_gtsam.cli.show",
        "draw a scenario (bounds, obstacles, starts, goals, anchors; 3-D: top and side views)",
    ),
    "plan": (
        "lcgp_gtsam.cli.plan",
        "plan trajectories and write DIR/{trajectories.csv,plan.json,scenario.yaml}",
    ),
    "check": (
        "lcgp_gtsam.cli.check",
        "independently verify a plan directory (geometry, collisions, LC)",
    ),
    "evaluate": (
        "lcgp_gtsam.cli.evaluate",
        "Monte Carlo localization errors (ALE, MLE, AD, CRLB) of a plan",
    ),
    "execute": (
        "lcgp_gtsam.cli.execute",
        "closed-loop runs of a plan: the team follows it from its own estimates; collisions, "
        "intrusions and the LC measured at the true positions",
    ),
    "plot": (
        "lcgp_gtsam.cli.plot",
        "figures of a plan directory (snapshots, lambda_min, the evaluation's errors) or of a "
        "localize result folder (estimates with covariance ellipses)",
    ),
    "animate": (
        "lcgp_gtsam.cli.animate",
        "animated GIF of a plan directory (range edges green while the LC holds, red otherwise)",
    ),
    "reproduce": (
        "lcgp_gtsam.cli.reproduce",
        "plan, check and evaluate the paper's five cases: Table I and figures",
    ),
    "study": (
        "lcgp_gtsam.cli.study",
        "run a study grid: plan, check and evaluate every grid point",
    ),
    "export": (
        "lcgp_gtsam.cli.export",
        "export trajectories of a plan or a localization (TUM for evo, CSV)",
    ),
    "localize": ("lcgp_gtsam.cli.localize", "localize a team from a range log (estimates.csv)"),
    "simulate-ranges": (
        "lcgp_gtsam.cli.localize",
        "write the range log a plan's team would record",
    ),
}

#: Loggers whose INFO records the command line shows without ``-v`` (not with ``-q``): the
#: announcement of a first compile (``lcgp_gtsam._jit.COMPILE_LOGGER``, named here so that
#: starting the command line does not import numba).
ANNOUNCING_LOGGERS = ("lcgp_gtsam._jit",)

#: Help text of every positional argument or option that names a scenario.
SCENARIO_HELP = "scenario YAML file or bundled name (see `lcgp scenarios`)"

#: The logger whose records the command line prints (the whole package).
LIBRARY_LOGGER = "lcgp_gtsam"


def command(name: str, help_: str, add_arguments: Callable[[argparse.ArgumentParser], None]):
    """Register the decorated handler as subcommand ``name`` with its argument builder."""

    def wrap(handler: Handler) -> Handler:
        COMMANDS[name] = (add_arguments, handler, help_)
        return handler

    return wrap


# -- parser -----------------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one ``error: ...`` line with exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {one_line(message)} (see `{self.prog} --help`)\n")


def _common_options(dest_suffix: str) -> _Parser:
    """-v/--verbose and -q/--quiet, for the top-level parser and (as a parent) every command.

    The two copies store into different attributes, because argparse lets a subcommand's
    defaults overwrite what the top-level parser parsed; :func:`_verbosity` combines them.
    """
    p = _Parser(add_help=False)
    group = p.add_argument_group("messages")
    group.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        dest=f"verbose{dest_suffix}",
        help="more messages on stderr: -v progress information, -vv debugging details",
    )
    group.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        dest=f"quiet{dest_suffix}",
        help="warnings and errors only, no progress bars",
    )
    return p


def _load_command(name: str) -> None:
    """Import the module of command ``name``; it registers the command in ``COMMANDS``."""
    importlib.import_module(COMMAND_MODULES[name][0])


def invoked_command(argv: Sequence[str]) -> str | None:
    """The command named on a command line: its first word that is not an option (the
    top-level options take no values), if it is a command."""
    for word in argv:
        if word == "--":
            return None
        if not word.startswith("-"):
            return word if word in COMMAND_MODULES else None
    return None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``lcgp`` parser. Every command is listed; with ``only`` just that command's module
    is imported and its arguments defined (what one command line needs), else every command's.
    """
    from lcgp_gtsam._version import __version__

    parser = _Parser(
        prog="lcgp",
        description="Localizability-constrained planning for range-only robot networks.",
        parents=[_common_options("_top")],
    )
    parser.add_argument("--version", action="version", version=f"lcgp-gtsam {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (_module, summary) in COMMAND_MODULES.items():
        if only is not None and name != only:
            sub.add_parser(name, help=summary)  # listed, never parsed
            continue
        _load_command(name)
        add_arguments, handler, help_ = COMMANDS[name]
        # "resolve": a command may define one of the common options itself (with the same
        # meaning, e.g. evaluate's --quiet); its own definition then wins. Resolving edits the
        # parent's actions, so every command gets its own copy of them.
        p = sub.add_parser(
            name,
            help=summary,
            description=help_,
            parents=[_common_options("")],
            conflict_handler="resolve",
        )
        add_arguments(p)
        p.set_defaults(handler=handler)
    return parser


# -- messages ---------------------------------------------------------------------------------


def _verbosity(args: argparse.Namespace) -> int:
    """Combine the top-level and the command's -v/-q into args.verbose, .quiet, .progress.

    Returns the logging level: WARNING by default and with -q, INFO with -v, DEBUG with -vv.
    """
    verbose = int(getattr(args, "verbose", 0) or 0) + int(args.verbose_top)
    quiet = bool(getattr(args, "quiet", False)) or bool(args.quiet_top)
    del args.verbose_top, args.quiet_top
    if quiet and verbose:
        raise InputError("--quiet", "cannot be combined with --verbose")
    args.verbose, args.quiet, args.progress = verbose, quiet, not quiet
    return {0: logging.WARNING, 1: logging.INFO}.get(verbose, logging.DEBUG)


class _MessageFormatter(logging.Formatter):
    """``lcgp: message``; ``lcgp: warning: message``; debug records also name their logger."""

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            text = f"{record.levelname.lower()}: {text}"
        elif record.levelno < logging.INFO:
            text = f"debug: {text} [{record.name}]"
        if record.exc_info and record.levelno < logging.INFO:
            text += "\n" + self.formatException(record.exc_info)
        return f"lcgp: {text}"


class _StderrHandler(logging.Handler):
    """Writes to whatever ``sys.stderr`` is at the time (test harnesses replace it)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
            sys.stderr.flush()
        except Exception:
            self.handleError(record)


class _Announcements(logging.Filter):
    """Passes records at ``level`` and above, and the INFO records of the announcing loggers."""

    def __init__(self, level: int) -> None:
        super().__init__()
        self.level = level

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= self.level or record.name in ANNOUNCING_LOGGERS


@contextlib.contextmanager
def _messages(level: int, quiet: bool = False) -> Iterator[None]:
    """Print the package's log records and Python warnings on stderr while the command runs
    (and, unless ``quiet``, the announcements of :data:`ANNOUNCING_LOGGERS`)."""
    logger = logging.getLogger(LIBRARY_LOGGER)
    handler = _StderrHandler(min(level, logging.INFO) if not quiet else level)
    handler.addFilter(_Announcements(level))
    handler.setFormatter(_MessageFormatter())
    old_level, old_showwarning = logger.level, warnings.showwarning
    announcers = [] if quiet else [logging.getLogger(name) for name in ANNOUNCING_LOGGERS]
    old_announcer_levels = [a.level for a in announcers]
    for announcer in announcers:
        announcer.setLevel(min(level, logging.INFO))

    def show_warning(message, category, filename, lineno, file=None, line=None):
        print(f"lcgp: warning: {message}", file=sys.stderr)

    logger.addHandler(handler)
    logger.setLevel(level)
    warnings.showwarning = show_warning
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
        for announcer, old in zip(announcers, old_announcer_levels, strict=True):
            announcer.setLevel(old)
        warnings.showwarning = old_showwarning


# -- entry point ------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (``--help`` and usage errors included)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=invoked_command(argv) or "")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed
        return exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 2
    try:
        level = _verbosity(args)
    except InputError as exc:
        print(f"error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    with _messages(level, quiet=args.quiet):
        try:
            return int(args.handler(args))
        except InputError as exc:
            print(f"error: {one_line(str(exc))}", file=sys.stderr)
            return 2
        except LCGPError as exc:
            print(f"error: {one_line(str(exc))}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
        except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        except OSError as exc:  # a file that cannot be written (or read): one line, exit 2
            print(f"error: {one_line(os_error_line(args, exc))}", file=sys.stderr)
            return 2


#: Longest error line printed (user values in messages are shortened before this).
MAX_ERROR_LENGTH = 500
_CONTROL = {c: f"\\x{c:02x}" for c in range(32)} | {10: "\\n", 13: "\\r", 9: "\\t"}


def one_line(text: str) -> str:
    """An error message as one printable line: control characters escaped, length capped."""
    text = text.translate(_CONTROL)
    return text if len(text) <= MAX_ERROR_LENGTH else text[: MAX_ERROR_LENGTH - 3] + "..."


#: The output options of the commands, by their ``argparse`` destination.
OUTPUT_OPTIONS = {"out": "--out", "output": "--output"}


def os_error_line(args: argparse.Namespace, exc: OSError) -> str:
    """``--out: PATH: reason`` for an ``OSError``, naming the option whose path it concerns."""
    reason = exc.strerror or exc.__class__.__name__
    filename = exc.filename if isinstance(exc.filename, str | os.PathLike) else None
    if filename is None:
        return f"{reason}"
    path = os.path.abspath(filename)
    for dest, flag in OUTPUT_OPTIONS.items():
        value = getattr(args, dest, None)
        if not isinstance(value, str | os.PathLike):
            continue
        given = os.path.abspath(value)
        if (
            path == given
            or path.startswith(given.rstrip(os.sep) + os.sep)
            or (given.startswith(path.rstrip(os.sep) + os.sep))
        ):
            return f"{flag}: {filename}: {reason}"
    return f"{filename}: {reason}"
