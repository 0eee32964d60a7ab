"""Laminar viscosity: u* += dt nu lap(u), with the Morris et al. (1997) Laplacian.

No-slip at walls follows Adami, Hu & Adams (2012, J. Comput. Phys. 231, eq. 22-23):
a wall particle takes the velocity 2 u_wall - u~, with u~ the Shepard average of
the fluid velocity around it, so that the velocity vanishes at the wall surface
rather than at the wall particles' centres.
"""

from __future__ import annotations

import numpy as np

from ..operators import laplacian
from ..scene import Viscosity


class ViscosityEffect:
    stage = "predict"
    name = "viscosity"

    def __init__(
        self, config: Viscosity, dim: int, h: float, cfl: float, dx: float, rho0: float, g: float
    ) -> None:
        self.nu = config.nu
        self.h = h

    def __call__(self, ctx) -> None:
        state, pk = ctx.state, ctx.pk
        fluid = state.fluid
        # Shepard average of fluid velocity at every wall particle.
        w_fluid_j = np.where(fluid[pk.j], pk.w, 0.0)
        w_fluid_i = np.where(fluid[pk.i], pk.w, 0.0)
        weight = np.bincount(pk.i, w_fluid_j, minlength=pk.n) + np.bincount(pk.j, w_fluid_i, minlength=pk.n)
        u = state.u.copy()
        wall = np.flatnonzero(state.wall)
        for axis in range(u.shape[1]):
            sums = np.bincount(pk.i, w_fluid_j * state.u[pk.j, axis], minlength=pk.n) + np.bincount(
                pk.j, w_fluid_i * state.u[pk.i, axis], minlength=pk.n
            )
            average = np.divide(sums[wall], weight[wall], out=np.zeros(wall.size), where=weight[wall] > 0)
            u[wall, axis] = 2.0 * state.u[wall, axis] - average
        lap_u = laplacian(pk, ctx.lap_coefficients, u)
        moving = ctx.moving
        ctx.u_star[moving] += (ctx.dt * self.nu) * lap_u[moving]

    def dt_limit(self, state) -> float:
        """Viscous diffusion limit dt <= 0.125 h^2/nu (Morris et al. 1997, eq. 19)."""
        return 0.125 * self.h**2 / self.nu
