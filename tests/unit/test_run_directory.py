"""An output directory holds one run: a fresh run clears an earlier one's files, and
`isph run` replaces them only with --overwrite."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from engine import build_preset, run
from engine.errors import RunDirectoryError
from engine.results import open_store, read_series
from engine.run_directory import RUN_ENTRIES, clear_run, run_entries

TINY = ["--set", "dx=0.02", "--set", "t_end=0.01", "--quiet"]
LONGER = ["--set", "dx=0.02", "--set", "t_end=0.02", "--quiet"]


def _isph(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "engine.cli", *args], capture_output=True, text=True, timeout=120
    )


def _one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _an_earlier_run(directory: Path) -> None:
    """Every entry a run and `isph plot` leave, and a file of the user's."""
    (directory / "results.zarr").mkdir(parents=True)
    (directory / "results.zarr" / "zarr.json").write_text("{}")
    (directory / "checkpoint.h5").write_bytes(b"old")
    (directory / "checkpoint.h5.partial").write_bytes(b"old")
    (directory / "snapshots").mkdir()
    (directory / "snapshots" / "snapshots.h5").write_bytes(b"old")
    (directory / "plots").mkdir()
    (directory / "plots" / "snapshot.png").write_bytes(b"old")
    (directory / "report.html").write_text("<h1>the old run</h1>")
    (directory / "notes.txt").write_text("mine")


def test_clear_run_removes_the_run_entries_and_nothing_else(tmp_path):
    _an_earlier_run(tmp_path)
    assert run_entries(tmp_path) == list(RUN_ENTRIES)
    assert clear_run(tmp_path) == list(RUN_ENTRIES)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
    assert run_entries(tmp_path / "absent") == []


def test_a_fresh_run_refuses_a_directory_holding_a_run_unless_told(tmp_path):
    _an_earlier_run(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(RunDirectoryError, match=r"already holds a run .*overwrite=True"):
        run(build_preset("dam_break", dx=0.02, t_end=0.01), out=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing touched


def test_a_fresh_run_keeps_nothing_of_an_earlier_one(tmp_path):
    _an_earlier_run(tmp_path)
    summary = run(build_preset("dam_break", dx=0.02, t_end=0.01), out=tmp_path, overwrite=True)
    assert summary.status == "complete"
    # The scene keeps no snapshots or checkpoints: the old ones must not pass for its own.
    assert run_entries(tmp_path) == ["results.zarr"]
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_isph_run_refuses_a_directory_holding_a_run_unless_told(tmp_path):
    out = tmp_path / "run"
    first = _isph("run", "dam_break", *TINY, "--out", str(out))
    assert first.returncode == 0, first.stderr
    (out / "plots").mkdir()
    (out / "plots" / "old.png").write_bytes(b"old")
    rows = read_series(open_store(out), "time").size

    again = _isph("run", "dam_break", *LONGER, "--out", str(out))
    _one_line_error(again, "--out", "already holds a run", "results.zarr", "plots", "--overwrite", "--resume")
    assert read_series(open_store(out), "time").size == rows  # untouched
    assert (out / "plots" / "old.png").exists()

    both = _isph("run", "dam_break", *TINY, "--resume", "--overwrite", "--out", str(out))
    _one_line_error(both, "--overwrite", "--resume")

    replaced = _isph("run", "dam_break", *LONGER, "--overwrite", "--out", str(out))
    assert replaced.returncode == 0, replaced.stderr
    time = read_series(open_store(out), "time")
    assert time.size > rows and np.isclose(time[-1], 0.02, atol=1e-3)
    assert not (out / "plots").exists()


def test_resume_with_settings_but_no_preset_is_refused(tmp_path):
    proc = _isph("run", "--resume", "--set", "dx=1", "--out", str(tmp_path))
    _one_line_error(proc, "--set", "--resume", "preset")


def test_compare_front_refuses_what_is_not_a_dam_break(tmp_path):
    missing = subprocess.run(
        [sys.executable, "-m", "engine.compare_front", str(tmp_path / "absent")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    _one_line_error(missing, "RUN_DIR", "no results store")
    run(build_preset("hydrostatic_tank", dx=0.05, t_end=0.01), out=tmp_path / "tank")
    other = subprocess.run(
        [sys.executable, "-m", "engine.compare_front", str(tmp_path / "tank")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    _one_line_error(other, "'hydrostatic_tank'", "dam break")
