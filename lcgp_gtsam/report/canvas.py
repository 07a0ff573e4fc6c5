"""Figures without pyplot, and files that never exist half-written.

Every figure of :mod:`lcgp_gtsam.report` is a ``matplotlib.figure.Figure`` on its own Agg
canvas: it is not registered with pyplot, so scripts leak no global figures, the process-wide
backend is neither needed nor changed, and a figure is freed like any other object. In a
notebook such a figure still displays when it is the value of a cell (IPython's inline
figure formatter renders any ``Figure``).

Files are written under a temporary name in the destination folder and renamed into place
(``os.replace``), so an interrupted run never leaves a truncated image under the final name.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lcgp_gtsam.errors import InputError

if TYPE_CHECKING:  # matplotlib is imported on first use: the command line lists formats cheaply
    from matplotlib.figure import Figure

#: Image formats the figures are written in (by file suffix).
IMAGE_FORMATS = ("png", "pdf", "svg", "jpg")

#: No creator/date stamps in the files, so that regenerated figures give stable diffs.
_METADATA: dict[str, dict[str, Any]] = {
    "png": {"Software": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    "svg": {"Creator": None, "Date": None},
}


def new_figure(figsize: tuple[float, float], **kw: Any) -> Figure:
    """A ``Figure`` attached to an Agg canvas (drawable and savable, unknown to pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, **kw)
    FigureCanvasAgg(fig)
    return fig


def image_format(path: str | Path, field: str = "path") -> str:
    """The image format of ``path`` from its suffix; ``InputError`` naming ``field`` if unknown."""
    fmt = Path(path).suffix.lower().removeprefix(".")
    if fmt == "jpeg":
        fmt = "jpg"
    if fmt not in IMAGE_FORMATS:
        shown = f"{Path(path).suffix!r}" if Path(path).suffix else "no suffix"
        raise InputError(
            field,
            f"unsupported image type {shown} (use {', '.join('.' + f for f in IMAGE_FORMATS)})",
        )
    return fmt


def temporary_name(path: Path) -> Path:
    """An unused hidden name beside ``path`` (same suffix, so writers infer the same format).

    Nothing is created: the writer creates the file with the usual permissions (umask), which
    a file from ``tempfile.mkstemp`` (always 0600) would not have.
    """
    while True:
        tmp = path.with_name(f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")
        if not tmp.exists():
            return tmp


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) that replaces ``path`` on success.

    The parent folder is created. On an exception the temporary file is removed and ``path``
    is left as it was.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(out)
    try:
        yield tmp
        os.replace(tmp, out)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def save_figure(fig: Figure, path: str | Path, dpi: float | None = None) -> Path:
    """Save ``fig`` to ``path`` (format from the suffix) atomically; returns the path."""
    out = Path(path)
    fmt = image_format(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi or fig.dpi, metadata=_METADATA.get(fmt))
    return out
