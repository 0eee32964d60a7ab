"""Service settings, from environment variables prefixed ISPH_ (or keyword arguments)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


def _cores() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


# ISPH_ variables the project reads that are not service settings (benchmarks, tests).
OTHER_VARIABLES = frozenset({"ISPH_FREE_SURFACE_CONDITION", "ISPH_FUZZ_EXAMPLES", "ISPH_FUZZ_EXAMPLES_SLOW"})


def ignored_variables(environ: Mapping[str, str]) -> list[str]:
    """The ISPH_ environment variables the service ignores: neither a setting nor one of the
    project's other variables (a typo, or a setting that has been renamed, such as
    ISPH_CHECKPOINT_FRACTION, now ISPH_CHECKPOINT_SECONDS). pydantic-settings skips unknown
    variables silently, so the service names them at start."""
    known = {f"ISPH_{name.upper()}" for name in Settings.model_fields} | OTHER_VARIABLES
    return sorted(name for name in environ if name.upper().startswith("ISPH_") and name.upper() not in known)


class Settings(BaseSettings):
    """Everything the service is configured by. `ISPH_DATA_DIR=/srv/isph` etc."""

    model_config = SettingsConfigDict(env_prefix="ISPH_", extra="forbid", frozen=True)

    host: str = Field("127.0.0.1", description="address to listen on")
    port: int = Field(8000, ge=0, le=65535)
    data_dir: Path = Field(Path("isph-data"), description="jobs.sqlite3 and one folder per job")
    executor: Literal["local", "dask"] = Field(
        "local", description="local: worker processes on this machine; dask: tasks on a Dask cluster"
    )
    scheduler_address: str | None = Field(None, description="the Dask scheduler, e.g. tcp://scheduler:8786")
    scheduler_timeout: float = Field(
        5.0, gt=0, description="seconds to wait when connecting to the scheduler"
    )
    scheduler_retry_seconds: float = Field(
        5.0, gt=0, description="wait between attempts to reach the scheduler"
    )
    workers: int = Field(
        default_factory=_cores, ge=0, description="jobs run at once, one process each (0: queue only)"
    )
    job_threads: int | None = Field(
        None,
        ge=1,
        description="engine threads of each job (default: the cores shared by the jobs at once, at most 2)",
    )
    job_nice: int = Field(
        10, ge=0, le=19, description="niceness of job processes, so the API stays responsive while they run"
    )
    tokens: str | None = Field(
        None,
        description="comma-separated bearer tokens, each 'owner:token' or a bare token; "
        "'owner:sha256:HEX' gives the SHA-256 of the token instead of the token",
    )
    tokens_file: Path | None = Field(None, description="a file of tokens, one entry per line as in `tokens`")
    max_particles: int = Field(300_000, ge=1, description="particles per job")
    max_t_end: float = Field(60.0, gt=0, description="simulated seconds per job")
    max_steps: int = Field(2_000_000, ge=1, description="estimated time steps per job")
    max_queued_per_token: int = Field(20, ge=1, description="accepted + running jobs per token")
    max_sweep_cases: int = Field(100, ge=1, description="cases (jobs) per sweep")
    max_request_bytes: int = Field(1_000_000, ge=1024, description="request body size")
    heartbeat_seconds: float = Field(1.0, gt=0, description="how often a running job reports")
    heartbeat_timeout: float = Field(30.0, gt=0, description="a running job silent this long is failed")
    cancel_grace_seconds: float = Field(5.0, gt=0, description="time a cancelled job has to stop cleanly")
    shutdown_grace_seconds: float = Field(
        5.0,
        gt=0,
        description=(
            "when the service is stopped, time its open connections (a client following "
            "/jobs/{id}/events) have to close before they are cut and the running jobs re-queued"
        ),
    )
    checkpoint_seconds: float = Field(
        60.0,
        gt=0,
        description=(
            "wall seconds between the checkpoints of a job: the most work it loses if its worker "
            "dies. A job that sets no interval gets t_end * this / its estimated wall time (so a job "
            "estimated shorter than this checkpoints only when it is stopped), and every job also "
            "checkpoints once this much wall time has passed since its last, whatever the estimate"
        ),
    )
    max_resumes: int = Field(
        3, ge=0, description="times a job whose worker died is resumed before it is failed"
    )
    poll_seconds: float = Field(0.2, gt=0, description="how often the dispatcher looks at the queue")
    keep_days: float | None = Field(
        None,
        gt=0,
        description=(
            "days a finished job's results are kept: older ones are purged (their folder removed, "
            "their record kept), at start and then hourly; none: kept until purged by hand"
        ),
    )

    @model_validator(mode="after")
    def _dask_needs_a_scheduler(self) -> "Settings":
        if self.executor == "dask" and not self.scheduler_address:
            raise ValueError(
                "scheduler_address: the dask executor needs the scheduler's address (ISPH_SCHEDULER_ADDRESS)"
            )
        return self

    @property
    def database(self) -> Path:
        return self.data_dir / "jobs.sqlite3"

    def threads_per_job(self, jobs_at_once: int | None = None) -> int:
        """The engine threads of a local job: job_threads, or its share of the cores
        among `jobs_at_once` jobs running together, itself included (default: all of
        the `workers`). Without job_threads a job starts with this and then follows its
        share as other jobs start and end (worker.run_job's share_among)."""
        from engine.workers import share_of_cores

        if self.job_threads is not None:
            return self.job_threads
        return share_of_cores(self.workers if jobs_at_once is None else jobs_at_once)

    def job_dir(self, job_id: str) -> Path:
        return self.data_dir / "jobs" / job_id
