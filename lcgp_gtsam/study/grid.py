"""Study grids: the YAML file of a study and its expansion into grid points.

A grid names scenarios, planners, settings and seeds (the format is in ``docs/studies.md``);
every combination is a *grid point*, planned, checked and evaluated once. Points that share a
scenario, planner and settings share one plan (:class:`PlanConfig`), evaluated once per seed.
A setting that a planner does not take (an option of another planner) is not an axis of that
planner's points, so no plan is made twice.

Every point carries a fingerprint of everything its numbers depend on (the scenario with the
settings applied, in canonical form, the planner with every option resolved, the evaluation
settings and the seed), so a resumed study reuses exactly the points that would be computed
again the same way, whatever else changed in the grid.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from lcgp_gtsam._input_file import read_input_text
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.model.schema import _SafeLoader, _YAMLLimit, show

#: Bumped whenever a change would alter the rows of a study, so old point files are not reused.
STUDY_FORMAT = 1

#: Largest number of grid points in one study (a typo such as ``seeds: 100000`` is refused).
MAX_POINTS = 100_000

#: Settings that change the scenario rather than a planner option; every planner sees them
#: (so a baseline's LC violations are counted against the same bound as LCGP's).
SCENARIO_SETTINGS = ("e_bound", "a_bound", "sensing_radius", "noise_sigma", "robot_radius")

#: The settings key of the planners' own ``seed`` option (``seed`` is the evaluation seed).
PLAN_SEED = "plan_seed"

#: Top-level keys of a grid file: whether each is required.
GRID_KEYS = {
    "name": True,
    "description": False,
    "scenarios": True,
    "planners": True,
    "settings": False,
    "seeds": False,
    "trials": False,
    "paper_trials": False,
    "init": False,
    "rules": False,
    "save_plans": False,
}


@dataclass(frozen=True)
class PlanConfig:
    """One plan of a study: a scenario (settings applied), a planner and its options."""

    key: str
    scenario_label: str
    scenario: Scenario
    planner: str
    settings: tuple[tuple[str, Any], ...]
    options: tuple[tuple[str, Any], ...]
    rules: str
    #: sha256 of the scenario's canonical YAML (``Scenario.to_yaml``)
    scenario_digest: str


@dataclass(frozen=True)
class GridPoint:
    """One row of the study: a plan evaluated with one seed."""

    index: int
    plan: PlanConfig
    seed: int
    fingerprint: str

    @property
    def id(self) -> str:
        return f"{self.plan.key}-seed{self.seed}"


@dataclass(frozen=True)
class StudyGrid:
    """A validated study grid (see :func:`load_grid`)."""

    name: str
    description: str
    source: str
    text: str
    data: dict[str, Any]
    settings_keys: tuple[str, ...]
    seeds: tuple[int, ...]
    trials: int
    paper_trials: int
    init: str
    rules: str
    save_plans: bool
    points: tuple[GridPoint, ...]

    @property
    def plans(self) -> list[PlanConfig]:
        """The distinct plans, in grid order."""
        seen: dict[str, PlanConfig] = {}
        for p in self.points:
            seen.setdefault(p.plan.key, p.plan)
        return list(seen.values())

    @property
    def fingerprint(self) -> str:
        """sha256 of every point's fingerprint in grid order."""
        h = hashlib.sha256(b"lcgp-study-grid\0")
        for p in self.points:
            h.update(p.fingerprint.encode())
        return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# Reading


def load_grid(path: str | Path) -> StudyGrid:
    """Read and validate a study grid file (or a bundled one: ``beta-sweep``).

    Scenario paths in the grid are relative to the grid file's folder. Every mistake raises
    ``InputError`` naming the field (``settings.e_bound[2]: ...``).
    """
    src = str(path)
    p = Path(path)
    if not p.exists() and isinstance(path, str):
        bundled = bundled_grid(src)
        if bundled is not None:
            return parse_grid(bundled.read_text(encoding="utf-8"), source=src)
    if not p.exists():
        close = difflib.get_close_matches(src, list(bundled_grids()), n=1)
        hint = f" (did you mean the bundled study {close[0]!r}?)" if close else ""
        raise InputError(src, f"no such grid file or bundled study{hint}")
    text = read_input_text(p, source=src)
    return parse_grid(text, source=src, base=p.parent)


def bundled_grids() -> dict[str, Any]:
    """The study grids shipped with the package (``data/studies``), by file stem."""
    from lcgp_gtsam.model.bundled import data_files

    folder = data_files().joinpath("studies")
    if not folder.is_dir():
        return {}
    files = [f for f in folder.iterdir() if f.name.endswith(".yaml")]
    return {f.name.removesuffix(".yaml"): f for f in sorted(files, key=lambda f: f.name)}


