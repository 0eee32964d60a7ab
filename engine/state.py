"""The particle state advanced by the time loop."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry import FLUID, WALL, ParticleSet


@dataclass
class ParticleState:
    """Arrays over all particles (fluid, wall, body) and the clock.

    x (m), u (m/s), p (Pa), volume (m^dim), mass (kg, or kg/m in 2D),
    sigma: kernel sum at the last step (1 in the bulk, after normalising by sigma_ref).
    """

    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    kind: np.ndarray
    group: np.ndarray
    volume: np.ndarray
    mass: np.ndarray
    sigma: np.ndarray
    free_surface: np.ndarray
    sigma_ref: float = 1.0
    t: float = 0.0
    step: int = 0
    counters: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def dim(self) -> int:
        return self.x.shape[1]

    @property
    def fluid(self) -> np.ndarray:
        return self.kind == FLUID

    @property
    def wall(self) -> np.ndarray:
        return self.kind == WALL


def initial_state(particles: ParticleSet, dx: float, rho0: float) -> ParticleState:
    n, dim = particles.x.shape
    volume = np.full(n, dx**dim)
    return ParticleState(
        x=particles.x.copy(),
        u=particles.u.copy(),
        p=np.zeros(n),
        kind=particles.kind.copy(),
        group=particles.group.copy(),
        volume=volume,
        mass=rho0 * volume,
        sigma=np.ones(n),
        free_surface=np.zeros(n, dtype=bool),
    )
