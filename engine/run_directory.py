"""What a run keeps in its output directory, and clearing it for a fresh run.

A run writes `results.zarr`, `checkpoint.h5` (and its `.partial` while one is written)
and `snapshots/`; `isph plot` adds `plots/`, `isph report` `report.html`. A fresh run
into a directory that holds an earlier run's files removes them all first, so nothing of
the old run (its snapshots or plots next to the new histories, its checkpoint, its report)
is mistaken for the new one's. Files of other names are the user's and are left alone.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from .checkpoint import CHECKPOINT_NAME

RESULTS_NAME = "results.zarr"
SNAPSHOTS_DIR = "snapshots"
PLOTS_DIR = "plots"  # engine/plots.py writes there
REPORT_NAME = "report.html"  # engine/report.py writes it
RUN_ENTRIES = (
    RESULTS_NAME,
    CHECKPOINT_NAME,
    CHECKPOINT_NAME + ".partial",
    SNAPSHOTS_DIR,
    PLOTS_DIR,
    REPORT_NAME,
)


def run_entries(directory: str | Path) -> list[str]:
    """The names of RUN_ENTRIES that `directory` holds (none if it does not exist)."""
    directory = Path(directory)
    return [name for name in RUN_ENTRIES if (directory / name).exists()]


def clear_run(directory: str | Path) -> list[str]:
    """Remove an earlier run's entries from `directory`; returns the names removed."""
    directory = Path(directory)
    removed = run_entries(directory)
    for name in removed:
        path = directory / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    return removed
