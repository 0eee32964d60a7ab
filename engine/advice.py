"""Warnings about a scene that runs but whose answer its settings weaken, given before
the run with its cost estimate (engine/estimate.py): a body its particles misrepresent,
a fixed time step the run's CFL check will stop, a history too sparse to read, and
values that are valid but likely mistyped or unintended (setting_warnings).
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import BODY, shape_measure
from .scene import Scene, bounds_overlap, polygon_signed_area, shape_bounds
from .state import ParticleState

# A body's particles may cover this much more or less than its shape before the run is
# warned: its weight, buoyancy and a bearing's friction capacity follow the particles.
BODY_MEASURE_TOLERANCE = 0.05
MIN_HISTORY_ROWS = 20  # fewer rows than this over the run is too sparse to read a history from
STANDARD_GRAVITY = 9.81  # m/s^2
GRAVITY_TOLERANCE = 0.02  # a g further than this fraction from STANDARD_GRAVITY is warned
MIN_PLAUSIBLE_DENSITY = 100.0  # kg/m^3: below it a density was likely given in t/m^3 or g/cm^3
MAX_PLAUSIBLE_FRICTION = 1.5  # a bearing's friction coefficient above it is unusual
INFLOW_VELOCITY_TOLERANCE = 0.05  # relative difference of an inflow's and its block's velocity
SUPPORT_GAP = 1.5  # in dx: a bearing body's wall must lie within this below its lowest point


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


def cfl_dt(scene: Scene, velocity_scale: float, h: float) -> float:
    """The step the CFL rule gives water at `velocity_scale` (m/s): cfl h / U (s)."""
    return scene.numerics.cfl * h / velocity_scale


def time_step_warnings(scene: Scene, velocity_scale: float, h: float, cfl_limit: float) -> list[str]:
    """A fixed dt under which a particle at the scene's velocity scale U (m/s) would move
    more than `cfl_limit` smoothing lengths h (m) a step, which the run's CFL check stops."""
    dt = scene.numerics.dt
    if dt is None or velocity_scale <= 0 or dt * velocity_scale / h <= cfl_limit:
        return []
    safe = cfl_dt(scene, velocity_scale, h)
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
    per_interval = scene.t_end / interval  # inf for an interval of 1e-308 s: a row every step
    rows = math.ceil(per_interval - 1e-9) if math.isfinite(per_interval) else math.inf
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


def density_warnings(scene: Scene) -> list[str]:
    """A bearing body lighter than the water (it floats: under water its buoyancy exceeds
    its weight), and any density below MIN_PLAUSIBLE_DENSITY kg/m^3 (a unit slip).

    A free body lighter than the water is not warned: floating is what such bodies are for
    (the floating_box and water_entry presets)."""
    rho0 = scene.fluid.rho0
    units = "did you give t/m^3 or g/cm^3? densities are kg/m^3 (water 1000, concrete about 2400)"
    warnings = []
    if rho0 < MIN_PLAUSIBLE_DENSITY:
        warnings.append(f"fluid.rho0: {rho0:g} kg/m^3 is below {MIN_PLAUSIBLE_DENSITY:g} kg/m^3: {units}")
    for k, body in enumerate(scene.bodies):
        where = f"bodies[{k}] ({body.name}).density"
        if body.motion == "bearing" and body.density < rho0:
            warnings.append(
                f"{where}: {body.density:g} kg/m^3 is below the fluid's rho0 = {rho0:g} kg/m^3, so the "
                "body floats: once under water its buoyancy exceeds its weight, its bearings' friction holds "
                "nothing and only their shear and uplift capacities keep it in place; check the density"
            )
        if body.density < MIN_PLAUSIBLE_DENSITY:
            warnings.append(
                f"{where}: {body.density:g} kg/m^3 is below {MIN_PLAUSIBLE_DENSITY:g} kg/m^3: {units}"
            )
    return warnings


