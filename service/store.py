"""The durable job store: one SQLite file (WAL) shared by the API and the job processes.
Sweeps (one job per case, made together in one transaction) are kept in the same file.

Every change of state is one conditional UPDATE (`... WHERE status = 'running'`), so
the API, the dispatcher and a job's own process can race without one overwriting
another's decision: a dismissed job stays dismissed when its process later reports.
Each thread keeps its own connection (sqlite3 connections must not be shared between
threads), and each process makes its own store, so the store is safe to use from the
API's request threads, the dispatcher and the job processes alike.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

STATUSES = ("accepted", "running", "successful", "failed", "dismissed")
ACTIVE = ("accepted", "running")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    owner TEXT NOT NULL,
    status TEXT NOT NULL,
    preset TEXT,
    parameters TEXT,
    scene TEXT NOT NULL,
    request_digest TEXT NOT NULL,
    idempotency_key TEXT,
    estimate TEXT,
    t_end REAL NOT NULL,
    created REAL NOT NULL,
    updated REAL NOT NULL,
    started REAL,
    finished REAL,
    heartbeat REAL,
    progress REAL NOT NULL DEFAULT 0,
    sim_time REAL NOT NULL DEFAULT 0,
    step INTEGER NOT NULL DEFAULT 0,
    message TEXT NOT NULL DEFAULT '',
    pid INTEGER,
    summary TEXT,
    resumes INTEGER NOT NULL DEFAULT 0,
    resumed_from REAL
);
CREATE UNIQUE INDEX IF NOT EXISTS jobs_idempotency ON jobs (owner, idempotency_key)
    WHERE idempotency_key IS NOT NULL;
CREATE INDEX IF NOT EXISTS jobs_owner_status ON jobs (owner, status, created);
-- the dispatcher's queue (claim_next) and the running jobs each job counts with its reports
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status, created);
CREATE TABLE IF NOT EXISTS sweeps (
    id TEXT PRIMARY KEY,
    owner TEXT NOT NULL,
    preset TEXT NOT NULL,
    parameters TEXT NOT NULL,
    grid TEXT,
    cases TEXT NOT NULL,
    request_digest TEXT NOT NULL,
    idempotency_key TEXT,
    created REAL NOT NULL
);
CREATE UNIQUE INDEX IF NOT EXISTS sweeps_idempotency ON sweeps (owner, idempotency_key)
    WHERE idempotency_key IS NOT NULL;
CREATE INDEX IF NOT EXISTS sweeps_owner ON sweeps (owner, created);
"""
# Made once the added columns are there (an older file has no sweep_id before that).
_AFTER_MIGRATION = """
CREATE INDEX IF NOT EXISTS jobs_sweep ON jobs (sweep_id, created) WHERE sweep_id IS NOT NULL;
"""

# Columns added after the first release, with their definitions: added to older files.
_ADDED_COLUMNS = {
    "resumes": "INTEGER NOT NULL DEFAULT 0",
    "resumed_from": "REAL",
    "sweep_id": "TEXT",
    "purged": "REAL",
    "figures": "TEXT",
}
FINISHED = ("successful", "failed", "dismissed")


@dataclass(frozen=True)
class Job:
    id: str
    owner: str
    status: str
    preset: str | None
    parameters: dict | None
    scene: dict
    request_digest: str
    idempotency_key: str | None
    estimate: dict | None
    t_end: float
    created: float
    updated: float
    started: float | None
    finished: float | None
    heartbeat: float | None
    progress: float
    sim_time: float
    step: int
    message: str
    pid: int | None
    summary: dict | None
    resumes: int = 0
    resumed_from: float | None = None
    sweep_id: str | None = None
    purged: float | None = None  # when its results (its folder) were removed
    figures: dict | None = None  # its bodies' figures (results.body_peaks), kept when purged

    @property
    def active(self) -> bool:
        return self.status in ACTIVE

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> Job:
        data = dict(row)
        for key in ("parameters", "scene", "estimate", "summary", "figures"):
            data[key] = json.loads(data[key]) if data[key] is not None else None
        return cls(**data)


@dataclass(frozen=True)
class Sweep:
    """A sweep: its preset, common parameters, grid (None for an explicit list) and
    cases, each {"name", "parameters", "job_id"} in case order."""

    id: str
    owner: str
    preset: str
    parameters: dict
    grid: dict | None
    cases: list[dict]
    request_digest: str
    idempotency_key: str | None
    created: float

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> Sweep:
        data = dict(row)
        for key in ("parameters", "grid", "cases"):
            data[key] = json.loads(data[key]) if data[key] is not None else None
        return cls(**data)


