"""History rows: gauges, probes and run diagnostics, computed from the state."""

from __future__ import annotations

import numpy as np

from .kernels import Kernel
from .scene import Scene
from .state import ParticleState

DIAGNOSTIC_UNITS = {
    "dt": "s",
    "ppe_iterations": "1",
    "ppe_residual": "1",
    "density_error": "1",
    "density_error_median": "1",
    "kinetic_energy": "J (J/m in 2D)",
    "n_fluid": "1",
    "wall_seconds": "s",
    "front_x": "m",
    "wall_corrections": "1",
    "max_speed": "m/s",
    "escaped": "1",
    "retries": "1",
}


class Recorder:
    """Computes one history row from the state (gauges, probes, diagnostics)."""

    def __init__(self, scene: Scene, state: ParticleState) -> None:
        self.scene = scene
        self.dx = scene.numerics.dx
        self.kernel = Kernel(scene.numerics.kernel, scene.dim, scene.numerics.h_factor * self.dx)
        fluid_z = state.x[state.fluid, -1]
        self.floor = float(fluid_z.min()) - 0.5 * self.dx
        self.gauge_xy = np.array([g.x for g in scene.gauges], dtype=float).reshape(-1, scene.dim - 1)
        self.probe_x = np.array([p.x for p in scene.probes], dtype=float).reshape(-1, scene.dim)

    def export(self) -> dict:
        """What a resumed run's recorder must share with this one (the floor of front_x)."""
        return {"floor": self.floor}

    def restore(self, saved: dict) -> None:
        self.floor = float(saved["floor"])

    def levels(self, state: ParticleState) -> np.ndarray:
        """Surface elevation (m) at each gauge: the top of the water column on the gauge's
        vertical line, plus dx/2; NaN where the gauge is dry. The column is the fluid within
        h of the line, from its lowest particle up to the first gap wider than the kernel
        support: a particle that far above the water below it shares no kernel with it, and
        is spray (a drop falling through the line read as a level for one row, 0.54 m over
        0.035 m of water). Water above a body that the line passes through is not read."""
        # Rows by index: a boolean mask over the rows of an (n, d) array gathers ten
        # times slower (1.6 ms against 0.15 ms at 100k particles in 2D).
        fluid = state.x.take(np.flatnonzero(state.fluid), axis=0)
        out = np.full(self.gauge_xy.shape[0], np.nan)
        h = self.kernel.h
        for k, xy in enumerate(self.gauge_xy):
            near = np.abs(fluid[:, 0] - xy[0]) <= h  # within h of the line, axis by axis
            for axis in range(1, xy.size):
                near &= np.abs(fluid[:, axis] - xy[axis]) <= h
            if near.any():
                z = np.sort(fluid[near, -1])
                gap = np.diff(z) > self.kernel.support
                top = z[int(np.argmax(gap))] if gap.any() else z[-1]
                out[k] = top + 0.5 * self.dx
        return out

    def pressures(self, state: ParticleState) -> np.ndarray:
        """Shepard-interpolated water pressure (Pa, ParticleState.water_pressure) at each
        probe; 0 in air. With the density term's part the washout's front_face probe read up
        to 8.8 kPa off (2.8 kPa on average) at dx 0.5 m."""
        if self.probe_x.shape[0] == 0:
            return np.zeros(0)
        index = np.flatnonzero(state.fluid)
        x_fluid, p_fluid = state.x.take(index, axis=0), state.water_pressure.take(index)
        support2 = self.kernel.support**2
        out = np.zeros(self.probe_x.shape[0])
        # A distance pass per probe: scenes have a few probes, and a KD-tree of every
        # fluid particle for each history row cost more than the step's own search.
        for k, point in enumerate(self.probe_x):
            offset = x_fluid - point
            r2 = np.einsum("nd,nd->n", offset, offset)
            near = np.flatnonzero(r2 <= support2)
            if near.size:
                w = self.kernel.w(np.sqrt(r2[near]))
                if w.sum() > 0:
                    out[k] = float(np.dot(w, p_fluid[near]) / w.sum())
        return out

    def diagnostics(self, state: ParticleState, report: dict, dt: float, wall: float) -> dict:
        fluid = state.fluid
        index = np.flatnonzero(fluid)
        u = state.u.take(index, axis=0)
        speed2 = np.einsum("nd,nd->n", u, u)
        interior = fluid & ~state.free_surface
        deviation = np.abs(state.sigma[interior] - 1.0)
        density_error = float(np.max(deviation)) if deviation.size else 0.0
        # The largest is set by the particles just below the surface, whose kernel sums
        # lose up to the free-surface threshold's 10% to the air; the median is the bulk's.
        density_error_median = float(np.median(deviation)) if deviation.size else 0.0
        on_floor = index[state.x[:, -1].take(index) <= self.floor + 2.0 * self.dx]
        front = float(state.x[:, 0].take(on_floor).max()) if on_floor.size else np.nan
        return {
            "dt": dt,
            "ppe_iterations": float(report.get("ppe_iterations", 0)),
            "ppe_residual": float(report.get("ppe_residual", 0.0)),
            "density_error": density_error,
            "density_error_median": density_error_median,
            "kinetic_energy": float(0.5 * np.sum(state.mass.take(index) * speed2)),
            "n_fluid": float(index.size),
            "wall_seconds": wall,
            "front_x": front,
            "wall_corrections": float(report.get("wall_corrections", 0)),
            "max_speed": float(np.sqrt(speed2.max())) if speed2.size else 0.0,
            "escaped": float(state.counters.get("escaped", 0)),
            "retries": float(report.get("retries", 0)),
        }
