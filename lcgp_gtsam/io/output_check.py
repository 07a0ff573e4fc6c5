"""The check every command makes before it writes into an existing output folder.

A command writes into a folder only when the folder is new, empty, or holds nothing but what
that command writes, *and* shows that the command wrote it (the folder's own summary naming
its kind, or a manifest): a user's ``summary.json``, ``errors.csv`` or ``snapshots.png`` of the
same name, a folder of another kind, or any other file is refused in one line naming the
first such entry and the override (``--force``), so that nothing is overwritten unseen.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from pathlib import Path

from lcgp_gtsam._atomic import LOCK_NAME
from lcgp_gtsam.errors import InputError


def _ours_in_passing(name: str) -> bool:
    """The lock file and the hidden temporary files of an atomic write (``.NAME.xxx``)."""
    return name == LOCK_NAME or (name.startswith(".") and len(name) > 1)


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
