"""Inflow: the water in a zone is held at a set velocity, and refilled at its upstream face.

As in the seed study (water given 10 m/s and kept at 10 m/s while it passes the
reservoir), every fluid particle inside `zone` takes `velocity` at the end of each
step. With injection, the distance the water has travelled since the last column
is accumulated in `state.counters["inflow_travel"]`; each time it passes dx a new
column of particles (one lattice spacing apart, up to `water_level`) is placed at
the zone's upstream face, so the reservoir never runs dry.

Inside the zone the pressure is held hydrostatic below `water_level`,
p = rho0 g (water_level - z), as at an open-channel inflow boundary with a given
depth and velocity: the pressure solve then sees a reservoir, not water forced
against the flow downstream of it (which would show up as suction at its edge).

The wall particles just upstream of that face act as the inlet: they keep the
inflow velocity (they do not move, but the pressure solve and the viscous term see
them as a piston going with the water), so that water leaving the face is not
held back by suction from a wall at rest.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import WALL, contains
from ..scene import Inflow


class InflowEffect:
    """Holds and refills the inflow zone (stage after_move; see the module doc)."""

    stage = "after_move"
    name = "inflow"
    resizes = True

    def __init__(
        self, config: Inflow, dim: int, h: float, cfl: float, dx: float, rho0: float, g: float
    ) -> None:
        self.zone = config.zone
        self.velocity = np.asarray(config.velocity, dtype=float)
        self.inject = config.inject
        self.dx = dx
        self.rho0 = rho0
        self.dim = dim
        lo, hi = np.asarray(config.zone.lo), np.asarray(config.zone.hi)
        top = config.water_level if config.water_level is not None else hi[-1]
        levels = lo[-1] + (np.arange(int(np.floor((top - lo[-1]) / dx + 1e-9))) + 0.5) * dx
        if dim == 3:
            across = lo[1] + (np.arange(int(np.floor((hi[1] - lo[1]) / dx + 1e-9))) + 0.5) * dx
            yy, zz = np.meshgrid(across, levels, indexing="ij")
            self.column = np.stack([np.zeros(yy.size), yy.ravel(), zz.ravel()], axis=1)
        else:
            self.column = np.stack([np.zeros(levels.size), levels], axis=1)
        self.x_face = lo[0]
        self.level = top
        self.g = g  # the scene's gravity (0 without it): the reservoir is hydrostatic
        inlet_lo = lo.copy()
        inlet_lo[0] = lo[0] - 2.5 * h
        inlet_hi = hi.copy()
        inlet_hi[0] = lo[0]
        self.inlet = type(config.zone)(lo=inlet_lo.tolist(), hi=inlet_hi.tolist())

    def __call__(self, ctx) -> None:
        state = ctx.state
        inlet = (state.kind == WALL) & contains(self.inlet, state.x, self.dim)
        state.u[inlet] = self.velocity
        fluid = np.flatnonzero(state.fluid)
        inside = fluid[contains(self.zone, state.x[fluid], self.dim)]
        state.u[inside] = self.velocity
        if not self.inject:
            return
        travel = state.counters.get("inflow_travel", 0.0) + self.velocity[0] * ctx.dt
        added = 0
        while travel >= self.dx:
            travel -= self.dx
            column = self.column.copy()
            column[:, 0] = self.x_face + 0.5 * self.dx + travel
            state.add_fluid(column, np.tile(self.velocity, (column.shape[0], 1)), 0, self.dx, self.rho0)
            added += column.shape[0]
        state.counters["inflow_travel"] = travel
        state.counters["injected"] = state.counters.get("injected", 0) + added

    def particles_added(self, duration: float) -> int:
        """Particles injected over `duration` s (none without injection): a column each
        time the water travels dx, as __call__ places them; used by the cost estimate."""
        if not self.inject or self.velocity[0] <= 0:
            return 0
        return int(math.floor(self.velocity[0] * duration / self.dx + 1e-9)) * self.column.shape[0]

    def prescribed_pressure(self, state) -> tuple[np.ndarray, np.ndarray]:
        """(mask, Pa): fluid in the zone held at rho0 g (water_level - z)."""
        mask = state.fluid & contains(self.zone, state.x, self.dim)
        return mask, np.where(mask, self.rho0 * self.g * np.maximum(self.level - state.x[:, -1], 0.0), 0.0)

    def dt_limit(self, state) -> float:
        speed = float(np.linalg.norm(self.velocity))
        return math.inf if speed == 0 else 0.5 * self.dx / speed
