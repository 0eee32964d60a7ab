"""Scene models: everything a run needs, validated before any work.

Coordinates: x streamwise, y across (3D only), z up. A 2D scene is an x-z
section, so its vectors have two entries (x, z); a 3D scene's have three.
SI units throughout.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .forces import DESIGN_WINDOW
from .kernels import KERNEL_NAMES


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


# --- shapes ------------------------------------------------------------------


class Box(_Model):
    """Axis-aligned box [lo, hi] (m)."""

    kind: Literal["box"] = "box"
    lo: list[float]
    hi: list[float]

    @model_validator(mode="after")
    def _ordered(self) -> "Box":
        if len(self.lo) != len(self.hi):
            raise ValueError("lo and hi must have the same length")
        for axis, (a, b) in enumerate(zip(self.lo, self.hi)):
            if not b > a:
                raise ValueError(f"hi[{axis}] = {b} must exceed lo[{axis}] = {a}")
        return self


def _check_span(span: tuple[float, float] | None) -> tuple[float, float] | None:
    """A 3D extrusion's [y0, y1] with y1 above y0: a reversed or empty span would lay no
    particle (a wall so given vanished from the run without a word)."""
    if span is not None and not span[1] > span[0]:
        raise ValueError(
            f"[y0, y1] = [{span[0]:g}, {span[1]:g}]: y1 must exceed y0 (give the y extent low to high)"
        )
    return span


# The most vertices a polygon may have: its self-crossing check looks at every pair of
# edges, 8.5 s of CPU at 4000 vertices (and a 20000-vertex one had taken a service's API
# to 23 GB before the check went in blocks); a girder section has tens, a surveyed bed a
# few hundred to a few thousand.
MAX_POLYGON_VERTICES = 4096


class Polygon(_Model):
    """Simple polygon in the x-z plane (m); in 3D extruded over y in `span`."""

    kind: Literal["polygon"] = "polygon"
    vertices: list[list[float]] = Field(min_length=3)
    span: tuple[float, float] | None = None

    @field_validator("span")
    @classmethod
    def _span_low_to_high(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        return _check_span(v)

    @field_validator("vertices")
    @classmethod
    def _simple(cls, v: list[list[float]]) -> list[list[float]]:
        """The vertices of one simple polygon, in either order. A closing vertex that
        repeats the first is dropped (the polygon closes itself); coinciding neighbours,
        zero area and edges that cross or touch are refused, naming the vertices."""
        if len(v) > MAX_POLYGON_VERTICES:
            raise ValueError(
                f"{len(v)} vertices, more than the {MAX_POLYGON_VERTICES} a polygon may have (its check "
                "for crossing edges looks at every pair): simplify it, or split it into several shapes"
            )
        if any(len(p) != 2 for p in v):
            raise ValueError("every vertex is an (x, z) pair")
        if len(v) > 3 and v[-1] == v[0]:
            v = v[:-1]
        if len(v) < 3:
            raise ValueError("a polygon needs at least 3 distinct vertices")
        for k in range(len(v)):
            if v[k] == v[(k + 1) % len(v)]:
                raise ValueError(f"vertices[{k}] and vertices[{(k + 1) % len(v)}] coincide ({v[k]})")
        crossing = _crossing_edges(v)
        if crossing is not None:
            a, b = crossing
            n = len(v)
            raise ValueError(
                f"edges vertices[{a}]-vertices[{(a + 1) % n}] and vertices[{b}]-vertices[{(b + 1) % n}] "
                "cross or touch: the polygon must not intersect itself (list its vertices in order "
                "round its boundary)"
            )
        extent = float(np.ptp(np.asarray(v, dtype=float), axis=0).max())
        if abs(polygon_signed_area(v)) <= 1e-12 * extent**2:
            raise ValueError("the vertices are collinear: the polygon has no area")
        return v


def polygon_signed_area(vertices) -> float:
    """Signed area of a polygon by the shoelace formula (m^2), positive when its vertices
    run anticlockwise in (x, z)."""
    x, z = np.asarray(vertices, dtype=float).T
    return 0.5 * float(np.dot(x, np.roll(z, -1)) - np.dot(z, np.roll(x, -1)))


def _crossing_edges(vertices: list[list[float]]) -> tuple[int, int] | None:
    """The first pair (a, b), a < b, of non-adjacent edges that cross or touch, or None.
    Edge k runs from vertex k to k + 1; the orientation tests of two segments
    (Cormen et al., Introduction to Algorithms, section 33.1), over all pairs at once."""
    points = np.asarray(vertices, dtype=float)
    n = len(points)
    start, end = points, np.roll(points, -1, axis=0)
    scale = float(np.abs(points).max()) or 1.0
    tol = 1e-12 * scale * scale

    def side(origin, tip, point):
        # sign of the cross product (tip - origin) x (point - origin), zero within round-off
        cross = (tip[..., 0] - origin[..., 0]) * (point[..., 1] - origin[..., 1]) - (
            tip[..., 1] - origin[..., 1]
        ) * (point[..., 0] - origin[..., 0])
        return np.where(np.abs(cross) <= tol, 0.0, np.sign(cross))

    def on_segment(origin, tip, point):
        return (
            (np.minimum(origin[..., 0], tip[..., 0]) - 1e-12 * scale <= point[..., 0])
            & (point[..., 0] <= np.maximum(origin[..., 0], tip[..., 0]) + 1e-12 * scale)
            & (np.minimum(origin[..., 1], tip[..., 1]) - 1e-12 * scale <= point[..., 1])
            & (point[..., 1] <= np.maximum(origin[..., 1], tip[..., 1]) + 1e-12 * scale)
        )

    # The pairs a < b - 1 in order of a, then b, a block of edges a at a time (so the
    # first pair found is the same): all n^2/2 pairs at once had a 20000-vertex polygon,
    # 0.8 MB of JSON sent to POST /estimate, grow the service to 23 GB until the
    # out-of-memory killer took it; a block of 500k pairs takes about 100 MB.
    rows = max(1, _PAIRS_PER_BLOCK // max(n, 1))
    for first_a in range(0, n, rows):
        a_range = np.arange(first_a, min(n, first_a + rows))
        counts = np.maximum(n - (a_range + 2), 0)
        a = np.repeat(a_range, counts)
        if a.size == 0:
            continue
        offsets = np.arange(a.size) - np.repeat(np.cumsum(counts) - counts, counts)
        b = a + 2 + offsets
        keep = ~((a == 0) & (b == n - 1))  # the last edge and the first share vertex 0
        a, b = a[keep], b[keep]
        p1, p2, q1, q2 = start[a], end[a], start[b], end[b]
        d1, d2 = side(q1, q2, p1), side(q1, q2, p2)
        d3, d4 = side(p1, p2, q1), side(p1, p2, q2)
        hit = (d1 * d2 < 0) & (d3 * d4 < 0)
        hit |= (d1 == 0) & on_segment(q1, q2, p1)
        hit |= (d2 == 0) & on_segment(q1, q2, p2)
        hit |= (d3 == 0) & on_segment(p1, p2, q1)
        hit |= (d4 == 0) & on_segment(p1, p2, q2)
        if hit.any():
            found = int(np.flatnonzero(hit)[0])
            return int(a[found]), int(b[found])
    return None


# pairs of edges _crossing_edges tests at once (about 200 bytes of temporaries each)
_PAIRS_PER_BLOCK = 500_000


class Circle(_Model):
    """Disc of `radius` about `centre` (x, z) (m); in 3D a cylinder along y over `span`."""

    kind: Literal["circle"] = "circle"
    centre: list[float] = Field(min_length=2, max_length=2)
    radius: float = Field(gt=0)
    span: tuple[float, float] | None = None

    @field_validator("span")
    @classmethod
    def _span_low_to_high(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        return _check_span(v)


Shape = Annotated[Union[Box, Polygon, Circle], Field(discriminator="kind")]


# --- matter ------------------------------------------------------------------


class FluidBlock(_Model):
    """A region filled with water at rest or with a uniform velocity (m/s)."""

    name: str = "water"
    shape: Shape
    velocity: list[float] | None = None


class Wall(_Model):
    """A fixed solid region; particles fill the layers facing open space."""

    name: str = "wall"
    shape: Shape


class Bearing(_Model):
    """Bearings holding a girder on its piers (all forces per metre of span in 2D).

    Held while |F_horizontal| <= friction * max(W - F_uplift, 0) + shear_capacity and
    F_uplift - W <= uplift_capacity, with W the girder's weight and F the fluid force's
    trailing mean over `release_window` (engine/effects/bodies.py): a bearing answers to the
    force over a time like the structure's response, not to a one-step spike of the
    sampled force, whose height follows dt and the solver's tolerance (engine/forces.py).

    With `spacing`, the bearings stand in two lines across the flow, `spacing` apart along
    x and centred under the girder's centre of mass, at its underside; the uplift criterion
    is then each line's own: the fluid force's moment about the lines unloads the upstream
    line and loads the downstream one (overturning), and a line lifts when its reaction
    pulls more than half the uplift_capacity (engine/effects/bodies.py, line_reactions)."""

    friction: float = Field(0.6, ge=0, description="friction coefficient mu, 1")
    shear_capacity: float = Field(0.0, ge=0, description="shear resistance beyond friction, N (N/m in 2D)")
    uplift_capacity: float = Field(0.0, ge=0, description="net uplift the anchors hold, N (N/m in 2D)")
    release_window: float = Field(
        DESIGN_WINDOW,
        ge=0,
        description="s: the criterion is applied to the fluid force's mean over the last release_window "
        "seconds (0: to each step's force)",
    )
    spacing: float | None = Field(
        None,
        gt=0,
        description="m: distance along x between the upstream and the downstream line of bearings, "
        "centred under the girder; given, each line answers to its own reaction, which the force's "
        "moment shifts from one line to the other (overturning); none: the uplift criterion takes "
        "the net force",
    )


class Body(_Model):
    """A rigid body coupled to the water (seed eqs. 5-7).

    motion: `fixed` never moves; `free` moves under fluid force and gravity;
    `bearing` is held until its bearings give way, then moves freely."""

    name: str
    shape: Shape
    density: float = Field(gt=0, description="kg/m^3")
    motion: Literal["fixed", "free", "bearing"] = "free"
    contact_friction: float | None = Field(
        None,
        ge=0,
        description="Coulomb friction coefficient of the body sliding on walls, 1 (default: its "
        "bearings' friction where it has bearings, else 0, frictionless)",
    )
    velocity: list[float] | None = Field(None, description="initial velocity, m/s")
    angular_velocity: list[float] | None = Field(
        None, description="initial angular velocity (x, y, z), rad/s; a 2D body turns about y only"
    )
    bearing: Bearing | None = None

    @model_validator(mode="after")
    def _bearing_for_bearing_motion(self) -> "Body":
        if self.motion == "bearing" and self.bearing is None:
            raise ValueError("motion 'bearing' needs bearing parameters")
        lo, hi = shape_bounds(self.shape, 2)  # x first in every dimension's bounds
        width = hi[0] - lo[0]
        if self.bearing is not None and self.bearing.spacing is not None and self.bearing.spacing > width:
            raise ValueError(
                f"bearing.spacing: {self.bearing.spacing:g} m is wider than the body, {width:g} m along x: "
                "its lines of bearings would stand outside it, and a wider spacing holds a moment the "
                f"girder's own seat could not (give at most {width:g} m, for example the distance between "
                "the main girders' webs)"
            )
        for field in ("velocity", "angular_velocity"):
            if getattr(self, field) is not None and self.motion != "free":
                raise ValueError(
                    f"{field}: given with motion {self.motion!r}, which starts at rest and would ignore "
                    "it; only a 'free' body starts moving"
                )
        return self


class Fluid(_Model):
    rho0: float = Field(1000.0, gt=0, description="reference density, kg/m^3")


class TaylorGreenFlow(_Model):
    """Initial field u = -U cos(2 pi x/L) sin(2 pi z/L), w = U sin(2 pi x/L) cos(2 pi z/L)."""

    kind: Literal["taylor_green"] = "taylor_green"
    U: float = Field(1.0, gt=0, description="m/s")
    L: float = Field(1.0, gt=0, description="m")


# --- effects -----------------------------------------------------------------


class Gravity(_Model):
    """Uniform gravity g (m/s^2) acting along -z."""

    kind: Literal["gravity"] = "gravity"
    g: float = Field(9.81, ge=0)


class Viscosity(_Model):
    """Laminar viscous diffusion nu lap(u), Morris et al. (1997)."""

    kind: Literal["viscosity"] = "viscosity"
    nu: float = Field(1.0e-6, gt=0, description="kinematic viscosity, m^2/s")


class BodyForce(_Model):
    """A uniform body acceleration on the fluid (m/s^2), e.g. a pressure gradient."""

    kind: Literal["body_force"] = "body_force"
    acceleration: list[float]


class Shifting(_Model):
    """Particle shifting (Skillen et al. 2013): dr = -coefficient h |u|max dt grad(sigma)."""

    kind: Literal["shifting"] = "shifting"
    coefficient: float = Field(2.0, ge=0, le=10)
    max_fraction_of_dx: float = Field(0.1, gt=0, le=0.5)


class Inflow(_Model):
    """Water inside `zone` is held at `velocity` (m/s); with `inject`, new particles
    enter at the zone's upstream face (lowest x) up to `water_level` (m) so that the
    reservoir never runs dry."""

    kind: Literal["inflow"] = "inflow"
    zone: Box
    velocity: list[float]
    inject: bool = True
    water_level: float | None = Field(None, description="top of injected water, m (default: zone top)")


class Outflow(_Model):
    """Fluid entering `zone` is removed, so nothing reflects back upstream."""

    kind: Literal["outflow"] = "outflow"
    zone: Box


Effect = Annotated[
    Union[Gravity, Viscosity, BodyForce, Shifting, Inflow, Outflow], Field(discriminator="kind")
]


# --- numerics and output -----------------------------------------------------


class Numerics(_Model):
    dx: float = Field(gt=0, description="particle spacing, m")
    h_factor: float = Field(1.3, ge=1.0, le=2.5, description="h/dx")
    kernel: str = "wendland_c2"
    dt: float | None = Field(None, gt=0, description="fixed time step, s (None: CFL-adaptive)")
    cfl: float = Field(0.25, gt=0, le=1.0, description="C in dt = C h/|u|max")
    dt_max: float | None = Field(None, gt=0, description="upper bound of the adaptive step, s")
    alpha: float = Field(0.01, ge=0, le=1, description="density-invariance relaxation")
    ppe_rtol: float = Field(
        1e-7,
        ge=1e-14,
        lt=1,
        description="CG relative residual; at least 1e-14, as round-off keeps a float64 residual above it",
    )
    ppe_maxiter: int = Field(500, ge=1)
    amg: Literal["smoothed_aggregation", "ruge_stuben"] = "ruge_stuben"
    amg_rebuild_interval: int = Field(20, ge=1, description="solves between hierarchy rebuilds")
    free_surface_threshold: float = Field(
        0.9, gt=0, lt=1, description="kernel sum below which a particle is on the free surface"
    )
    free_surface_condition: Literal["dirichlet", "ghost"] = Field(
        "dirichlet",
        description=(
            "dirichlet: free-surface particles held at p = 0; ghost: the rows whose kernel support "
            "the surface cuts stay unknowns, with virtual neighbours putting p = 0 at the surface "
            "the kernel sum places (engine/free_surface.py, docs/stability.md)"
        ),
    )
    free_surface_dirichlet_below: float = Field(
        0.5, ge=0, lt=1, description="ghost: kernel sum below which a particle keeps p = 0 (spray)"
    )
    pressure_gradient: Literal["corrected", "difference", "symmetric"] = "corrected"
    clamp_negative_pressure: bool = False

    @field_validator("kernel")
    @classmethod
    def _known_kernel(cls, v: str) -> str:
        if v not in KERNEL_NAMES:
            raise ValueError(f"unknown kernel {v!r}; choose from {', '.join(KERNEL_NAMES)}")
        return v

    @model_validator(mode="after")
    def _ghost_needs_corrected_gradient(self) -> "Numerics":
        # The ghosts' pressure gradient is the corrected one's; with the solve's ghosts
        # alone (another gradient) a still tank ran away within 700 steps.
        if self.free_surface_condition == "ghost" and self.pressure_gradient != "corrected":
            raise ValueError(
                "free_surface_condition 'ghost' needs pressure_gradient 'corrected', "
                f"not {self.pressure_gradient!r}"
            )
        return self


class Output(_Model):
    history_interval: float | None = Field(
        None, gt=0, description="simulated seconds between history rows (None: every step)"
    )
    snapshot_interval: float | None = Field(None, gt=0, description="s; particle snapshots")
    checkpoint_interval: float | None = Field(None, gt=0, description="s; restart files")


class Gauge(_Model):
    """Water-level gauge at horizontal position x (2D: [x]; 3D: [x, y]) (m)."""

    name: str
    x: list[float]


class Probe(_Model):
    """Pressure probe at a point (m)."""

    name: str
    x: list[float]


class Domain(_Model):
    """The box particles must stay in (m). With `open_top`, water thrown above the top
    (spray) leaves the run and is counted in `diagnostics/escaped` instead of stopping it."""

    lo: list[float]
    hi: list[float]
    periodic: list[bool] | None = None
    open_top: bool = False

    @model_validator(mode="after")
    def _ordered(self) -> "Domain":
        if len(self.lo) != len(self.hi):
            raise ValueError("lo and hi must have the same length")
        for axis, (a, b) in enumerate(zip(self.lo, self.hi)):
            if not b > a:
                raise ValueError(f"hi[{axis}] = {b} must exceed lo[{axis}] = {a}")
        if self.periodic is not None and len(self.periodic) != len(self.lo):
            raise ValueError("periodic needs one flag per axis")
        return self


# --- the scene ---------------------------------------------------------------


def shape_bounds(shape: Box | Polygon | Circle, dim: int) -> tuple[list[float], list[float]]:
    """Axis-aligned bounds of a shape in the scene's coordinates."""
    if isinstance(shape, Box):
        return list(shape.lo), list(shape.hi)
    if isinstance(shape, Polygon):
        xs = [v[0] for v in shape.vertices]
        zs = [v[1] for v in shape.vertices]
        lo2, hi2 = [min(xs), min(zs)], [max(xs), max(zs)]
    else:
        cx, cz = shape.centre
        lo2 = [cx - shape.radius, cz - shape.radius]
        hi2 = [cx + shape.radius, cz + shape.radius]
    if dim == 2:
        return lo2, hi2
    y0, y1 = shape.span if shape.span is not None else (-math.inf, math.inf)
    return [lo2[0], y0, lo2[1]], [hi2[0], y1, hi2[1]]