def gravity_warnings(scene: Scene) -> list[str]:
    """A gravity g (m/s^2) further than GRAVITY_TOLERANCE from STANDARD_GRAVITY."""
    warnings = []
    for k, effect in enumerate(scene.effects):
        if effect.kind != "gravity":
            continue
        off = abs(abs(effect.g) / STANDARD_GRAVITY - 1.0)
        if off > GRAVITY_TOLERANCE:
            warnings.append(
                f"effects[{k}] (gravity).g: {effect.g:g} m/s^2 differs from the standard "
                f"{STANDARD_GRAVITY:g} m/s^2 by {off:.0%}; g is in m/s^2, check the value"
            )
    return warnings


def bearing_warnings(scene: Scene) -> list[str]:
    """A bearing friction coefficient above MAX_PLAUSIBLE_FRICTION, and a bearing body with
    no wall within SUPPORT_GAP dx below its lowest point over its horizontal extent (by the
    shapes' bounds): held in mid-air until released, then nothing to rest on."""
    d, dx = scene.dim, scene.numerics.dx
    horizontal = range(d - 1)
    walls = [shape_bounds(w.shape, d) for w in scene.walls]
    warnings = []
    for k, body in enumerate(scene.bodies):
        if body.motion != "bearing":
            continue
        friction = body.bearing.friction
        if friction > MAX_PLAUSIBLE_FRICTION:
            warnings.append(
                f"bodies[{k}] ({body.name}).bearing.friction: {friction:g} is unusual for a friction "
                "coefficient (typical steel, elastomer and concrete bearings: 0.1-0.7); check the value"
            )
        lo, hi = shape_bounds(body.shape, d)
        bottom, gap = lo[-1], SUPPORT_GAP * dx
        supported = any(
            bounds_overlap(lo, hi, w_lo, w_hi, horizontal) and w_hi[-1] >= bottom - gap and w_lo[-1] <= bottom
            for w_lo, w_hi in walls
        )
        if not supported:
            warnings.append(
                f"bodies[{k}] ({body.name}): motion 'bearing' with no wall within {SUPPORT_GAP:g} dx "
                f"({gap:.3g} m) below its lowest point (z = {bottom:g} m) over its horizontal extent: its "
                "bearings hold it in mid-air, and when they give way it has nothing to rest on; check its "
                "position and the walls under it"
            )
            continue
        seats = [
            (np.maximum(lo[:-1], w_lo[:-1]), np.minimum(hi[:-1], w_hi[:-1]))
            for w_lo, w_hi in walls
            if bounds_overlap(lo, hi, w_lo, w_hi, horizontal)
            and bottom - gap <= w_hi[-1] <= bottom + 1e-9 * dx
        ]
        centre = plan_centre(body.shape, d)
        if seats and not _within_seats(centre, seats):
            where = " and ".join(f"{a:g}-{b:g} m" for a, b in zip(*_seat_extent(seats)))
            warnings.append(
                f"bodies[{k}] ({body.name}): its centre (plan {', '.join(f'{c:g}' for c in centre)} m) "
                f"lies outside the walls it rests on ({where} in {'x' if d == 2 else 'x, y'}): the "
                "bearings hold it however it is seated (their criterion has the fluid force, its moment and "
                "the weight, with any lines of bearings centred under the body, not the walls under it), "
                "but seated so it would tip; check the supports under it"
            )
    return warnings


def plan_centre(shape, dim: int) -> np.ndarray:
    """The horizontal coordinates (x in 2D; x, y in 3D; m) of a shape's centroid: a polygon's
    by the shoelace formula, in 3D at the middle of its span."""
    lo, hi = shape_bounds(shape, dim)
    if hasattr(shape, "vertices"):
        x, z = np.asarray(shape.vertices, dtype=float).T
        cross = x * np.roll(z, -1) - np.roll(x, -1) * z  # twice each edge's triangle's signed area
        cx = float(np.sum((x + np.roll(x, -1)) * cross) / (6.0 * polygon_signed_area(shape.vertices)))
    else:
        cx = 0.5 * (lo[0] + hi[0])
    return np.array([cx] if dim == 2 else [cx, 0.5 * (lo[1] + hi[1])])


def _seat_extent(seats) -> tuple[np.ndarray, np.ndarray]:
    return np.min([a for a, _ in seats], axis=0), np.max([b for _, b in seats], axis=0)


