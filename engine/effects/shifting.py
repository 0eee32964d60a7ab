"""Particle shifting against clustering (Skillen et al. 2013, CMAME 265, eq. 22; Lind et al. 2012).

    dr_i = -D grad(sigma_i),  D = A h |u|max dt,   u_i += (grad u)_i . dr_i

with sigma the kernel sum. The velocity is carried to the shifted position by a
first-order Taylor expansion (Lind et al. 2012, J. Comput. Phys. 231, eq. 13), so
that shifting moves particles, not momentum. Free-surface particles are not
shifted (their kernel-sum gradient points out of the water, not to a gap), and
each shift is capped at a fraction of dx so that it never moves water through a wall.
"""

from __future__ import annotations

import math

import numpy as np

from ..operators import gradient, kernel_sum_gradient
from ..scene import Shifting


class ShiftingEffect:
    stage = "after_move"
    name = "shifting"

    def __init__(self, config: Shifting, dim: int, h: float, cfl: float, dx: float, rho0: float) -> None:
        self.coefficient = config.coefficient
        self.max_fraction = config.max_fraction_of_dx
        self.h = h
        self.dim = dim

    def __call__(self, ctx) -> None:
        state = ctx.state
        fluid = state.fluid
        u_max = float(np.sqrt(np.max(np.sum(state.u[fluid] ** 2, axis=1)))) if fluid.any() else 0.0
        if u_max == 0.0:
            return
        grad_sigma = kernel_sum_gradient(ctx.pk, state.volume)
        diffusion = self.coefficient * self.h * u_max * ctx.dt
        shift = -diffusion * grad_sigma
        shift[~fluid | state.free_surface] = 0.0
        dx = state.volume[0] ** (1.0 / self.dim)
        cap = self.max_fraction * dx
        length = np.sqrt(np.sum(shift**2, axis=1))
        too_long = length > cap
        shift[too_long] *= (cap / length[too_long])[:, None]
        moved = np.flatnonzero(np.any(shift != 0.0, axis=1))
        correction = ctx.gradient_correction()[moved]
        for axis in range(self.dim):
            grad_u = gradient(ctx.pk, state.u[:, axis], state.volume)[moved]
            grad_u = np.einsum("kab,kb->ka", correction, grad_u)
            state.u[moved, axis] += np.einsum("ka,ka->k", grad_u, shift[moved])
        state.x += shift

    def dt_limit(self, state) -> float:
        return math.inf
