"""The planner registry: every planner's name, function, motion model and options, in one place.

A planner is a ``PlannerSpec``: the function that plans (``function(scenario, **options)``
returns a ``PlanResult``), how its robots move (``"roadmap"``: along roadmap edges, one edge
or a wait per timestep; ``"continuous"``: straight segments anywhere free), whether it plans
robots one after another with reordering (``prioritized``), and its options, each an
``OptionSpec`` (``lcgp_gtsam._options``, re-exported here) with a type, a default, the values
and limits it allows and one line of help. The options are declared there only: ``plan()``
checks them and fills in the defaults before the planner's function is called (which restates
none), and the flags of ``lcgp plan`` read their help, defaults and limits from them.
``plan()``, ``lcgp plan``, ``lcgp check`` (the motion model), ``lcgp reproduce`` and the
benchmarks all read this registry, so a planner registered here is usable everywhere at once.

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
import textwrap
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Any, Literal

from lcgp_gtsam._options import OptionSpec

__all__ = [
    "ENTRY_POINT_GROUP",
    "MOTIONS",
    "RULES",
    "OptionSpec",
    "PlannerSpec",
    "define_planner",
    "get_planner",
    "planners",
    "register_planner",
    "rules_preset",
    "unregister_planner",
]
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
