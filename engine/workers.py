"""A run's worker threads, for the work that releases the GIL: cKDTree's queries, numpy's
loops and gathers over the pair arrays, scipy's sparse products.

One set per run (the Stepper's), shared by the pair search and the sums over the pairs,
made at the first task and let go with the run: a pool made per call cost about 0.15 ms
each time, and a step makes about a dozen such calls.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable, Iterable, Mapping, TypeVar

T = TypeVar("T")
R = TypeVar("R")


def available_cores() -> int:
    """Cores this process may run on (its affinity, not the machine's count)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


# A machine whose 1-minute load average is above this many times its usable cores runs a
# new job slower than the cost model, calibrated on a machine of its own, says: a review
# measured 3D jobs at 2-12 times their estimates at a load of 5-8 on 2 cores.
BUSY_LOAD_PER_CORE = 1.25


def busy_machine_note(load_average: Callable[[], tuple[float, float, float]] | None = None) -> str | None:
    """A warning that the estimate will be short, when the machine is busy now (the
    1-minute load average over the cores this process may use above BUSY_LOAD_PER_CORE);
    None otherwise, or where the load cannot be read."""
    try:
        load = (load_average or os.getloadavg)()[0]
    except (OSError, AttributeError):
        return None
    cores = available_cores()
    if load <= BUSY_LOAD_PER_CORE * cores:
        return None
    return (
        f"this machine is busy (load average {load:.1f} on {cores} core(s)): the estimate is for a "
        "machine of its own, so expect the run to take longer"
    )


# glibc's mallopt parameters (malloc.h)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD, M_ARENA_MAX = -1, -3, -8
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024  # glibc's own ceiling for its dynamic mmap threshold
TRIM_THRESHOLD_BYTES = 2 * MMAP_THRESHOLD_BYTES  # what glibc pairs with it as that ceiling grows


def mallopt(*settings: tuple[int, int]) -> bool:
    """glibc's mallopt(parameter, value) for each setting, in order; False where one
    cannot be made (not glibc), True if every one was."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return all(bool(libc.mallopt(parameter, value)) for parameter, value in settings)
    except (OSError, AttributeError):
        return False


def share_one_malloc_arena() -> bool:
    """Have every thread of this process allocate from glibc's main arena (mallopt
    M_ARENA_MAX = 1); False where that cannot be set (not glibc).

    By default glibc gives each new thread an arena of its own, which keeps the memory
    freed in it for that thread: with the pair search's two threads allocating their
    pairs (tens of MB at 100k particles), the step's peak memory rose from 3.1 to 3.7 KB
    a particle (2D dam break, 100k particles, 6 steps); with one arena it stays at 3.1.
    The setting is the process's: it is made before any worker thread allocates (again
    for every set of workers, which changes nothing)."""
    return mallopt((M_ARENA_MAX, 1))


def undo_small_malloc_thresholds(environ: Mapping[str, str]) -> bool:
    """Where the process was started with glibc's MALLOC_TRIM_THRESHOLD_ or
    MALLOC_MMAP_THRESHOLD_ set (a Dask nanny sets MALLOC_TRIM_THRESHOLD_=65536 for its
    workers), set the mmap threshold to 32 MiB and the trim threshold to 64 MiB; True if set.

    Either variable fixes glibc's thresholds, so that every array above 128 KB is mapped
    and unmapped again and its pages faulted in each time it is made: the fixed washout at
    dx = 0.25 m (6.6k particles, 346 steps) took 15.1-16.3 s under MALLOC_TRIM_THRESHOLD_=65536
    against 8.2-8.4 s without, and 6.7 s with these thresholds set. They are what glibc's
    dynamic thresholds grow to at most; a process started without the variables keeps its own."""
    if not any(key in environ for key in ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_")):
        return False
    return _fix_malloc_thresholds()


def settle_malloc_thresholds(environ: Mapping[str, str]) -> bool:
    """Fix glibc's mmap threshold at 32 MiB and its trim threshold at 64 MiB, the values
    its dynamic thresholds grow to at most, unless the process was started with
    MALLOC_MMAP_THRESHOLD_ (a choice of its own); True if set.

    Left dynamic, the thresholds rise only when a large mapped array is freed, so that what
    the step's arrays cost depended on what the process had done before the run: a 10k
    particle dam break's viscosity stage took 0.08-0.12 s over 131 steps in a process that
    had imported json before the engine, against 0.03 s otherwise and 0.027 s with the
    thresholds fixed, its pair arrays mapped and their pages faulted in anew at each step."""
    if "MALLOC_MMAP_THRESHOLD_" in environ:
        return False
    return _fix_malloc_thresholds()


def _fix_malloc_thresholds() -> bool:
    """glibc's mmap threshold at MMAP_THRESHOLD_BYTES and its trim threshold at
    TRIM_THRESHOLD_BYTES; True if both were set."""
    return mallopt((M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES), (M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def checked_threads(threads: int | None) -> int:
    """The thread count a run asks for, checked: None gives the default, two where the
    process has two cores or more, else one (the engine's sums are cut in two parts, so
    a third thread would have nothing to do)."""
    if threads is None:
        return min(2, available_cores())
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads: must be a whole number of at least 1, got {threads!r}")
    return threads


def share_of_cores(runs_at_once: int) -> int:
    """Threads for each of `runs_at_once` runs sharing this process's cores: the cores
    divided among them, at least one, at most the engine's two. Two runs on two cores get
    one thread each: four threads on two cores would take turns, each half of a sum
    waiting for the other."""
    return max(1, min(2, available_cores() // max(1, runs_at_once)))


class Workers:
    """`threads` worker threads (checked_threads: default two where the process has two
    cores, else one, which means none: the tasks run in the caller's thread); `map` runs
    its tasks on them and returns their results in order. A task must not itself call
    `map` on the same workers (with every thread busy it would wait for ever)."""

    def __init__(self, threads: int | None = None) -> None:
        self.threads = checked_threads(threads)
        self._pool: ThreadPoolExecutor | None = None
        if self.threads >= 2:
            share_one_malloc_arena()

    @property
    def parallel(self) -> bool:
        return self.threads >= 2

    def resize(self, threads: int) -> None:
        """Use `threads` from the next task on (a run whose share of the cores changes as
        other runs start and end); a no-op when it is already the count."""
        threads = checked_threads(threads)
        if threads == self.threads:
            return
        self.close()
        self.threads = threads
        if threads >= 2:
            share_one_malloc_arena()

    def map(self, task: Callable[[T], R], items: Iterable[T]) -> list[R]:
        if not self.parallel:
            return [task(item) for item in items]
        return list(self._executor().map(task, items))

    def submit(self, task: Callable[..., R], *args) -> Future:
        """A future of task(*args) on a worker thread (run at once where there are none)."""
        if self.parallel:
            return self._executor().submit(task, *args)
        done: Future = Future()
        done.set_result(task(*args))
        return done

    def _executor(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=self.threads, thread_name_prefix="isph")
        return self._pool

    def close(self) -> None:
        """Let the threads go (the next task makes them again)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
