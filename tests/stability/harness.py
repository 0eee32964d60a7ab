"""Watch a run step by step: the invariants every hard case must keep.

After every step: no NaN or Inf in positions, velocities or pressures; no fluid
particle (nor a particle of a moving body) inside a wall deeper than WALL_TOLERANCE dx
(the contact and wall guards leave particles within a thousandth of a spacing of a
wall face); none outside the domain;
the density error max |rho/rho0 - 1| over interior fluid below the case's bound; and
energy: in a closed scene the kinetic energy KE of fluid and bodies never exceeds the
kinetic energy at the start plus the potential energy released since, within
ENERGY_SLACK_RELEASED of the energy released (the corrected pressure gradient is not
exactly conservative) plus ENERGY_SLACK_SCALE M g H (particle shifting moves particles
without a force, and lifts the water by micrometres at its surface); in a scene with inflow, where the
reservoir does work, no particle is faster than twice U_in + sqrt(2 g H), the speed
a bore fed at U_in over a depth H can reach. PPE convergence is enforced by the run
itself (a solve that does not converge, even at a smaller dt, stops it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from engine import run
from engine.geometry import BODY, contains, push_outside

WALL_TOLERANCE = 1e-3
ENERGY_SLACK_RELEASED = 0.05
ENERGY_SLACK_SCALE = 1e-3


@dataclass
class Watch:
    scene: object
    density_bound: float
    max_density_error: float = 0.0
    max_energy_excess: float = -math.inf  # (KE - KE0 - (1 + slack) PE released) / (M g H)
    max_speed: float = 0.0
    steps: int = 0
    problems: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        scene = self.scene
        self.g = next((e.g for e in scene.effects if e.kind == "gravity"), 0.0)
        inflow = [e for e in scene.effects if e.kind == "inflow"]
        self.inflow_speed = max((float(np.linalg.norm(e.velocity)) for e in inflow), default=None)
        self.walls = [w.shape for w in scene.walls]
        self.lo = np.asarray(scene.domain.lo)
        self.hi = np.asarray(scene.domain.hi)
        self.energy0 = None

    def _energies(self, state) -> tuple[float, float]:
        moving = ~state.wall
        ke = 0.5 * float(np.sum(state.mass[moving] * np.sum(state.u[moving] ** 2, axis=1)))
        pe = self.g * float(np.sum(state.mass[moving] * state.x[moving, -1]))
        return ke, pe

    def __call__(self, info: dict) -> None:
        state = info["state"]
        self.steps = info["step"]
        if self.energy0 is None:
            self.energy0 = self._energies(state)  # after the first step; close to the start
            fluid_z = state.x[state.fluid, -1]
            self.depth = float(fluid_z.max() - fluid_z.min()) if fluid_z.size else 0.0
            self.energy_scale = self.g * float(state.mass[state.fluid].sum()) * max(self.depth, 1e-9)
        where = f"step {info['step']}, t = {info['t']:.4g} s"
        if not (np.isfinite(state.x).all() and np.isfinite(state.u).all() and np.isfinite(state.p).all()):
            self.problems.append(f"non-finite values at {where}")
        moving_body = np.zeros(state.n, dtype=bool)
        for k, body in enumerate(state.bodies):
            if body.moves:
                moving_body |= (state.kind == BODY) & (state.group == k)
        checked = state.fluid | moving_body
        points = state.x[checked]
        for shape in self.walls:
            inside = contains(shape, points, state.dim)
            if inside.any():
                moved, _normal = push_outside(shape, points[inside], state.dim, 0.0)
                depth = float(np.max(np.linalg.norm(moved - points[inside], axis=1)))
                if depth > WALL_TOLERANCE * self.scene.numerics.dx:
                    self.problems.append(
                        f"{int(inside.sum())} particles up to {depth:.3g} m inside a wall at {where}"
                    )
        if np.any((state.x < self.lo) | (state.x > self.hi)):
            self.problems.append(f"particles outside the domain at {where}")
        interior = state.fluid & ~state.free_surface
        if interior.any():
            error = float(np.max(np.abs(state.sigma[interior] - 1.0)))
            self.max_density_error = max(self.max_density_error, error)
        moving = ~state.wall
        speed = float(np.sqrt(np.max(np.sum(state.u[moving] ** 2, axis=1)))) if moving.any() else 0.0
        self.max_speed = max(self.max_speed, speed)
        if self.inflow_speed is None:
            ke, pe = self._energies(state)
            ke0, pe0 = self.energy0
            released = pe0 - pe
            excess = ke - ke0 - released - ENERGY_SLACK_RELEASED * max(released, 0.0)
            self.max_energy_excess = max(self.max_energy_excess, excess / max(self.energy_scale, 1e-30))

    @property
    def speed_bound(self) -> float:
        return 2.0 * (self.inflow_speed + math.sqrt(2.0 * self.g * self.depth))

    def verify(self) -> None:
        assert not self.problems, self.problems[:5]
        assert self.max_density_error <= self.density_bound, (self.max_density_error, self.density_bound)
        if self.inflow_speed is None:
            assert self.max_energy_excess <= ENERGY_SLACK_SCALE, (
                f"kinetic energy above the energy released by {self.max_energy_excess:.3g} M g H"
            )
        else:
            assert self.max_speed <= self.speed_bound, (self.max_speed, self.speed_bound)

    def summary(self) -> str:
        energy = (
            f"KE excess {self.max_energy_excess:+.3g} M g H"
            if self.inflow_speed is None
            else f"max speed {self.max_speed:.3g} <= {self.speed_bound:.3g} m/s"
        )
        density = f"density error {self.max_density_error:.3g} <= {self.density_bound}"
        return f"{self.steps} steps, {density}, {energy}"


def watched_run(scene, density_bound: float, **kwargs):
    """Run `scene` under a Watch; returns (summary, watch)."""
    watch = Watch(scene, density_bound)
    summary = run(scene, progress=watch, **kwargs)
    return summary, watch
