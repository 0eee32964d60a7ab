"""Jobs run in their own child processes, started and watched by a dispatcher thread.

The child (`run_job`) runs the engine with the job's scene, writes `results.zarr` in
the job's folder, and reports progress to the job store; a heartbeat thread in the
child keeps the job's heartbeat fresh during long steps and notices when the job was
dismissed or the service that started it has gone, and then stops the run between two
steps (the store keeps every row written). The dispatcher (`LocalExecutor`) starts
accepted jobs up to the pool size, terminates dismissed ones (SIGTERM, then SIGKILL
after a grace period), and fails jobs whose process died or whose heartbeat stopped,
with a message that says so.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
import traceback
from pathlib import Path

from .store import Job, JobStore

log = logging.getLogger("isph.service")


# --- the child process -----------------------------------------------------------


class _StopFlag:
    def __init__(self) -> None:
        self.reason: str | None = None

    def set(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason


SERVICE_GONE = "the service that ran this job stopped"


def _heartbeat(
    store: JobStore, job_id: str, parent_pid: int | None, interval: float, flag: _StopFlag, done
) -> None:
    while not done.wait(interval):
        if parent_pid is not None and os.getppid() != parent_pid:
            flag.set(SERVICE_GONE)
        job = store.get(job_id)
        if job is None or job.status != "running":
            flag.set("the job was dismissed" if job is None or job.status == "dismissed" else "re-queued")
            return
        store.report(job_id, job.progress, job.sim_time, job.step, job.message)


def run_job(
    job_id: str,
    database: str,
    job_dir: str,
    heartbeat_seconds: float,
    parent_pid: int | None,
    nice: int = 0,
    threads: int | None = None,
    share_among: int | None = None,
    checkpoint_seconds: float | None = None,
) -> None:
    """Run one job: the entry point of a job's child process (local executor), or a task
    in a Dask worker (then not in the main thread: no signals, no niceness, and no
    parent to watch; the job stops when the store says it is no longer running).
    `threads` are the engine's for this job; None: the job's share of the cores among
    the tasks its Dask worker runs at once (_dask_tasks_at_once). With `share_among` (the
    service's workers) the job starts on `threads` and then follows its share of the
    cores among the jobs running in the store, looked at with each report (about every
    heartbeat_seconds): a job left alone takes both cores (0.86 of one thread's time a
    step at 100k particles, docs/performance.md), one joined by another gives one up.
    With `checkpoint_seconds` the job also checkpoints once that much wall time has passed
    since its last checkpoint (engine.run's checkpoint_wall_seconds)."""
    flag = _StopFlag()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service stops its jobs itself
        os.nice(nice)  # simulations yield the CPU to the API that reports on them
        signal.signal(signal.SIGTERM, lambda signum, frame: flag.set("the job was cancelled"))
    store = JobStore(database)
    job = store.get(job_id)
    if job is None or job.status != "running":
        return
    done = threading.Event()
    beat = threading.Thread(
        target=_heartbeat, args=(store, job_id, parent_pid, heartbeat_seconds, flag, done), daemon=True
    )
    beat.start()  # before the engine's imports, which take a while on a busy machine
    out = Path(job_dir)
    out.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(filename=out / "job.log", level=logging.INFO, format="%(asctime)s %(message)s")

    from engine import load_scene, run
    from engine.checkpoint import saved_time
    from engine.errors import RunStopped
    from engine.workers import share_of_cores, undo_small_malloc_thresholds

    if threads is None:
        threads = share_of_cores(_dask_tasks_at_once())
    if undo_small_malloc_thresholds(os.environ):  # a Dask nanny's worker (its doc)
        logging.info("glibc's malloc thresholds set to 32 MiB (mmap) and 64 MiB (trim)")

    last_report = 0.0
    share = {"threads": threads}

    def follow_share(step: int) -> None:
        running = store.count_running()
        now_share = share_of_cores(min(max(running, 1), share_among))
        if now_share != share["threads"]:
            logging.info(
                "threads %d -> %d at step %d (%d jobs running)", share["threads"], now_share, step, running
            )
            share["threads"] = now_share

    def progress(info: dict) -> None:
        nonlocal last_report
        if flag.reason is not None:
            raise RunStopped(flag.reason)
        now = time.monotonic()
        if now - last_report >= heartbeat_seconds:
            last_report = now
            if share_among is not None:
                follow_share(info["step"])
            percent = 100.0 * min(1.0, info["t"] / info["t_end"]) if info["t_end"] > 0 else 0.0
            message = f"step {info['step']}, t = {info['t']:.4g} of {info['t_end']:.4g} s"
            if not store.report(job_id, min(percent, 99.9), info["t"], info["step"], message):
                raise RunStopped("the job was dismissed")

    try:
        # A job's folder is its own: a checkpoint there means an earlier attempt of this
        # very job (its worker died, its service stopped, or Dask ran it again elsewhere).
        resume_at = saved_time(out)
        if resume_at is not None:
            store.mark_resuming(job_id, resume_at)
        else:
            store.report(job_id, 0.0, 0.0, 0, "building particles")
        start = (
            f"resumes from its checkpoint at t = {resume_at:.6g} s"
            if resume_at is not None
            else "starts at t = 0"
        )
        logging.info("job %s %s in process %d on %d thread(s)", job_id, start, os.getpid(), threads)
        summary = run(
            load_scene(job.scene),
            out=out,
            progress=progress,
            flush_seconds=1.0,
            resume=resume_at is not None,
            threads=(lambda: share["threads"]) if share_among is not None else threads,
            overwrite=True,  # the job's own folder: what a lost attempt left there is its own
            # the estimate spaced the checkpoints; this keeps the promise on a busy machine
            checkpoint_wall_seconds=checkpoint_seconds,
        )
        _report_end(store, job_id, summary, saved_time(out))
        ended = store.get(job_id)
        if ended is not None:
            logging.info("job %s %s: %s", job_id, ended.status, ended.message)
    except BaseException as exc:  # noqa: BLE001 - a job process must always leave a final state
        logging.error("job %s crashed:\n%s", job_id, traceback.format_exc())
        store.finish(job_id, "failed", f"internal error in the job process: {type(exc).__name__}: {exc}")
    finally:
        done.set()


def _dask_tasks_at_once() -> int:
    """How many tasks the Dask worker running this one runs at once (its nthreads; 1
    outside a Dask worker)."""
    try:
        from distributed import get_worker

        return max(1, int(get_worker().state.nthreads))
    except (ImportError, ValueError, AttributeError):
        return 1


def _report_end(store: JobStore, job_id: str, summary, checkpoint_time: float | None) -> None:
    # with each body's figures and the run's quality figures, as `isph run` prints them
    facts = summary.as_dict()
    facts.pop("out", None)  # the job's folder on the server: the job's own links serve it
    reached = {"sim_time": summary.t, "step": summary.steps}
    if summary.status == "complete":
        resumed = (
            f", resumed from t = {summary.resumed_from:.4g} s" if summary.resumed_from is not None else ""
        )
        message = f"complete: {summary.steps} steps to t = {summary.t:.4g} s in {summary.wall_seconds:.1f} s"
        store.finish(job_id, "successful", message + resumed, facts, **reached)
    elif summary.status == "failed":
        store.finish(job_id, "failed", f"the simulation failed: {summary.error}", facts, **reached)
    elif summary.error.startswith(SERVICE_GONE) and checkpoint_time is not None:
        store.requeue(
            job_id,
            f"re-queued: {SERVICE_GONE} at t = {summary.t:.4g} s; it resumes from its checkpoint at "
            f"t = {checkpoint_time:.4g} s when the service runs again",
            checkpoint_time,
        )
    else:  # dismissed or re-queued (the store says so already), or stopped for good
        store.finish(job_id, "failed", f"{summary.error}; histories so far are kept", facts, **reached)


# --- the dispatcher in the service process --------------------------------------


def describe_exit(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (killed, perhaps by the out-of-memory killer)" if -code == signal.SIGKILL else ""
        return f"killed by {name}{hint}"
    return f"exit code {code}"


def mark_store_failed(job_dir: Path, error: str) -> None:
    """Set a results store left 'running' by a dead process to 'failed' (its rows stay)."""
    path = job_dir / "results.zarr"
    if not (path / "zarr.json").exists():
        return
    try:
        import zarr

        from engine.results import consolidate

        root = zarr.open_group(store=str(path), mode="r+", use_consolidated=False)
        if root.attrs.get("status") == "running":
            root.update_attributes({"status": "failed", "error": error})  # one write
            consolidate(path)
    except Exception:  # noqa: BLE001 - the job's state in the database is what matters
        log.exception("could not mark %s failed", path)


class SpawnError(Exception):
    """A job's worker process could not start (the cause is chained)."""


class LocalExecutor:
    """Runs accepted jobs in child processes, at most `settings.workers` at once."""

    def __init__(self, settings, store: JobStore) -> None:
        self.settings = settings
        self.store = store
        self.context = multiprocessing.get_context("spawn")
        self.procs: dict[str, multiprocessing.process.BaseProcess] = {}
        self.terminated_at: dict[str, float] = {}
        self.kill_reasons: dict[str, str] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        # why the dispatcher's last turn failed (GET /health is then degraded), None if it went
        self.error: str | None = None
        self._error_logged_at = 0.0

    # lifecycle
    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="isph-dispatcher", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the dispatcher; running jobs go back to the queue (requeue_for_stop) and their
        processes stop cleanly with a checkpoint, or are killed after the grace period."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        with self._lock:
            requeued = set()
            for job_id, proc in self.procs.items():
                job = self.store.get(job_id)
                if job is not None and job.status == "running":
                    requeue_for_stop(self.store, job)
                    requeued.add(job_id)
                if proc.is_alive():
                    proc.terminate()
            deadline = time.monotonic() + self.settings.cancel_grace_seconds
            for job_id, proc in self.procs.items():
                proc.join(timeout=max(0.0, deadline - time.monotonic()))
                if proc.is_alive():
                    proc.kill()
                    proc.join(timeout=5)
                    if job_id in requeued:
                        killed_at_stop(self.store, self.settings, job_id)
            self._reap()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def busy(self) -> int:
        return sum(1 for p in self.procs.values() if p.is_alive())

    def jobs_running(self) -> int:
        """Our jobs still running by the store: a process whose job has ended there is only
        exiting, and its cores are about to be free."""
        alive = {job_id for job_id, proc in self.procs.items() if proc.is_alive()}
        return sum(1 for job in self.store.running() if job.id in alive)

    # the loop
    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                with self._lock:
                    self._reap()
                    self._cancel_dismissed()
                    self._watch_heartbeats()
                    self._start_accepted()
            except Exception as exc:  # noqa: BLE001 - the dispatcher must survive a bad moment
                self._failed_turn(exc)
            else:
                if self.error is not None:
                    log.info("the dispatcher works again (it had failed: %s)", self.error)
                    self.error = None
            self._stop.wait(self.settings.poll_seconds)

    # A failure that lasts (a full disk: 'database or disk is full') fails every turn, five
    # a second: its traceback is logged when it is new and then once a minute, not each turn.
    ERROR_LOG_SECONDS = 60.0

    def _failed_turn(self, exc: Exception) -> None:
        error = f"the dispatcher's last turn failed: {type(exc).__name__}: {exc}"
        now = time.monotonic()
        if error != self.error or now - self._error_logged_at >= self.ERROR_LOG_SECONDS:
            log.exception(
                "dispatcher iteration failed (logged again in %.0f s if it goes on)", self.ERROR_LOG_SECONDS
            )
            self._error_logged_at = now
        self.error = error

    def _reap(self) -> None:
        for job_id, proc in list(self.procs.items()):
            if proc.is_alive():
                continue
            proc.join()
            del self.procs[job_id]
            self.terminated_at.pop(job_id, None)
            reason = self.kill_reasons.pop(job_id, None)
            job = self.store.get(job_id)
            if job is not None and job.status == "running":
                died = describe_exit(proc.exitcode)
                self._recover(job, reason or f"the job's worker process ended unexpectedly ({died})")
                continue
            if job is not None and job.status in ("dismissed", "accepted"):
                self.store.clear_pid(job_id)
                mark_store_failed(self.settings.job_dir(job_id), job.message)
            if job is not None:  # how it ended, as its owner sees it (its process said so)
                level = logging.WARNING if job.status == "failed" else logging.INFO
                log.log(level, "job %s %s: %s", job_id, job.status, job.message)

    def _cancel_dismissed(self) -> None:
        for job_id, proc in self.procs.items():
            job = self.store.get(job_id)
            if job is None or job.status != "dismissed" or not proc.is_alive():
                continue
            if job_id not in self.terminated_at:
                self.terminated_at[job_id] = time.monotonic()
                proc.terminate()  # the job stops between two steps and closes its store
            elif time.monotonic() - self.terminated_at[job_id] > self.settings.cancel_grace_seconds:
                proc.kill()

    def _watch_heartbeats(self) -> None:
        now = time.time()
        for job in self.store.running():
            stale = job.heartbeat is None or now - job.heartbeat > self.settings.heartbeat_timeout
            proc = self.procs.get(job.id)
            if proc is not None:
                if stale and proc.is_alive() and job.id not in self.kill_reasons:
                    silent = now - (job.heartbeat or now)
                    log.warning("job %s stopped responding; killing its process", job.id)
                    self.kill_reasons[job.id] = (
                        f"the job's worker process stopped responding (no heartbeat for {silent:.0f} s) "
                        "and was killed"
                    )
                    proc.kill()  # reaped as failed at the next turn
                continue
            # running in the store but not ours: its service stopped or crashed
            if stale or not pid_alive(job.pid):
                self._recover(job, "no live worker: the service stopped while this job ran")

    def _recover(self, job: Job, how: str) -> None:
        recover(self.store, self.settings, job, how)

    def _start_accepted(self) -> None:
        claimed: list[Job] = []
        while self.busy() + len(claimed) < self.settings.workers and not self._stop.is_set():
            job = self.store.claim_next()
            if job is None:
                break
            claimed.append(job)
        # Each job's engine threads are its share of the cores among the jobs running once
        # these have started: a job that starts alone takes both cores (0.86 of one thread's
        # time a step in the developed flow at 100k particles), one that joins a running job
        # takes what is left (benchmarks/shared_cores.py, docs/performance.md).
        at_once = self.jobs_running() + len(claimed)
        for index, job in enumerate(claimed):
            try:
                self._spawn(job, self.settings.threads_per_job(at_once))
            except SpawnError as exc:
                self._spawn_failed(job, claimed[index + 1 :], exc.__cause__)
                return

    def _spawn_failed(self, job: Job, untried: list[Job], exc: BaseException) -> None:
        """The job whose process could not start fails, saying why; the jobs claimed with
        it and not yet tried go back to the queue in their places, for the next turn (a
        lasting failure, the process limit say, fails one job a turn, each with the reason)."""
        log.error("job %s: its worker process could not start: %r", job.id, exc)
        reason = f"{type(exc).__name__}: {exc}"
        self.store.finish(job.id, "failed", f"its worker process could not start ({reason})")
        for other in untried:
            waiting = "queued"
            if other.resumed_from is not None:
                waiting = f"re-queued; it goes on from t = {other.resumed_from:.4g} s"
            self.store.unclaim(other.id, waiting)

    def _spawn(self, job: Job, threads: int) -> None:
        job_dir = self.settings.job_dir(job.id)
        proc = self.context.Process(
            target=run_job,
            args=(
                job.id,
                str(self.store.path),
                str(job_dir),
                self.settings.heartbeat_seconds,
                os.getpid(),
                self.settings.job_nice,
                threads,
                self.settings.workers if self.settings.job_threads is None else None,
                self.settings.checkpoint_seconds,
            ),
            name=f"isph-job-{job.id[:8]}",
            daemon=True,
        )
        try:
            proc.start()
        except Exception as exc:  # noqa: BLE001 - the process limit, memory, a bad job folder
            raise SpawnError(job.id) from exc
        self.procs[job.id] = proc
        self.store.set_pid(job.id, proc.pid)
        log.info("job %s started in process %d on %d thread(s)", job.id, proc.pid, threads)


def requeue_for_stop(store: JobStore, job: Job) -> None:
    """A service that stops puts its running jobs back in the queue first: each stops
    cleanly, writing a checkpoint at the step it stops, and resumes from it when the
    service is back. A planned stop does not count against the job's resume limit."""
    message = (
        f"re-queued: the service was stopped while this job ran (at t = {job.sim_time:.4g} s); "
        "it resumes from its checkpoint when the service runs again"
    )
    if store.requeue(job.id, message, job.sim_time, count=False):
        log.info("job %s %s", job.id, message)


def killed_at_stop(store: JobStore, settings, job_id: str) -> None:
    """A job re-queued by a stop whose process did not stop within the grace period and was
    killed: it may have written no checkpoint at the step it stopped. Its message says
    where it will really go on from (requeue_for_stop's promise of a checkpoint there would
    be wrong), the checkpoint an earlier attempt left, or t = 0."""
    from engine.checkpoint import saved_time

    job = store.get(job_id)
    if job is None or job.status != "accepted":
        return
    at = saved_time(settings.job_dir(job_id))
    head = (
        f"re-queued: the service was stopped while this job ran (at t = {job.sim_time:.4g} s) and its "
        f"process, not stopped within {settings.cancel_grace_seconds:g} s, was killed"
    )
    if at is not None:
        message = (
            f"{head}; it resumes from its last checkpoint, at t = {at:.4g} s, when the service runs again"
        )
    else:
        message = (
            f"{head} before it wrote a checkpoint; it starts again from t = 0 when the service runs again"
        )
    if store.set_requeued(job_id, message, at if at is not None else 0.0):
        log.warning("job %s %s", job_id, message)


def recover(store: JobStore, settings, job: Job, how: str) -> None:
    """A running job lost its worker: back to the queue to resume from its checkpoint, or
    to start again from t = 0 if it has none yet (a job estimated shorter than
    checkpoint_seconds writes none until it is stopped), up to max_resumes times; then
    failed, keeping its rows."""
    from engine.checkpoint import saved_time

    job_dir = settings.job_dir(job.id)
    at = saved_time(job_dir)
    where = f"at t = {job.sim_time:.4g} s"
    if job.resumes < settings.max_resumes:
        if at is not None:
            message = f"re-queued after {how} {where}; it resumes from its checkpoint at t = {at:.4g} s"
        else:
            message = (
                f"re-queued after {how} {where}; it had no checkpoint yet, so it starts again from t = 0"
            )
        if store.requeue(job.id, message, at if at is not None else 0.0):
            log.warning("job %s: %s", job.id, message)
            return
    why = f"it was resumed {job.resumes} times" + ("" if at is not None else " and has no checkpoint")
    message = f"{how} {where}; {why}; the histories written until then are kept"
    if store.finish(job.id, "failed", message):
        log.error("job %s failed: %s", job.id, message)
        mark_store_failed(job_dir, message)


def pid_alive(pid: int | None) -> bool:
    """True if the process exists and is not a zombie (an exited child nobody reaped)."""
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True  # no /proc: trust kill(0)
    return stat.rsplit(")", 1)[-1].split()[0] != "Z"
