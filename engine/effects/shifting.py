"""Particle shifting against clustering (Skillen et al. 2013, CMAME 265, eq. 22; Lind et al. 2012).

    dr_i = -D grad(sigma_i),  D = A h |u|max dt

with sigma the kernel sum. Lind et al. (2012, J. Comput. Phys. 231, eq. 13) also
carry the velocity to the shifted position, u_i += (grad u)_i . dr_i; that
correction is left out here: next to spray, where the velocity gradient between
sparse particles is huge, it threw particles out at several times the flow speed
(the 2D bridge washout reached 100 m/s from a 10 m/s inflow with it, 25 m/s
without). Free-surface particles are not
shifted (their kernel-sum gradient points out of the water, not to a gap), and
each shift is capped at a fraction of dx so that it never moves water through a wall.
"""

from __future__ import annotations

import math

import numpy as np

from ..operators import kernel_sum_gradient, max_speed
from ..scene import Shifting


class ShiftingEffect:
    stage = "after_move"
    name = "shifting"

    def __init__(
        self, config: Shifting, dim: int, h: float, cfl: float, dx: float, rho0: float, g: float
    ) -> None:
        self.coefficient = config.coefficient
        self.max_fraction = config.max_fraction_of_dx
        self.h = h
        self.dim = dim

    def __call__(self, ctx) -> None:
        state = ctx.state
        fluid = state.fluid
        u_max = max_speed(state.u, fluid)
        if u_max == 0.0:
            return
        grad_sigma = kernel_sum_gradient(ctx.pk, state.volume)
        diffusion = self.coefficient * self.h * u_max * ctx.dt
        shift = -diffusion * grad_sigma
        shift[~fluid | state.free_surface] = 0.0
        dx = state.volume[0] ** (1.0 / self.dim)
        cap = self.max_fraction * dx
        length = np.sqrt(np.einsum("nd,nd->n", shift, shift))
        too_long = length > cap
        shift[too_long] *= (cap / length[too_long])[:, None]
        state.x += shift

    def dt_limit(self, state) -> float:
        return math.inf
