"""Starting the command line: `lcgp --help` imports no command, a command imports only its own
module, and the first compile of the kernels is announced on stderr."""

from __future__ import annotations

import importlib
import json
import os
import re
import subprocess
import sys

from lcgp_gtsam import _jit
from lcgp_gtsam.cli.main import ANNOUNCING_LOGGERS, COMMAND_MODULES, COMMANDS, invoked_command

#: Modules that take long to import; `lcgp --help` needs none of them.
HEAVY = ("numba", "scipy", "gtsam", "pandas", "matplotlib", "networkx", "shapely", "dask")


def _python(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=600,
        check=False,
    )


def test_the_command_table_lists_what_the_modules_register():
    for module, _summary in COMMAND_MODULES.values():
        importlib.import_module(module)
    assert set(COMMANDS) == set(COMMAND_MODULES)
    for name, (_module, summary) in COMMAND_MODULES.items():
        assert COMMANDS[name][2] == summary, name
    assert ANNOUNCING_LOGGERS == (_jit.COMPILE_LOGGER,)


def test_the_invoked_command_is_the_first_word_that_is_not_an_option():
    assert invoked_command(["plan", "case1", "--out", "x"]) == "plan"
    assert invoked_command(["-v", "-q", "show", "case1"]) == "show"
    assert invoked_command(["--help"]) is None
    assert invoked_command(["--version"]) is None
    assert invoked_command(["bogus", "plan"]) is None
    assert invoked_command(["--", "plan"]) is None
    assert invoked_command([]) is None


def test_help_imports_no_command_and_no_heavy_library():
    code = (
        "import contextlib, io, json, sys\n"
        "from lcgp_gtsam.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    status = main(['--help'])\n"
        "print(json.dumps({'status': status, 'help': out.getvalue(),\n"
        "                  'modules': sorted(sys.modules)}))"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["status"] == 0
    for name in COMMAND_MODULES:
        assert re.search(rf"^ +{re.escape(name)}(\s|$)", result["help"], re.M), name
    loaded = set(result["modules"])
    heavy = sorted(m for m in loaded if m.split(".")[0] in HEAVY)
    assert heavy == []
    assert not any(module in loaded for module, _ in COMMAND_MODULES.values())


def test_a_command_imports_only_its_own_module():
    code = (
        "import contextlib, io, json, sys\n"
        "from lcgp_gtsam.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    status = main(['study', '--help'])\n"
        "print(json.dumps({'status': status, 'modules': sorted(sys.modules)}))"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["status"] == 0
    loaded = {m for m in result["modules"] if m.startswith("lcgp_gtsam.cli.")}
    assert loaded == {"lcgp_gtsam.cli.main", "lcgp_gtsam.cli.study"}


def test_the_first_plan_after_an_install_announces_the_compile_and_a_warm_cache_does_not(
    tmp_path,
):
    """An empty kernel cache is what a fresh install has: the first `lcgp plan` says once that
    it compiles; the next one, with the cache that plan filled, says nothing."""
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    env = {"NUMBA_CACHE_DIR": str(cache)}

    def plan(out: str) -> subprocess.CompletedProcess[str]:
        argv = ["plan", "case1", "--out", str(tmp_path / out)]
        return _python(
            f"import sys\nfrom lcgp_gtsam.cli.main import main\nsys.exit(main({argv}))", env
        )

    cold = plan("cold")
    assert cold.returncode == 0, cold.stderr
    assert cold.stderr.splitlines() == [f"lcgp: {_jit.compile_message()}"]
    assert any(cache.iterdir()), "the kernels were cached"
    warm = plan("warm")
    assert warm.returncode == 0, warm.stderr
    assert warm.stderr == ""
    cold_plan = (tmp_path / "cold" / "trajectories.csv").read_bytes()
    assert (tmp_path / "warm" / "trajectories.csv").read_bytes() == cold_plan
