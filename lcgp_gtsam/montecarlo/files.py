"""The resumable trial chunks of an evaluation (result files: :mod:`lcgp_gtsam.io.evaluation_dir`).

While trials run, every finished chunk of trials is saved at once as
``OUT/chunks/trials-FIRST-LAST.npz`` (raw estimates, status codes, iterations, and the NEES of
the trajectory estimators; written to a
temporary name and renamed, so a killed run never leaves a half-written chunk). Next to them
``OUT/chunks/manifest.json`` holds the fingerprints of everything the numbers depend on: the
plan's (trajectories, scenario, planner) and the evaluation settings' (seed, trials, init,
init_sigma, variant, noise). Every chunk file carries the same two fingerprints, so a chunk is
recognised as belonging to another run even without the manifest. ``--resume`` refuses a
manifest of another run (naming what differs), recomputes with a warning any chunk file that
is unreadable or carries other fingerprints, and runs only the missing trials; because trial
k depends on (seed, k) alone and the final tables are computed from the assembled arrays, the
final files are byte-identical to an uninterrupted run. The chunk files can be deleted once
the run has finished. While an evaluation writes OUT it holds the lock file ``OUT/.lcgp.lock``
(:class:`lcgp_gtsam._atomic.FolderLock`): a second evaluation into the same folder is refused.
"""

from __future__ import annotations

import io
import json
import math
import re
import sys
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from lcgp_gtsam._atomic import atomic_write_bytes, atomic_write_text
from lcgp_gtsam.errors import InputError
from lcgp_gtsam.montecarlo.trials import ChunkResult

CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"
MANIFEST_FORMAT = 2
_CHUNK_RE = re.compile(r"^trials-(\d{6,})-(\d{6,})\.npz$")


def json_ready(value: Any) -> Any:
    """Plain JSON data: numpy scalars to Python, NaN and infinities to null (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


class ChunkStore:
    """The ``chunks/`` folder of one output directory (see the module docstring).

    ``plan_fingerprint`` identifies what is scored, ``settings_fingerprint`` how; ``settings``
    (a dict) is what the manifest records and names when a resume is refused.
    """

    def __init__(
        self,
        out_dir: str | Path,
        plan_fingerprint: str,
        settings_fingerprint: str,
        settings: dict[str, Any],
        shape: tuple[int, int, int],
    ) -> None:
        self.dir = Path(out_dir) / CHUNK_DIR
        self.plan_fingerprint = plan_fingerprint
        self.settings_fingerprint = settings_fingerprint
        self.settings = settings
        self.shape = shape  # (S, m, d) of one trial's estimates

    def _files(self) -> Iterable[tuple[Path, int, int]]:
        if not self.dir.is_dir():
            return []
        out = []
        for p in sorted(self.dir.iterdir()):
            m = _CHUNK_RE.match(p.name)
            if m:
                out.append((p, int(m.group(1)), int(m.group(2))))
        return out

    def start(self, resume: bool) -> list[ChunkResult]:
        """Prepare the folder; with ``resume``, return the chunks already computed.

        Without ``resume`` earlier chunk files are removed, so a fresh run never mixes with
        an old one. Resuming next to a manifest of another plan or other settings is an
        ``InputError`` rather than a silent mix of two experiments; a chunk file that cannot
        be read, or that carries fingerprints of another run, is recomputed with a warning.
        """
        manifest = self.dir / MANIFEST
        if resume and manifest.is_file():
            try:
                old = json.loads(manifest.read_text())
            except (json.JSONDecodeError, OSError, UnicodeDecodeError):
                old = {}
            if (
                old.get("plan_fingerprint") != self.plan_fingerprint
                or old.get("settings_fingerprint") != self.settings_fingerprint
            ):
                differs = [
                    k for k, v in self.settings.items() if old.get("settings", {}).get(k) != v
                ]
                if old.get("format") != MANIFEST_FORMAT:
                    differs = ["the format: written by an older version"]
                elif old.get("plan_fingerprint") != self.plan_fingerprint:
                    differs.insert(0, "the plan scored")
                what = ", ".join(differs) if differs else "scenario or trajectories"
                raise InputError(
                    "--resume",
                    f"{self.dir} holds trials of a different run (differs in: {what}); "
                    "run without --resume to start over",
                )
        loaded: list[ChunkResult] = []
        for path, first, last in self._files():
            if not resume:
                path.unlink()
                continue
            chunk, problem = self._load(path, first, last)
            if chunk is None:
                _warn(f"{path}: {problem}; recomputing its trials")
                path.unlink()
            else:
                loaded.append(chunk)
        if not resume or not manifest.is_file():
            body = {
                "format": MANIFEST_FORMAT,
                "plan_fingerprint": self.plan_fingerprint,
                "settings_fingerprint": self.settings_fingerprint,
                "settings": self.settings,
            }
            atomic_write_text(manifest, json.dumps(json_ready(body), indent=2) + "\n")
        return loaded

    def _load(self, path: Path, first: int, last: int) -> tuple[ChunkResult | None, str]:
        try:
            with np.load(path) as data:
                plan_fp = str(data["plan_fingerprint"]) if "plan_fingerprint" in data else None
                settings_fp = (
                    str(data["settings_fingerprint"]) if "settings_fingerprint" in data else None
                )
                chunk = ChunkResult(
                    trials=data["trials"],
                    estimates=data["estimates"],
                    status=data["status"],
                    iterations=data["iterations"],
                    nees=data.get("nees"),
                )
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            return None, f"unreadable chunk file ({type(exc).__name__})"
        if plan_fp is None or settings_fp is None:
            return None, "carries no fingerprints (written by an older version)"
        if plan_fp != self.plan_fingerprint:
            return None, "computed for another plan"
        if settings_fp != self.settings_fingerprint:
            return None, "computed with other evaluation settings"
        k = chunk.trials.shape[0]
        ok = (
            k == last - first + 1
            and np.array_equal(chunk.trials, np.arange(first, last + 1))
            and chunk.estimates.shape == (k, *self.shape)
            and chunk.status.shape == (k, self.shape[0])
            and chunk.iterations.shape == (k, self.shape[0])
            and (chunk.nees is None or chunk.nees.shape == (k, *self.shape[:2]))
        )
        return (chunk, "") if ok else (None, "holds arrays of the wrong shape")

    def save(self, chunk: ChunkResult) -> None:
        first, last = int(chunk.trials[0]), int(chunk.trials[-1])
        buf = io.BytesIO()
        arrays: dict[str, np.ndarray] = {
            "trials": chunk.trials,
            "estimates": chunk.estimates,
            "status": chunk.status,
            "iterations": chunk.iterations,
            "plan_fingerprint": np.array(self.plan_fingerprint),
            "settings_fingerprint": np.array(self.settings_fingerprint),
        }
        if chunk.nees is not None:
            arrays["nees"] = chunk.nees
        np.savez(buf, **arrays)  # type: ignore[arg-type]
        atomic_write_bytes(self.dir / f"trials-{first:06d}-{last:06d}.npz", buf.getvalue())
