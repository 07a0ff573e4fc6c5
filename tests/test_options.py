"""Options declared once: planner specs, their CLI flags, EvaluationSettings, failure causes.

Every planner option lives in its ``OptionSpec`` and every evaluation setting in
``EvaluationSettings``; the command line reads defaults, limits and help from there. These tests
walk every registered planner and option, so a flag or a default that drifts from its
declaration fails here. The guarantee profiles ``plan()`` fills in are checked against the FIM
GTSAM builds from the range factors of the returned trajectories (``fim_gtsam``).
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from lcgp_gtsam.cli import main as cli
from lcgp_gtsam.cli.evaluate import (
    EVALUATION_FLAGS,
    evaluation_settings,
    flag_of,
    setting_help,
)
from lcgp_gtsam.cli.main import build_parser
from lcgp_gtsam.cli.plan import OPTION_FLAGS, flag_help, planner_listing, planner_options
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.estimation.fim import fim_gtsam
from lcgp_gtsam.io.plan_dir import load_plan_result
from lcgp_gtsam.model.noise import RangeModel
from lcgp_gtsam.model.scenario import Scenario, load_scenario
from lcgp_gtsam.montecarlo import EvaluationSettings, evaluate
from lcgp_gtsam.planning import FailureCause, OptionSpec, plan, planners

PLANNERS = list(planners())


def _spaced(text: str) -> str:
    """``text`` with every run of whitespace one space (help is wrapped to the terminal)."""
    return " ".join(text.split())


def _text(value: object) -> str:
    """The command-line text of an option value."""
    if value is None:
        return "none"
    if isinstance(value, list):
        return ",".join(value)
    return str(value)


def _outside(spec: OptionSpec) -> list[float]:
    """Values just outside the spec's limits (none when it has no limits)."""
    step = 1 if spec.type is int else 1e-3
    out = []
    if spec.minimum is not None:
        out.append(spec.minimum - step)
    if spec.above is not None:
        out.append(spec.above)
    if spec.maximum is not None:
        out.append(spec.maximum + step)
    return [int(v) if spec.type is int else float(v) for v in out]


def _plan_args(planner: str, *extra: str) -> argparse.Namespace:
    return build_parser().parse_args(["plan", "case1", "--planner", planner, "--out", "x", *extra])


# -- planner options and their flags ------------------------------------------------------------


@pytest.mark.parametrize("planner", PLANNERS)
def test_no_flag_means_every_option_at_its_spec_default(planner):
    spec = planners()[planner]
    scn = load_scenario("case1")
    assert planner_options(_plan_args(planner), spec, scn) == {}
    assert spec.resolve({}) == {o.name: o.default for o in spec.options}


@pytest.mark.parametrize("planner", PLANNERS)
def test_every_flag_and_option_shows_and_parses_its_spec_default(planner):
    spec = planners()[planner]
    scn = load_scenario("case1")
    listing = _spaced(planner_listing(width=200))
    for option in spec.options:
        assert _spaced(option.describe()) in listing  # kind (limits, choices) and default
        text = _text(option.default)
        flag = OPTION_FLAGS.get(option.name)
        argv = [flag, text] if flag else ["-O", f"{option.name}={text}"]
        parsed = planner_options(_plan_args(planner, *argv), spec, scn)
        assert parsed == {option.name: option.default}, option.name
        if flag:
            shown = _spaced(flag_help(option.name))
            assert option.help in shown and option.kind() in shown
            assert repr(option.default) in shown
            if any(p.has_option(option.name) for n, p in planners().items() if n != planner):
                assert planner in shown.split(":")[0]


def test_flags_name_only_options_some_planner_takes():
    taken = {o.name for p in planners().values() for o in p.options}
    assert set(OPTION_FLAGS) <= taken


def test_a_default_that_differs_by_planner_is_shown_per_planner():
    shown = flag_help("search")
    assert "'sweep' (lcgp)" in shown and "'sipp' (astar)" in shown


@pytest.mark.parametrize("planner", PLANNERS)
def test_spec_limits_are_enforced_by_plan_and_the_cli(planner, tmp_path, capsys):
    spec = planners()[planner]
    scn = load_scenario("case1")
    limited = [(o, v) for o in spec.options for v in _outside(o)]
    assert limited  # every built-in planner has bounded options
    for option, value in limited:
        with pytest.raises(InputError) as caught:
            plan(scn, planner, **{option.name: value})
        assert caught.value.field == option.name
        assert option.kind() in str(caught.value)
        flag = OPTION_FLAGS.get(option.name)
        argv = [flag, str(value)] if flag else ["-O", f"{option.name}={value}"]
        out = tmp_path / f"{planner}-{option.name}"
        code = cli(["plan", "case1", "--planner", planner, "--out", str(out), *argv])
        err = capsys.readouterr().err.strip()
        named = flag if flag else f"-O {option.name}"
        assert code == 2 and err.startswith(f"error: {named}: must be") and "\n" not in err
        assert not out.exists()


