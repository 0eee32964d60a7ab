"""Checkpoint and restart: a resumed run has exactly the histories of one run straight
through (no missing, no duplicated rows), with every effect of the washout scene in play
(inflow with injection, outflow removal, a bearing that gives way), and bad checkpoints
are refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
import zarr

from engine import build_preset, run
from engine.checkpoint import CHECKPOINT_NAME
from engine.errors import ResumeError, RunStopped

# 2D washout, girder on bearings: injection and removal every few steps; the bearings
# give way at t = 1.55 s. About 240 steps, a few seconds.
WASHOUT = {"dx": 0.5, "girder": "bearing", "t_end": 2.0, "checkpoint_interval": 0.25}


def _histories(out) -> dict[str, np.ndarray]:
    root = zarr.open_group(str(out / "results.zarr"), mode="r")
    paths = ["time"] + [f"diagnostics/{name}" for name, _ in root["diagnostics"].arrays()]
    for body, _ in root["bodies"].groups() if "bodies" in root else []:
        paths += [f"bodies/{body}/{name}" for name, _ in root[f"bodies/{body}"].arrays()]
    return {path: np.asarray(root[path][:]) for path in paths}


def _same(a: dict, b: dict, skip=("diagnostics/wall_seconds",)) -> None:
    assert a.keys() == b.keys()
    for path in a:
        if path in skip:
            continue
        assert a[path].shape == b[path].shape, path
        np.testing.assert_array_equal(a[path], b[path], err_msg=path)


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    summary = run(build_preset("bridge_washout", **WASHOUT), out=out)
    assert summary.status == "complete" and summary.release_times["girder"] is not None
    return out, _histories(out), summary


@pytest.mark.parametrize("stop_step", [60, 200])  # before and after the bearings give way
def test_clean_stop_and_resume_matches_a_straight_run(tmp_path, straight, stop_step):
    _, reference, whole = straight
    scene = build_preset("bridge_washout", **WASHOUT)

    def stop(info):
        if info["step"] == stop_step:
            raise RunStopped("stopped by the test")

    first = run(scene, out=tmp_path, progress=stop)
    assert first.status == "stopped" and first.steps == stop_step
    assert (tmp_path / CHECKPOINT_NAME).exists()
    assert zarr.open_group(str(tmp_path / "results.zarr"), mode="r").attrs["status"] == "failed"
    second = run(scene, out=tmp_path, resume=True)
    assert second.status == "complete" and second.resumed_from == pytest.approx(first.t)
    assert second.steps == whole.steps and second.release_times == whole.release_times
    assert second.state.counters == whole.state.counters  # injected, removed, inflow travel
    _same(reference, _histories(tmp_path))
    assert zarr.open_group(str(tmp_path / "results.zarr"), mode="r").attrs["status"] == "complete"


def _isph(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "engine.cli", *args], **kwargs)


def _sets(params: dict) -> list[str]:
    return [item for key, value in params.items() for item in ("--set", f"{key}={value}")]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_run_stopped_by_a_signal_resumes_to_the_same_histories(tmp_path, straight, sig):
    _, reference, _ = straight
    out = tmp_path / "run"
    proc = _isph(
        "run", "bridge_washout", *_sets(WASHOUT), "--out", str(out), "--quiet",
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not (out / CHECKPOINT_NAME).exists():  # the first checkpoint: t = 0.25 s
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    if sig == signal.SIGTERM:
        assert proc.returncode == 1 and "stopped by SIGTERM" in stderr and "isph run --resume" in stderr
    else:
        assert proc.returncode == -signal.SIGKILL  # rows after the last checkpoint are cut on resume
    resumed = subprocess.run(
        [sys.executable, "-m", "engine.cli", "run", "--resume", "--out", str(out), "--quiet"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    _same(reference, _histories(out))


def test_free_body_resumes_exactly(tmp_path):
    scene = build_preset("floating_box", dx=0.05, t_end=0.4, checkpoint_interval=0.1, density_ratio=0.3)
    reference_dir = tmp_path / "a"
    run(scene, out=reference_dir)

    def stop(info):
        if info["step"] == 25:
            raise RunStopped("test")

    run(scene, out=tmp_path / "b", progress=stop)
    assert run(scene, out=tmp_path / "b", resume=True).status == "complete"
    _same(_histories(reference_dir), _histories(tmp_path / "b"))


def test_resume_refusals(tmp_path, straight):
    scene = build_preset("bridge_washout", **WASHOUT)
    with pytest.raises(ResumeError, match="no checkpoint"):
        run(scene, out=tmp_path / "empty", resume=True)
    with pytest.raises(ResumeError, match="output directory"):
        run(scene, resume=True)

    def stop(info):
        if info["step"] == 10:
            raise RunStopped("test")

    out = tmp_path / "run"
    run(scene, out=out, progress=stop)
    before = _histories(out)
    other = build_preset("bridge_washout", **(WASHOUT | {"inflow_velocity": 8.0}))
    with pytest.raises(ResumeError, match="belongs to another scene") as refused:
        run(other, out=out, resume=True)
    # it names what differs, with both values (the faster bore's scene is taller too)
    assert "in the checkpoint, " in str(refused.value) and " given" in str(refused.value)
    longer = build_preset("bridge_washout", **(WASHOUT | {"t_end": 3.0}))
    with pytest.raises(ResumeError, match=r"t_end: .* in the checkpoint, .* given.*t_end included"):
        run(longer, out=out, resume=True)
    _same(before, _histories(out), skip=())  # a refusal touches nothing

    path = out / CHECKPOINT_NAME
    with h5py.File(path, "a") as f:
        f.attrs["layout"] = 99
    with pytest.raises(ResumeError, match="state layout 99"):
        run(scene, out=out, resume=True)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ResumeError, match="damaged"):
        run(scene, out=out, resume=True)
    path.write_bytes(b"not an HDF5 file at all")
    with pytest.raises(ResumeError, match="damaged"):
        run(scene, out=out, resume=True)
    _same(before, _histories(out), skip=())


def test_cli_refuses_to_resume_without_a_checkpoint(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "engine.cli", "run", "dam_break", "--resume", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2 and "no checkpoint" in result.stderr


def test_checkpoints_are_written_atomically(tmp_path, monkeypatch):
    """A checkpoint that fails halfway never replaces the good one."""
    import engine.checkpoint as checkpoint_module

    scene = build_preset("bridge_washout", **WASHOUT | {"t_end": 0.6})
    out = tmp_path / "run"
    real_save = checkpoint_module.save
    calls = []

    def failing_save(directory, saved):
        calls.append(saved.state.t)
        if len(calls) == 2:
            with h5py.File(directory / (CHECKPOINT_NAME + ".partial"), "w") as f:
                f["half"] = np.zeros(3)
            raise OSError("disk full (simulated)")
        return real_save(directory, saved)

    monkeypatch.setattr(checkpoint_module, "save", failing_save)
    with pytest.raises(OSError, match="disk full"):
        run(scene, out=out)
    monkeypatch.setattr(checkpoint_module, "save", real_save)
    with h5py.File(out / CHECKPOINT_NAME, "r") as f:
        assert float(f.attrs["t"]) == pytest.approx(calls[0])  # the first, complete one
    assert run(scene, out=out, resume=True).status == "complete"
    assert os.path.exists(out / "results.zarr")


def test_a_checkpoint_keeps_the_bearings_force_window():
    """The rows of the bearings' release window ([t, F...] per step) come back from a
    checkpoint's JSON as the same array, so a run resumed while the girder is held and
    loaded averages over the same steps as the uninterrupted one."""
    import json

    from engine.checkpoint import _body_from_json, _body_to_json
    from engine.state import BodyState

    window = np.array([[1.50, 1.2e5, 0.0, -3.0e3], [1.51, 1.4e5, 0.0, -2.5e3]])
    body = BodyState(
        name="girder",
        mode="bearing",
        mass=2.2e4,
        inertia=np.eye(1),
        centre0=np.zeros(2),
        centre=np.zeros(2),
        velocity=np.zeros(2),
        orientation=np.zeros(1),
        omega=np.zeros(1),
        force_window=window,
    )
    back = _body_from_json(json.loads(json.dumps(_body_to_json(body))))
    assert isinstance(back.force_window, np.ndarray)
    np.testing.assert_array_equal(back.force_window, window)


@pytest.mark.parametrize("every", [None, 0.5])
def test_checkpoints_also_follow_wall_time_and_change_no_history(tmp_path, straight, every):
    """With checkpoint_wall_seconds a run checkpoints once that much wall time has passed
    since its last, whatever its simulated interval (here past t_end, as the service's
    estimate gives a job it thought short): by step 150 one is on disk. Without it, none
    is. Either way the histories are those of the straight run."""
    from engine.checkpoint import saved_time

    _, reference, _ = straight
    scene = build_preset("bridge_washout", **(WASHOUT | {"checkpoint_interval": 10.0}))
    seen = {}

    def look(info):
        if info["step"] == 150:
            seen["saved"], seen["t"] = saved_time(tmp_path), info["t"]

    summary = run(scene, out=tmp_path, progress=look, checkpoint_wall_seconds=every)
    assert summary.status == "complete", summary.error
    if every is None:
        assert seen["saved"] is None
    else:
        assert seen["saved"] is not None and 0.0 < seen["saved"] <= seen["t"]
    _same(reference, _histories(tmp_path))
