"""Gravity: u* += dt g along -z for every moving particle."""

from __future__ import annotations

import math

import numpy as np

from ..scene import Gravity


class GravityEffect:
    stage = "predict"
    name = "gravity"

    def __init__(
        self, config: Gravity, dim: int, h: float, cfl: float, dx: float, rho0: float, g: float
    ) -> None:
        self.g = config.g
        self.h = h
        self.cfl = cfl
        # Walls mirror gravity into their ghost pressure and velocity (pressure.py).
        self.wall_acceleration = np.zeros(dim)
        self.wall_acceleration[-1] = -config.g

    def __call__(self, ctx) -> None:
        vertical = ctx.u_star[:, -1]  # a view: `where` updates the moving rows in place
        np.subtract(vertical, ctx.dt * self.g, out=vertical, where=ctx.moving)

    def dt_limit(self, state) -> float:
        """dt <= min(0.25 sqrt(h/g), C h / sqrt(g H)).

        The first is the force criterion of Monaghan (1992); the second a CFL
        condition on the fastest free-surface signal, the long gravity wave
        sqrt(g H) over the water's vertical extent H. Without it a still tank,
        whose particle velocities are near zero, would take steps at which the
        free surface oscillates and grows.
        """
        if self.g <= 0:
            return math.inf
        z = state.x[:, -1][state.fluid]
        depth = float(z.max() - z.min()) + self.h if z.size else self.h
        return min(0.25 * math.sqrt(self.h / self.g), self.cfl * self.h / math.sqrt(self.g * depth))
