"""The planner registry: every planner's name, function, motion model and options, in one place.

A planner is a ``PlannerSpec``: the function that plans (``function(scenario, **options)``
returns a ``PlanResult``), how its robots move (``"roadmap"``: along roadmap edges, one edge
or a wait per timestep; ``"continuous"``: straight segments anywhere free), whether it plans
robots one after another with reordering (``prioritized``), and its options, each an
``OptionSpec`` with a type, a default, the values it allows and one line of help. ``plan()``,
``lcgp plan``, ``lcgp check`` (the motion model), ``lcgp reproduce`` and the benchmarks all
read this registry, so a planner registered here is usable everywhere at once.

The four built-in planners (lcgp, astar, rrt, potential-field) are registered the first time
the registry is asked (``planners()``, ``get_planner()``), and so are third-party planners
installed under the package entry-point group ``lcgp_gtsam.planners``: each entry point loads
to a ``PlannerSpec`` or to a zero-argument callable returning one. A plugin that cannot be
loaded is skipped with a warning naming it.

``RULES`` holds the option presets: ``"default"`` (the planners' own defaults) and
``"paper"`` (the paper's rules: file order, unconstrained anchors).
"""

from __future__ import annotations

import difflib
import importlib
import math
import textwrap
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from lcgp_gtsam.errors import InputError

if TYPE_CHECKING:
    from lcgp_gtsam.planning.result import PlanResult

#: The package entry-point group third-party planners register under.
ENTRY_POINT_GROUP = "lcgp_gtsam.planners"

Motion = Literal["roadmap", "continuous"]
MOTIONS: tuple[str, ...] = ("roadmap", "continuous")

#: The modules that register the built-in planners, in the order the planners are listed.
_BUILTIN_MODULES = (
    "lcgp_gtsam.planning.roadmap_search.specs",
    "lcgp_gtsam.planning.baselines.rrt",
    "lcgp_gtsam.planning.baselines.potential_field",
)

#: Option presets for ``plan(..., rules=NAME)``: values applied before the caller's own
#: options (which override them), to the planners that take the option.
RULES: dict[str, dict[str, Any]] = {
    "default": {},
    # The paper's rules: robots in file order (anchors first) and anchors free to leave at
    # once; on failure, the reordering of Algorithm 1 (``prioritized.next_order``).
    "paper": {"order": "file", "anchor_release": 0},
}

_TYPE_WORDS = {
    bool: "true or false",
    int: "an integer",
    float: "a number",
    str: "a string",
    list: "a list of robot names",
}


