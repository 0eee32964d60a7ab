"""A uniform body acceleration on the fluid (m/s^2), e.g. a driving pressure gradient."""

from __future__ import annotations

import math

import numpy as np

from ..scene import BodyForce


class BodyForceEffect:
    stage = "predict"
    name = "body_force"

    def __init__(
        self, config: BodyForce, dim: int, h: float, cfl: float, dx: float, rho0: float, g: float
    ) -> None:
        self.acceleration = np.asarray(config.acceleration, dtype=float)
        self.h = h

    def __call__(self, ctx) -> None:
        fluid = ctx.state.fluid
        np.add(ctx.u_star, ctx.dt * self.acceleration, out=ctx.u_star, where=fluid[:, None])

    def dt_limit(self, state) -> float:
        a = float(np.linalg.norm(self.acceleration))
        return 0.25 * math.sqrt(self.h / a) if a > 0 else math.inf
