"""The command line: shared -v/-q options, `lcgp scenarios`, `show`, `plot`, `animate`, and
one-line errors with exit code 2 for every bad input."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image
from test_figures import scenario_3d

from lcgp_gtsam.cli.main import COMMANDS, build_parser, main
from lcgp_gtsam.io.plan_dir import load_plan_dir
from lcgp_gtsam.model.bundled import PAPER_CASES, bundled_scenarios
from lcgp_gtsam.model.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def figure_paths(out: Path) -> list[Path]:
    """The figures in a figures folder, without its manifest (``figures.json``)."""
    return sorted(p for p in out.iterdir() if p.name != "figures.json")


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory) -> Path:
    """case 1 planned by A* (fast; it even violates the LC at some timesteps)."""
    d = tmp_path_factory.mktemp("plans") / "case1-astar"
    assert main(["plan", "case1", "--planner", "astar", "--out", str(d)]) == 0
    return d


@pytest.fixture(scope="module")
def evaluated_dir(plan_dir, tmp_path_factory) -> Path:
    """The same plan with a (tiny) Monte Carlo evaluation in DIR/evaluation."""
    d = tmp_path_factory.mktemp("evaluated") / "case1-astar"
    shutil.copytree(plan_dir, d)
    assert main(["evaluate", str(d), "--trials", "2", "-q"]) == 0
    assert (d / "evaluation" / "timesteps.csv").is_file()
    return d


# -- options shared by every command ----------------------------------------------------------

#: The fewest arguments each command parses with (the handler is replaced in the test).
MINIMAL_ARGS = {
    "scenarios": [],
    "validate": ["case1"],
    "show": ["case1", "-o", "x.png"],
    "plan": ["case1", "--out", "x"],
    "check": ["x"],
    "evaluate": ["x"],
    "execute": ["x", "--out", "y"],
    "plot": ["x"],
    "animate": ["x", "-o", "x.gif"],
    "reproduce": [],
    "study": ["grid.yaml", "--out", "y"],
    "export": ["x", "--format", "tum", "--out", "y"],
    "localize": ["--scenario", "case1", "--ranges", "r.csv", "--out", "y"],
    "simulate-ranges": ["x", "--out", "y"],
}


def test_every_command_accepts_verbose_and_quiet_before_and_after_its_name(monkeypatch):
    build_parser()  # registers every command
    assert set(COMMANDS) == set(MINIMAL_ARGS), "give a new command its minimal arguments here"
    seen: list[tuple[int, bool, bool]] = []

    def record(args: argparse.Namespace) -> int:
        seen.append((args.verbose, args.quiet, args.progress))
        return 0

    for name, (add_arguments, _handler, help_) in list(COMMANDS.items()):
        monkeypatch.setitem(COMMANDS, name, (add_arguments, record, help_))
    cases = {
        (): (0, False, True),
        ("-v",): (1, False, True),
        ("-vv",): (2, False, True),
        ("--verbose", "--verbose"): (2, False, True),
        ("-q",): (0, True, False),
        ("--quiet",): (0, True, False),
    }
    for name, rest in MINIMAL_ARGS.items():
        for flags, expected in cases.items():
            for argv in ([*flags, name, *rest], [name, *rest, *flags]):
                seen.clear()
                assert main(argv) == 0, argv
                assert seen == [expected], argv
        seen.clear()
        assert main(["-v", name, *rest, "-v"]) == 0  # both places add up
        assert seen == [(2, False, True)]


def test_quiet_and_verbose_together_is_one_line_exit_2(capsys):
    code, out, err = run(["-q", "validate", "case1", "-v"], capsys)
    assert code == 2 and out == ""
    assert "--quiet" in one_error_line(err)


def test_messages_go_to_stderr_and_results_to_stdout(capsys):
    code, out, err = run(["validate", "case1"], capsys)
    assert code == 0 and out.startswith("scenario   case1-rectangle-6robots")
    assert err == ""
    code, out2, err = run(["-v", "validate", "case1"], capsys)
    assert code == 0 and out2 == out
    assert "lcgp: building the roadmap of case1-rectangle-6robots" in err.splitlines()
    code, _, err = run(["scenarios", "-vv"], capsys)
    assert code == 0
    debug = [line for line in err.splitlines() if line.startswith("lcgp: debug: loading")]
    assert len(debug) == len(bundled_scenarios())
    code, out3, err = run(["validate", "case1", "-q"], capsys)
    assert code == 0 and out3 == out and err == ""


def test_quiet_turns_the_evaluation_progress_bar_off(plan_dir, tmp_path, capsys):
    args = ["evaluate", str(plan_dir), "--trials", "2", "--out"]
    code, _, err = run([*args, str(tmp_path / "a")], capsys)
    assert code == 0 and "100%|" in err  # the progress bar
    code, _, err = run(["-q", *args, str(tmp_path / "b")], capsys)
    assert code == 0 and err == ""
    code, _, err = run([*args, str(tmp_path / "c"), "--quiet"], capsys)
    assert code == 0 and err == ""


def test_help_lists_the_allowed_values_of_choice_options(capsys):
    code, out, _ = run(["show", "--help"], capsys)
    assert code == 0 and "{png,pdf,svg,jpg}" in out and "bundled name" in out
    code, out, _ = run(["plot", "--help"], capsys)
    assert code == 0 and "{png,pdf,svg}" in out
    for name in ("validate", "plan"):
        code, out, _ = run([name, "--help"], capsys)
        assert code == 0 and "see `lcgp scenarios`" in " ".join(out.split())


def test_version_usage_errors_and_unknown_commands(capsys):
    code, out, _ = run(["--version"], capsys)
    assert code == 0 and out.startswith("lcgp-gtsam ")
    code, _, err = run([], capsys)
    assert code == 2 and "COMMAND" in one_error_line(err)
    code, _, err = run(["frobnicate"], capsys)
    assert code == 2 and "invalid choice" in one_error_line(err)
    code, _, err = run(["plot", "x", "--format", "gif"], capsys)
    assert code == 2 and "--format" in one_error_line(err)
    code, _, err = run(["animate", "x"], capsys)
    assert code == 2 and "-o/--output" in one_error_line(err)


# -- lcgp scenarios ---------------------------------------------------------------------------


def test_scenarios_lists_every_bundled_scenario(capsys):
    code, out, err = run(["scenarios"], capsys)
    assert code == 0 and err == ""
    header, *rows = out.splitlines()
    assert header.split()[:5] == ["name", "alias", "robots", "anchors", "dim"]
    table = {row.split()[0]: row.split() for row in rows}
    assert list(table) == list(bundled_scenarios())
    for k, full in PAPER_CASES.items():
        _name, alias, robots, anchors, dim, *description = table[full]
        scn = load_scenario(f"case{k}")
        assert alias == f"case{k}"
        assert (int(robots), int(anchors), int(dim)) == (
            len(scn.robots),
            int(scn.anchors.sum()),
            2,
        )
        assert " ".join(description).startswith(f"Paper case {k}:")
    for n in (20, 50, 100):
        _name, alias, robots, *_ = table[f"scale-{n}robots"]
        assert alias == "-" and int(robots) == n


def test_scenarios_paths_point_at_the_files(capsys):
    code, out, _ = run(["scenarios", "--paths"], capsys)
    assert code == 0
    rows = [line.split(maxsplit=1) for line in out.splitlines()]
    assert [name for name, _ in rows] == list(bundled_scenarios())
    for name, path in rows:
        p = Path(path)
        assert p.is_file() and p.name == f"{name}.yaml"
        assert load_scenario(p) == load_scenario(name)


# -- lcgp show --------------------------------------------------------------------------------


def test_show_infers_the_format_from_the_suffix_or_adds_it(tmp_path, capsys):
    png = tmp_path / "case1.png"
    code, out, _ = run(["show", "case1", "-o", str(png)], capsys)
    assert code == 0 and out.strip() == f"wrote {png}"
    assert png.read_bytes()[:8] == PNG_MAGIC
    code, out, _ = run(
        ["show", "case1", "-o", str(tmp_path / "drawing"), "--format", "svg"], capsys
    )
    assert code == 0 and (tmp_path / "drawing.svg").is_file()
    assert b"<svg" in (tmp_path / "drawing.svg").read_bytes()[:2000]
    code, _, _ = run(["show", "case1", "-o", str(tmp_path / "c.pdf"), "--format", "pdf"], capsys)
    assert code == 0 and (tmp_path / "c.pdf").read_bytes()[:4] == b"%PDF"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pdf", "case1.png", "drawing.svg"]


def test_show_of_a_3d_scenario_puts_a_side_view_beside_the_top_view(tmp_path, capsys):
    src = tmp_path / "tiny3d.yaml"
    src.write_text(scenario_3d().to_yaml())
    flat, tall = tmp_path / "flat.png", tmp_path / "tall.png"
    assert run(["show", "case1", "-o", str(flat)], capsys)[0] == 0
    assert run(["show", str(src), "-o", str(tall), "--roadmap"], capsys)[0] == 0
    with Image.open(flat) as a, Image.open(tall) as b:
        assert a.width < 1.3 * a.height  # one square map
        assert b.width > 1.6 * b.height  # two views side by side


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["show", "case1", "-o", "x.gif"], "--output: unsupported image type '.gif'"),
        (["show", "case1", "-o", "x.png", "--format", "pdf"], "--format: pdf contradicts"),
        (["show", "nope", "-o", "x.png"], "nope: no such file or bundled scenario"),
        (["show", "case9", "-o", "x.png"], "did you mean"),
        (["show", "case1"], "-o/--output"),
    ],
)
def test_show_bad_inputs_exit_2_with_one_line(argv, expect, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(argv, capsys)
    assert code == 2 and expect in one_error_line(err)
    assert os.listdir(tmp_path) == []


# -- lcgp plot --------------------------------------------------------------------------------


def test_plot_writes_snapshots_and_lambda_min(plan_dir, tmp_path, capsys):
    out = tmp_path / "figs"
    code, stdout, err = run(["plot", str(plan_dir), "-o", str(out)], capsys)
    assert code == 0, err
    # figures.json: the manifest of the figures plot wrote (its folder is verified by it)
    assert sorted(p.name for p in out.iterdir()) == [
        "figures.json",
        "lambda_min.png",
        "snapshots.png",
    ]
    assert stdout.splitlines() == [
        f"wrote {out / 'snapshots.png'}",
        f"wrote {out / 'lambda_min.png'}",
    ]
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == PNG_MAGIC and p.stat().st_size > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figs"]  # no temporary folder left


def test_plot_adds_the_error_plots_of_an_evaluation(evaluated_dir, capsys):
    code, stdout, err = run(["plot", str(evaluated_dir), "--format", "svg"], capsys)
    assert code == 0, err
    out = evaluated_dir / "figures"  # the default folder
    names = ["errors.svg", "lambda_min.svg", "robot_errors.svg", "snapshots.svg"]
    assert sorted(p.name for p in out.iterdir()) == sorted([*names, "figures.json"])
    assert sorted(Path(line.removeprefix("wrote ")).name for line in stdout.splitlines()) == names
    for p in out.glob("*.svg"):
        assert b"<svg" in p.read_bytes()[:2000]
    # text stays text in an SVG: the labels, the key and what the error bars are
    svg = {p.name: p.read_text() for p in figure_paths(out)}
    assert "x (m)" in svg["snapshots.svg"] and "y (m)" in svg["snapshots.svg"]
    assert "anchors" in svg["snapshots.svg"] and "scale-bar" in svg["snapshots.svg"]
    summary = json.loads((evaluated_dir / "evaluation" / "summary.json").read_text())
    assert f"95% CI of the mean error, N = {summary['trials']} trials" in svg["errors.svg"]
    assert "CRLB (RMS bound)" in svg["errors.svg"]
    assert "position error" not in svg["errors.svg"]


def test_plot_style_paper_writes_column_wide_serif_pdfs(evaluated_dir, tmp_path, capsys):
    import re

    out = tmp_path / "paper"
    code, _, err = run(["plot", str(evaluated_dir), "--style", "paper", "-o", str(out)], capsys)
    assert code == 0, err
    names = ["errors.pdf", "lambda_min.pdf", "robot_errors.pdf", "snapshots.pdf"]
    assert [p.name for p in figure_paths(out)] == names
    for p in figure_paths(out):
        data = p.read_bytes()
        assert data[:5] == b"%PDF-"
        assert re.search(rb"/BaseFont /[\w+]*Serif", data), p.name  # serif fonts, as text
        (box,) = re.findall(rb"/MediaBox \[ *0 0 ([0-9.]+) ([0-9.]+) *\]", data)
        width = float(box[0]) / 72.0  # inches
        wide = p.name == "snapshots.pdf"  # five panels: two columns wide
        assert width == pytest.approx(7.16 if wide else 3.5, abs=0.01), p.name
    code, _, err = run(
        ["plot", str(evaluated_dir), "--style", "paper", "--format", "png", "-o", str(out)],
        capsys,
    )
    assert code == 0 and (out / "snapshots.png").read_bytes()[:8] == PNG_MAGIC
    code, _, err = run(["plot", str(evaluated_dir), "--style", "poster"], capsys)
    assert code == 2 and "--style" in err


def test_plot_into_an_existing_folder_replaces_only_its_own_files(plan_dir, tmp_path, capsys):
    out = tmp_path / "existing"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "snapshots.png").write_text("old")
    code, _, err = run(["plot", str(plan_dir), "-o", str(out)], capsys)
    assert code == 2 and "notes.txt" in err and "--force" in err  # a user's file: refused
    assert (out / "snapshots.png").read_text() == "old"
    assert run(["plot", str(plan_dir), "-o", str(out), "--force"], capsys)[0] == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "figures.json",
        "lambda_min.png",
        "notes.txt",
        "snapshots.png",
    ]
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "snapshots.png").read_bytes()[:8] == PNG_MAGIC


def test_plot_of_an_unfinished_evaluation_warns_and_skips_the_error_plots(
    plan_dir, tmp_path, capsys
):
    d = tmp_path / "plan"
    shutil.copytree(plan_dir, d)
    (d / "evaluation" / "chunks").mkdir(parents=True)
    code, stdout, err = run(["plot", str(d), "-o", str(tmp_path / "figs")], capsys)
    assert code == 0 and len(stdout.splitlines()) == 2
    assert err.startswith("lcgp: warning: ") and "timesteps.csv" in err


def test_plot_bad_inputs_exit_2_with_one_line(plan_dir, tmp_path, capsys):
    code, _, err = run(["plot", str(tmp_path / "missing")], capsys)
    assert code == 2 and "no such folder" in one_error_line(err)
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = run(["plot", str(empty)], capsys)
    assert code == 2 and one_error_line(err).endswith(
        "is not a result folder of lcgp (lcgp plot takes a plan, evaluation, localization or "
        "execution folder)"
    )
    (empty / "trajectories.csv").write_text("robot,t,x,y\n")
    code, _, err = run(["plot", str(empty)], capsys)
    assert code == 2 and "has no scenario.yaml" in one_error_line(err)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    code, _, err = run(["plot", str(plan_dir), "-o", str(a_file)], capsys)
    assert code == 2 and one_error_line(err).startswith("error: --output:")
    broken = tmp_path / "broken"
    shutil.copytree(plan_dir, broken)
    (broken / "evaluation").mkdir()
    (broken / "evaluation" / "timesteps.csv").write_text("t,mean_error\n0,0.1\n")
    code, _, err = run(["plot", str(broken), "-o", str(tmp_path / "never")], capsys)
    assert code == 2 and "timesteps.csv: missing column(s) ci95, crlb" in one_error_line(err)
    assert not (tmp_path / "never").exists()  # nothing half written under the final name
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".never")]


# -- lcgp animate -----------------------------------------------------------------------------


def test_animate_writes_a_gif_with_one_frame_per_timestep(plan_dir, tmp_path, capsys):
    out = tmp_path / "anim" / "plan.gif"
    code, stdout, err = run(["animate", str(plan_dir), "-o", str(out), "--fps", "5"], capsys)
    assert code == 0, err
    _scn, traj, _meta = load_plan_dir(plan_dir)
    steps = traj.shape[1]

    def frame_durations() -> list[int]:
        with Image.open(out) as im:
            assert im.format == "GIF"
            durations = []
            for k in range(im.n_frames):
                im.seek(k)
                durations.append(im.info["duration"])
        return durations

    # one frame per timestep (each title names its t) at 5 fps; the last one is held 1 s
    # longer (the GIF writer merges the identical held frames into one long frame)
    durations = frame_durations()
    assert len(durations) == steps > 1
    assert set(durations[:-1]) == {200} and durations[-1] == 1200
    assert stdout.strip() == f"wrote {out} ({steps} timesteps at 5 fps)"
    assert sorted(p.name for p in out.parent.iterdir()) == ["plan.gif"]
    code, _, _ = run(["animate", str(plan_dir), "-o", str(out), "--hold", "0", "-q"], capsys)
    durations = frame_durations()  # the default 8 fps (GIF stores whole centiseconds), no hold
    assert code == 0 and len(durations) == steps and set(durations) == {120}


@pytest.mark.parametrize(
    ("extra", "expect"),
    [
        (["-o", "plan.mp4"], "--output: animations are written as .gif"),
        (["-o", "plan.gif", "--fps", "0"], "--fps: must be at least 1"),
        (["-o", "plan.gif", "--fps", "fast"], "--fps: expected an integer"),
        (["-o", "plan.gif", "--hold", "-1"], "--hold: must be at least 0"),
    ],
)
def test_animate_bad_inputs_exit_2_with_one_line(
    plan_dir, extra, expect, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["animate", str(plan_dir), *extra], capsys)
    assert code == 2 and expect in one_error_line(err)
    assert os.listdir(tmp_path) == []


def test_animate_of_a_missing_plan_dir(tmp_path, capsys):
    code, _, err = run(["animate", str(tmp_path / "nope"), "-o", str(tmp_path / "a.gif")], capsys)
    assert code == 2 and "no such plan directory" in one_error_line(err)


# -- the module entry point -------------------------------------------------------------------


def test_python_dash_m_runs_the_command_line(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    ok = subprocess.run(
        [sys.executable, "-m", "lcgp_gtsam", "scenarios"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        check=False,
    )
    assert ok.returncode == 0 and "case3-adversarial1-8robots" in ok.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "lcgp_gtsam", "plot", "missing", "-v"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        check=False,
    )
    assert bad.returncode == 2 and bad.stdout == ""
    assert "missing: no such folder" in one_error_line(bad.stderr)