@dataclass(frozen=True)
class OptionSpec:
    """One option of a planner.

    ``type`` is ``int``, ``float``, ``str``, ``bool`` or ``list`` (a list of robot names; on
    the command line, comma-separated). ``choices``: the only values allowed (a choice
    option), or None. ``keywords``: named values accepted besides the type (``"auto"`` for an
    integer that can also be chosen automatically). ``nullable``: None is allowed (its meaning
    is in ``help``). ``minimum`` / ``maximum`` bound numbers (inclusive), ``above`` from below
    (exclusive).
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

    def __post_init__(self) -> None:
        if self.type not in _TYPE_WORDS:
            raise InputError(f"option {self.name}", "type must be int, float, str, bool or list")

    def kind(self) -> str:
        """What a value must look like, for help and error messages."""
        if self.choices is not None:
            text = "one of " + ", ".join(repr(c) for c in self.choices)
        else:
            text = _TYPE_WORDS[self.type]
            if self.minimum is not None and self.maximum is not None:
                text += f" in [{self.minimum:g}, {self.maximum:g}]"
            elif self.minimum is not None:
                text += f" >= {self.minimum:g}"
            elif self.maximum is not None:
                text += f" <= {self.maximum:g}"
            if self.above is not None:
                text += f" > {self.above:g}"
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
        out = self._typed(value)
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
            else:
                value = s
        except ValueError:
            raise InputError(where, f"must be {self.kind()}, got {text!r}") from None
        return self.validate(value, where)

    def describe(self) -> str:
        """One line for help texts: name, what it takes, default, help."""
        return f"{self.name} ({self.kind()}; default {self.default!r}): {self.help}"


_BAD = object()


@dataclass(frozen=True)
class PlannerSpec:
    """A planner as the registry knows it (see the module docstring)."""

    name: str
    function: Callable[..., PlanResult]
    motion: Motion
    prioritized: bool
    options: tuple[OptionSpec, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        where = f"planner {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise InputError("planner", "a planner needs a non-empty name")
        if self.motion not in MOTIONS:
            raise InputError(
                where, f"motion must be 'roadmap' or 'continuous', not {self.motion!r}"
            )
        if not callable(self.function):
            raise InputError(where, "function must be callable")
        names = [o.name for o in self.options]
        if len(set(names)) != len(names):
            raise InputError(where, "declares an option twice")
        if "rules" in names:
            raise InputError(where, "'rules' is plan()'s own option, not a planner's")

    @property
    def option_names(self) -> list[str]:
        return [o.name for o in self.options]

    def has_option(self, name: str) -> bool:
        return any(o.name == name for o in self.options)

    def option(self, name: str, field: str | None = None) -> OptionSpec:
        """The option called ``name``; ``InputError`` (naming ``field``) with a suggestion
        and the accepted options when there is none."""
        for o in self.options:
            if o.name == name:
                return o
        close = difflib.get_close_matches(name, self.option_names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        accepted = ", ".join(self.option_names) or "none"
        raise InputError(
            field or name,
            f"not an option of planner {self.name}{hint} (its options: {accepted})",
        )

    def defaults(self) -> dict[str, Any]:
        return {o.name: o.default for o in self.options}

    def resolve(
        self, options: Mapping[str, Any], field: Callable[[str], str] | None = None
    ) -> dict[str, Any]:
        """Every option of this planner: the given ones checked, the others at their default.

        ``field`` names an option in error messages (default: the option's own name).
        """
        label = field or (lambda name: name)
        values = self.defaults()
        for name, value in options.items():
            values[name] = self.option(name, label(name)).validate(value, label(name))
        return values

    def help_text(self, indent: str = "  ", width: int = 96) -> str:
        """The planner and each of its options, wrapped to ``width`` columns."""
        kind = f"{self.motion}, {'prioritized' if self.prioritized else 'simultaneous'}"
        lines = textwrap.wrap(
            f"{self.name} ({kind}): {self.description}", width, subsequent_indent=indent * 2
        )
        for o in self.options:
            lines += textwrap.wrap(
                o.describe(), width, initial_indent=indent, subsequent_indent=indent * 2
            )
        return "\n".join(lines)


_REGISTRY: dict[str, PlannerSpec] = {}
_loaded = False


def register_planner(spec: PlannerSpec, *, replace: bool = False) -> PlannerSpec:
    """Add ``spec`` to the registry (``replace`` to overwrite a planner of the same name)."""
    _ensure_loaded()
    if not isinstance(spec, PlannerSpec):
        raise InputError("planner", f"expected a PlannerSpec, got {type(spec).__name__}")
    old = _REGISTRY.get(spec.name)
    if old is not None and old is not spec and not replace and not _same(old, spec):
        raise InputError("planner", f"a planner called {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec
    return spec


def _same(a: PlannerSpec, b: PlannerSpec) -> bool:
    """The same planner defined again (a module imported twice, e.g. by a reload)."""
    fa, fb = a.function, b.function
    return (getattr(fa, "__module__", None), getattr(fa, "__qualname__", None)) == (
        getattr(fb, "__module__", None),
        getattr(fb, "__qualname__", None),
    )


def unregister_planner(name: str) -> None:
    """Remove a planner from the registry (a no-op when it is not there)."""
    _REGISTRY.pop(name, None)


def define_planner(
    name: str,
    *,
    motion: Motion,
    prioritized: bool,
    options: Iterable[OptionSpec] = (),
    description: str = "",
) -> Callable[[Callable[..., PlanResult]], Callable[..., PlanResult]]:
    """Decorator form of ``register_planner``: registers the decorated function."""

    def wrap(fn: Callable[..., PlanResult]) -> Callable[..., PlanResult]:
        register_planner(
            PlannerSpec(
                name=name,
                function=fn,
                motion=motion,
                prioritized=prioritized,
                options=tuple(options),
                description=description,
            )
        )
        return fn

    return wrap


def planners() -> dict[str, PlannerSpec]:
    """Every registered planner by name: the built-in ones first, then the plugins."""
    _ensure_loaded()
    return dict(_REGISTRY)


def get_planner(name: str, field: str = "planner") -> PlannerSpec:
    """The planner called ``name``; ``InputError`` (naming ``field``) if there is none."""
    known = planners()
    spec = known.get(name) if isinstance(name, str) else None
    if spec is None:
        close = difflib.get_close_matches(str(name), list(known), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise InputError(field, f"unknown planner {name!r}{hint} (available: {', '.join(known)})")
    return spec


def rules_preset(rules: str, field: str = "rules") -> dict[str, Any]:
    """The options of the preset ``rules`` (see ``RULES``)."""
    if rules not in RULES:
        raise InputError(field, f"must be one of {', '.join(map(repr, RULES))}, got {rules!r}")
    return dict(RULES[rules])


def _ensure_loaded() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True  # first: a plugin that registers itself while loading must not recurse
    # The built-in modules declare their planners (PLANNER_SPECS) rather than registering on
    # import, so the listing order is fixed whatever was imported first.
    for module in _BUILTIN_MODULES:
        for spec in importlib.import_module(module).PLANNER_SPECS:
            _REGISTRY[spec.name] = spec
    _load_entry_points()


def _load_entry_points() -> None:
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        label = f"planner plugin {ep.name!r} ({ep.value})"
        try:
            obj = ep.load()
            spec = obj if isinstance(obj, PlannerSpec) else obj() if callable(obj) else obj
            if not isinstance(spec, PlannerSpec):
                raise TypeError(f"it gave {type(spec).__name__}, not a PlannerSpec")
        except Exception as exc:
            warnings.warn(
                f"{label} could not be loaded and is skipped: {type(exc).__name__}: {exc}",
                RuntimeWarning,
                stacklevel=2,
            )
            continue
        old = _REGISTRY.get(spec.name)
        if old is not None and (old is spec or _same(old, spec)):
            continue  # the same plugin found twice on the path (e.g. installed and editable)
        if old is not None:
            warnings.warn(
                f"{label} is skipped: a planner called {spec.name!r} is already registered",
                RuntimeWarning,
                stacklevel=2,
            )
            continue
        _REGISTRY[spec.name] = spec
