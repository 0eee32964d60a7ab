"""However a run ends, its store says how and keeps its rows: an error that is not the
simulation's own (a progress callback's, a library's), an interrupt, and a Scene edited with
model_copy, which pydantic does not check, is checked before any work."""

from __future__ import annotations

import numpy as np
import pytest

from engine import build_preset, run
from engine.results import open_store
from engine.scene import SceneError

L = 0.146


def _scene():
    return build_preset("dam_break", dx=L / 10, t_end=1.0)


def _stop_at(step: int, exc: BaseException):
    def progress(info):
        if info["step"] == step:
            raise exc

    return progress


def test_an_error_in_a_progress_callback_ends_the_store_failed_with_its_rows(tmp_path):
    with pytest.raises(ValueError, match="my callback broke"):
        run(_scene(), out=tmp_path, progress=_stop_at(30, ValueError("my callback broke")))
    root = open_store(tmp_path)
    assert root.attrs["status"] == "failed"
    assert root.attrs[
        "error"
    ] == "the run stopped at step 30, t = %.6g s on ValueError: my callback broke" % (float(root["time"][-1]))
    assert root["time"].shape[0] == 31  # t = 0 and every step, though no flush was due
    assert (
        root.attrs["steps"] == 30
        and root.attrs["n_particles"] > 0
        and "pressure" in root.attrs["stage_seconds"]
    )


def test_an_interrupt_keeps_the_rows_and_the_runs_attributes(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        run(_scene(), out=tmp_path, progress=_stop_at(20, KeyboardInterrupt()))
    root = open_store(tmp_path)
    assert root.attrs["status"] == "failed" and root.attrs["error"].startswith(
        "interrupted by the user at t ="
    )
    assert root["time"].shape[0] == 21 and root.attrs["steps"] == 20
    assert np.isfinite(np.asarray(root["diagnostics/kinetic_energy"][:])).all()


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda s: s.model_copy(update={"t_end": -1.0}), "t_end"),
        (
            lambda s: s.model_copy(update={"numerics": s.numerics.model_copy(update={"cfl": 5.0})}),
            "numerics.cfl",
        ),
        (lambda s: s.model_copy(update={"dim": 3}), "domain: needs 3 coordinates"),
    ],
)
def test_a_scene_edited_with_model_copy_is_checked_before_any_work(tmp_path, edit, field):
    with pytest.raises(SceneError, match=field):
        run(edit(_scene()), out=tmp_path)
    assert not (tmp_path / "results.zarr").exists()


def test_resuming_without_a_checkpoint_says_how_to_start_afresh_from_python_too(tmp_path):
    from engine.errors import ResumeError

    with pytest.raises(ResumeError, match=r"no checkpoint in .*run\(\) without resume=True"):
        run(_scene(), out=tmp_path, resume=True)
