"""Errors a run reports to its user."""


class SimulationError(RuntimeError):
    """A run that cannot go on: the message says what, where and what to change."""
