"""Evaluation files: resumable chunk files while running, the tidy CSVs and JSON at the end.

While trials run, every finished chunk of trials is saved at once as
``OUT/chunks/trials-FIRST-LAST.npz`` (raw estimates, status codes, iterations; written to a
temporary name and renamed, so a killed run never leaves a half-written chunk). Next to them
``OUT/chunks/manifest.json`` holds a fingerprint of everything the numbers depend on (scenario,
trajectories, seed, init, variant). ``--resume`` loads the chunks whose fingerprint matches and
runs only the missing trials; because trial k depends on (seed, k) alone and the final tables
are computed from the assembled arrays, the final files are byte-identical to an uninterrupted
run. The chunk files can be deleted once the run has finished.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lcgp_gtsam.errors import InputError
from lcgp_gtsam.montecarlo.trials import ChunkResult

CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"
ERRORS = "errors.csv"
TIMESTEPS = "timesteps.csv"
TRIALS = "trials.csv"
SUMMARY_JSON = "summary.json"
SUMMARY_CSV = "summary.csv"
FLOAT_FORMAT = "%.9g"
_CHUNK_RE = re.compile(r"^trials-(\d{6,})-(\d{6,})\.npz$")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write via a temporary file in the same directory and rename: never a partial file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def csv_text(frame: pd.DataFrame) -> str:
    """The one CSV formatting used for every output table (fixed float format, LF endings)."""
    return frame.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")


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


class ChunkStore:
    """The ``chunks/`` folder of one output directory (see the module docstring)."""

    def __init__(
        self,
        out_dir: str | Path,
        fingerprint: str,
        settings: dict[str, Any],
        shape: tuple[int, int, int],
    ) -> None:
        self.dir = Path(out_dir) / CHUNK_DIR
        self.fingerprint = fingerprint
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
        an old one. Resuming chunks computed with other inputs or settings is an ``InputError``
        rather than a silent mix of two experiments.
        """
        manifest = self.dir / MANIFEST
        if resume and manifest.is_file():
            try:
                old = json.loads(manifest.read_text())
            except (json.JSONDecodeError, OSError):
                old = {}
            if old.get("fingerprint") != self.fingerprint:
                differs = [
                    k for k, v in self.settings.items() if old.get("settings", {}).get(k) != v
                ]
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
            chunk = self._load(path, first, last)
            if chunk is None:
                path.unlink()  # unreadable (should not happen with atomic writes): recompute
            else:
                loaded.append(chunk)
        if not resume or not manifest.is_file():
            body = {"format": 1, "fingerprint": self.fingerprint, "settings": self.settings}
            atomic_write_text(manifest, json.dumps(json_ready(body), indent=2) + "\n")
        return loaded

    def _load(self, path: Path, first: int, last: int) -> ChunkResult | None:
        try:
            with np.load(path) as data:
                chunk = ChunkResult(
                    trials=data["trials"],
                    estimates=data["estimates"],
                    status=data["status"],
                    iterations=data["iterations"],
                )
        except (OSError, ValueError, KeyError, EOFError):
            return None
        k = chunk.trials.shape[0]
        ok = (
            k == last - first + 1
            and np.array_equal(chunk.trials, np.arange(first, last + 1))
            and chunk.estimates.shape == (k, *self.shape)
            and chunk.status.shape == (k, self.shape[0])
            and chunk.iterations.shape == (k, self.shape[0])
        )
        return chunk if ok else None

    def save(self, chunk: ChunkResult) -> None:
        first, last = int(chunk.trials[0]), int(chunk.trials[-1])
        buf = io.BytesIO()
        np.savez(
            buf,
            trials=chunk.trials,
            estimates=chunk.estimates,
            status=chunk.status,
            iterations=chunk.iterations,
        )
        atomic_write_bytes(self.dir / f"trials-{first:06d}-{last:06d}.npz", buf.getvalue())


def flatten_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """One flat row for ``summary.csv``: nested statistics become ``ale_mean``, ``ale_std``..."""
    row: dict[str, Any] = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                row[f"{key}_{sub}"] = v
        elif isinstance(value, list | tuple):
            row[key] = " ".join(str(v) for v in value)
        else:
            row[key] = value
    return row


def write_outputs(
    directory: str | Path,
    *,
    errors: pd.DataFrame,
    timesteps: pd.DataFrame,
    trials: pd.DataFrame,
    summary: dict[str, Any],
) -> Path:
    """Write the five result files into ``directory`` (each atomically)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / ERRORS, csv_text(errors))
    atomic_write_text(out / TIMESTEPS, csv_text(timesteps))
    atomic_write_text(out / TRIALS, csv_text(trials))
    atomic_write_text(out / SUMMARY_JSON, json.dumps(json_ready(summary), indent=2) + "\n")
    flat = {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v)
        for k, v in flatten_summary(json_ready(summary)).items()
    }
    atomic_write_text(out / SUMMARY_CSV, csv_text(pd.DataFrame([flat])))
    return out
