"""What one step's stages share: the state, dt, the step's pairs and intermediate fields."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .free_surface import GhostRows
from .operators import PairKernel, gradient_correction, moment_matrix
from .state import ParticleState


@dataclass
class StepContext:
    state: ParticleState
    dt: float
    moving: np.ndarray  # particles advanced by the fluid step (fluid now; bodies later)
    pk: PairKernel | None = None
    lap_coefficients: np.ndarray | None = None
    body_pairs: np.ndarray | None = None  # pairs with a body end (scenes with bodies)
    wall_pairs: np.ndarray | None = None  # pairs with a wall end (one: no wall-wall pairs)
    wall_at_i: np.ndarray | None = None  # bool per wall pair: the wall is its i end
    wall_pair_water: np.ndarray | None = None  # their other end
    wall_pair_wall: np.ndarray | None = None  # their wall end
    walled_hydrostatic: np.ndarray | None = None  # rho0 g.(x_i - x_j) on them, Pa
    tangential_hydrostatic: np.ndarray | None = None  # Pa: the part of their offset along the wall
    prescribed: tuple[np.ndarray, np.ndarray] | None = None  # rows held by effects, their Pa
    rho: np.ndarray | None = None  # kg/m^3: each particle's density in the projection
    near_surface: np.ndarray | None = None  # particles with a pair to the step's free surface
    hidden_surface: np.ndarray | None = None  # water on a wall face held as free surface (step.py)
    surface_ghost: GhostRows | None = None  # rows with the free surface's virtual neighbours
    u_star: np.ndarray | None = None
    u_start: np.ndarray | None = None  # velocities at the start of the step
    density_pressure: np.ndarray | None = None  # Pa: the part of p from the density term
    density_velocity: np.ndarray | None = None  # m/s: dt (-grad p_rho)/rho0, moves x but is not kept in u
    report: dict = field(default_factory=dict)
    _moment_matrix: np.ndarray | None = None
    _gradient_correction: np.ndarray | None = None

    def moment_matrix(self) -> np.ndarray:
        """The moment matrices of this step's pairs (operators.moment_matrix), made once."""
        if self._moment_matrix is None:
            self._moment_matrix = moment_matrix(self.pk, self.state.volume)
        return self._moment_matrix

    def gradient_correction(self) -> np.ndarray:
        """Kernel gradient correction of this step's pairs, computed once when first needed."""
        if self._gradient_correction is None:
            self._gradient_correction = gradient_correction(
                self.pk, self.state.volume, moment=self.moment_matrix()
            )
        return self._gradient_correction