@dataclass(frozen=True)
class NewJob:
    """What a job is made of (one of the cases of a sweep)."""

    scene: dict
    t_end: float
    request_digest: str
    preset: str | None = None
    parameters: dict | None = None
    estimate: dict | None = None


class IdempotencyConflict(Exception):
    """An Idempotency-Key reused with a different request."""

    def __init__(self, job: Job | Sweep) -> None:
        super().__init__(job.id)
        self.job = job


class QueueFull(Exception):
    """The jobs of a sweep would take their owner over the limit of active jobs."""

    def __init__(self, active: int) -> None:
        super().__init__(active)
        self.active = active


class JobStore:
    def __init__(self, path: str | Path, timeout: float = 30.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.timeout = timeout
        self._local = threading.local()
        with self._connect() as db:
            db.execute("PRAGMA journal_mode=WAL")
            db.executescript(_SCHEMA)
            present = {row["name"] for row in db.execute("PRAGMA table_info(jobs)")}
            for column, definition in _ADDED_COLUMNS.items():
                if column not in present:
                    db.execute(f"ALTER TABLE jobs ADD COLUMN {column} {definition}")
            db.executescript(_AFTER_MIGRATION)

    @contextmanager
    def _connect(self):
        """This thread's connection (made on first use; a forked child makes its own)."""
        db = getattr(self._local, "db", None)
        if db is None or self._local.pid != os.getpid():
            db = sqlite3.connect(
                self.path, timeout=self.timeout, isolation_level=None, check_same_thread=True
            )
            db.row_factory = sqlite3.Row
            db.execute("PRAGMA busy_timeout = %d" % int(self.timeout * 1000))
            db.execute("PRAGMA synchronous = NORMAL")
            self._local.db, self._local.pid = db, os.getpid()
        yield db

    # --- reading ---------------------------------------------------------------

    def get(self, job_id: str, owner: str | None = None) -> Job | None:
        """The job, or None if it does not exist or belongs to another owner."""
        with self._connect() as db:
            row = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        if row is None or (owner is not None and row["owner"] != owner):
            return None
        return Job.from_row(row)

    def list(
        self, owner: str | None, status: list[str] | None = None, limit: int = 50, offset: int = 0
    ) -> tuple[list[Job], int]:
        """A page of jobs (newest first) and the number matching in all."""
        where, args = [], []
        if owner is not None:
            where.append("owner = ?")
            args.append(owner)
        if status:
            where.append("status IN (%s)" % ",".join("?" * len(status)))
            args += status
        clause = ("WHERE " + " AND ".join(where)) if where else ""
        with self._connect() as db:
            total = db.execute(f"SELECT COUNT(*) FROM jobs {clause}", args).fetchone()[0]
            rows = db.execute(
                f"SELECT * FROM jobs {clause} ORDER BY created DESC, id LIMIT ? OFFSET ?",
                args + [limit, offset],
            ).fetchall()
        return [Job.from_row(r) for r in rows], int(total)

    def by_idempotency_key(self, owner: str, key: str) -> Job | None:
        with self._connect() as db:
            row = db.execute(
                "SELECT * FROM jobs WHERE owner = ? AND idempotency_key = ?", (owner, key)
            ).fetchone()
        return Job.from_row(row) if row is not None else None

    def count_active(self, owner: str) -> int:
        with self._connect() as db:
            return _count_active(db, owner)

    def get_sweep(self, sweep_id: str, owner: str | None = None) -> Sweep | None:
        """The sweep, or None if it does not exist or belongs to another owner."""
        with self._connect() as db:
            row = db.execute("SELECT * FROM sweeps WHERE id = ?", (sweep_id,)).fetchone()
        if row is None or (owner is not None and row["owner"] != owner):
            return None
        return Sweep.from_row(row)

    def list_sweeps(self, owner: str, limit: int = 50, offset: int = 0) -> tuple[list[Sweep], int]:
        """A page of the owner's sweeps (newest first) and their number in all."""
        with self._connect() as db:
            total = db.execute("SELECT COUNT(*) FROM sweeps WHERE owner = ?", (owner,)).fetchone()[0]
            rows = db.execute(
                "SELECT * FROM sweeps WHERE owner = ? ORDER BY created DESC, id LIMIT ? OFFSET ?",
                (owner, limit, offset),
            ).fetchall()
        return [Sweep.from_row(r) for r in rows], int(total)

    def sweep_by_idempotency_key(self, owner: str, key: str) -> Sweep | None:
        with self._connect() as db:
            row = db.execute(
                "SELECT * FROM sweeps WHERE owner = ? AND idempotency_key = ?", (owner, key)
            ).fetchone()
        return Sweep.from_row(row) if row is not None else None

    def sweep_jobs(self, sweep_ids: list[str]) -> dict[str, Job]:
        """The jobs of these sweeps, by id."""
        if not sweep_ids:
            return {}
        marks = ",".join("?" * len(sweep_ids))
        with self._connect() as db:
            rows = db.execute(f"SELECT * FROM jobs WHERE sweep_id IN ({marks})", list(sweep_ids)).fetchall()
        return {row["id"]: Job.from_row(row) for row in rows}

    def count_running(self) -> int:
        with self._connect() as db:
            return int(db.execute("SELECT COUNT(*) FROM jobs WHERE status = 'running'").fetchone()[0])

    def running(self) -> list[Job]:
        with self._connect() as db:
            rows = db.execute("SELECT * FROM jobs WHERE status = 'running'").fetchall()
        return [Job.from_row(r) for r in rows]

    # --- writing ---------------------------------------------------------------

    def create(
        self,
        owner: str,
        scene: dict,
        t_end: float,
        request_digest: str,
        preset: str | None = None,
        parameters: dict | None = None,
        estimate: dict | None = None,
        idempotency_key: str | None = None,
        max_active: int | None = None,
    ) -> tuple[Job, bool]:
        """A new accepted job, or (with a known Idempotency-Key) the existing one.

        Returns (job, created). Raises IdempotencyConflict if the key was used for a
        different request, and QueueFull (creating nothing) if the owner already has
        `max_active` accepted and running jobs: counted in the same transaction as the
        insert, so that two requests at once cannot both take the last place."""
        now = time.time()
        job_id = uuid.uuid4().hex
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            try:
                if idempotency_key is not None:
                    row = db.execute(
                        "SELECT * FROM jobs WHERE owner = ? AND idempotency_key = ?", (owner, idempotency_key)
                    ).fetchone()
                    if row is not None:
                        db.execute("COMMIT")
                        job = Job.from_row(row)
                        if job.request_digest != request_digest:
                            raise IdempotencyConflict(job)
                        return job, False
                if max_active is not None:
                    active = _count_active(db, owner)
                    if active >= max_active:
                        raise QueueFull(active)
                new = NewJob(scene, t_end, request_digest, preset, parameters, estimate)
                _insert_job(db, job_id, owner, new, now, idempotency_key=idempotency_key)
                db.execute("COMMIT")
            except IdempotencyConflict:
                raise
            except BaseException:
                db.execute("ROLLBACK")
                raise
        return self.get(job_id), True

    def create_sweep(
        self,
        owner: str,
        preset: str,
        parameters: dict,
        grid: dict | None,
        cases: list[tuple[str, dict, NewJob]],
        request_digest: str,
        idempotency_key: str | None = None,
        max_active: int | None = None,
    ) -> tuple[Sweep, bool]:
        """A new sweep and one accepted job per case (name, own parameters, job), all in
        one transaction; or (with a known Idempotency-Key) the existing sweep.

        Returns (sweep, created). The jobs are queued in case order. Raises
        IdempotencyConflict if the key was used for a different request, and QueueFull
        (creating nothing) if the owner's accepted and running jobs would go above
        `max_active`."""
        now = time.time()
        sweep_id = uuid.uuid4().hex
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            try:
                if idempotency_key is not None:
                    row = db.execute(
                        "SELECT * FROM sweeps WHERE owner = ? AND idempotency_key = ?",
                        (owner, idempotency_key),
                    ).fetchone()
                    if row is not None:
                        db.execute("COMMIT")
                        sweep = Sweep.from_row(row)
                        if sweep.request_digest != request_digest:
                            raise IdempotencyConflict(sweep)
                        return sweep, False
                if max_active is not None:
                    active = _count_active(db, owner)
                    if active + len(cases) > max_active:
                        raise QueueFull(active)
                listed = []
                for number, (name, own, new) in enumerate(cases):
                    job_id = uuid.uuid4().hex
                    # created a microsecond apart: the queue (oldest first) runs them in case order
                    _insert_job(db, job_id, owner, new, now + 1e-6 * number, sweep_id=sweep_id)
                    listed.append({"name": name, "parameters": own, "job_id": job_id})
                db.execute(
                    "INSERT INTO sweeps (id, owner, preset, parameters, grid, cases, request_digest, "
                    "idempotency_key, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        sweep_id,
                        owner,
                        preset,
                        json.dumps(parameters),
                        json.dumps(grid) if grid is not None else None,
                        json.dumps(listed),
                        request_digest,
                        idempotency_key,
                        now,
                    ),
                )
                db.execute("COMMIT")
            except IdempotencyConflict:
                raise
            except BaseException:
                db.execute("ROLLBACK")
                raise
        return self.get_sweep(sweep_id), True

    def claim_next(self) -> Job | None:
        """Mark the oldest accepted job running and return it (None if the queue is empty)."""
        now = time.time()
        with self._connect() as db:
            row = db.execute(
                "UPDATE jobs SET status = 'running', started = ?, updated = ?, heartbeat = ?, "
                "message = 'starting' WHERE id = (SELECT id FROM jobs WHERE status = 'accepted' "
                "ORDER BY created, id LIMIT 1) AND status = 'accepted' RETURNING *",
                (now, now, now),
            ).fetchone()
        return Job.from_row(row) if row is not None else None

    def _update_if(self, job_id: str, statuses: tuple[str, ...], **fields) -> bool:
        fields["updated"] = time.time()
        assignments = ", ".join(f"{k} = ?" for k in fields)
        marks = ",".join("?" * len(statuses))
        values = [json.dumps(v) if isinstance(v, dict) else v for v in fields.values()]
        with self._connect() as db:
            cursor = db.execute(
                f"UPDATE jobs SET {assignments} WHERE id = ? AND status IN ({marks})",
                values + [job_id, *statuses],
            )
            return cursor.rowcount == 1

    def set_pid(self, job_id: str, pid: int) -> bool:
        return self._update_if(job_id, ("running",), pid=pid)

    def report(self, job_id: str, progress: float, sim_time: float, step: int, message: str) -> bool:
        """Progress and heartbeat from a running job; False once it is no longer running."""
        now = time.time()
        return self._update_if(
            job_id,
            ("running",),
            progress=progress,
            sim_time=sim_time,
            step=step,
            message=message,
            heartbeat=now,
        )

    def finish(
        self,
        job_id: str,
        status: str,
        message: str,
        summary: dict | None = None,
        sim_time: float | None = None,
        step: int | None = None,
    ) -> bool:
        """A running job ends successful or failed. One dismissed meanwhile keeps its status
        and message, and gets the summary of the rows its run wrote (its figures so far)."""
        assert status in ("successful", "failed")
        fields = {"status": status, "message": message, "finished": time.time(), "pid": None}
        if sim_time is not None:
            fields.update(sim_time=sim_time, step=step or 0)
        if status == "successful":
            fields["progress"] = 100.0
        if summary is not None:
            fields["summary"] = summary
        if self._update_if(job_id, ("running",), **fields):
            return True
        if summary is not None:
            self._stopped_after_dismissal(job_id, summary, sim_time, step)
        return False

    def _stopped_after_dismissal(self, job_id: str, summary: dict, sim_time: float | None, step: int | None):
        """A dismissed job's run has stopped: its record follows the rows it wrote (it went
        on for a moment after the dismissal), and its message says where it stopped."""
        with self._connect() as db:
            if sim_time is None:
                db.execute(
                    "UPDATE jobs SET summary = ? WHERE id = ? AND status = 'dismissed'",
                    (json.dumps(summary), job_id),
                )
                return
            db.execute(
                "UPDATE jobs SET summary = ?, sim_time = ?, step = ?, "
                "progress = MIN(100.0, 100.0 * ? / t_end), message = message || ?, updated = ? "
                "WHERE id = ? AND status = 'dismissed'",
                (
                    json.dumps(summary),
                    sim_time,
                    step or 0,
                    sim_time,
                    f"; its run stopped at t = {sim_time:.4g} s (step {step or 0}), keeping its rows",
                    time.time(),
                    job_id,
                ),
            )

    def mark_resuming(self, job_id: str, t: float) -> bool:
        return self._update_if(
            job_id,
            ("running",),
            resumed_from=t,
            sim_time=t,
            message=f"resuming from its checkpoint at t = {t:.4g} s",
        )

    def requeue(self, job_id: str, message: str, resume_from: float, count: bool = True) -> bool:
        """A running job whose worker went away goes back to the queue, to resume from
        its checkpoint at `resume_from` s (a no-op if it is no longer running). `count`:
        the loss counts towards the job's resume limit."""
        with self._connect() as db:
            cursor = db.execute(
                "UPDATE jobs SET status = 'accepted', message = ?, resumes = resumes + ?, "
                "resumed_from = ?, pid = NULL, updated = ? WHERE id = ? AND status = 'running'",
                (message, 1 if count else 0, resume_from, time.time(), job_id),
            )
            return cursor.rowcount == 1

    def set_requeued(self, job_id: str, message: str, resume_from: float) -> bool:
        """A re-queued (accepted) job's message and the time it goes on from, once it is
        known better than when it was re-queued (a no-op once it runs again)."""
        return self._update_if(job_id, ("accepted",), message=message, resumed_from=resume_from)

    def unclaim(self, job_id: str, message: str) -> bool:
        """A job claimed (running) whose process was never started goes back to the queue
        in its old place, as if never claimed (a no-op once it has a process)."""
        with self._connect() as db:
            cursor = db.execute(
                "UPDATE jobs SET status = 'accepted', message = ?, started = NULL, heartbeat = NULL, "
                "updated = ? WHERE id = ? AND status = 'running' AND pid IS NULL",
                (message, time.time(), job_id),
            )
            return cursor.rowcount == 1

    def dismiss(self, job_id: str, message: str) -> bool:
        """accepted or running -> dismissed; a finished job is dismissed too, keeping its results."""
        fields = {"status": "dismissed", "message": message}
        if self._update_if(job_id, ACTIVE, finished=time.time(), **fields):
            return True
        return self._update_if(job_id, ("successful", "failed"), **fields)

    def mark_purged(self, job_id: str, figures: dict | None = None) -> bool:
        """A finished job's results are being removed: it keeps its record (state, message,
        summary) with the time and its bodies' `figures` (what a sweep's summary table
        reports of it); a no-op for an active job or one already purged."""
        now = time.time()
        kept = json.dumps(figures) if figures is not None else None
        with self._connect() as db:
            cursor = db.execute(
                "UPDATE jobs SET purged = ?, updated = ?, figures = ? WHERE id = ? AND purged IS NULL "
                "AND status IN (%s)" % ",".join("?" * len(FINISHED)),
                (now, now, kept, job_id, *FINISHED),
            )
            return cursor.rowcount == 1

    def finished_before(self, cutoff: float) -> list[Job]:
        """The finished jobs not yet purged that ended before `cutoff` (epoch s), oldest first."""
        with self._connect() as db:
            rows = db.execute(
                "SELECT * FROM jobs WHERE purged IS NULL AND status IN (%s) "
                "AND COALESCE(finished, updated) < ? ORDER BY COALESCE(finished, updated), id"
                % ",".join("?" * len(FINISHED)),
                (*FINISHED, cutoff),
            ).fetchall()
        return [Job.from_row(r) for r in rows]

    def clear_pid(self, job_id: str) -> None:
        with self._connect() as db:
            db.execute("UPDATE jobs SET pid = NULL WHERE id = ?", (job_id,))


def _count_active(db: sqlite3.Connection, owner: str) -> int:
    return int(
        db.execute(
            "SELECT COUNT(*) FROM jobs WHERE owner = ? AND status IN ('accepted', 'running')", (owner,)
        ).fetchone()[0]
    )


def _insert_job(
    db: sqlite3.Connection,
    job_id: str,
    owner: str,
    new: NewJob,
    now: float,
    idempotency_key: str | None = None,
    sweep_id: str | None = None,
) -> None:
    db.execute(
        "INSERT INTO jobs (id, owner, status, preset, parameters, scene, request_digest, "
        "idempotency_key, estimate, t_end, created, updated, message, sweep_id) "
        "VALUES (?, ?, 'accepted', ?, ?, ?, ?, ?, ?, ?, ?, ?, 'queued', ?)",
        (
            job_id,
            owner,
            new.preset,
            json.dumps(new.parameters) if new.parameters is not None else None,
            json.dumps(new.scene),
            new.request_digest,
            idempotency_key,
            json.dumps(new.estimate) if new.estimate is not None else None,
            new.t_end,
            now,
            now,
            sweep_id,
        ),
    )
