"""A run's threads: the count it asks for, checked; each run's share of the cores where
several run at once (the service's jobs, a sweep's cases); and the run's record of it."""

from __future__ import annotations

import os
import platform

import numpy as np
import pytest

import engine.workers as workers
from engine import build_preset, run
from engine.workers import Workers, checked_threads, share_of_cores


@pytest.mark.parametrize("bad", [0, -2, 1.5, "2", True])
def test_threads_must_be_a_whole_number_of_at_least_one(bad):
    with pytest.raises(ValueError, match="threads: must be a whole number of at least 1"):
        checked_threads(bad)


@pytest.mark.parametrize(
    ("cores", "runs", "threads"),
    [(1, 1, 1), (2, 1, 2), (2, 2, 1), (2, 3, 1), (4, 2, 2), (8, 2, 2), (8, 5, 1), (3, 0, 2)],
)
def test_each_run_gets_its_share_of_the_cores(monkeypatch, cores, runs, threads):
    monkeypatch.setattr(workers, "available_cores", lambda: cores)
    assert share_of_cores(runs) == threads
    assert checked_threads(None) == min(2, cores)


def test_one_thread_runs_the_tasks_in_the_callers_thread():
    import threading

    one = Workers(1)
    names = one.map(lambda _: threading.current_thread().name, range(3))
    assert not one.parallel and names == [threading.current_thread().name] * 3
    two = Workers(2)
    try:
        names = two.map(lambda _: threading.current_thread().name, range(2))
        assert two.parallel and all(name.startswith("isph") for name in names)
    finally:
        two.close()


def test_a_run_refuses_bad_threads_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="threads"):
        run(build_preset("dam_break", dx=0.146 / 10), out=tmp_path / "out", threads=0)
    assert not (tmp_path / "out").exists()


def test_a_run_records_its_threads_and_leaves_no_thread_behind():
    """A dam break of 58k particles, above the pair search's split (50k moving
    particles): its threads are there during the step and gone after the run."""
    import threading

    def ours() -> set[str]:
        return {t.name for t in threading.enumerate() if t.name.startswith("isph")}

    before = ours()
    during: list[set[str]] = []
    scene = build_preset("dam_break", dx=0.146 / 170)
    summary = run(scene, max_steps=1, threads=2, progress=lambda info: during.append(ours() - before))
    assert summary.status == "complete" and summary.steps == 1, summary.error
    assert summary.n_fluid > 50_000
    assert summary.threads == 2 and summary.as_dict()["threads"] == 2
    assert len(during[0]) == 2, during
    assert ours() - before == set()


def test_a_thread_source_is_asked_before_every_step_and_its_count_used_from_the_next():
    """run(threads=function): the count may change as other runs start and end. The 58k
    particles split their pair search only with two threads: none of ours during the first
    two steps (one thread), two during the last two, none left after the run."""
    import threading

    def ours() -> set[str]:
        return {t.name for t in threading.enumerate() if t.name.startswith("isph")}

    before = ours()
    asked: list[int] = []
    during: list[int] = []

    def share() -> int:
        asked.append(len(asked))
        return 1 if len(asked) <= 3 else 2  # the start's call and the first two steps'

    scene = build_preset("dam_break", dx=0.146 / 170)
    summary = run(
        scene, max_steps=4, threads=share, progress=lambda info: during.append(len(ours() - before))
    )
    assert summary.status == "complete" and summary.steps == 4, summary.error
    assert len(asked) == 1 + 4 and during == [0, 0, 2, 2], during
    assert summary.threads == 2
    assert ours() - before == set()
    pool = Workers(2)
    pool.resize(2)  # the same count: the pool is kept
    assert pool.map(lambda k: k, [1, 2]) == [1, 2] and pool._pool is not None
    kept = pool._pool
    pool.resize(2)
    assert pool._pool is kept
    pool.resize(1)
    assert pool._pool is None and not pool.parallel
    with pytest.raises(ValueError, match="threads"):
        pool.resize(0)


@pytest.mark.parametrize(
    ("density_ratio", "condition", "gradient"), [(0.5, "ghost", "corrected"), (2.0, "dirichlet", "symmetric")]
)
def test_a_body_in_water_on_two_threads_follows_one_threads_run(density_ratio, condition, gradient):
    """The floating box at 63.5k particles (the pair search and the pair sums split in two,
    the body's forces among them), a light box with the ghost free-surface condition and a
    heavy one with p = 0 held and the symmetric pressure force (summed by
    operators.scatter_pair_forces): four steps on two threads give one thread's histories to
    rounding (measured: 1e-9 of each series' largest value at most, in the body's moment,
    which is near zero); a half of a sum lost or counted twice would differ by order one."""
    from engine import load_scene

    data = build_preset("floating_box", dx=0.0033, density_ratio=density_ratio, t_end=1.0).model_dump(
        mode="json"
    )
    data["numerics"]["free_surface_condition"] = condition
    data["numerics"]["pressure_gradient"] = gradient
    histories = {}
    for threads in (1, 2):
        summary = run(load_scene(data), max_steps=4, threads=threads)
        assert summary.status == "complete" and summary.steps == 4, summary.error
        histories[threads] = summary.history
    assert summary.n_particles > 60_000
    for name, one in histories[1].items():
        if name.endswith("wall_seconds"):
            continue
        one, two = np.asarray(one, dtype=float), np.asarray(histories[2][name], dtype=float)
        scale = float(np.max(np.abs(one))) if one.size else 0.0
        # |sigma - 1| is a difference from 1: its rounding is some ulps of 1 (2.2e-16 each)
        # whatever its size, so the density errors of a box still near its lattice (the
        # bulk's median 3e-10 after four steps, its two sums 3e-15 apart) get that floor.
        floor = 1e-13 if name.startswith("diagnostics/density_error") else 0.0
        np.testing.assert_allclose(two, one, rtol=0, atol=max(1e-6 * scale, floor), err_msg=name)


def test_small_malloc_thresholds_are_undone_only_where_the_environment_set_them():
    """A process started with MALLOC_TRIM_THRESHOLD_ (as a Dask nanny starts its workers)
    gets glibc's thresholds set to 32/64 MiB; one started without keeps glibc's own. Run in
    child processes: mallopt is the process's."""
    import subprocess
    import sys

    from engine.workers import undo_small_malloc_thresholds

    assert undo_small_malloc_thresholds({}) is False
    snippet = "import os; from engine.workers import undo_small_malloc_thresholds as u; print(u(os.environ))"
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}

    def child(environ: dict) -> str:
        done = subprocess.run([sys.executable, "-c", snippet], env=environ, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    assert child(env) == "False"
    glibc = platform.libc_ver()[0] == "glibc"
    assert child({**env, "MALLOC_TRIM_THRESHOLD_": "65536"}) == ("True" if glibc else "False")