def _within_seats(centre: np.ndarray, seats, tol: float = 1e-9) -> bool:
    """Whether a plan point lies within the convex hull of the seats (the rectangles, in plan,
    where a body rests on its walls: an interval in 2D)."""
    lo, hi = _seat_extent(seats)
    if np.any(centre < lo - tol) or np.any(centre > hi + tol):
        return False
    if centre.size == 1:
        return True
    from scipy.spatial import ConvexHull, QhullError

    corners = np.array([[x, y] for a, b in seats for x in (a[0], b[0]) for y in (a[1], b[1])])
    try:
        hull = ConvexHull(corners)
    except QhullError:  # seats in a line: within their extent is within them
        return True
    scale = max(float(np.ptp(corners)), 1.0)
    return bool(np.all(hull.equations[:, :2] @ centre + hull.equations[:, 2] <= tol * scale))


def inflow_warnings(scene: Scene) -> list[str]:
    """An inflow without water_level whose zone's top (where the injected water then reaches)
    is more than dx above the highest block it overlaps, and an inflow velocity that differs
    by more than INFLOW_VELOCITY_TOLERANCE from the initial velocity of a block it overlaps."""
    d, dx = scene.dim, scene.numerics.dx
    warnings = []
    for k, effect in enumerate(scene.effects):
        if effect.kind != "inflow":
            continue
        zone_lo, zone_hi = effect.zone.lo, effect.zone.hi
        overlapped = [
            (b, block, *shape_bounds(block.shape, d))
            for b, block in enumerate(scene.blocks)
            if bounds_overlap(zone_lo, zone_hi, *shape_bounds(block.shape, d), range(d))
        ]
        if effect.water_level is None and overlapped:
            b, block, _, block_hi = max(overlapped, key=lambda item: item[3][-1])
            if zone_hi[-1] > block_hi[-1] + dx:
                warnings.append(
                    f"effects[{k}] (inflow).water_level: not given, so the injected water reaches the "
                    f"zone's top, z = {zone_hi[-1]:g} m, {zone_hi[-1] - block_hi[-1]:.3g} m above the top of "
                    f"blocks[{b}] ({block.name}) at z = {block_hi[-1]:g} m, and the bore's depth follows it; "
                    "give water_level (m) or check the zone's top"
                )
        inflow = np.asarray(effect.velocity, dtype=float)
        for b, block, _, _ in overlapped:
            initial = np.zeros(d) if block.velocity is None else np.asarray(block.velocity, dtype=float)
            scale = max(float(np.linalg.norm(inflow)), float(np.linalg.norm(initial)))
            if float(np.linalg.norm(inflow - initial)) > INFLOW_VELOCITY_TOLERANCE * scale:
                warnings.append(
                    f"effects[{k}] (inflow).velocity: {inflow.tolist()} m/s differs from the initial "
                    f"velocity {initial.tolist()} m/s of blocks[{b}] ({block.name}), which its zone "
                    f"overlaps, by more than {INFLOW_VELOCITY_TOLERANCE:.0%}: the zone's water is set to "
                    "the inflow's velocity at once; check both"
                )
    return warnings


# The lightest free body the stability suite covers (its light body rising from deep, 0.2 rho0).
LIGHTEST_COVERED_BODY = 0.2
# Above this cfl most steps fail the CFL check and are taken again at half the dt (the
# dam break at cfl 1: 69 retries in 93 steps, slower than at 0.5 with none; a user review).
CFL_WITHOUT_RETRIES = 0.5
# The free-surface threshold of every validation and stability case, and how far from it a
# setting is warned: the dam break stops before t = 0.3 s at 0.5 and at 0.01, runs at 0.7.
FREE_SURFACE_THRESHOLD = 0.9
FREE_SURFACE_THRESHOLD_SPREAD = 0.15


