"""The particle state advanced by the time loop."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from .geometry import BODY, FLUID, WALL, ParticleSet

# Per-particle arrays, kept aligned when particles are added or removed.
PER_PARTICLE = (
    "x",
    "u",
    "p",
    "p_density",
    "kind",
    "group",
    "volume",
    "mass",
    "sigma",
    "free_surface",
    "body_offset",
)


@dataclass
class BodyState:
    """Rigid-body state of one body (SI; 2D rotation is the angle about -y, i.e. in x-z).

    centre (m), velocity (m/s), angle (rad, 2D) or quaternion (w, x, y, z; 3D),
    omega (rad/s: scalar in 2D, vector in 3D), released (bearing given way), and the
    last fluid force (N or N/m) and moment (N m or N m/m) about the centre."""

    name: str
    mode: str  # fixed | free | bearing
    mass: float
    inertia: np.ndarray  # body-frame inertia: (1, 1) in 2D, (3, 3) in 3D
    centre0: np.ndarray
    centre: np.ndarray
    velocity: np.ndarray
    orientation: np.ndarray  # [angle] in 2D, quaternion in 3D
    omega: np.ndarray  # (1,) in 2D, (3,) in 3D
    released: bool = False
    release_time: float | None = None
    release_cause: str | None = None  # sliding | lifting | overturning (bearing_gives_way)
    force: np.ndarray | None = None
    force_surface: np.ndarray | None = None
    moment: np.ndarray | None = None
    # While the bearings hold: one row [t, force..., tau_y] per step over the bearings'
    # release window (engine/effects/bodies.py, settled_force); None otherwise.
    force_window: np.ndarray | None = None

    @property
    def moves(self) -> bool:
        return self.mode == "free" or (self.mode == "bearing" and self.released)


@dataclass
class ParticleState:
    """Arrays over all particles (fluid, wall, body) and the clock.

    x (m), u (m/s), p (Pa), p_density (Pa): the part of p that the PPE's density term
    gave at the last step (zero where it gave none), volume (m^dim), mass (kg, or kg/m in 2D),
    sigma: kernel sum at the last step, normalised by the lattice value sigma_ref,
    body_offset: a body particle's position in its body's frame (m), zero otherwise.
    """

    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    p_density: np.ndarray
    kind: np.ndarray
    group: np.ndarray
    volume: np.ndarray
    mass: np.ndarray
    sigma: np.ndarray
    free_surface: np.ndarray
    body_offset: np.ndarray
    sigma_ref: float = 1.0
    t: float = 0.0
    step: int = 0
    bodies: list[BodyState] = field(default_factory=list)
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

    @property
    def body(self) -> np.ndarray:
        return self.kind == BODY

    @property
    def water_pressure(self) -> np.ndarray:
        """p less the density term's part p_density (Pa): the pressure the water's velocity
        and the bodies' force take (engine/step.py), which probes and snapshots report. The
        density part corrects the particles' packing, moving them but kept out of their
        velocity: with it the dam break's bottom corner at t = 0.3 s read -18.5 kPa under
        0.11 m of water, where the water's own is +1.1 kPa."""
        return self.p - self.p_density

    def body_particles(self, index: int) -> np.ndarray:
        return np.flatnonzero((self.kind == BODY) & (self.group == index))

    def copy(self) -> "ParticleState":
        """A deep copy (arrays, bodies, counters), to go back to if a step fails."""
        return copy.deepcopy(self)

    def restore(self, saved: "ParticleState") -> None:
        """Become `saved` again (in place, so that references to this state stay valid)."""
        self.__dict__.update(copy.deepcopy(saved).__dict__)

    def keep(self, mask: np.ndarray) -> None:
        """Remove the particles where `mask` is False."""
        for name in PER_PARTICLE:
            setattr(self, name, getattr(self, name)[mask])

    def add_fluid(self, x: np.ndarray, u: np.ndarray, group: int, dx: float, rho0: float) -> None:
        """Append fluid particles at positions x (m) with velocities u (m/s)."""
        k = x.shape[0]
        volume = dx**self.dim
        new = {
            "x": x,
            "u": u,
            "p": np.zeros(k),
            "p_density": np.zeros(k),
            "kind": np.full(k, FLUID, dtype=self.kind.dtype),
            "group": np.full(k, group, dtype=self.group.dtype),
            "volume": np.full(k, volume),
            "mass": np.full(k, rho0 * volume),
            "sigma": np.ones(k),
            "free_surface": np.zeros(k, dtype=bool),
            "body_offset": np.zeros((k, self.dim)),
        }
        for name in PER_PARTICLE:
            setattr(self, name, np.concatenate([getattr(self, name), new[name]]))


def initial_state(particles: ParticleSet, dx: float, rho0: float, body_density: np.ndarray) -> ParticleState:
    """State at t = 0; body particles carry the mass of their body's density."""
    n, dim = particles.x.shape
    volume = np.full(n, dx**dim)
    density = np.full(n, rho0)
    is_body = particles.kind == BODY
    if is_body.any():
        density[is_body] = body_density[particles.group[is_body]]
    return ParticleState(
        x=particles.x.copy(),
        u=particles.u.copy(),
        p=np.zeros(n),
        p_density=np.zeros(n),
        kind=particles.kind.copy(),
        group=particles.group.copy(),
        volume=volume,
        mass=density * volume,
        sigma=np.ones(n),
        free_surface=np.zeros(n, dtype=bool),
        body_offset=np.zeros((n, dim)),
    )