def bundled_grid(name: str) -> Any:
    """The bundled grid file called ``name`` (with or without ``.yaml``), or None."""
    return bundled_grids().get(name.removesuffix(".yaml"))


def parse_grid(text: str, *, source: str = "grid", base: str | Path | None = None) -> StudyGrid:
    """Validate the YAML text of a grid; ``base``: the folder scenario paths are relative to."""
    if not text.strip():
        raise InputError(source, "file is empty")
    try:
        data = yaml.load(text, Loader=_SafeLoader)  # bounded nesting and aliases, no dup keys
    except _YAMLLimit as exc:
        raise InputError(exc.field or source, exc.problem) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise InputError(source, f"not valid YAML{where}: {problem}") from None
    except (ValueError, OverflowError) as exc:
        raise InputError(source, f"not valid YAML: {show(str(exc))}") from None
    if not isinstance(data, Mapping):
        raise InputError(source, "expected a YAML mapping of study fields at top level")
    return grid_from_data(data, source=source, text=text, base=base)


def grid_from_data(
    data: Mapping[str, Any],
    *,
    source: str = "grid",
    text: str | None = None,
    base: str | Path | None = None,
) -> StudyGrid:
    """Validate plain grid data (what a grid file holds) and expand it into grid points."""
    from lcgp_gtsam.planning.registry import get_planner, rules_preset

    top = _mapping(data, "", GRID_KEYS)
    name = _string(top["name"], "name")
    description = str(top.get("description") or "")
    rules = top.get("rules", "default")
    rules_preset(rules, field="rules")
    planners = [_string(v, f"planners[{k}]") for k, v in enumerate(_list(top, "planners"))]
    specs = [get_planner(p, field=f"planners[{k}]") for k, p in enumerate(planners)]
    _no_repeats(planners, "planners")
    labels = [_string(v, f"scenarios[{k}]") for k, v in enumerate(_list(top, "scenarios"))]
    _no_repeats(labels, "scenarios")
    scenarios = [_scenario(label, f"scenarios[{k}]", base) for k, label in enumerate(labels)]
    variants = _Variants()
    settings = _settings(
        top.get("settings") or {}, specs, dict(zip(labels, scenarios, strict=True)), variants
    )
    seeds = _seeds(top.get("seeds", [0]))
    trials = _integer(top.get("trials", 20), "trials", 0)
    paper_trials = _integer(top.get("paper_trials", 0), "paper_trials", 0)
    init = _evaluation_setting(top, "init")
    save_plans = top.get("save_plans", False)
    if not isinstance(save_plans, bool):
        raise InputError("save_plans", f"expected true or false, got {show(save_plans)}")

    count = 0
    for spec in specs:
        axes = [len(v) for k, v in settings.items() if _applies(k, spec)]
        count += len(scenarios) * _product(axes) * len(seeds)
    if count > MAX_POINTS:
        raise InputError("", f"the grid has {count:,} points, more than the limit {MAX_POINTS:,}")

    points: list[GridPoint] = []
    evaluation = {"trials": trials, "paper_trials": paper_trials, "init": init}
    for label, scn in zip(labels, scenarios, strict=True):
        for spec in specs:
            keys = [k for k in settings if _applies(k, spec)]
            for combo in itertools.product(*(settings[k] for k in keys)):
                chosen = tuple(zip(keys, combo, strict=True))
                config = _plan_config(label, variants.get(label, scn, chosen), spec, chosen, rules)
                for seed in seeds:
                    fp = _fingerprint(config, spec, evaluation, seed)
                    points.append(GridPoint(len(points), config, seed, fp))
    return StudyGrid(
        name=name,
        description=description,
        source=source,
        text=text if text is not None else yaml.safe_dump(dict(data), sort_keys=False),
        data=_plain(dict(data)),
        settings_keys=tuple(settings),
        seeds=tuple(seeds),
        trials=trials,
        paper_trials=paper_trials,
        init=init,
        rules=rules,
        save_plans=save_plans,
        points=tuple(points),
    )


# ---------------------------------------------------------------------------------------------
# Fields


