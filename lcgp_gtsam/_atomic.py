"""Crash-safe file and folder writes, and an exclusive lock on an output folder.

- :func:`atomic_write_bytes` / :func:`atomic_write_text`: write to a temporary file in the same
  folder, then rename over the target: a reader sees the old file or the new one, never a
  partial one. The file gets the usual permissions of a new file (0666 minus the umask, so
  0644 under the common umask 022), not the 0600 of the temporary file.
- :func:`replace_dir`: build a whole folder under a temporary name in the same parent, then
  rename it into place. An existing folder is first renamed aside and deleted only once the
  new one is in place, so the target always holds the complete old or the complete new set of
  files, never a mix.
- :class:`FolderLock`: an exclusive lock file (``O_CREAT | O_EXCL``) holding the owner's pid
  and host, so that two commands never write the same folder at once. A lock left behind by a
  process of this host that no longer runs is stale and taken over; a lock of another host is
  never taken over (its pid means nothing here): it is removed by hand once that host's
  process is known to be gone. :func:`FolderLock.beside` locks a folder that is replaced
  as a whole (:func:`replace_dir`) with a lock file next to it; each of the two locks of a
  folder is refused while another process holds the other one.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

from lcgp_gtsam.errors import InputError

LOCK_NAME = ".lcgp.lock"
_umask_lock = threading.Lock()


def current_umask() -> int:
    """The process umask (read by setting and restoring it, under a lock)."""
    with _umask_lock:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o666 & ~current_umask())
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def replace_dir(target: str | Path, build: Callable[[Path], None]) -> Path:
    """Create folder ``target`` atomically: ``build(tmp)`` fills a temporary sibling folder,
    which is then renamed to ``target``.

    An existing ``target`` is renamed aside first and removed after the new folder is in
    place; if anything fails before that, the temporary folder is removed and the old folder
    is put back untouched. Returns ``target``.
    """
    target = Path(target)
    parent = target.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.new-"))
    aside: Path | None = None
    try:
        os.chmod(tmp, 0o777 & ~current_umask())
        build(tmp)
        if target.exists() or target.is_symlink():
            aside = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.old-"))
            os.rmdir(aside)  # only the unique name is wanted
            os.rename(target, aside)
        os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if aside is not None and not target.exists():
            with contextlib.suppress(OSError):
                os.rename(aside, target)
        raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    return target


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


#: Locks held by this process, by lock file and thread: taking one again nests.
_held_here: dict[tuple[Path, int], int] = {}
_held_lock = threading.Lock()


class FolderLock:
    """Exclusive lock on a folder, held by this process while the ``with`` block runs.

    Taking a lock that another process holds raises ``InputError`` naming the folder and the
    holder (pid and host); a lock file of a dead process on this host is replaced, one of
    another host never is. The thread that holds a lock may take it again (nested ``with``
    blocks); it is released when the outermost one ends.
    """

    def __init__(self, folder: str | Path, field: str | None = None, *, path: Path | None = None):
        self.folder = Path(folder)
        self.path = path if path is not None else self.folder / LOCK_NAME
        self.field = field or str(self.folder)
        self._held = False

    @classmethod
    def beside(cls, folder: str | Path, field: str | None = None) -> FolderLock:
        """The lock of a folder that is replaced as a whole: the file ``.NAME.lcgp.lock`` in
        its parent folder, so that it outlives the folder's replacement."""
        d = Path(folder)
        return cls(d, field, path=d.parent / f".{d.name}{LOCK_NAME}")

    def _partner(self) -> FolderLock:
        """The folder's other lock: the one beside it for a lock inside it, and the other way
        round. A writer into a folder (its lock inside) and a writer replacing it (its lock
        beside) each take their own lock, then check the other's: never both at once."""
        inside = self.folder / LOCK_NAME
        if self.path == inside:
            return FolderLock.beside(self.folder, self.field)
        return FolderLock(self.folder, self.field, path=inside)

    def _refuse_if_partner_held(self) -> None:
        partner = self._partner()
        other = partner.holder()
        if other is not None:  # a writer of the other kind has the folder
            raise InputError(self.field, partner._refusal(*other))

    def _key(self) -> tuple[Path, int]:
        return (self.path.absolute(), threading.get_ident())

    def acquire(self) -> None:
        with _held_lock:
            if self._key() in _held_here:
                _held_here[self._key()] += 1
                self._held = True
                return
        self._refuse_if_partner_held()  # before the folder is created
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = f"{os.getpid()} {socket.gethostname()} {time.time():.0f}\n"
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                holder = self._holder()
                if holder is None:
                    continue  # removed meanwhile, or stale and removed: try again
                raise InputError(self.field, self._refusal(*holder)) from None
            with os.fdopen(fd, "w") as fh:
                fh.write(me)
            with _held_lock:
                _held_here[self._key()] = 1
            self._held = True
            try:
                self._refuse_if_partner_held()  # again: it may have come meanwhile
            except InputError:
                self.release()
                raise
            return
        raise InputError(self.field, f"could not lock {self.folder} ({self.path} keeps changing)")

    def _refusal(self, pid: int, host: str) -> str:
        if host not in (socket.gethostname(), "unknown host"):
            return (
                f"{self.folder} is locked by pid {pid} on another host, {host} (lock file "
                f"{self.path}); a lock of another host is never taken over: delete the lock "
                f"file once that process is known to be gone"
            )
        return (
            f"{self.folder} is being written by another process (pid {pid} on {host}, "
            f"lock file {self.path}); wait for it to finish, or delete the lock file "
            "if that process is gone"
        )

    def _holder(self) -> tuple[int, str] | None:
        """(pid, host) of a live holder; None if the lock file is gone or was stale."""
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return None
        parts = text.split()
        try:
            pid, host = int(parts[0]), parts[1]
        except (IndexError, ValueError):
            # being written right now, or garbage: treat as held unless it is old
            age = time.time() - self.path.stat().st_mtime if self.path.exists() else 0.0
            if age > 60:
                with contextlib.suppress(FileNotFoundError):
                    self.path.unlink()
                return None
            return (-1, "unknown host")
        if host == socket.gethostname() and not _pid_alive(pid):
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
            return None
        return pid, host

    def holder(self) -> tuple[int, str] | None:
        """(pid, host) of the process holding this lock (live, or of another host), or None:
        no lock, held by this thread, or stale (a stale lock file is removed)."""
        with _held_lock:
            if self._key() in _held_here:
                return None
        if not self.path.exists():
            return None
        return self._holder()

    def release(self) -> None:
        if not self._held:
            return
        self._held = False
        with _held_lock:
            key = self._key()
            _held_here[key] = _held_here.get(key, 1) - 1
            if _held_here[key] > 0:
                return  # an outer block still holds it
            del _held_here[key]
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()
