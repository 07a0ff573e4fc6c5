"""Errors that carry a field name, so every front end can print one clear line."""

from __future__ import annotations


class LCGPError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(LCGPError, ValueError):
    """Bad user input: names the offending field and what is wrong with it.

    The command line prints ``str(error)`` as a single line and exits with code 2.
    """

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}" if field else problem)


class ScenarioError(InputError):
    """A scenario file or object that cannot be used."""
