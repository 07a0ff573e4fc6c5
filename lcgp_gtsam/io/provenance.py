"""Provenance: what every result folder records about what produced it.

Every folder's summary (``summary.json``, or ``plan.json`` of a plan) carries the same three
keys, written by :func:`provenance`:

    inputs     {name: {"path": ..., "sha256": ...}}: the input files read, with their hashes
    settings   the settings that produced the folder (a JSON object)
    versions   Python and the packages the numbers depend on (:func:`package_versions`)

next to the folder's ``kind`` and ``schema_version`` (:func:`folder_header`).
"""

from __future__ import annotations

import hashlib
import platform
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

#: The packages whose versions every folder records (besides Python and lcgp-gtsam).
PACKAGES = ("gtsam", "numpy", "scipy", "pandas", "matplotlib", "numba", "distributed")


def package_versions() -> dict[str, str | None]:
    """Versions of Python, lcgp-gtsam and :data:`PACKAGES` (None: not installed)."""
    from lcgp_gtsam._version import __version__

    out: dict[str, str | None] = {"python": platform.python_version(), "lcgp_gtsam": __version__}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def file_sha256(path: str | Path) -> str:
    """sha256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def text_sha256(text: str) -> str:
    """sha256 hex digest of a text's UTF-8 bytes."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def input_files(paths: Mapping[str, str | Path]) -> dict[str, dict[str, str]]:
    """``{name: {"path", "sha256"}}`` of input files."""
    return {k: {"path": str(p), "sha256": file_sha256(p)} for k, p in paths.items()}


def provenance(
    *,
    inputs: Mapping[str, Mapping[str, Any]] | None = None,
    settings: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``inputs``, ``settings`` and ``versions`` keys of a folder's summary."""
    return {
        "inputs": {k: dict(v) for k, v in (inputs or {}).items()},
        "settings": dict(settings or {}),
        "versions": package_versions(),
    }


def folder_header(kind: str, schema_version: int) -> dict[str, Any]:
    """The first two keys of every folder's summary: what the folder is and its layout."""
    return {"kind": kind, "schema_version": schema_version}
