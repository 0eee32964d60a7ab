"""Errors a run reports to its user."""


class SimulationError(RuntimeError):
    """A run that cannot go on: the message says what, where and what to change.

    `retryable`: the step may succeed with a smaller time step (a non-finite value, a
    pressure solve that did not converge, a CFL violation, a particle thrown out of the
    domain); with an adaptive dt the stepper then retries it."""

    def __init__(self, message: str, retryable: bool = False) -> None:
        super().__init__(message)
        self.retryable = retryable


class RunStopped(Exception):
    """Raised by a progress callback to stop a run cleanly between two steps.

    The run closes its store (status ``failed``, with the message as its error),
    keeping every history row written so far, and returns a summary with status
    ``stopped``. Used by the job service to cancel a job or to stop when its
    parent service has gone.
    """


class RunDirectoryError(ValueError):
    """A fresh run asked to write into a directory that holds another run's results,
    without overwrite=True: nothing there is touched."""


class ResumeError(ValueError):
    """A run that cannot be resumed (no checkpoint, another scene or engine, a damaged
    file): the message says which, and nothing already written is touched."""
