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
  process that no longer runs (same host) is stale and taken over.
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


class FolderLock:
    """Exclusive lock on a folder, held by this process while the ``with`` block runs.

    Taking a lock that another live process holds raises ``InputError`` naming the folder and
    the holder (pid and host); a lock file of a dead process on this host is replaced.
    """

    def __init__(self, folder: str | Path, field: str | None = None) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.field = field or str(self.folder)
        self._held = False

    def acquire(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        me = f"{os.getpid()} {socket.gethostname()} {time.time():.0f}\n"
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                holder = self._holder()
                if holder is None:
                    continue  # removed meanwhile, or stale and removed: try again
                pid, host = holder
                raise InputError(
                    self.field,
                    f"{self.folder} is being written by another process (pid {pid} on {host}, "
                    f"lock file {self.path}); wait for it to finish, or delete the lock file "
                    "if that process is gone",
                ) from None
            with os.fdopen(fd, "w") as fh:
                fh.write(me)
            self._held = True
            return
        raise InputError(self.field, f"could not lock {self.folder} ({self.path} keeps changing)")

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
        """(pid, host) of the live process holding this lock, or None (a stale lock file is
        removed)."""
        if not self.path.exists():
            return None
        return self._holder()

    def release(self) -> None:
        if self._held:
            self._held = False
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
