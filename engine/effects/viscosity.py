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
        u = state.u.copy()
        wall = state.wall
        if wall.any():
            average = _fluid_average_at_walls(pk, ctx.wall_pairs, state.u, state.fluid, wall)
            u[wall] = 2.0 * state.u[wall] - average[wall]
        lap_u = laplacian(pk, ctx.lap_coefficients, u)
        moving = ctx.moving
        # A ufunc's `where` keeps the other rows as they are without gathering and
        # scattering the moving ones (1 ms instead of 7 at 100k particles in 2D).
        np.add(ctx.u_star, (ctx.dt * self.nu) * lap_u, out=ctx.u_star, where=moving[:, None])

    def dt_limit(self, state) -> float:
        """Viscous diffusion limit dt <= 0.125 h^2/nu (Morris et al. 1997, eq. 19)."""
        return 0.125 * self.h**2 / self.nu


def _fluid_average_at_walls(pk, walled, u: np.ndarray, fluid: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """Shepard average sum_f W_wf u_f / sum_f W_wf of the fluid velocity at every wall
    particle (zero where no fluid is near), from the wall-fluid pairs only (m/s); `walled`
    holds the pairs with a wall end."""
    i, j = pk.i.take(walled), pk.j.take(walled)
    wall_i = walled[wall.take(i) & fluid.take(j)]  # pairs (wall i, fluid j)
    wall_j = walled[fluid.take(i) & wall.take(j)]  # pairs (fluid i, wall j)
    walls = np.concatenate([pk.i[wall_i], pk.j[wall_j]])
    fluids = np.concatenate([pk.j[wall_i], pk.i[wall_j]])
    w = np.concatenate([pk.w[wall_i], pk.w[wall_j]])
    weight = np.bincount(walls, w, minlength=pk.n)
    average = np.zeros_like(u)
    near = weight > 0
    for axis in range(u.shape[1]):
        sums = np.bincount(walls, w * u[fluids, axis], minlength=pk.n)
        average[near, axis] = sums[near] / weight[near]
    return average
