"""The check every command makes before it writes into an existing output folder.

A command writes into a folder only when the folder is new, empty, or holds nothing but what
that command writes, *and* shows that the command wrote it (the folder's own summary naming
its kind, or a manifest): a user's ``summary.json``, ``errors.csv`` or ``snapshots.png`` of the
same name, a folder of another kind, or any other file is refused in one line naming the
first such entry and the override (``--force``), so that nothing is overwritten unseen.

:func:`write_folder` writes a folder that a command replaces as a whole (a localization, a
range log, an export, a plan) under the lock beside it (:meth:`FolderLock.beside`, the lock
``lcgp plan`` holds while it plans), checking the folder again under that lock; with
``force`` the new files are moved into the existing folder one by one and what else it holds
is left as it is.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Collection
from pathlib import Path

from lcgp_gtsam._atomic import LOCK_NAME, FolderLock, current_umask, replace_dir
from lcgp_gtsam.errors import InputError

#: Temporary names of the atomic writes: ``.NAME.xxx.tmp`` (a file), ``.NAME.new-xxx`` and
#: ``.NAME.old-xxx`` (a folder being replaced), ``.NAME.lcgp.lock`` (the lock beside one).
_IN_PASSING = re.compile(r"^\..+(\.tmp|\.(new|old)-[^/]*|\.lcgp\.lock)$")


def _ours_in_passing(name: str) -> bool:
    """The lock file and the temporary files and folders of an atomic write."""
    return name == LOCK_NAME or _IN_PASSING.match(name) is not None


def check_output_folder(
    out: str | Path,
    *,
    command: str,
    field: str,
    own: Collection[str],
    written_by_us: Callable[[Path], bool],
    force: bool,
    kind_of: Callable[[Path], str | None] | None = None,
    own_kind: str | None = None,
) -> None:
    """Refuse (``InputError`` naming ``field``) to write into ``out`` unless it is new, empty,
    or holds only entries named in ``own`` and ``written_by_us(out)`` says ``command`` wrote
    them. ``kind_of`` names the kind of a result folder (other than ``own_kind``, the kind
    ``command`` writes), for the message. ``force`` skips the check (the entries of the same
    names are then replaced, the others left as they are)."""
    d = Path(out)
    if d.exists() and not d.is_dir():
        raise InputError(field, f"{d} exists and is not a folder")
    if force or not d.is_dir():
        return
    entries = sorted(p.name for p in d.iterdir() if not _ours_in_passing(p.name))
    if not entries:
        return
    override = "give a new or empty folder, or --force to write there anyway"
    kind = kind_of(d) if kind_of is not None else None
    kind = None if kind == own_kind else kind
    foreign = [e for e in entries if e not in own]
    if kind is not None and (foreign or not written_by_us(d)):
        article = "an" if kind[0] in "aeiou" else "a"
        raise InputError(field, f"{d} is {article} {kind} folder, not {command}'s; {override}")
    if foreign:
        raise InputError(
            field, f"{d} holds {foreign[0]!r}, which {command} did not write; {override}"
        )
    if not written_by_us(d):
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise InputError(
            field,
            f"{d} holds {shown}, which {command} did not write (or not recorded so); {override}",
        )


def write_folder(
    target: str | Path,
    build: Callable[[Path], None],
    *,
    check: Callable[[Path], None],
    force: bool = False,
    field: str | None = None,
) -> Path:
    """Write folder ``target`` as ``build(tmp)`` fills a temporary folder; returns ``target``.

    Under the lock beside ``target`` (a second writer is refused), ``check(target)`` runs
    first (it raises ``InputError`` for a folder that may not be written). The folder is then
    replaced as a whole (:func:`lcgp_gtsam._atomic.replace_dir`), or with ``force`` and an
    existing folder, each entry ``build`` wrote replaces the entry of its name there and what
    else the folder holds is left."""
    out = Path(target)
    with FolderLock.beside(out, field):
        check(out)
        if not (force and out.is_dir() and any(out.iterdir())):
            return replace_dir(out, build)
        tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.new-"))
        try:
            os.chmod(tmp, 0o777 & ~current_umask())
            build(tmp)
            for entry in sorted(tmp.iterdir()):
                dest = out / entry.name
                if dest.is_dir() and not dest.is_symlink():
                    shutil.rmtree(dest)
                os.replace(entry, dest)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return out


#: The files in which a result folder records its kind (``lcgp-<kind>``).
_RECORDS = ("plan.json", "summary.json")
#: Recorded kinds whose name is not the recorded kind without its ``lcgp-`` prefix.
_KIND_NAMES = {"lcgp-localize": "localization"}


def kind_name(kind: str) -> str:
    """The name of a recorded kind in messages: ``lcgp-plan`` is a plan folder."""
    return _KIND_NAMES.get(kind, kind.removeprefix("lcgp-"))


def recorded_kind(folder: str | Path) -> str | None:
    """The kind (:func:`kind_name`) that ``folder`` records in its plan.json or summary.json,
    None for a folder that records none."""
    d = Path(folder)
    for name in _RECORDS:
        with contextlib.suppress(OSError, ValueError, RecursionError):
            data = json.loads((d / name).read_text(encoding="utf-8"))
            kind = data.get("kind") if isinstance(data, dict) else None
            if isinstance(kind, str) and kind.startswith("lcgp-"):
                return kind_name(kind)
    return None


def results_inside(folder: str | Path) -> set[str]:
    """The sub-folders of ``folder`` that are result folders of lcgp (a kind recorded in
    their plan.json or summary.json, or a figures folder's manifest): results of the folder's
    own data."""
    from lcgp_gtsam.io.figures_dir import manifest_files

    d = Path(folder)
    if not d.is_dir():
        return set()
    return {
        p.name
        for p in d.iterdir()
        if p.is_dir() and (recorded_kind(p) is not None or manifest_files(p) is not None)
    }