def test_anchor_release_maximum_is_the_spec_limit():
    release = planners()["lcgp"].option("anchor_release")
    assert release.maximum == 10_000
    assert release.validate(10_000) == 10_000 and release.validate("auto") == "auto"
    with pytest.raises(InputError, match=r"anchor_release: must be an integer in \[0, 10000\]"):
        plan(load_scenario("case1"), "lcgp", anchor_release=10_001)


def test_an_option_a_planner_does_not_take_names_the_flag(tmp_path, capsys):
    code = cli(["plan", "case1", "--planner", "rrt", "--out", str(tmp_path / "o"), "--beta", "1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: --beta: not an option of planner rrt")


def test_plan_help_shows_defaults_and_limits(capsys):
    assert cli(["plan", "--help"]) == 0
    out = _spaced(capsys.readouterr().out)
    assert "--anchor-release N|auto" in out
    assert "an integer in [0, 10000] or 'auto'; default 'auto'" in out
    assert "--bound-tolerance X" in out and "a number in (0, 1]; default 0.1" in out


# -- evaluation settings ------------------------------------------------------------------------


def test_evaluation_settings_round_trip():
    model = RangeModel(sigma=0.3, robust="huber")
    settings = EvaluationSettings(
        trials=7,
        seed=3,
        init="perturbed",
        init_sigma=0.2,
        unlocalizable=("penalty", 2),
        estimator="smoothing",
        odometry_sigma=0.05,
        range_model=model,
        workers=2,
        chunk_trials=3,
    )
    data = settings.to_dict()
    assert json.loads(json.dumps(data)) == data  # plain values
    assert EvaluationSettings.from_dict(data) == settings
    assert EvaluationSettings.from_dict({}) == EvaluationSettings()
    assert settings.unlocalizable == ("penalty", 2.0)
    assert EvaluationSettings.from_options(settings, trials=9).trials == 9


def test_every_setting_is_declared_with_its_default_and_checked():
    defaults = EvaluationSettings()
    for spec in EvaluationSettings.options():
        assert getattr(defaults, spec.name) == spec.default
        assert spec.help
        for value in _outside(spec):
            with pytest.raises(InputError) as caught:
                EvaluationSettings(**{spec.name: value})
            assert caught.value.field == spec.name
    with pytest.raises(InputError, match="trails: not an evaluation setting; did you mean"):
        EvaluationSettings.from_options(trails=3)
    with pytest.raises(InputError, match=r"estimator: .*paper"):
        EvaluationSettings(estimator="isam2", paper_metrics=True)


def test_every_setting_with_a_text_form_has_a_flag_that_shows_its_default():
    with_text = {
        s.name for s in EvaluationSettings.options() if s.type is not object or s.from_text
    }
    assert set(EVALUATION_FLAGS) == with_text
    args = build_parser().parse_args(["evaluate", "DIR"])
    assert evaluation_settings(args) == EvaluationSettings()
    for name in EVALUATION_FLAGS:
        spec = EvaluationSettings.option(name)
        shown = _spaced(setting_help(name))
        assert spec.help in shown
        if spec.type is bool:
            assert "default: off" in shown and spec.default is False
            continue
        assert f"default {spec.default!r}" in shown and spec.kind() in shown
        text = "exclude" if name == "unlocalizable" else _text(spec.default)
        given = build_parser().parse_args(["evaluate", "DIR", flag_of(name), text])
        assert evaluation_settings(given) == EvaluationSettings()


def test_evaluate_flags_parse_into_settings_and_errors_name_the_flag():
    argv = ["evaluate", "DIR", "--trials", "5", "--unlocalizable", "penalty=1.5"]
    args = build_parser().parse_args([*argv, "--paper-metrics"])
    assert evaluation_settings(args) == EvaluationSettings(
        trials=5, unlocalizable=("penalty", 1.5), paper_metrics=True
    )
    for bad, flag in (
        (["--trials", "0"], "--trials"),
        (["--init-sigma", "inf"], "--init-sigma"),
        (["--chunk-trials", "0"], "--chunk-trials"),
        (["--unlocalizable", "penalty=-1"], "--unlocalizable"),
        (["--estimator", "smoothing", "--paper-metrics"], "--estimator"),
    ):
        with pytest.raises(InputError) as caught:
            evaluation_settings(build_parser().parse_args(["evaluate", "DIR", *bad]))
        assert caught.value.field == flag


def test_settings_and_keyword_forms_give_the_same_evaluation():
    scn = load_scenario("case1")
    traj = plan(scn, "astar").trajectories
    by_keywords = evaluate(scn, traj, trials=2, seed=4, init="previous")
    settings = EvaluationSettings(trials=2, seed=4, init="previous")
    by_settings = evaluate(scn, traj, settings)
    np.testing.assert_array_equal(by_keywords.raw.estimates, by_settings.raw.estimates)
    assert by_keywords.summary == by_settings.summary
    # keywords next to settings replace its fields
    replaced = evaluate(scn, traj, settings, trials=1)
    assert replaced.summary["trials"] == 1
    with pytest.raises(InputError, match="settings: expected EvaluationSettings"):
        evaluate(scn, traj, {"trials": 2})


# -- failure causes ------------------------------------------------------------------------------


ANCHORS = [
    {"name": "a0", "start": [3, 3], "goal": [3, 3], "anchor": True},
    {"name": "a1", "start": [3, 7], "goal": [3, 7], "anchor": True},
    {"name": "a2", "start": [8, 3], "goal": [8, 3], "anchor": True},
]


def _box_scenario(robots: list[dict], **kw) -> Scenario:
    data = {
        "name": "causes",
        "bounds": {"x": [0, 30], "y": [0, 10]},
        "robots": robots,
        "sensing_radius": 6.0,
        "constraints": {"e_bound": 1.0},
        "roadmap": {"samples": 300, "max_edge": 2.5, "neighbors": 8},
    }
    data.update(kw)
    return Scenario.from_dict(data)


def _written(tmp_path, result, name: str) -> dict:
    from lcgp_gtsam.io.plan_dir import write_plan

    out = write_plan(tmp_path / name, result)
    return json.loads((out / "plan.json").read_text())


def test_failure_causes_are_enum_values_in_plan_json(tmp_path):
    wall = {"polygon": {"points": [[0, 4.9], [22, 4.9], [22, 5.1], [0, 5.1]]}}
    scn = _box_scenario(
        [*ANCHORS, {"name": "n0", "start": [6, 2], "goal": [6, 8]}], obstacles=[wall]
    )
    res = plan(scn, "lcgp", max_orderings=2)
    assert not res.success and res.cause is FailureCause.LOCALIZABILITY
    assert all(a.cause is FailureCause.LOCALIZABILITY for a in res.attempts)
    meta = _written(tmp_path, res, "lc")
    assert meta["cause"] == "localizability"
    assert {a["cause"] for a in meta["orderings"]} == {"localizability"}
    back = load_plan_result(tmp_path / "lc")
    assert back.cause is FailureCause.LOCALIZABILITY
    assert all(a.cause is FailureCause.LOCALIZABILITY for a in back.attempts)

    far = _box_scenario([*ANCHORS, {"name": "n0", "start": [28, 2], "goal": [28, 8]}])
    infeasible = plan(far, "lcgp")
    assert infeasible.cause is FailureCause.START_LC and infeasible.cause.proven
    meta = _written(tmp_path, infeasible, "far")
    assert meta["cause"] == "start_lc" and meta["infeasible"][0]["kind"] == "start_lc"
    assert load_plan_result(tmp_path / "far").cause is FailureCause.START_LC

    timed = plan(load_scenario("case1"), "rrt", time_limit=0.0)
    assert timed.cause is FailureCause.TIME_LIMIT
    assert _written(tmp_path, timed, "timed")["cause"] == "time_limit"
    done = plan(load_scenario("case1"), "astar")
    assert done.cause is None and _written(tmp_path, done, "ok")["cause"] is None


def test_budget_failures_say_which_budget():
    scn = load_scenario("case1")
    rrt = plan(scn, "rrt", max_iterations=1, max_orderings=1)
    assert not rrt.success and rrt.cause is FailureCause.ITERATION_LIMIT
    field = plan(scn, "potential-field", max_iterations=1)
    assert not field.success and field.cause is FailureCause.ITERATION_LIMIT


def test_a_cause_text_reads_back_as_its_member():
    assert FailureCause.of("collision") is FailureCause.COLLISION
    assert FailureCause.of("a plugin's own word") is FailureCause.UNKNOWN
    assert FailureCause.of(None) is None
    assert FailureCause.COLLISION == "collision"


# -- guarantee profiles ---------------------------------------------------------------------------


@pytest.mark.parametrize("planner", PLANNERS)
def test_plan_fills_both_profiles_as_gtsam_computes_them(planner):
    scn = load_scenario("case1")
    res = plan(scn, planner)
    assert res.lambda_min is not None and res.crlb is not None
    T = res.trajectories.shape[1]
    assert res.lambda_min.shape == res.crlb.shape == (T,)
    m = int((~scn.anchors).sum())
    for t in range(T):
        fim = fim_gtsam(res.trajectories[:, t], scn.anchors, scn.sensing_radius, scn.noise)
        eig = np.linalg.eigvalsh(fim)
        assert math.isclose(res.lambda_min[t], eig[0], rel_tol=1e-6, abs_tol=1e-9)
        crlb = math.sqrt(np.trace(np.linalg.inv(fim)) / m) if eig[0] > 1e-12 else math.inf
        assert math.isclose(res.crlb[t], crlb, rel_tol=1e-6)


def test_an_infeasible_plan_has_both_profiles_too():
    far = _box_scenario([*ANCHORS, {"name": "n0", "start": [28, 2], "goal": [28, 8]}])
    res = plan(far, "lcgp")
    assert not res.success and not res.attempts
    assert res.lambda_min is not None and res.crlb is not None
