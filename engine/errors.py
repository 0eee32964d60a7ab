"""Errors a run reports to its user."""


class SimulationError(RuntimeError):
    """A run that cannot go on: the message says what, where and what to change."""


class RunStopped(Exception):
    """Raised by a progress callback to stop a run cleanly between two steps.

    The run closes its store (status ``failed``, with the message as its error),
    keeping every history row written so far, and returns a summary with status
    ``stopped``. Used by the job service to cancel a job or to stop when its
    parent service has gone.
    """


class ResumeError(ValueError):
    """A run that cannot be resumed (no checkpoint, another scene or engine, a damaged
    file): the message says which, and nothing already written is touched."""
