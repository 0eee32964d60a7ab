"""The `dask` executor: jobs run as tasks on an existing Dask distributed cluster.

Same job semantics as the local executor, through the same job store: a task runs
`service.worker.run_job`, which reports progress and a heartbeat to the store, stops
itself when its job is dismissed or re-queued, and resumes from the job's checkpoint
when it is run again (after Dask reschedules it from a worker that died, or after the
dispatcher re-queued it). The job store and the results live on storage that the API
and every worker reach (`settings.data_dir`, a shared path).

The dispatcher thread connects to `settings.scheduler_address`; while the scheduler is
unreachable it says so in `error` (shown by GET /health) and leaves jobs queued. Dask
cannot stop a running task from outside: a dismissed job's task stops itself at its
next step, and a task whose heartbeat stops is given up (its job re-queued or failed)
and, should it wake, finds its job no longer running and stops.
"""

from __future__ import annotations

import logging
import threading
import time

from .store import JobStore
from .worker import recover, requeue_for_stop, run_job

log = logging.getLogger("isph.service")


class DaskExecutor:
    def __init__(self, settings, store: JobStore) -> None:
        self.settings = settings
        self.store = store
        self.client = None
        self.error: str | None = "not connected yet"
        self.futures: dict = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="isph-dask-dispatcher", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop dispatching; running jobs go back to the queue and their tasks stop themselves."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        with self._lock:
            for job_id, future in self.futures.items():
                job = self.store.get(job_id)
                if job is not None and job.status == "running" and not future.done():
                    requeue_for_stop(self.store, job)
            deadline = time.monotonic() + self.settings.cancel_grace_seconds
            for future in self.futures.values():
                while not future.done() and time.monotonic() < deadline:
                    time.sleep(0.1)
            if self.client is not None:
                self.client.close()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and self.client is not None

    def busy(self) -> int:
        return sum(1 for f in self.futures.values() if not f.done())

    def capacity(self) -> int:
        if self.settings.workers > 0:
            return self.settings.workers
        try:
            return max(1, sum(w.get("nthreads", 1) for w in self.client.scheduler_info()["workers"].values()))
        except Exception:  # noqa: BLE001 - no answer: run one at a time
            return 1

    def _connect(self) -> None:
        from distributed import Client

        address = self.settings.scheduler_address
        try:
            self.client = Client(address, timeout=self.settings.scheduler_timeout, set_as_default=False)
            self.error = None
            log.info("connected to the Dask scheduler at %s", address)
        except Exception as exc:  # noqa: BLE001 - any failure to connect is reported the same way
            self.client = None
            self.error = f"the Dask scheduler at {address} is unreachable ({type(exc).__name__}: {exc})"
            log.warning("%s; jobs stay queued", self.error)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                if self.client is None:
                    self._connect()
                    if self.client is None:
                        self._stop.wait(self.settings.scheduler_retry_seconds)
                        continue
                with self._lock:
                    self._reap()
                    self._watch_heartbeats()
                    self._start_accepted()
            except Exception:  # noqa: BLE001 - the dispatcher must survive a bad moment
                log.exception("dask dispatcher iteration failed")
            self._stop.wait(self.settings.poll_seconds)

    def _reap(self) -> None:
        for job_id, future in list(self.futures.items()):
            if not future.done():
                continue
            del self.futures[job_id]
            job = self.store.get(job_id)
            if job is None or job.status != "running":
                continue
            if future.status == "error":
                exc = future.exception()
                recover(self.store, self.settings, job, f"its Dask task failed ({type(exc).__name__}: {exc})")
            else:
                recover(self.store, self.settings, job, "its Dask task ended without a result")

    def _watch_heartbeats(self) -> None:
        now = time.time()
        for job in self.store.running():
            stale = job.heartbeat is None or now - job.heartbeat > self.settings.heartbeat_timeout
            if stale:
                self.futures.pop(job.id, None)
                silent = now - (job.heartbeat or now)
                recover(
                    self.store, self.settings, job, f"its Dask task stopped reporting (for {silent:.0f} s)"
                )

    def _start_accepted(self) -> None:
        while self.busy() < self.capacity() and not self._stop.is_set():
            job = self.store.claim_next()
            if job is None:
                return
            future = self.client.submit(
                run_job,
                job.id,
                str(self.store.path),
                str(self.settings.job_dir(job.id)),
                self.settings.heartbeat_seconds,
                None,
                0,
                self.settings.job_threads,
                None,
                self.settings.checkpoint_seconds,
                key=f"isph-job-{job.id}-{time.time_ns()}",
                pure=False,
            )
            self.futures[job.id] = future
            log.info("job %s submitted to Dask", job.id)
