"""How long a queued job waits: the service's queue seen as list scheduling.

The local dispatcher starts the oldest accepted job whenever one of its `workers` is
free (JobStore.claim_next). Each running job frees its worker after its remaining time,
and each queued job, in order, takes the worker that frees first for its estimated wall
time: the start this gives a queued job (and a job submitted now, after all of them) is
what a user waits before the estimate of its own run begins to count.

A running job's remaining time is its estimate less what it has done, `estimate (1 - f)`
at progress f, until f = 0.1; from then on the pace it has shown, `elapsed (1 - f) / f`,
which follows a job running slower than its estimate (a busy machine).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

from .store import Job

# Below this progress a running job's pace says little (its set-up, the first steps).
PACE_FROM_PROGRESS = 0.1


@dataclass(frozen=True)
class QueueView:
    """The queue at one moment: per queued job, the jobs ahead of it and its expected
    start (s from now); and the start of a job submitted now."""

    workers: int
    running: int
    ahead: dict[str, int]
    start_in: dict[str, float]
    next_start_in: float

    @property
    def queued(self) -> int:
        return len(self.ahead)


def estimated_seconds(job: Job) -> float:
    """The job's estimated wall time, s (0 where it has none)."""
    return float((job.estimate or {}).get("wall_seconds") or 0.0)


def remaining_seconds(job: Job, now: float) -> float:
    """Expected wall seconds until a running job frees its worker (module doc)."""
    done = min(max(job.progress / 100.0, 0.0), 1.0)
    if done >= PACE_FROM_PROGRESS and job.started is not None:
        return max(now - job.started, 0.0) * (1.0 - done) / done
    return estimated_seconds(job) * (1.0 - done)


def queue_view(running: list[Job], queued: list[Job], workers: int, now: float) -> QueueView:
    """List scheduling of the queued jobs (oldest first, as the dispatcher takes them) on
    `workers` workers, the running jobs holding theirs for their remaining time."""
    if workers < 1:
        raise ValueError(f"queue_view: workers must be at least 1, not {workers}")
    # With more jobs running than workers (fewer configured since they started) a worker
    # frees only once the surplus has finished.
    remaining = sorted(remaining_seconds(job, now) for job in running)
    free_at = remaining[max(len(remaining) - workers, 0) :]
    free_at += [0.0] * (workers - len(free_at))
    heapq.heapify(free_at)
    ahead, start_in = {}, {}
    for position, job in enumerate(sorted(queued, key=lambda j: (j.created, j.id))):
        start = heapq.heappop(free_at)
        ahead[job.id] = position
        start_in[job.id] = start
        heapq.heappush(free_at, start + estimated_seconds(job))
    return QueueView(
        workers=workers, running=len(running), ahead=ahead, start_in=start_in, next_start_in=free_at[0]
    )