def _mapping(value: Any, fld: str, allowed: Mapping[str, bool]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise InputError(fld, f"expected a mapping, got {type(value).__name__}")
    for key in value:
        if key not in allowed:
            shown = str(key)[:40]
            close = difflib.get_close_matches(shown, list(allowed), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise InputError(
                f"{fld}.{shown}" if fld else shown,
                f"unknown key ({hint}allowed: {', '.join(allowed)})",
            )
    for key, required in allowed.items():
        if required and key not in value:
            raise InputError(f"{fld}.{key}" if fld else key, "missing required key")
    return dict(value)


def _string(value: Any, fld: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise InputError(fld, f"expected a non-empty string, got {show(value)}")
    return value


def _list(top: Mapping[str, Any], key: str) -> list[Any]:
    value = top[key]
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, Sequence) or not value:
        raise InputError(key, f"expected a non-empty list, got {show(value)}")
    return list(value)


def _no_repeats(values: Sequence[str], fld: str) -> None:
    seen: set[str] = set()
    for k, v in enumerate(values):
        if v in seen:
            raise InputError(f"{fld}[{k}]", f"{v!r} is listed twice")
        seen.add(v)


def _evaluation_setting(top: Mapping[str, Any], key: str) -> Any:
    """The grid's evaluation setting ``key``, checked by its declaration in
    ``EvaluationSettings`` (its default there when the grid does not set it)."""
    from lcgp_gtsam.montecarlo.settings import EvaluationSettings

    spec = EvaluationSettings.option(key)
    return spec.validate(top.get(key, spec.default), key)


def _integer(value: Any, fld: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(fld, f"expected an integer, got {show(value)}")
    if value < minimum:
        raise InputError(fld, f"must be at least {minimum}, got {value}")
    return int(value)


def _scenario(label: str, fld: str, base: str | Path | None) -> Scenario:
    """A grid's scenario: a file relative to the grid's folder, or a bundled name."""
    path = Path(base) / label if base is not None else Path(label)
    try:
        return load_scenario(path if path.exists() else label)
    except InputError as exc:
        # the scenario's own field (robots[3].start) follows the grid's (scenarios[1])
        own = not exc.field or exc.field in (label, str(path))
        where = label if own else f"{label}: {exc.field}"
        raise InputError(fld, f"{where}: {exc.problem}") from None


def _seeds(value: Any) -> list[int]:
    """``seeds``: a list of non-negative integers, or a count N (seeds 0 .. N-1)."""
    if isinstance(value, int) and not isinstance(value, bool):
        if not 1 <= value <= MAX_POINTS:
            raise InputError("seeds", f"a count must be in [1, {MAX_POINTS:,}], got {value}")
        return list(range(value))
    if isinstance(value, str) or not isinstance(value, Sequence) or not value:
        raise InputError("seeds", f"expected a list of integers or a count, got {show(value)}")
    seeds = [_integer(v, f"seeds[{k}]", 0) for k, v in enumerate(value)]
    for k, s in enumerate(seeds):
        if s in seeds[:k]:
            raise InputError(f"seeds[{k}]", f"seed {s} is listed twice")
    return seeds


def _applies(key: str, spec: Any) -> bool:
    """Whether setting ``key`` is an axis of planner ``spec``'s points."""
    if key in SCENARIO_SETTINGS:
        return True
    return bool(spec.has_option("seed" if key == PLAN_SEED else key))


def _settings(
    value: Any, specs: Sequence[Any], scenarios: Mapping[str, Scenario], variants: _Variants
) -> dict[str, list[Any]]:
    """``settings``: each key a scenario setting or a planner option, each value a list of
    values (an axis of the grid) or one value; every value checked (a scenario setting on
    every scenario)."""
    if not isinstance(value, Mapping):
        raise InputError("settings", f"expected a mapping, got {type(value).__name__}")
    names = {o for spec in specs for o in spec.option_names}
    names -= {"seed", *SCENARIO_SETTINGS}
    known = [*SCENARIO_SETTINGS, PLAN_SEED, *sorted(names)]
    out: dict[str, list[Any]] = {}
    for raw_key, raw in value.items():
        key = str(raw_key)
        fld = f"settings.{key[:40]}"
        if key == "seed":
            raise InputError(
                fld, f"the evaluation seeds are `seeds`; the planners' seed is {PLAN_SEED}"
            )
        if key in ("e_optimality", "a_optimality"):
            new = "e_bound" if key == "e_optimality" else "a_bound"
            raise InputError(fld, f"use {new}")
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise InputError(
                fld,
                f"not a scenario setting nor an option of the grid's planners ({hint}"
                f"allowed: {', '.join(known)})",
            )
        values = list(raw) if isinstance(raw, list | tuple) else [raw]
        if not values:
            raise InputError(fld, "is an empty list")
        checked = []
        for k, v in enumerate(values):
            where = f"{fld}[{k}]" if isinstance(raw, list | tuple) else fld
            checked.append(_setting_value(key, v, where, specs))
            if key in SCENARIO_SETTINGS:
                for label, scn in scenarios.items():
                    variants.get(label, scn, ((key, checked[-1]),), where)
        for k, v in enumerate(checked):
            if v in checked[:k]:
                raise InputError(f"{fld}[{k}]", f"value {show(v)} is listed twice")
        out[key] = checked
    return out


def _setting_value(key: str, value: Any, fld: str, specs: Sequence[Any]) -> Any:
    if key in SCENARIO_SETTINGS:
        nullable = key in ("e_bound", "a_bound")
        if value is None and nullable:
            return None
        if isinstance(value, bool) or not isinstance(value, int | float):
            kind = "a number or null" if nullable else "a number"
            raise InputError(fld, f"expected {kind}, got {show(value)}")
        return float(value)
    option = "seed" if key == PLAN_SEED else key
    result: Any = value
    for spec in specs:
        if spec.has_option(option):
            result = spec.option(option).validate(value, fld)
    return result


def _scenario_with(
    scn: Scenario, settings: Sequence[tuple[str, Any]], fld: str, label: str
) -> Scenario:
    """``scn`` with the scenario settings among ``settings`` applied (validated again)."""
    changes: dict[str, Any] = {}
    constraints = {"e_bound": scn.constraints.e_bound, "a_bound": scn.constraints.a_bound}
    try:
        for key, value in settings:
            if key in ("e_bound", "a_bound"):
                constraints[key] = value
                changes["constraints"] = constraints
            elif key == "noise_sigma":  # every other field of the noise is kept
                changes["noise"] = replace(scn.noise, sigma=value).to_dict()
            elif key in ("sensing_radius", "robot_radius"):
                changes[key] = value
        if not changes:
            return scn
        return scn.with_changes(**changes)
    except InputError as exc:
        shown = ", ".join(f"{k}={show(v)}" for k, v in settings if k in SCENARIO_SETTINGS)
        raise InputError(fld, f"{exc.problem} ({shown} in scenario {label})") from None


class _Variants:
    """The scenarios with scenario settings applied, each built (validated) once, with the
    digest of its canonical YAML."""

    def __init__(self) -> None:
        self._made: dict[tuple[str, tuple[tuple[str, Any], ...]], tuple[Scenario, str]] = {}

    def get(
        self, label: str, scn: Scenario, settings: Sequence[tuple[str, Any]], fld: str = "settings"
    ) -> tuple[Scenario, str]:
        key = (label, tuple((k, v) for k, v in settings if k in SCENARIO_SETTINGS))
        if key not in self._made:
            variant = _scenario_with(scn, key[1], fld, label)
            digest = hashlib.sha256(variant.to_yaml().encode("utf-8")).hexdigest()
            self._made[key] = (variant, digest)
        return self._made[key]


def _plan_config(
    label: str,
    variant: tuple[Scenario, str],
    spec: Any,
    chosen: tuple[tuple[str, Any], ...],
    rules: str,
) -> PlanConfig:
    scenario, digest = variant
    options = tuple(
        ("seed" if k == PLAN_SEED else k, v) for k, v in chosen if k not in SCENARIO_SETTINGS
    )
    # the label too: two scenario files of the same content are two plans of the grid
    ident = json.dumps(
        {
            "scenario": digest,
            "label": label,
            "planner": spec.name,
            "options": options,
            "rules": rules,
        },
        sort_keys=True,
        default=str,
    )
    short = hashlib.sha256(ident.encode()).hexdigest()[:10]
    stem = Path(label).name.removesuffix(".yaml")
    return PlanConfig(
        key=f"{_safe(stem)}-{_safe(spec.name)}-{short}",
        scenario_label=label,
        scenario=scenario,
        planner=spec.name,
        settings=chosen,
        options=options,
        rules=rules,
        scenario_digest=digest,
    )


def _fingerprint(config: PlanConfig, spec: Any, evaluation: dict[str, Any], seed: int) -> str:
    from lcgp_gtsam.montecarlo.evaluation import RESULTS_FORMAT
    from lcgp_gtsam.planning.registry import rules_preset

    preset = {k: v for k, v in rules_preset(config.rules).items() if spec.has_option(k)}
    resolved = spec.resolve({**preset, **dict(config.options)})
    data = {
        "study_format": STUDY_FORMAT,
        "results_format": RESULTS_FORMAT,
        "scenario": config.scenario_digest,
        "planner": config.planner,
        "rules": config.rules,
        "options": resolved,
        "evaluation": evaluation,
        "seed": seed,
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _safe(text: str) -> str:
    """``text`` as a file-name part: letters, digits, ``-``, ``_`` and ``.`` only."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)[:60] or "_"


def _product(sizes: Sequence[int]) -> int:
    out = 1
    for s in sizes:
        out *= s
    return out


def _plain(value: Any) -> Any:
    """Grid data as JSON-ready plain values (for summary.json)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)
