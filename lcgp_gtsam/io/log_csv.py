"""Reading measured range logs: one CSV file of a log into a frame.

What the files hold and how the frames are checked is :mod:`lcgp_gtsam.model.range_log`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from lcgp_gtsam.io.csv_table import read_csv_table

__all__ = ["read_log_csv"]


def read_log_csv(path: str | Path, name_columns: Sequence[str] = ("robot",)) -> pd.DataFrame:
    """Read one log CSV into a frame; ``name_columns`` are read as text, as written."""
    frame = read_csv_table(path, dtype=dict.fromkeys(name_columns, str), keep_default_na=False)
    frame.columns = [str(c).strip() for c in frame.columns]
    return frame
