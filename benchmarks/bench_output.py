"""Where the benchmarks put what they measure: benchmarks/output/ (kept out of git)."""

from __future__ import annotations

import csv
from pathlib import Path

OUTPUT = Path(__file__).parent / "output"


def save_csv(rows: list[dict], name: str) -> Path:
    """rows (dicts with the first row's keys) as OUTPUT/name, a CSV with a header line."""
    OUTPUT.mkdir(exist_ok=True)
    path = OUTPUT / name
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path
