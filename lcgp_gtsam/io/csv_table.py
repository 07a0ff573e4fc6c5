"""Reading a user's CSV file into a pandas frame, every failure as one ``InputError`` line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from lcgp_gtsam._input_file import check_input_file
from lcgp_gtsam.errors import InputError

#: What pandas raises for a file that is not a readable CSV.
_CSV_ERRORS = (
    pd.errors.ParserError,
    pd.errors.EmptyDataError,
    UnicodeDecodeError,
    ValueError,
    OverflowError,
)


def read_csv_table(
    path: str | Path, *, missing: str = "no such file", **options: Any
) -> pd.DataFrame:
    """``pd.read_csv(path, **options)``. A missing file raises ``InputError(path, missing)``;
    one that is not a regular file (a directory, a device, a FIFO) or is larger than
    :data:`~lcgp_gtsam._input_file.MAX_DATA_BYTES` is refused before it is read; an unreadable
    one raises ``InputError(path, "not a readable CSV (<first line of pandas' reason>)")``."""
    src = str(path)
    p = Path(path)
    if not p.exists():
        raise InputError(src, missing)
    check_input_file(p, source=src)
    try:
        return pd.read_csv(p, **options)
    except _CSV_ERRORS as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0][:100]
        raise InputError(src, f"not a readable CSV ({first})") from None
