"""Warnings about a scene that runs but whose answer its settings weaken, given before
the run with its cost estimate (engine/estimate.py): a body its particles misrepresent,
a fixed time step the run's CFL check will stop, a history too sparse to read.
"""

from __future__ import annotations

import math

from .geometry import BODY, shape_measure
from .scene import Scene
from .state import ParticleState

# A body's particles may cover this much more or less than its shape before the run is
# warned: its weight, buoyancy and a bearing's friction capacity follow the particles.
BODY_MEASURE_TOLERANCE = 0.05
MIN_HISTORY_ROWS = 20  # fewer rows than this over the run is too sparse to read a history from


def body_measures(scene: Scene, state: ParticleState) -> list[tuple[str, float, float, float]]:
    """(name, particles' measure, shape's measure, particles' mass) of each body: its
    particles' volumes summed (m^2 in 2D, m^3 in 3D), its shape's exact area or volume
    (geometry.shape_measure) and the mass the run gives it (kg/m in 2D, kg in 3D)."""
    measures = []
    for b, body in enumerate(scene.bodies):
        mine = (state.kind == BODY) & (state.group == b)
        measures.append(
            (
                body.name,
                float(state.volume[mine].sum()),
                shape_measure(body.shape, scene.dim),
                float(state.mass[mine].sum()),
            )
        )
    return measures


def body_warnings(scene: Scene, state: ParticleState) -> list[str]:
    """A body whose particles cover more or less than BODY_MEASURE_TOLERANCE of its shape:
    the run's weight of it (and a bearing's friction capacity, mu times the weight) is off
    by as much, since each particle has the lattice's volume dx^d."""
    dx = scene.numerics.dx
    unit = "m^2" if scene.dim == 2 else "m^3"
    weight_unit = "kN/m" if scene.dim == 2 else "kN"
    g = next((e.g for e in scene.effects if e.kind == "gravity"), 9.81)
    warnings = []
    for k, (name, covered, exact, mass) in enumerate(body_measures(scene, state)):
        if exact <= 0 or abs(covered / exact - 1.0) <= BODY_MEASURE_TOLERANCE:
            continue
        ratio = covered / exact
        weight, shape_weight = mass * g / 1e3, mass / ratio * g / 1e3
        bearing = (
            ", and so does its bearings' friction capacity" if scene.bodies[k].motion == "bearing" else ""
        )
        warnings.append(
            f"bodies[{k}] ({name}): at dx = {dx:g} m its particles cover {covered:.3g} {unit} against the "
            f"shape's {exact:.3g} {unit} ({ratio - 1:+.0%}): the run's {name} weighs {weight:.3g} "
            f"{weight_unit}, {ratio:.2f} times the shape's {shape_weight:.3g}{bearing}; a smaller dx "
            "follows the shape more closely"
        )
    return warnings


def time_step_warnings(scene: Scene, velocity_scale: float, h: float, cfl_limit: float) -> list[str]:
    """A fixed dt under which a particle at the scene's velocity scale U (m/s) would move
    more than `cfl_limit` smoothing lengths h (m) a step, which the run's CFL check stops."""
    dt = scene.numerics.dt
    if dt is None or velocity_scale <= 0 or dt * velocity_scale / h <= cfl_limit:
        return []
    safe = scene.numerics.cfl * h / velocity_scale
    return [
        f"numerics.dt: the fixed dt = {dt:.3g} s moves water at the scene's speed scale "
        f"({velocity_scale:.3g} m/s) {dt * velocity_scale / h:.2g} smoothing lengths a step, more than "
        f"the run's CFL check allows ({cfl_limit:g}); the run is likely to stop there. Use dt <= "
        f"{safe:.3g} s or leave dt unset (adaptive)"
    ]


def history_warnings(scene: Scene, dt: float) -> list[str]:
    """A history interval that leaves fewer than MIN_HISTORY_ROWS rows over the run, or
    that skips steps (about `dt` s each) of a scene with bodies, whose figures (peaks,
    impact mean, release force, bearing utilisation) are read from the rows recorded."""
    interval = scene.output.history_interval
    if interval is None:
        return []
    warnings = []
    rows = math.ceil(scene.t_end / interval - 1e-9)  # one each interval, the last at t_end
    if rows < MIN_HISTORY_ROWS:
        warnings.append(
            f"output.history_interval: {interval:g} s gives {rows} history row(s) over t_end = "
            f"{scene.t_end:g} s; give at most {scene.t_end / MIN_HISTORY_ROWS:.3g} s for a readable history"
        )
    if scene.bodies and interval > 1.5 * dt:
        warnings.append(
            f"output.history_interval: one row every {interval:g} s (about {interval / dt:.0f} steps) leaves "
            "out the steps between, and the bodies' figures (the force's peaks, the impact mean, the "
            "force at a release, the bearings' utilisation) are read from the rows: leave it unset to "
            "record every step"
        )
    return warnings


def scene_warnings(
    scene: Scene, state: ParticleState, velocity_scale: float, h: float, cfl_limit: float, dt: float
):
    """All of the above, as a tuple of messages that each name the field to change; dt (s)
    is the step the run is expected to take."""
    return tuple(
        body_warnings(scene, state)
        + time_step_warnings(scene, velocity_scale, h, cfl_limit)
        + history_warnings(scene, dt)
    )
