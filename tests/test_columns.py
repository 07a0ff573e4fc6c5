"""The one column vocabulary of the result tables: the names every table writes are the
documented ones (docs/formats.md), and tables written under the older names are still read,
with a warning naming each renamed column."""

from __future__ import annotations

import warnings
from pathlib import Path

import pandas as pd
import pytest
from test_execute import safe_plan, tiny_scenario

from lcgp_gtsam.io.columns import current_name, with_current_names
from lcgp_gtsam.io.evaluation_dir import evaluate_into
from lcgp_gtsam.io.execution_dir import execute_into
from lcgp_gtsam.io.study_dir import read_study
from lcgp_gtsam.study import parse_grid, run_study

ROOT = Path(__file__).resolve().parent.parent
#: The tables the evaluation scripts committed (written by evaluation/*.py and lcgp reproduce).
DOCS_TABLES = sorted((ROOT / "docs").glob("*.csv"))


def test_the_checker_rejects_old_and_unknown_names(undocumented_columns):
    assert undocumented_columns(["mle_mean", "ale_ci95_low", "success", "range_model_sigma"]) == []
    assert undocumented_columns(["mle_m", "mle_ci_low", "planned", "mle_average"]) == [
        "mle_m",
        "mle_ci_low",
        "planned",
        "mle_average",
    ]
    assert undocumented_columns(["availability"]) == []  # one run's value (runs.csv)
    assert undocumented_columns(["availability"], study=True) == ["availability"]


@pytest.mark.parametrize("path", DOCS_TABLES, ids=lambda p: p.name)
def test_the_committed_tables_use_documented_names(path, undocumented_columns):
    assert DOCS_TABLES
    columns = pd.read_csv(path, nrows=0).columns
    assert undocumented_columns(columns, study=path.name == "table1.csv") == []


def test_summary_csv_and_runs_csv_use_documented_names(tmp_path, undocumented_columns):
    sc = tiny_scenario()
    evaluate_into(tmp_path / "evaluation", sc, safe_plan(), trials=2, seed=0)
    summary = pd.read_csv(tmp_path / "evaluation" / "summary.csv")
    assert {"mle_mean", "mle_ci95_low", "mle_ci95_high", "mle_std", "mle_n"} <= set(summary)
    assert undocumented_columns(summary.columns) == []
    execute_into(tmp_path / "execution", sc, safe_plan(), runs=2, seed=0)
    runs = pd.read_csv(tmp_path / "execution" / "runs.csv")
    assert {"ale", "mle", "availability", "safe"} <= set(runs)
    assert undocumented_columns(runs.columns) == []


def test_study_csv_uses_documented_names_and_old_ones_are_read(tmp_path, undocumented_columns):
    grid = parse_grid("name: t\nscenarios: [case1]\nplanners: [astar]\ntrials: 2\n")
    out = tmp_path / "study"
    table = run_study(grid, out).table
    assert {"mle_mean", "ad_mean", "availability_mean", "crlb_mean", "success"} <= set(table)
    assert undocumented_columns(table.columns, study=True) == []
    # the same table as an older version wrote it: read under the current names
    old = pd.read_csv(out / "study.csv").rename(
        columns={
            "mle_mean": "mle_m",
            "ad_mean": "ad_m",
            "availability_mean": "availability",
            "crlb_mean": "crlb_mean_m",
            "mle_ci95_low": "mle_ci_low",
        }
    )
    old.to_csv(out / "study.csv", index=False)
    with pytest.warns(FutureWarning, match="mle_m -> mle_mean") as caught:
        back = read_study(out).table
    message = str(caught[0].message)
    for pair in ("ad_m -> ad_mean", "availability -> availability_mean", "mle_ci_low"):
        assert pair in message
    pd.testing.assert_frame_equal(
        back, pd.read_csv(out / "study.csv").rename(columns=lambda c: current_name(c, study=True))
    )
    assert list(back.columns) == list(table.columns)


def test_with_current_names_keeps_a_column_whose_new_name_is_present():
    frame = pd.DataFrame({"mle_m": [1.0], "mle_mean": [2.0], "ale_m": [3.0]})
    with pytest.warns(FutureWarning, match="ale_m -> ale_mean") as caught:
        out = with_current_names(frame, "t.csv")
    assert "mle_m ->" not in str(caught[0].message)
    assert list(out.columns) == ["mle_m", "mle_mean", "ale_mean"]
    assert out["mle_mean"].tolist() == [2.0]
    current = pd.DataFrame({"mle_mean": [1.0]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert with_current_names(current, "t.csv") is current
