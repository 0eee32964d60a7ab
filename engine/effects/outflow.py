"""Outflow: fluid that enters the sink zone is removed, so no wave reflects upstream."""

from __future__ import annotations

import math

from ..geometry import FLUID, contains
from ..scene import Outflow


class OutflowEffect:
    stage = "after_move"
    name = "outflow"
    resizes = True

    def __init__(
        self, config: Outflow, dim: int, h: float, cfl: float, dx: float, rho0: float, g: float
    ) -> None:
        self.zone = config.zone
        self.dim = dim

    def __call__(self, ctx) -> None:
        state = ctx.state
        sink = (state.kind == FLUID) & contains(self.zone, state.x, self.dim)
        if sink.any():
            state.keep(~sink)
            state.counters["removed"] = state.counters.get("removed", 0) + int(sink.sum())

    def dt_limit(self, state) -> float:
        return math.inf
