"""The figures folder of ``lcgp plot`` (default ``DIR/figures/``): the figures, and the
manifest ``figures.json`` (``kind`` and the ``files`` lcgp plot wrote there), so that a later
``lcgp plot`` replaces its own figures and never a user's file of the same name."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from lcgp_gtsam._atomic import atomic_write_text

#: The manifest of a figures folder: which files ``lcgp plot`` wrote there.
MANIFEST = "figures.json"
#: ``kind`` of a figures folder (its manifest).
KIND = "lcgp-figures"


def manifest_files(folder: str | Path) -> list[str] | None:
    """The files the manifest of figures folder ``folder`` lists; None without a manifest."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(data, dict) or data.get("kind") != KIND:
        return None
    files = data.get("files")
    return [f for f in files if isinstance(f, str)] if isinstance(files, list) else []


def write_manifest(folder: str | Path, files: Iterable[str]) -> None:
    """Write the manifest of ``folder`` listing ``files`` (sorted, once each)."""
    text = json.dumps({"kind": KIND, "files": sorted(set(files))}, indent=2) + "\n"
    atomic_write_text(Path(folder) / MANIFEST, text)


def record_written(folder: str | Path, written: Iterable[str]) -> None:
    """Add the files ``written`` to those the manifest of ``folder`` lists."""
    write_manifest(folder, [*(manifest_files(folder) or []), *written])


def forget_figures(folder: str | Path, names: Iterable[str]) -> list[str]:
    """Remove the figures ``names`` that the manifest of ``folder`` lists (files lcgp plot
    wrote there) and drop them from the manifest; returns those removed."""
    d = Path(folder)
    listed = manifest_files(d) or []
    gone = [n for n in names if n in listed and (d / n).is_file()]
    for n in gone:
        (d / n).unlink()
    if gone:
        write_manifest(d, [f for f in listed if f not in gone])
    return gone
