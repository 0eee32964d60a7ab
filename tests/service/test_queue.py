"""The queue's expected starts (service/queue.py): list scheduling of the queued jobs on
the service's workers, worked by hand for small queues."""

from __future__ import annotations

import pytest

from service.queue import queue_view, remaining_seconds
from service.store import Job

NOW = 1000.0


def _job(
    job_id: str, estimate: float, created: float, progress: float = 0.0, started: float | None = None
) -> Job:
    return Job(
        id=job_id,
        owner="alice",
        status="running" if started is not None else "accepted",
        preset="bridge_washout",
        parameters={},
        scene={},
        request_digest="",
        idempotency_key=None,
        estimate={"wall_seconds": estimate},
        t_end=1.0,
        created=created,
        updated=created,
        started=started,
        finished=None,
        heartbeat=None,
        progress=progress,
        sim_time=0.0,
        step=0,
        message="",
        pid=None,
        summary=None,
    )


def test_a_running_job_frees_its_worker_by_its_estimate_then_by_its_pace():
    # 5% done: the estimate's remaining part.
    assert remaining_seconds(_job("a", 100.0, 0.0, progress=5.0, started=NOW - 30.0), NOW) == pytest.approx(
        95.0
    )
    # 25% done after 60 s: it runs at a quarter a minute, three minutes to go, whatever its estimate.
    assert remaining_seconds(_job("a", 100.0, 0.0, progress=25.0, started=NOW - 60.0), NOW) == pytest.approx(
        180.0
    )


def test_queued_jobs_take_the_worker_that_frees_first_in_the_order_they_came():
    running = [
        _job("r1", 40.0, 0.0, progress=0.0, started=NOW),
        _job("r2", 10.0, 1.0, progress=0.0, started=NOW),
    ]
    # Listed out of order: the dispatcher takes the oldest first.
    queued = [_job("q3", 5.0, 12.0), _job("q1", 20.0, 10.0), _job("q2", 30.0, 11.0)]
    view = queue_view(running, queued, workers=2, now=NOW)
    assert view.ahead == {"q1": 0, "q2": 1, "q3": 2}
    # workers free at 10 (r2) and 40 (r1): q1 starts at 10 (to 30), q2 at 30 (to 60), q3 at 40 (to 45)
    assert view.start_in == pytest.approx({"q1": 10.0, "q2": 30.0, "q3": 40.0})
    assert view.next_start_in == pytest.approx(45.0)
    assert (view.running, view.queued, view.workers) == (2, 3, 2)


def test_an_idle_service_starts_a_job_at_once_and_surplus_running_jobs_hold_the_queue():
    assert queue_view([], [], workers=2, now=NOW).next_start_in == 0.0
    one_free = queue_view([_job("r", 50.0, 0.0, started=NOW)], [], workers=2, now=NOW)
    assert one_free.next_start_in == 0.0
    # Three running on a service now configured for one worker: a worker frees once two have ended.
    running = [_job(f"r{k}", seconds, k, started=NOW) for k, seconds in enumerate((30.0, 10.0, 20.0))]
    assert queue_view(running, [], workers=1, now=NOW).next_start_in == pytest.approx(30.0)
    with pytest.raises(ValueError, match="workers must be at least 1"):
        queue_view([], [], workers=0, now=NOW)
