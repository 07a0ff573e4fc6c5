"""``EvaluationSettings``: every option of a Monte Carlo evaluation, declared once.

Each field is declared with its default, type, limits and help (``option(...)``), and checked
when the settings are made, in one place: ``evaluate(scenario, trajectories,
settings=EvaluationSettings(trials=200))`` and its keyword form ``evaluate(..., trials=200)``
(the keywords build the settings), ``lcgp evaluate`` (its flags' help, defaults and parsing are
read from here) and the study grids all share this declaration. ``EvaluationSettings.options()``
lists the fields as ``OptionSpec``; ``to_dict`` / ``from_dict`` round-trip the plain values.

What does not change the numbers and is not a plain value stays with ``evaluate`` itself: the
Dask cluster, the output folder, ``resume``, the progress bar and the plan's fingerprint.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from lcgp_gtsam._options import OptionSpec, check_fields, field_options, option
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.model.noise import RangeModel
from lcgp_gtsam.montecarlo.odometry import DEFAULT_ODOMETRY_SIGMA
from lcgp_gtsam.montecarlo.trajectory_trials import ESTIMATORS
from lcgp_gtsam.montecarlo.trials import INITS, SOLVERS


def _finite(value: float, field: str) -> float:
    if not math.isfinite(value):
        raise InputError(field, f"must be finite, got {value!r}")
    return value


def _unlocalizable(value: Any, field: str) -> str | tuple[str, float]:
    """``"exclude"``, or ``("penalty", metres)`` with finite metres >= 0."""
    if isinstance(value, str) and value == "exclude":
        return "exclude"
    if (
        isinstance(value, tuple | list)
        and len(value) == 2
        and value[0] == "penalty"
        and isinstance(value[1], int | float)
        and not isinstance(value[1], bool)
        and math.isfinite(value[1])
        and value[1] >= 0
    ):
        return ("penalty", float(value[1]))
    raise InputError(field, f'expected "exclude" or ("penalty", metres >= 0), got {value!r}')


def _unlocalizable_text(text: str, field: str) -> str | tuple[str, float]:
    """The command-line form: ``exclude`` or ``penalty=M``."""
    key, sep, value = text.partition("=")
    if text == "exclude":
        return "exclude"
    if key == "penalty" and sep:
        try:
            metres = float(value)
        except ValueError:
            raise InputError(field, f"expected a number of metres, got {value!r}") from None
        if not (math.isfinite(metres) and metres >= 0):
            raise InputError(field, f"the penalty must be finite and >= 0 m, got {value!r}")
        return ("penalty", metres)
    raise InputError(field, f"expected exclude or penalty=METRES, got {text!r}")


def _range_model(value: Any, field: str) -> RangeModel:
    if not isinstance(value, RangeModel):
        raise InputError(field, f"expected a RangeModel, got {type(value).__name__}")
    return value


@dataclass(frozen=True)
class EvaluationSettings:
    """The settings of one Monte Carlo evaluation (see ``evaluate`` for what each one does)."""

    trials: int = option(100, int, minimum=1, help="independent Monte Carlo trials")
    seed: int = option(
        0,
        int,
        minimum=0,
        help="seed of numpy's SeedSequence: trial k is seeded with SeedSequence(seed).spawn("
        "trials)[k]",
    )
    init: str = option(
        "truth",
        str,
        choices=INITS,
        help="Levenberg-Marquardt start: truth (the paper's), previous (the previous "
        "timestep's estimate; truth at t = 0) or perturbed (truth + N(0, init_sigma^2))",
    )
    init_sigma: float = option(
        0.5, float, above=0.0, check=_finite, help="std (m) of the perturbation of init perturbed"
    )
    paper_metrics: bool = option(
        False,
        bool,
        help="the paper's Table I variant: 10 solves averaged per timestep, error over all "
        "robots (anchors 0), goal timestep excluded",
    )
    unlocalizable: str | tuple[str, float] = option(
        "exclude",
        object,
        check=_unlocalizable,
        from_text=_unlocalizable_text,
        kind_text="exclude or penalty=M, M >= 0 metres",
        help="how a trial-timestep without an estimate enters ALE/MLE: exclude (left out, "
        "reported as availability) or scored at an error of M metres",
    )
    solver: str = option(
        "gtsam",
        str,
        choices=SOLVERS,
        help="MAP solver: gtsam (the reference: GTSAM Levenberg-Marquardt per solve) or "
        "batched (the same Levenberg-Marquardt, compiled, much faster; falls back to gtsam, "
        "with a warning, for estimators it does not model)",
    )
    estimator: str = option(
        "snapshot",
        str,
        choices=ESTIMATORS,
        help="snapshot (per-timestep MAP, as the paper), smoothing (the whole trajectory with "
        "simulated odometry, batch LM) or isam2 (the same online, filtered)",
    )
    odometry_sigma: float = option(
        DEFAULT_ODOMETRY_SIGMA,
        float,
        above=0.0,
        check=_finite,
        help="std (m) per axis per step of the simulated odometry of the smoothing and isam2 "
        "estimators",
    )
    range_model: RangeModel | None = option(
        None,
        object,
        nullable=True,
        check=_range_model,
        kind_text="a RangeModel",
        help="what the estimator assumes (robust kernel, known bias, model, sigma); None: the "
        "scenario's estimator block (matched to the simulated noise when there is none)",
    )
    workers: int = option(
        1, int, minimum=1, help="local worker processes (ignored on a Dask cluster)"
    )
    chunk_trials: int | None = option(
        None,
        int,
        nullable=True,
        minimum=1,
        help="trials per task and chunk file; None: about four chunks per worker, at most 10 "
        "(batched solver: one chunk per worker, at most 200)",
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.estimator != "snapshot" and self.paper_metrics:
            raise InputError(
                "estimator",
                f"{self.estimator} estimates whole trajectories; the paper's variant "
                "(paper_metrics) averages snapshot solves: use estimator snapshot",
            )

    @classmethod
    def options(cls) -> tuple[OptionSpec, ...]:
        """Every setting as an ``OptionSpec`` (name, type, default, limits, help)."""
        return field_options(cls)

    @classmethod
    def option(cls, name: str, field: str | None = None) -> OptionSpec:
        """The setting called ``name``; ``InputError`` (naming ``field``) if there is none."""
        for spec in cls.options():
            if spec.name == name:
                return spec
        names = [o.name for o in cls.options()]
        close = difflib.get_close_matches(name, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise InputError(
            field or name, f"not an evaluation setting{hint} (the settings: {', '.join(names)})"
        )

    @classmethod
    def from_options(
        cls, base: EvaluationSettings | None = None, /, **options: Any
    ) -> EvaluationSettings:
        """``base`` (default: the defaults) with ``options`` replaced; an unknown name is an
        ``InputError`` naming it."""
        for name in options:
            cls.option(name)
        return dataclasses.replace(base if base is not None else cls(), **options)

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain values (``range_model`` as its ``to_dict``)."""
        out = {spec.name: getattr(self, spec.name) for spec in self.options()}
        if isinstance(out["unlocalizable"], tuple):
            out["unlocalizable"] = list(out["unlocalizable"])
        if self.range_model is not None:
            out["range_model"] = self.range_model.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EvaluationSettings:
        """The settings of ``to_dict`` (missing keys at their defaults)."""
        values = dict(data)
        if isinstance(values.get("unlocalizable"), list):
            values["unlocalizable"] = tuple(values["unlocalizable"])
        if isinstance(values.get("range_model"), Mapping):
            values["range_model"] = RangeModel.from_dict(values["range_model"])
        return cls.from_options(**values)