def numerics_warnings(scene: Scene) -> list[str]:
    """Valid numerics the suites do not cover and that go wrong (user reviews): a pressure
    gradient other than the corrected one (still water does not stay at rest), a cfl above
    CFL_WITHOUT_RETRIES, a free-surface threshold far from FREE_SURFACE_THRESHOLD, a free body
    lighter than LIGHTEST_COVERED_BODY rho0."""
    num, rho0 = scene.numerics, scene.fluid.rho0
    warnings = []
    if num.pressure_gradient != "corrected":
        warnings.append(
            f"numerics.pressure_gradient: {num.pressure_gradient!r} is kept for the energy studies "
            "(docs/stability.md), not for results: with it still water does not stay at rest (the "
            "hydrostatic tank reaches 1.1 m/s by t = 0.5 s with 'symmetric'; with 'difference' it "
            "throws water out by t = 0.12 s); leave it 'corrected'"
        )
    if num.cfl > CFL_WITHOUT_RETRIES:
        warnings.append(
            f"numerics.cfl: {num.cfl:g} is above {CFL_WITHOUT_RETRIES:g}: most steps will move the "
            "fastest particle more than the CFL check allows and be taken again at half the dt, "
            f"which costs more than cfl {CFL_WITHOUT_RETRIES:g}"
        )
    if abs(num.free_surface_threshold - FREE_SURFACE_THRESHOLD) > FREE_SURFACE_THRESHOLD_SPREAD:
        warnings.append(
            f"numerics.free_surface_threshold: {num.free_surface_threshold:g} is far from "
            f"{FREE_SURFACE_THRESHOLD:g}, which every validation and stability case uses: too low, "
            "surface particles are not held at p = 0 and the water is squeezed or runs away (the dam "
            "break stops before t = 0.3 s at 0.5)"
        )
    for k, body in enumerate(scene.bodies):
        if body.motion == "free" and body.density < LIGHTEST_COVERED_BODY * rho0:
            warnings.append(
                f"bodies[{k}] ({body.name}).density: {body.density:g} kg/m^3 is below "
                f"{LIGHTEST_COVERED_BODY:g} rho0, the lightest body the stability suite covers: the "
                "force on so light a body swings from step to step (at 0.05 rho0 the vertical force "
                "changed sign in half the steps) and below about 0.02 rho0 the run becomes unstable"
            )
    return warnings


def setting_warnings(scene: Scene) -> list[str]:
    """Valid values that are likely mistyped or unintended, from the scene alone: densities,
    gravity, bearings, inflows and numerics (the functions above)."""
    return (
        density_warnings(scene)
        + gravity_warnings(scene)
        + bearing_warnings(scene)
        + inflow_warnings(scene)
        + numerics_warnings(scene)
    )


def effect_limit_warnings(scene: Scene, effect_limits: dict[str, float], advised_dt: float) -> list[str]:
    """A fixed dt above the least of the effects' own stability limits (s, by effect name;
    the adaptive rule takes them all: viscous diffusion's 0.125 h^2/nu, Morris et al.
    1997), where that limit is below `advised_dt`, the dt the CFL warning advises (inf: none):
    beyond it the effect amplifies what it should damp, and the run is stopped later by
    whatever it sets off (a CFL violation, for a viscosity ten times too stiff)."""
    dt = scene.numerics.dt
    if dt is None or not effect_limits:
        return []
    name, limit = min(effect_limits.items(), key=lambda item: item[1])
    if dt <= limit or limit >= advised_dt:
        return []
    return [
        f"numerics.dt: the fixed dt = {dt:.3g} s is above the {name} effect's stability limit "
        f"{limit:.3g} s; the run is likely to become unstable. Use dt <= {limit:.3g} s or leave dt "
        "unset (adaptive)"
    ]


def scene_warnings(
    scene: Scene,
    state: ParticleState,
    velocity_scale: float,
    h: float,
    cfl_limit: float,
    dt: float,
    effect_limits: dict[str, float] | None = None,
):
    """All of the above, as a tuple of messages that each name the field to change; dt (s)
    is the step the run is expected to take, effect_limits each effect's stable dt (s)."""
    cfl_warned = time_step_warnings(scene, velocity_scale, h, cfl_limit)
    advised = cfl_dt(scene, velocity_scale, h) if cfl_warned else math.inf
    return tuple(
        body_warnings(scene, state)
        + cfl_warned
        + effect_limit_warnings(scene, effect_limits or {}, advised)
        + history_warnings(scene, dt)
        + setting_warnings(scene)
    )