def bounds_overlap(lo_a, hi_a, lo_b, hi_b, axes, tol: float = 0.0) -> bool:
    """Whether two axis-aligned bounds (m) share more than `tol` along every one of `axes`."""
    return all(min(hi_a[i], hi_b[i]) - max(lo_a[i], lo_b[i]) > tol for i in axes)


def _strictly_inside(shape: Box | Polygon | Circle, point: list[float], dim: int, tol: float) -> bool:
    """Whether a point (m) lies inside the shape by more than `tol` (m): on its boundary, or
    within tol of it, is outside (geometry.contains, which counts the boundary in, imports
    this module). A polygon by the crossing number of a ray along +x."""
    p = np.asarray(point, dtype=float)
    if isinstance(shape, Box):
        return bool(np.all(p > np.asarray(shape.lo) + tol) and np.all(p < np.asarray(shape.hi) - tol))
    if dim == 3:
        y0, y1 = shape.span
        if not y0 + tol < p[1] < y1 - tol:
            return False
        p = p[[0, 2]]
    if isinstance(shape, Circle):
        return bool(np.hypot(*(p - np.asarray(shape.centre))) < shape.radius - tol)
    a = np.asarray(shape.vertices, dtype=float)
    edge = np.roll(a, -1, axis=0) - a
    t = np.clip(np.einsum("ed,ed->e", p - a, edge) / np.einsum("ed,ed->e", edge, edge), 0.0, 1.0)
    if np.min(np.linalg.norm(a + t[:, None] * edge - p, axis=1)) <= tol:
        return False  # on an edge
    spans = (a[:, 1] > p[1]) != (a[:, 1] + edge[:, 1] > p[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        cross_x = a[:, 0] + (p[1] - a[:, 1]) * edge[:, 0] / edge[:, 1]
    return bool(np.count_nonzero(spans & (p[0] < cross_x)) % 2)


class Scene(_Model):
    """A complete, validated simulation set-up."""

    name: str = "scene"
    dim: Literal[2, 3] = 2
    domain: Domain
    t_end: float = Field(gt=0, description="simulated end time, s")
    fluid: Fluid = Fluid()
    blocks: list[FluidBlock] = Field(default_factory=list)
    walls: list[Wall] = Field(default_factory=list)
    bodies: list[Body] = Field(default_factory=list)
    effects: list[Effect] = Field(default_factory=list)
    numerics: Numerics
    output: Output = Output()
    gauges: list[Gauge] = Field(default_factory=list)
    probes: list[Probe] = Field(default_factory=list)
    initial_flow: TaylorGreenFlow | None = None

    @property
    def periodic(self) -> list[bool]:
        return list(self.domain.periodic or [False] * self.dim)

    @model_validator(mode="after")
    def _consistent(self) -> "Scene":
        d = self.dim
        if len(self.domain.lo) != d:
            raise ValueError(f"domain: needs {d} coordinates for a {d}D scene")
        dx = self.numerics.dx
        for axis, periodic in enumerate(self.periodic):
            if periodic:
                cells = (self.domain.hi[axis] - self.domain.lo[axis]) / dx
                if abs(cells - round(cells)) > 1e-6:
                    raise ValueError(
                        f"numerics.dx: periodic axis {axis} has length "
                        f"{self.domain.hi[axis] - self.domain.lo[axis]} m, not a whole number "
                        f"of spacings dx = {dx} m"
                    )
        groups = [("blocks", self.blocks), ("walls", self.walls), ("bodies", self.bodies)]
        for group, items in groups:
            for k, item in enumerate(items):
                self._check_shape(f"{group}[{k}] ({item.name})", item.shape)
        if not self.blocks:
            raise ValueError("blocks: a scene needs at least one fluid block")
        for k, block in enumerate(self.blocks):
            if block.velocity is not None and len(block.velocity) != d:
                raise ValueError(f"blocks[{k}].velocity: needs {d} components")
        self._check_unique_names()
        for k, body in enumerate(self.bodies):
            if body.bearing is not None and body.motion != "bearing":
                raise ValueError(
                    f"bodies[{k}] ({body.name}).bearing: given with motion {body.motion!r}, which ignores "
                    "it; set motion 'bearing' or drop the bearing"
                )
            if body.velocity is not None and len(body.velocity) != d:
                raise ValueError(f"bodies[{k}].velocity: needs {d} components")
            if body.angular_velocity is not None:
                w = body.angular_velocity
                if len(w) != 3 or (d == 2 and (w[0] != 0.0 or w[2] != 0.0)):
                    raise ValueError(
                        f"bodies[{k}].angular_velocity: needs (x, y, z) components, only y in 2D"
                    )
        for k, effect in enumerate(self.effects):
            if isinstance(effect, BodyForce) and len(effect.acceleration) != d:
                raise ValueError(f"effects[{k}].acceleration: needs {d} components")
            if isinstance(effect, (Inflow, Outflow)):
                self._check_shape(f"effects[{k}].zone ({effect.kind})", effect.zone)
            if isinstance(effect, Inflow) and len(effect.velocity) != d:
                raise ValueError(f"effects[{k}].velocity: needs {d} components")
        kinds = [e.kind for e in self.effects]
        for kind in set(kinds):
            if kinds.count(kind) > 1:
                raise ValueError(f"effects: {kind!r} is listed more than once")
        self._check_inflow_outflow()
        tol = self._tolerance()
        for k, gauge in enumerate(self.gauges):
            if len(gauge.x) != d - 1:
                raise ValueError(f"gauges[{k}].x: needs {d - 1} horizontal coordinate(s)")
            for axis, x in enumerate(gauge.x):
                a, b = self.domain.lo[axis], self.domain.hi[axis]
                if not a - tol <= x <= b + tol:
                    raise ValueError(
                        f"gauges[{k}] ({gauge.name}).x: x[{axis}] = {x:g} m lies outside the domain's "
                        f"[{a:g}, {b:g}] m along axis {axis}"
                    )
        for k, probe in enumerate(self.probes):
            if len(probe.x) != d:
                raise ValueError(f"probes[{k}].x: needs {d} coordinates")
            self._check_inside(f"probes[{k}] ({probe.name})", probe.x, probe.x)
            self._check_probe_in_open_space(k, probe)
        return self

    def _tolerance(self) -> float:
        """Round-off allowance on positions (m), relative to the domain's extent."""
        return 1e-9 * max(1.0, max(abs(v) for v in self.domain.hi + self.domain.lo))

    def _check_unique_names(self) -> None:
        """Names within each list differ: results, reports and messages tell them apart by name."""
        groups = [
            ("gauges", self.gauges),
            ("probes", self.probes),
            ("bodies", self.bodies),
            ("walls", self.walls),
            ("blocks", self.blocks),
        ]
        for group, items in groups:
            first: dict[str, int] = {}
            for k, item in enumerate(items):
                if item.name in first:
                    raise ValueError(
                        f"{group}[{k}].name: {item.name!r} is also the name of {group}[{first[item.name]}]; "
                        f"names within {group} must differ"
                    )
                first[item.name] = k

    def _check_inflow_outflow(self) -> None:
        """An inflow's water_level lies between its zone's bottom and the domain's top (m); an
        outflow's zone leaves every body's bounds clear at the start (it would delete the
        water at the body)."""
        d = self.dim
        top = self.domain.hi[d - 1]
        tol = self._tolerance()
        for k, effect in enumerate(self.effects):
            if isinstance(effect, Inflow) and effect.water_level is not None:
                level, bottom = effect.water_level, effect.zone.lo[d - 1]
                if level > top + tol:
                    raise ValueError(
                        f"effects[{k}] (inflow).water_level: {level:g} m is above the domain's top "
                        f"(z = {top:g} m)"
                    )
                if level < bottom - tol:
                    raise ValueError(
                        f"effects[{k}] (inflow).water_level: {level:g} m is below its zone's bottom "
                        f"(z = {bottom:g} m), so no water would be injected"
                    )
            if isinstance(effect, Outflow):
                for b, body in enumerate(self.bodies):
                    lo, hi = shape_bounds(body.shape, d)
                    if bounds_overlap(lo, hi, effect.zone.lo, effect.zone.hi, range(d), tol):
                        raise ValueError(
                            f"effects[{k}] (outflow).zone: overlaps the bounds of body {body.name!r} "
                            f"(bodies[{b}]) at the start: the outflow would delete the water at the "
                            "body; keep the zone clear of it"
                        )

    def _check_probe_in_open_space(self, k: int, probe: Probe) -> None:
        """A probe strictly inside a wall, or inside a body at the start, reads no water (0 Pa,
        as in air); one on a solid's face is accepted (the pressure at the face)."""
        tol = self._tolerance()
        for group, kind, solids in (("walls", "wall", self.walls), ("bodies", "body", self.bodies)):
            for index, solid in enumerate(solids):
                if _strictly_inside(solid.shape, probe.x, self.dim, tol):
                    when = " at the start" if kind == "body" else ""
                    raise ValueError(
                        f"probes[{k}] ({probe.name}).x: {[float(v) for v in probe.x]} lies inside {kind} "
                        f"{solid.name!r} ({group}[{index}]){when}, where it would read 0 Pa as in air; "
                        "move it into the water or onto the solid's face"
                    )

    def _check_shape(self, where: str, shape: Box | Polygon | Circle) -> None:
        d = self.dim
        if isinstance(shape, Box) and len(shape.lo) != d:
            raise ValueError(f"{where}: a box needs {d} coordinates in a {d}D scene")
        if d == 3 and not isinstance(shape, Box) and shape.span is None:
            raise ValueError(f"{where}: a {shape.kind} in 3D needs a y span")
        if d == 2 and not isinstance(shape, Box) and shape.span is not None:
            raise ValueError(f"{where}: a {shape.kind} in 2D takes no span (a 2D section has no y extent)")
        lo, hi = shape_bounds(shape, d)
        self._check_inside(where, lo, hi)

    def _check_inside(self, where: str, lo: list[float], hi: list[float]) -> None:
        tol = self._tolerance()
        for axis in range(self.dim):
            if lo[axis] < self.domain.lo[axis] - tol or hi[axis] > self.domain.hi[axis] + tol:
                raise ValueError(
                    f"{where}: extends outside the domain along axis {axis} "
                    f"([{lo[axis]}, {hi[axis]}] not within "
                    f"[{self.domain.lo[axis]}, {self.domain.hi[axis]}])"
                )


def speed_scale(scene: Scene, height: float) -> float:
    """U = |u_inflow| + sqrt(2 g H) for a fall through `height` H (m), or the initial flow's
    or a block's or body's initial speed if larger (m/s); 0 where none of these sets one."""
    g = next((e.g for e in scene.effects if e.kind == "gravity"), 0.0)
    inflow = max((math.hypot(*e.velocity) for e in scene.effects if e.kind == "inflow"), default=0.0)
    scale = inflow + math.sqrt(2.0 * abs(g) * height)
    if scene.initial_flow is not None:
        scale = max(scale, float(scene.initial_flow.U))
    for item in list(scene.blocks) + list(scene.bodies):
        if item.velocity is not None:
            scale = max(scale, math.hypot(*item.velocity))
    return scale


def surface_speed_scale(scene: Scene, z_surface: np.ndarray) -> float:
    """U = |u_inflow| + sqrt(2 g H), H the drop over the free-surface heights z_surface (m),
    or the initial flow's or a body's speed if larger (m/s): the cost estimate's velocity
    scale, and the speed a fixed dt's advice is made for."""
    height = float(z_surface.max() - z_surface.min()) if z_surface.size else 0.0
    return speed_scale(scene, height)


class SceneError(ValueError):
    """A scene that cannot be run, with a message naming the field and the reason."""


def format_validation_error(exc: Exception) -> str:
    """One line per problem: 'field.path: reason'."""
    errors = getattr(exc, "errors", None)
    if errors is None:
        return str(exc)
    lines = []
    for err in errors():
        loc = ".".join(str(part) for part in err.get("loc", ()))
        msg = err.get("msg", "").removeprefix("Value error, ")
        bound = _BOUNDS.get(err.get("type", ""))
        if bound is not None and isinstance(err.get("ctx", {}).get(bound[0]), (int, float)):
            # pydantic writes 1e-14 as 0.00000000000001
            msg = f"Input should be {bound[1]} {err['ctx'][bound[0]]:g}"
        # A scene-wide check (a value error) names its own field; pydantic's own errors at the
        # top (the scene not an object) name none.
        named = bool(loc) or err.get("type") == "value_error"
        lines.append(f"{loc}: {msg}" if loc else msg if named else f"scene: {msg}")
    return "; ".join(lines)


# pydantic's bound errors: the ctx key of the bound and the words before it
_BOUNDS = {
    "greater_than": ("gt", "greater than"),
    "greater_than_equal": ("ge", "greater than or equal to"),
    "less_than": ("lt", "less than"),
    "less_than_equal": ("le", "less than or equal to"),
}


def load_scene(data: dict) -> Scene:
    """Validate a scene from plain data, raising SceneError with readable messages."""
    try:
        return Scene.model_validate(data)
    except Exception as exc:  # pydantic.ValidationError
        raise SceneError(format_validation_error(exc)) from None
