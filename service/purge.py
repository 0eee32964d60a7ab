"""Removing finished jobs' results to give their disk back.

A job's folder (DATA_DIR/jobs/ID: its results store, checkpoint, snapshots, plots and
logs) stays until it is purged: by its owner (DELETE /jobs/ID?purge=true), by the
operator (`isph purge --older-than DAYS`), or by the service's retention
(ISPH_KEEP_DAYS: jobs finished longer ago than that, looked for at start and then every
hour). A purged job keeps its record (its state, message, estimate and summary, with the
time it was purged) and its bodies' figures, so that a sweep's summary table still gives
its peaks: its results answer 410 Gone, saying when they went.

Only finished jobs are purged, and never while their process is still stopping (a
dismissed job's process has a few seconds to stop): removing a folder a process still
writes would leave half a store behind.
"""

from __future__ import annotations

import logging
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from . import results
from .store import Job, JobStore

log = logging.getLogger("isph.service")

DAY_SECONDS = 86400.0


class NotPurgeable(Exception):
    """The job cannot be purged now; the message says why and what to do."""


@dataclass(frozen=True)
class Purged:
    job: Job
    freed_bytes: int


def folder_bytes(path: Path) -> int:
    """Bytes of the files under `path` (0 if there is none)."""
    if not path.exists():
        return 0
    return sum(entry.stat().st_size for entry in path.rglob("*") if entry.is_file())


def kept_figures(job_dir: Path) -> dict | None:
    """The bodies' figures a purged job keeps (results.body_peaks); None when its store
    is missing or unreadable, which must not stop its folder being removed."""
    try:
        return results.body_peaks(job_dir)
    except results.ResultsNotFound:
        return None
    except Exception as exc:  # a damaged store: it goes anyway, without figures
        log.warning("purging %s: its figures could not be read (%s)", job_dir.name, exc)
        return None


def check_purgeable(job: Job, process_alive) -> None:
    """Raise NotPurgeable for a job still queued or running, or whose process is still
    stopping (`process_alive(pid)`)."""
    if job.active:
        raise NotPurgeable(
            f"job {job.id} is {job.status}: dismiss it first (DELETE /jobs/{job.id}), then purge it "
            "once it has stopped"
        )
    if job.pid is not None and process_alive(job.pid):
        raise NotPurgeable(
            f"job {job.id} is {job.status} but its process is still stopping; try again in a few seconds"
        )


def purge_job(store: JobStore, job_dir: Path, job: Job, process_alive) -> Purged:
    """Remove a finished job's folder, marking the job purged first (so that nothing
    serves a folder being removed). An already purged job frees nothing."""
    check_purgeable(job, process_alive)
    if job.purged is not None:
        return Purged(job, 0)
    freed = folder_bytes(job_dir)
    if not store.mark_purged(job.id, kept_figures(job_dir)):  # it changed meanwhile: say how it is now
        now = store.get(job.id)
        if now is None or now.purged is not None:
            return Purged(now or job, 0)
        check_purgeable(now, process_alive)
        raise NotPurgeable(f"job {job.id} changed while it was being purged; try again")
    shutil.rmtree(job_dir, ignore_errors=True)
    return Purged(store.get(job.id) or job, freed)


def purge_finished_before(
    store: JobStore, job_dir_of, cutoff: float, process_alive, dry_run: bool = False
) -> list[Purged]:
    """Purge every finished job that ended before `cutoff` (epoch s); with `dry_run`,
    only say what would go. Jobs whose process is still stopping are left for later."""
    done = []
    for job in store.finished_before(cutoff):
        try:
            check_purgeable(job, process_alive)
        except NotPurgeable:
            continue
        if dry_run:
            done.append(Purged(job, folder_bytes(job_dir_of(job.id))))
        else:
            done.append(purge_job(store, job_dir_of(job.id), job, process_alive))
    return done


def describe(purged: Purged) -> str:
    """One line per purged job, as `isph purge` and the service's log give it."""
    job = purged.job
    ended = job.finished if job.finished is not None else job.updated
    when = time.strftime("%Y-%m-%d %H:%M", time.gmtime(ended))
    what = job.preset or "scene"
    size = f"{purged.freed_bytes / 1e6:.1f} MB"
    return f"job {job.id} ({job.owner}, {what}, {job.status}, ended {when} UTC): {size}"


class Retention:
    """The service's retention (ISPH_KEEP_DAYS): a thread that purges the jobs finished more
    than `keep_days` ago, at start and then every CHECK_SECONDS."""

    CHECK_SECONDS = 3600.0

    def __init__(self, store: JobStore, settings, process_alive) -> None:
        self.store = store
        self.settings = settings
        self.process_alive = process_alive
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="isph-retention", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def run_once(self, now: float | None = None) -> list[Purged]:
        cutoff = (time.time() if now is None else now) - self.settings.keep_days * DAY_SECONDS
        done = purge_finished_before(self.store, self.settings.job_dir, cutoff, self.process_alive)
        for purged in done:
            log.info("retention (%g days) purged %s", self.settings.keep_days, describe(purged))
        return done

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.run_once()
            except Exception:  # noqa: BLE001 - a bad moment (a locked database) must not end retention
                log.exception("retention: purging old jobs failed; tried again in %.0f s", self.CHECK_SECONDS)
            self._stop.wait(self.CHECK_SECONDS)
