"""Options declared once: a name, a type, a default, limits and one line of help.

``OptionSpec`` describes one option; everything that takes the option reads it from there: the
Python API validates values with ``validate``, the command line parses text with ``parse`` and
prints ``describe`` / ``kind`` as help, so defaults, limits and choices are never restated. The
planners declare theirs in their ``PlannerSpec`` (``planning.registry``); settings dataclasses
such as the Monte Carlo ``EvaluationSettings`` declare each field with ``option(...)`` and
check themselves with ``check_fields`` (``field_options`` lists them as ``OptionSpec``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lcgp_gtsam.errors import InputError

_TYPE_WORDS = {
    bool: "true or false",
    int: "an integer",
    float: "a number",
    str: "a string",
    list: "a list of robot names",
    object: "a value",
}


@dataclass(frozen=True)
class OptionSpec:
    """One option.

    ``type`` is ``int``, ``float``, ``str``, ``bool``, ``list`` (a list of robot names; on
    the command line, comma-separated) or ``object`` (anything ``check`` accepts).
    ``choices``: the only values allowed (a choice option), or None. ``keywords``: named values
    accepted besides the type (``"auto"`` for an integer that can also be chosen
    automatically). ``nullable``: None is allowed (its meaning is in ``help``). ``minimum`` /
    ``maximum`` bound numbers (inclusive), ``above`` from below (exclusive). ``check``: a
    further check ``check(value, field) -> value`` after the type's (the one check of an
    ``object`` option), raising ``InputError``; ``from_text``: how a command-line string becomes
    a value (``from_text(text, field)``), instead of the type's parsing; ``kind_text``: what a
    value must look like, when ``kind`` cannot say it.
    """

    name: str
    type: type
    default: Any
    choices: tuple[Any, ...] | None = None
    help: str = ""
    keywords: tuple[str, ...] = ()
    nullable: bool = False
    minimum: float | None = None
    maximum: float | None = None
    above: float | None = None
    check: Callable[[Any, str], Any] | None = None
    from_text: Callable[[str, str], Any] | None = None
    kind_text: str | None = None

    def __post_init__(self) -> None:
        if self.type not in _TYPE_WORDS:
            raise InputError(
                f"option {self.name}", "type must be int, float, str, bool, list or object"
            )
        if self.type is object and self.check is None:
            raise InputError(f"option {self.name}", "an object option needs a check")

    def kind(self) -> str:
        """What a value must look like, for help and error messages."""
        if self.kind_text is not None:
            text = self.kind_text
        elif self.choices is not None:
            text = "one of " + ", ".join(repr(c) for c in self.choices)
        else:
            text = _TYPE_WORDS[self.type]
            low = None
            if self.above is not None and (self.minimum is None or self.above >= self.minimum):
                low = ("(", ">", self.above)
            elif self.minimum is not None:
                low = ("[", ">=", self.minimum)
            if low is not None and self.maximum is not None:
                text += f" in {low[0]}{low[2]:g}, {self.maximum:g}]"
            elif low is not None:
                text += f" {low[1]} {low[2]:g}"
            elif self.maximum is not None:
                text += f" <= {self.maximum:g}"
        extra = [repr(k) for k in self.keywords] + (["None"] if self.nullable else [])
        if extra:
            text += " or " + " or ".join(extra)
        return text

    def validate(self, value: Any, field: str | None = None) -> Any:
        """``value`` checked and normalized (numpy scalars to Python, sequences to lists);
        raises ``InputError`` naming ``field`` (default: the option's name)."""
        where = field or self.name
        if value is None:
            if self.nullable:
                return None
            raise InputError(where, f"must be {self.kind()}, got None")
        if isinstance(value, str) and value in self.keywords:
            return value
        out = value if self.type is object else self._typed(value)
        if out is _BAD:
            named = self.keywords if isinstance(value, str) else ()
            close = difflib.get_close_matches(value, named, n=1) if named else []
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise InputError(where, f"must be {self.kind()}, got {value!r}{hint}")
        if self.choices is not None and out not in self.choices:
            close = difflib.get_close_matches(str(out), [str(c) for c in self.choices], n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise InputError(where, f"must be {self.kind()}, got {value!r}{hint}")
        if self.type in (int, float):
            if math.isnan(out):
                raise InputError(where, f"must be {self.kind()}, got {value!r}")
            low_ok = (self.minimum is None or out >= self.minimum) and (
                self.above is None or out > self.above
            )
            if not low_ok or (self.maximum is not None and out > self.maximum):
                raise InputError(where, f"must be {self.kind()}, got {value!r}")
        if self.check is not None:
            out = self.check(out, where)
        return out

    def _typed(self, value: Any) -> Any:
        is_bool = isinstance(value, (bool, np.bool_))
        if self.type is bool:
            return bool(value) if is_bool else _BAD
        if self.type is int:
            return int(value) if isinstance(value, (int, np.integer)) and not is_bool else _BAD
        if self.type is float:
            number = isinstance(value, (int, float, np.integer, np.floating))
            return float(value) if number and not is_bool else _BAD
        if self.type is str:
            return value if isinstance(value, str) else _BAD
        # list of robot names
        if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
            return _BAD
        items = list(value)
        return items if all(isinstance(v, str) for v in items) else _BAD

    def parse(self, text: str, field: str | None = None) -> Any:
        """The value of ``text`` (a command-line string), checked like ``validate``."""
        where = field or self.name
        s = text.strip()
        if self.nullable and s.lower() in ("none", "null"):
            return None
        if s in self.keywords:
            return s
        value: Any
        if self.from_text is not None:
            return self.validate(self.from_text(s, where), where)
        try:
            if self.type is bool:
                lowered = s.lower()
                if lowered in ("true", "yes", "on", "1"):
                    value = True
                elif lowered in ("false", "no", "off", "0"):
                    value = False
                else:
                    raise ValueError(s)
            elif self.type is int:
                value = int(s)
            elif self.type is float:
                value = float(s)
            elif self.type is list:
                value = [n.strip() for n in s.split(",") if n.strip()]
            elif self.type is object:
                raise ValueError(s)  # an object option without from_text has no text form
            else:
                value = s
        except ValueError:
            raise InputError(where, f"must be {self.kind()}, got {text!r}") from None
        return self.validate(value, where)

    def describe(self) -> str:
        """One line for help texts: name, what it takes, default, help."""
        return f"{self.name} ({self.kind()}; default {self.default!r}): {self.help}"


_BAD = object()


def option(default: Any, type: type, **spec: Any) -> Any:
    """A dataclass field declared as an option: its default here, the rest of its
    ``OptionSpec`` (type, limits, help, ...) in the field's metadata (see ``field_options``)."""
    return dataclasses.field(default=default, metadata={"option": {"type": type, **spec}})


def field_options(cls: Any) -> tuple[OptionSpec, ...]:
    """The ``OptionSpec`` of every ``option(...)`` field of dataclass ``cls``, in field order."""
    return tuple(
        OptionSpec(name=f.name, default=f.default, **f.metadata["option"])
        for f in dataclasses.fields(cls)
        if "option" in f.metadata
    )


def check_fields(obj: Any, field: Callable[[str], str] | None = None) -> None:
    """Validate every ``option(...)`` field of the frozen dataclass ``obj`` in place (values
    normalized, e.g. numpy integers to ``int``); ``field`` names a field in error messages."""
    label = field or (lambda name: name)
    for spec in field_options(type(obj)):
        value = spec.validate(getattr(obj, spec.name), label(spec.name))
        object.__setattr__(obj, spec.name, value)
