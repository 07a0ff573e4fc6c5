"""The compiled kernels' cache stays out of the package folder (and out of other packages')."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import lcgp_gtsam

PACKAGE = Path(lcgp_gtsam.__file__).resolve().parent

SCRIPT = """
import numba
from lcgp_gtsam.estimation import lc_kernel

@numba.njit(cache=True)
def other_package_kernel(x):
    return x + 1

print(lc_kernel.e_check._cache._cache_path)
print(other_package_kernel._cache._cache_path)
print(repr(numba.config.CACHE_DIR))
"""


def _run(tmp_path: Path, **env: str) -> list[str]:
    environ = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    environ.update(env)
    script = tmp_path / "other_package.py"
    script.write_text(SCRIPT)
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=environ, check=True
    )
    return out.stdout.strip().splitlines()


def test_kernels_cache_in_the_user_cache_folder_not_the_package(tmp_path):
    ours, theirs, setting = _run(tmp_path, XDG_CACHE_HOME=str(tmp_path / "cache"))
    assert Path(ours).is_relative_to(tmp_path / "cache" / "lcgp-gtsam" / "numba")
    assert not Path(ours).is_relative_to(PACKAGE)
    # another package's kernel keeps numba's default: next to its own source file
    assert Path(theirs).is_relative_to(tmp_path) and "lcgp-gtsam" not in theirs
    assert setting == "''"


def test_numba_cache_dir_chooses_the_folder(tmp_path):
    ours, _, _ = _run(tmp_path, NUMBA_CACHE_DIR=str(tmp_path / "chosen"))
    assert Path(ours).is_relative_to(tmp_path / "chosen")


def test_an_unwritable_user_cache_falls_back_to_numbas_choice(tmp_path):
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("")  # a file where the cache folder would go: cannot be created
    ours, _, _ = _run(tmp_path, XDG_CACHE_HOME=str(blocked))
    assert "lcgp-gtsam" not in ours
