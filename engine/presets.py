"""Named scene builders: plain functions of keyword arguments returning a Scene.

Every preset takes `dx` and, through `build_preset`, the common parameters of
DESIGN.md section 4 (t_end, dt, cfl, alpha, ppe_rtol, history_interval,
snapshot_interval, checkpoint_interval), which override the built scene.
"""

from __future__ import annotations

import inspect
import math
import typing
from dataclasses import dataclass
from types import MappingProxyType
from typing import Annotated, Callable

from .scene import (
    Bearing,
    Body,
    Box,
    Circle,
    Domain,
    FluidBlock,
    Gauge,
    Numerics,
    Output,
    Polygon,
    Probe,
    Scene,
    SceneError,
    Wall,
    load_scene,
)

ALL_DIMS = (2, 3)


@dataclass(frozen=True)
class Param:
    """Description and units of a preset parameter, the dimensions whose scenes it
    shapes (a 3D span means nothing to a 2D section: giving it there is refused), and
    the values of another parameter it needs, `needs = (name, values)` (a bearing's
    friction means nothing to a fixed girder)."""

    description: str
    units: str = ""
    dims: tuple[int, ...] = ALL_DIMS
    needs: tuple[str, tuple] | None = None


@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: type
    default: object
    description: str
    units: str
    dims: tuple[int, ...] = ALL_DIMS
    needs: tuple[str, tuple] | None = None


def _numerics_default(field: str):
    return Numerics.model_fields[field].default


COMMON_PARAMETERS: dict[str, ParamSpec] = {
    "t_end": ParamSpec("t_end", float, None, "simulated end time", "s"),
    "dt": ParamSpec("dt", float, None, "fixed time step (default: CFL-adaptive)", "s"),
    # the numerics' defaults are the scene model's own
    "cfl": ParamSpec("cfl", float, _numerics_default("cfl"), "CFL number C in dt = C h/|u|max", "1"),
    "alpha": ParamSpec(
        "alpha", float, _numerics_default("alpha"), "density-invariance relaxation of the PPE", "1"
    ),
    "ppe_rtol": ParamSpec(
        "ppe_rtol", float, _numerics_default("ppe_rtol"), "relative tolerance of the pressure solve", "1"
    ),
    "history_interval": ParamSpec(
        "history_interval", float, None, "time between history rows (default: every step)", "s"
    ),
    "snapshot_interval": ParamSpec("snapshot_interval", float, None, "time between snapshots", "s"),
    "checkpoint_interval": ParamSpec("checkpoint_interval", float, None, "time between checkpoints", "s"),
}

_NUMERICS_KEYS = ("dt", "cfl", "alpha", "ppe_rtol")
_OUTPUT_KEYS = ("history_interval", "snapshot_interval", "checkpoint_interval")


def wall_layers(h_factor: float = 1.3) -> int:
    """Wall layers covering the kernel support 2h."""
    return int(math.ceil(2.0 * h_factor - 1e-9))


def tank_walls(lo: list[float], hi: list[float], thickness: float) -> list[Wall]:
    """Floor and side walls (open top) around the interior box [lo, hi]; the last axis is up.

    In 3D the tank is closed in y too."""
    dim = len(lo)
    t = thickness
    walls = [
        Wall(
            name="floor",
            shape=Box(lo=[a - t for a in lo[:-1]] + [lo[-1] - t], hi=[b + t for b in hi[:-1]] + [lo[-1]]),
        )
    ]
    for axis in range(dim - 1):
        for side, name in ((0, "left"), (1, "right")) if axis == 0 else ((0, "front"), (1, "back")):
            wlo = [a - t for a in lo[:-1]] + [lo[-1]]
            whi = [b + t for b in hi[:-1]] + [hi[-1]]
            if side == 0:
                whi[axis] = lo[axis]
            else:
                wlo[axis] = hi[axis]
            walls.append(Wall(name=name, shape=Box(lo=wlo, hi=whi)))
    return walls


def _water_effects(nu: float = 1.0e-6, g: float = 9.81) -> list[dict]:
    return [{"kind": "gravity", "g": g}, {"kind": "viscosity", "nu": nu}]


# --- presets -------------------------------------------------------------------


def hydrostatic_tank(
    dx: Annotated[float, Param("particle spacing", "m")] = 0.02,
    width: Annotated[float, Param("tank width", "m")] = 0.4,
    depth: Annotated[float, Param("still water depth H", "m")] = 0.6,
    dim: Annotated[int, Param("2 (x-z section) or 3")] = 2,
) -> Scene:
    """Still water in a tank: pressure should be rho0 g (H - z), particles at rest."""
    t = wall_layers() * dx
    span = [0.0, width] if dim == 3 else []
    lo = [0.0] + span[:1] + [0.0]
    hi = [width] + span[1:] + [depth]
    top = 1.5 * depth
    probes = [
        Probe(name=f"z={z:.3f}", x=[0.5 * width] + ([0.5 * width] if dim == 3 else []) + [z])
        for z in (0.1 * depth, 0.3 * depth, 0.5 * depth, 0.7 * depth)
    ]
    return Scene(
        name="hydrostatic_tank",
        dim=dim,
        domain=Domain(lo=[a - t for a in lo], hi=[b + t for b in hi[:-1]] + [top]),
        t_end=2.0,
        blocks=[FluidBlock(name="water", shape=Box(lo=lo, hi=hi))],
        walls=tank_walls(lo, hi[:-1] + [top], t),
        effects=_water_effects(),
        numerics=Numerics(dx=dx),
        gauges=[Gauge(name="centre", x=[0.5 * width] + ([0.5 * width] if dim == 3 else []))],
        probes=probes,
    )


def dam_break(
    dx: Annotated[float, Param("particle spacing", "m")] = 0.146 / 20,
    column_width: Annotated[float, Param("water column width L (height is 2L)", "m")] = 0.146,
    tank_length: Annotated[float, Param("tank length in units of L", "1")] = 4.0,
    dim: Annotated[int, Param("2 (x-z section) or 3")] = 2,
    span: Annotated[float, Param("tank width across the flow", "m", dims=(3,))] = 0.146 / 2,
    shifting: Annotated[bool, Param("particle shifting against clustering")] = True,
) -> Scene:
    """Koshizuka & Oka (1996): a column L wide and 2L high collapses along a tank 4L long."""
    L = column_width
    t = wall_layers() * dx
    y = [0.0, span] if dim == 3 else []
    lo = [0.0] + y[:1] + [0.0]
    column_hi = [L] + y[1:] + [2.0 * L]
    tank_hi = [tank_length * L] + y[1:] + [4.0 * L]
    effects = _water_effects()
    if shifting:
        effects.append({"kind": "shifting"})
    side = [0.5 * span] if dim == 3 else []
    return Scene(
        name="dam_break",
        dim=dim,
        # The run-up on the far wall can be thrown above the tank: such spray leaves.
        domain=Domain(
            lo=[a - t for a in lo], hi=[b + t for b in tank_hi[:-1]] + [tank_hi[-1]], open_top=True
        ),
        t_end=3.1 / math.sqrt(2.0 * 9.81 / L),
        blocks=[FluidBlock(name="column", shape=Box(lo=lo, hi=column_hi))],
        walls=tank_walls(lo, tank_hi, t),
        effects=effects,
        numerics=Numerics(dx=dx),
        gauges=[Gauge(name=f"x={k}L", x=[k * L] + side) for k in (0.5, 2, 3)],
        probes=[Probe(name="right_wall_base", x=[tank_length * L - dx] + side + [0.1 * L])],
    )


def taylor_green(
    dx: Annotated[float, Param("particle spacing", "m")] = 1.0 / 32,
    reynolds: Annotated[float, Param("Reynolds number U L/nu", "1")] = 100.0,
    velocity: Annotated[float, Param("velocity scale U", "m/s")] = 1.0,
    length: Annotated[float, Param("periodic box side L", "m")] = 1.0,
) -> Scene:
    """Periodic Taylor-Green vortex; kinetic energy decays as exp(-16 pi^2 nu t / L^2)."""
    nu = velocity * length / reynolds
    return Scene(
        name="taylor_green",
        dim=2,
        domain=Domain(lo=[0.0, 0.0], hi=[length, length], periodic=[True, True]),
        t_end=0.5 * length / velocity,
        blocks=[FluidBlock(name="water", shape=Box(lo=[0.0, 0.0], hi=[length, length]))],
        effects=[{"kind": "viscosity", "nu": nu}, {"kind": "shifting"}],
        numerics=Numerics(dx=dx),
        initial_flow={"kind": "taylor_green", "U": velocity, "L": length},
    )


def poiseuille(
    dx: Annotated[float, Param("particle spacing", "m")] = 1.0e-3 / 20,
    gap: Annotated[float, Param("distance L between the plates", "m")] = 1.0e-3,
    nu: Annotated[float, Param("kinematic viscosity", "m^2/s")] = 1.0e-6,
    force: Annotated[float, Param("driving body acceleration F along x", "m/s^2")] = 1.0e-4,
) -> Scene:
    """Plane Poiseuille flow started from rest (Morris et al. 1997): u_max = F L^2/(8 nu)."""
    t = wall_layers() * dx
    width = 10 * dx
    return Scene(
        name="poiseuille",
        dim=2,
        domain=Domain(lo=[0.0, -t], hi=[width, gap + t], periodic=[True, False]),
        t_end=0.5 * gap**2 / nu,
        blocks=[FluidBlock(name="water", shape=Box(lo=[0.0, 0.0], hi=[width, gap]))],
        walls=[
            Wall(name="lower_plate", shape=Box(lo=[0.0, -t], hi=[width, 0.0])),
            Wall(name="upper_plate", shape=Box(lo=[0.0, gap], hi=[width, gap + t])),
        ],
        effects=[
            {"kind": "viscosity", "nu": nu},
            {"kind": "body_force", "acceleration": [force, 0.0]},
        ],
        numerics=Numerics(dx=dx),
        output=Output(),
    )


def _body_in_still_tank(
    name: str, dx: float, tank_width: float, depth: float, top: float, t_end: float, body: Body, gauges
) -> Scene:
    """A 2D tank of still water, open at the top, with one body in it: a splash thrown
    above `top` leaves as spray (counted in diagnostics/escaped)."""
    t = wall_layers() * dx
    return Scene(
        name=name,
        dim=2,
        domain=Domain(lo=[-t, -t], hi=[tank_width + t, top], open_top=True),
        t_end=t_end,
        blocks=[FluidBlock(name="water", shape=Box(lo=[0.0, 0.0], hi=[tank_width, depth]))],
        walls=tank_walls([0.0, 0.0], [tank_width, top], t),
        bodies=[body],
        effects=_water_effects() + [{"kind": "shifting"}],
        numerics=Numerics(dx=dx),
        gauges=gauges,
    )


def floating_box(
    dx: Annotated[float, Param("particle spacing", "m")] = 0.02,
    density_ratio: Annotated[float, Param("box density over water density", "1")] = 0.5,
    box_width: Annotated[float, Param("box width (wider than 1.22 x height is stable in roll)", "m")] = 0.4,
    box_height: Annotated[float, Param("box height", "m")] = 0.2,
    initial_draft: Annotated[
        float, Param("submerged fraction of the height at t = 0 (to the nearest dx)", "1")
    ] = 0.25,
    tank_width: Annotated[float, Param("tank width", "m")] = 1.2,
    depth: Annotated[float, Param("still water depth", "m")] = 0.5,
    motion: Annotated[str, Param("free, or fixed to measure the force on a held box")] = "free",
) -> Scene:
    """A 2D box in a still tank: density 0.5 rho0 floats half submerged, 2 rho0 sinks (Archimedes)."""
    if motion not in ("free", "fixed"):  # a box has no bearings (bridge_washout's girder has)
        raise SceneError(f"parameters.motion: {motion!r} is not one of free, fixed")
    # The box's faces are put on the lattice's cell faces (multiples of dx): a face on a
    # row of particle centres would take that row in as well, and a 0.2 m box at
    # dx = 0.02 m would weigh and displace as one 0.22 m high.
    x0 = dx * round(0.5 * (tank_width - box_width) / dx)
    z0 = dx * round((depth - initial_draft * box_height) / dx)
    box = Body(
        name="box",
        shape=Box(lo=[x0, z0], hi=[x0 + box_width, z0 + box_height]),
        density=1000.0 * density_ratio,
        motion=motion,
    )
    gauges = [Gauge(name="left", x=[0.1 * tank_width]), Gauge(name="right", x=[0.9 * tank_width])]
    return _body_in_still_tank(
        "floating_box", dx, tank_width, depth, depth + 3.0 * box_height, 3.0, box, gauges
    )


def water_entry(
    dx: Annotated[float, Param("particle spacing", "m")] = 0.011,
    diameter: Annotated[float, Param("cylinder diameter D", "m")] = 0.11,
    density: Annotated[float, Param("cylinder density", "kg/m^3")] = 500.0,
    entry_speed: Annotated[float, Param("downward speed at entry", "m/s")] = 2.955,
    tank_width: Annotated[float, Param("tank width", "m")] = 1.0,
    depth: Annotated[float, Param("still water depth", "m")] = 0.5,
) -> Scene:
    """A cylinder entering still water (Greenhow & Lin 1983 set-up): D = 0.11 m, 500 kg/m^3, 2.955 m/s."""
    centre = [0.5 * tank_width, depth + 0.5 * diameter + dx]
    cylinder = Body(
        name="cylinder",
        shape=Circle(centre=centre, radius=0.5 * diameter),
        density=density,
        motion="free",
        velocity=[0.0, -entry_speed],
    )
    gauges = [Gauge(name="beside", x=[centre[0] + diameter])]
    return _body_in_still_tank(
        "water_entry", dx, tank_width, depth, depth + 4.0 * diameter, 0.3, cylinder, gauges
    )


def girder_section(front: float, soffit: float, width: float, height: float, slab: float, web: float):
    """A pi-shaped girder section in the x-z plane: a deck slab over two main girders (m)."""
    x0, x1 = front, front + width
    zs, zt = soffit, soffit + height
    zw = zt - slab
    return [
        [x0, zs], [x0 + web, zs], [x0 + web, zw], [x1 - web, zw],
        [x1 - web, zs], [x1, zs], [x1, zt], [x0, zt],
    ]  # fmt: skip


def _check_section(width: float, height: float, slab: float, web: float) -> None:
    """A pi section needs a slab thinner than the girder and two webs that do not meet."""
    for name, value in (("girder_width", width), ("girder_height", height), ("slab", slab), ("web", web)):
        if not value > 0:
            raise SceneError(f"parameters.{name}: {value:g} m; a length of the section must be above 0")
    if not slab < height:
        raise SceneError(
            f"parameters.slab: {slab:g} m is not less than girder_height = {height:g} m; the deck slab "
            "sits on the webs, so it must be thinner than the whole girder"
        )
    if not 2 * web < width:
        raise SceneError(
            f"parameters.web: two webs of {web:g} m do not fit apart in girder_width = {width:g} m; "
            f"give web < {width / 2:g} m"
        )


def _check_washout_layout(params: dict, dim: int) -> None:
    """The washout's lengths and density positive, and its parts in order along the flow
    and up from the ground, each refusal naming the parameter given (not the wall or body
    the preset would have built from it)."""
    for name, unit in (
        ("water_depth", "m"),
        ("reservoir_length", "m"),
        ("girder_density", "kg/m^3"),
        ("soffit", "m"),
        ("pier_cap", "m"),
        ("pier_thickness", "m"),
        ("span", "m"),
        ("length", "m"),
    ):
        if not params[name] > 0:
            raise SceneError(f"parameters.{name}: {params[name]:g} {unit}; it must be above 0")
    if params["pier_overhang"] < 0:
        raise SceneError(f"parameters.pier_overhang: {params['pier_overhang']:g} m; it must be 0 or more")
    if dim == 2 and params["pier_cap"] > params["soffit"]:
        raise SceneError(
            f"parameters.pier_cap: {params['pier_cap']:g} m is more than soffit = {params['soffit']:g} m; "
            "the cap beam hangs from the soffit and must end above the ground"
        )
    upstream = params["girder_front"] - params["pier_overhang"]
    if not upstream > params["reservoir_length"]:
        raise SceneError(
            f"parameters.girder_front: the pier starts at x = {upstream:g} m, not downstream of the "
            f"reservoir (reservoir_length = {params['reservoir_length']:g} m); move the girder downstream"
        )
    end = params["girder_front"] + params["girder_width"] + params["pier_overhang"]
    if not end < params["length"] - 8.0:
        raise SceneError(
            f"parameters.length: {params['length']:g} m leaves no room for the 8 m sink downstream of the "
            f"pier, which ends at x = {end:g} m; give length > {end + 8.0:g} m"
        )
    if dim == 3 and not 2 * params["pier_thickness"] < params["span"]:
        raise SceneError(
            f"parameters.pier_thickness: two piers of {params['pier_thickness']:g} m do not fit apart in "
            f"span = {params['span']:g} m"
        )


def _on_a_row(face: float, lo: float, dx: float) -> bool:
    """Whether a face at `face` (m) holds a row of the lattice lo + (k + 1/2) dx, computed as
    engine.geometry.lattice lays it (a point on a face counts as inside both shapes)."""
    k = round((face - lo) / dx - 0.5)
    return any(lo + (j + 0.5) * dx == face for j in (k - 1, k, k + 1))


def _check_washout_faces_off_rows(dx: float, faces: dict[str, float]) -> None:
    """The washout's touching faces (the girder on its pier top at `soffit`; in 3D also the
    water and the girder against the side walls at 0 and `span`) must not fall on a row of
    particle centres, where both solids would claim the row: refused naming parameters.dx
    and the face, with spacings near dx that clear them all, instead of the lattice's
    'girder overlaps wall pier' that names no parameter. The lattice starts 3 dx below 0."""
    lo = -wall_layers() * dx

    def clear(step: float) -> bool:
        return not any(_on_a_row(f, -wall_layers() * step, step) for f in faces.values())

    hit = [f"{name} = {face:g} m" for name, face in faces.items() if _on_a_row(face, lo, dx)]
    if not hit:
        return
    nearby = sorted({round(dx * (1 + k / 20), 6) for k in range(-8, 9)} - {dx}, key=lambda c: abs(c - dx))
    advice = [f"{c:g}" for c in nearby if clear(c)][:3]
    raise SceneError(
        f"parameters.dx: at dx = {dx:g} m the {'faces' if len(hit) > 1 else 'face'} at {' and '.join(hit)} "
        f"{'fall' if len(hit) > 1 else 'falls'} on a row of particle centres (the lattice's rows lie at "
        "(k + 1/2) dx), which the solids on both sides would share; pick a dx that puts "
        f"{'them' if len(hit) > 1 else 'it'} between rows"
        + (f", e.g. {', '.join(advice)} m" if advice else "")
        + " (docs/scenes.md: regions that touch)"
    )


def bridge_washout(
    dx: Annotated[float, Param("particle spacing", "m")] = 0.25,
    dim: Annotated[int, Param("2 (x-z section) or 3 (span extruded along y)")] = 2,
    inflow_velocity: Annotated[float, Param("tsunami inflow velocity", "m/s")] = 10.0,
    water_depth: Annotated[float, Param("inflow water depth", "m")] = 6.0,
    reservoir_length: Annotated[float, Param("reservoir length, held at inflow velocity", "m")] = 50.0,
    girder: Annotated[str, Param("girder support: fixed, free or bearing")] = "bearing",
    girder_front: Annotated[float, Param("x of the girder's upstream face", "m")] = 62.0,
    girder_width: Annotated[float, Param("girder width along the flow", "m")] = 10.0,
    girder_height: Annotated[float, Param("girder height, soffit to deck top", "m")] = 2.5,
    soffit: Annotated[float, Param("soffit elevation above the ground", "m")] = 5.0,
    slab: Annotated[float, Param("deck slab thickness", "m")] = 0.4,
    web: Annotated[float, Param("main girder web width", "m")] = 0.8,
    girder_density: Annotated[float, Param("density of the girder section", "kg/m^3")] = 2500.0,
    pier_cap: Annotated[
        float, Param("height of the pier cap beam under the girder (water passes below)", "m", dims=(2,))
    ] = 1.5,
    pier_overhang: Annotated[float, Param("pier cap beyond the girder on each side", "m")] = 0.5,
    pier_thickness: Annotated[
        float, Param("thickness of each end pier along the span", "m", dims=(3,))
    ] = 1.0,
    friction: Annotated[
        float, Param("bearing friction coefficient", "1", needs=("girder", ("bearing",)))
    ] = 0.6,
    shear_capacity: Annotated[
        float,
        Param("bearing shear capacity beyond friction", "N/m (2D), N (3D)", needs=("girder", ("bearing",))),
    ] = 0.0,
    uplift_capacity: Annotated[
        float, Param("net uplift the bearings hold", "N/m (2D), N (3D)", needs=("girder", ("bearing",)))
    ] = 0.0,
    overturning: Annotated[
        bool,
        Param(
            "bearings in two lines under the main girders' webs (girder_width - web apart), each "
            "checked for lifting under the force's moment; false: the net uplift only",
            needs=("girder", ("bearing",)),
        ),
    ] = True,
    span: Annotated[float, Param("span (y extent)", "m", dims=(3,))] = 12.2,
    length: Annotated[float, Param("domain length", "m")] = 95.0,
) -> Scene:
    """A tsunami bore at inflow_velocity strikes a girder on its pier; bearings may give way.

    As in the seed study: the reservoir (x < reservoir_length) is held at the inflow
    velocity and refilled upstream; the last 8 m are a sink so nothing reflects back.
    The girder's main girders rest on a pier cap as wide as the deck (plus
    `pier_overhang`). In 3D there are two wall piers, one at each end of the span,
    from the ground to the soffit; a 2D section is taken between them, where the cap
    beam of height `pier_cap` is all there is and the water passes under it (a
    full-height pier would close the whole channel)."""
    if girder not in ("fixed", "free", "bearing"):
        raise SceneError(f"parameters.girder: {girder!r} is not one of fixed, free, bearing")
    _check_section(girder_width, girder_height, slab, web)
    _check_washout_layout(
        dict(
            water_depth=water_depth,
            reservoir_length=reservoir_length,
            girder_density=girder_density,
            soffit=soffit,
            pier_cap=pier_cap,
            pier_thickness=pier_thickness,
            span=span,
            length=length,
            pier_overhang=pier_overhang,
            girder_front=girder_front,
            girder_width=girder_width,
        ),
        dim,
    )
    if not inflow_velocity > 0:
        raise SceneError(
            f"parameters.inflow_velocity: {inflow_velocity:g} m/s; the bore runs along +x from the "
            "reservoir towards the girder, so it must be above 0"
        )
    _check_washout_faces_off_rows(dx, {"soffit": soffit} | ({"span": span} if dim == 3 else {}))
    t = wall_layers() * dx
    # Room for spray above the deck (less in 3D, where the side walls go up to the top).
    top = soffit + girder_height + (2.0 if dim == 2 else 1.0) * inflow_velocity**2 / (2 * 9.81) + 4.0
    y = [0.0, span] if dim == 3 else []
    section = girder_section(girder_front, soffit, girder_width, girder_height, slab, web)
    centre_x = girder_front + 0.5 * girder_width
    pier_x = [girder_front - pier_overhang, girder_front + girder_width + pier_overhang]

    def box(x0, x1, z0, z1):
        return Box(lo=[x0] + y[:1] + [z0], hi=[x1] + y[1:] + [z1])

    side = [0.5 * span] if dim == 3 else []
    y_lo = [a - t for a in y[:1]]
    y_hi = [b + t for b in y[1:]]
    walls = [
        Wall(name="ground", shape=Box(lo=[-t] + y_lo + [-t], hi=[length] + y_hi + [0.0])),
        Wall(name="back", shape=Box(lo=[-t] + y_lo + [0.0], hi=[0.0] + y_hi + [top])),
    ]
    # The girder sits on the pier top (soffit): no gap to trap water between them.
    if dim == 2:
        walls.append(Wall(name="pier", shape=Box(lo=[pier_x[0], soffit - pier_cap], hi=[pier_x[1], soffit])))
    else:
        for name, y0, y1 in (("pier_a", 0.0, pier_thickness), ("pier_b", span - pier_thickness, span)):
            walls.append(Wall(name=name, shape=Box(lo=[pier_x[0], y0, 0.0], hi=[pier_x[1], y1, soffit])))
    if dim == 3:
        walls += [
            Wall(name="side_front", shape=Box(lo=[0.0, -t, 0.0], hi=[length, 0.0, top])),
            Wall(name="side_back", shape=Box(lo=[0.0, span, 0.0], hi=[length, span + t, top])),
        ]
    velocity = [inflow_velocity] + ([0.0] if dim == 3 else []) + [0.0]
    girder_shape = Polygon(vertices=section, span=(0.0, span) if dim == 3 else None)
    bearing = Bearing(
        friction=friction,
        shear_capacity=shear_capacity,
        uplift_capacity=uplift_capacity,
        spacing=girder_width - web if overturning else None,
    )
    mid = soffit + 0.5 * girder_height
    return Scene(
        name="bridge_washout",
        dim=dim,
        domain=Domain(
            lo=[-t] + [a - t for a in y[:1]] + [-t],
            hi=[length] + [b + t for b in y[1:]] + [top],
            open_top=True,
        ),
        t_end=3.0,
        blocks=[
            FluidBlock(
                name="reservoir", shape=box(0.0, reservoir_length, 0.0, water_depth), velocity=velocity
            )
        ],
        walls=walls,
        bodies=[
            Body(
                name="girder",
                shape=girder_shape,
                density=girder_density,
                motion=girder,
                bearing=bearing if girder == "bearing" else None,
            )
        ],
        effects=_water_effects()
        + [
            {"kind": "shifting"},
            {
                "kind": "inflow",
                "zone": box(0.0, reservoir_length, 0.0, water_depth + 2.0 * dx).model_dump(),
                "velocity": velocity,
                "water_level": water_depth,
            },
            {"kind": "outflow", "zone": box(length - 8.0, length, 0.0, top).model_dump()},
        ],
        numerics=Numerics(dx=dx),
        gauges=[
            Gauge(name="upstream", x=[0.8 * reservoir_length] + side),
            Gauge(name="before_bridge", x=[girder_front - 2.0] + side),
            Gauge(name="bridge", x=[centre_x] + side),
        ],
        probes=[
            Probe(name="front_face", x=[girder_front - 0.5 * dx] + side + [mid]),
            # Under the girder: in 3D the soffit between the piers; in 2D the cap beam is
            # under the whole girder, so the water there meets the cap's underside.
            (
                Probe(name="soffit", x=[girder_front + 0.5 * web] + side + [soffit - 0.5 * dx])
                if dim == 3
                else Probe(name="cap_underside", x=[centre_x, soffit - pier_cap - 0.5 * dx])
            ),
            Probe(name="deck_top", x=[centre_x] + side + [soffit + girder_height + 0.5 * dx]),
            Probe(name="rear_face", x=[girder_front + girder_width + 0.5 * dx] + side + [mid]),
        ],
    )


PRESETS: typing.Mapping[str, Callable[..., Scene]] = MappingProxyType(
    {
        "hydrostatic_tank": hydrostatic_tank,
        "dam_break": dam_break,
        "taylor_green": taylor_green,
        "poiseuille": poiseuille,
        "floating_box": floating_box,
        "water_entry": water_entry,
        "bridge_washout": bridge_washout,
    }
)


# --- parameters ------------------------------------------------------------------


def preset_parameters(name: str) -> list[ParamSpec]:
    """The preset's own parameters (dx first), then the common ones."""
    builder = _builder(name)
    hints = typing.get_type_hints(builder, include_extras=True)
    specs = []
    for pname, param in inspect.signature(builder).parameters.items():
        hint = hints[pname]
        base = typing.get_args(hint)[0] if typing.get_origin(hint) is Annotated else hint
        meta = next((m for m in getattr(hint, "__metadata__", ()) if isinstance(m, Param)), Param(""))
        specs.append(
            ParamSpec(pname, base, param.default, meta.description, meta.units, meta.dims, meta.needs)
        )
    return specs + list(COMMON_PARAMETERS.values())


def _dim_of(specs: dict, params: dict) -> int | None:
    """The dimension `params` choose (their `dim`, else the preset's default); None for
    a preset without one, or a `dim` that is not 2 or 3 (left to the builder to refuse)."""
    if "dim" not in specs:
        return None
    dim = params.get("dim", specs["dim"].default)
    if isinstance(dim, str):
        try:
            dim = int(dim.strip())
        except ValueError:
            return None
    if not isinstance(dim, int) or isinstance(dim, bool) or dim not in ALL_DIMS:
        return None
    return dim


def not_shaping(
    name: str, key: str, params: dict, specs: dict[str, ParamSpec] | None = None
) -> tuple[str, str] | None:
    """Why parameter `key` shapes nothing in the scene `params` make, as (the parameter
    that decides it, a sentence naming both), or None where it does: a 3D span given to
    a 2D section, a bearing's friction given to a fixed girder. Values as given or
    coerced. `specs` ({name: ParamSpec} of the preset) saves reading its signature again
    (about 1 ms) when a caller asks for several keys."""
    specs = _specs(name) if specs is None else specs
    spec = specs.get(key)
    if spec is None:
        return None
    dim = _dim_of(specs, params)
    if dim is not None and dim not in spec.dims:
        shapes = " or ".join(f"{d}D" for d in spec.dims)
        return "dim", (
            f"shapes only the {shapes} scenes of preset {name!r}, and this one is {dim}D (dim = {dim}): "
            f"leave {key} out, or set dim = {spec.dims[0]}"
        )
    if spec.needs is not None:
        other, wanted = spec.needs
        value = params.get(other, specs[other].default)
        if isinstance(value, str):
            value = value.strip()
        if value not in wanted:
            choices = " or ".join(f"{other} = {w}" for w in wanted)
            return other, (
                f"shapes only the scenes of preset {name!r} with {choices}, and this one has "
                f"{other} = {value}: leave {key} out, or set {choices}"
            )
    return None


def applies_note(spec: ParamSpec) -> str:
    """What a parameter's description ends with where it shapes only some scenes:
    " (only with dim = 3)", " (only with girder = bearing)"."""
    notes = []
    if spec.dims != ALL_DIMS:
        notes.append(f"dim = {' or '.join(map(str, spec.dims))}")
    if spec.needs is not None:
        notes.append(" or ".join(f"{spec.needs[0]} = {value}" for value in spec.needs[1]))
    return f" (only with {', '.join(notes)})" if notes else ""


def _specs(name: str) -> dict[str, ParamSpec]:
    return {s.name: s for s in preset_parameters(name)}


def inapplicable(name: str, params: dict) -> list[str]:
    """The parameters of `params` that shape nothing in the scene they make (not_shaping)."""
    specs = _specs(name)
    return [key for key in params if not_shaping(name, key, params, specs) is not None]


def case_parameters(name: str, common: dict, own: dict) -> tuple[dict, list[str]]:
    """One sweep case's parameters, `common | own`, less the common ones that shape nothing
    in the scene the case's own values make (a sweep over dim with a 3D span for its 3D
    cases, over girder with a friction for its bearing cases), and the names so left
    out. A common parameter is left out only where the case itself sets what decides
    it; elsewhere it stays, to be refused as a single run would be."""
    merged = common | own
    if name not in PRESETS:
        return merged, []
    left_out, specs = [], _specs(name)
    for key in common:
        if key in own:
            continue
        why = not_shaping(name, key, merged, specs)
        if why is not None and why[0] in own:
            left_out.append(key)
    return {k: v for k, v in merged.items() if k not in left_out}, left_out


def _builder(name: str) -> Callable[..., Scene]:
    if name not in PRESETS:
        raise SceneError(f"preset: unknown preset {name!r}; choose from {', '.join(PRESETS)}")
    return PRESETS[name]


def _coerce(name: str, kind: type, value: object) -> object:
    """A parameter value of the declared type, from a string (command line) or a value."""
    if isinstance(value, str):
        text = value.strip()
        if text.lower() in ("none", "null", ""):
            value = None
        else:
            try:
                if kind is bool:
                    if text.lower() in ("1", "true", "yes", "on"):
                        return True
                    if text.lower() in ("0", "false", "no", "off"):
                        return False
                    raise ValueError(text)
                return kind(text)
            except ValueError:
                accepted = " (true or false)" if kind is bool else ""
                raise SceneError(
                    f"parameters.{name}: {value!r} is not a valid {kind.__name__}{accepted}"
                ) from None
    if value is None:
        if name in COMMON_PARAMETERS:
            return None
        raise SceneError(f"parameters.{name}: needs a {kind.__name__} value, not none")
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if kind is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if kind is bool and isinstance(value, bool):
        return value
    if kind is str and isinstance(value, str):
        return value
    raise SceneError(f"parameters.{name}: {value!r} is not a valid {kind.__name__}")


def typed_parameters(name: str, values: dict) -> dict:
    """`values` (strings from a command line, or values) as the preset's declared types,
    for records such as a sweep's sweep.json; names it does not know are left as given."""
    specs = _specs(name)
    return {k: _coerce(k, specs[k].type, v) if k in specs else v for k, v in values.items()}


def build_preset(name: str, **params: object) -> Scene:
    """Build a preset's scene from keyword parameters (strings are converted). A scene the
    values cannot make is refused at the parameter given that makes it fail (_blamed)."""
    try:
        return _build_preset(name, params)
    except SceneError as exc:
        raise _blamed(name, params, exc) from None


def _blamed(name: str, params: dict, exc: SceneError) -> SceneError:
    """The refusal `exc` of preset `name` built from `params`, named at the parameter the
    user gave that it comes from where its own field is not one: a scene field (a block
    outside the domain), a model's (a box's density) or a parameter left at its default
    (pier_cap against the soffit given). The culprits are the parameters given without
    which, at the preset's default, the scene builds; where none alone is (two values
    each too large), the refusal stays as it was."""
    field = str(exc).partition(": ")[0]
    if field.removeprefix("parameters.") in params:
        return exc
    culprits = []
    for key in params:
        try:
            _build_preset(name, {k: v for k, v in params.items() if k != key})
        except SceneError:
            continue
        culprits.append(key)
    if not culprits:
        return exc
    given = " and ".join(f"{key} = {params[key]}" for key in culprits)
    reason = str(exc).removeprefix(f"parameters: preset {name} cannot be built from these values: ")
    default = "its default" if len(culprits) == 1 else "the default of any one of them"
    return SceneError(
        f"parameters.{culprits[0]}: preset {name} cannot be built with {given} "
        f"(it builds with {default}): {reason}"
    )


def _build_preset(name: str, params: dict) -> Scene:
    builder = _builder(name)
    specs = _specs(name)
    unknown = [k for k in params if k not in specs]
    if unknown:
        raise SceneError(
            f"parameters.{unknown[0]}: unknown parameter for preset {name!r}; it accepts {', '.join(specs)}"
        )
    values = {k: _coerce(k, specs[k].type, v) for k, v in params.items()}
    for key, value in values.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise SceneError(f"parameters.{key}: must be a finite number, not {value}")
    if "dx" in values and values["dx"] is not None and not values["dx"] > 0:
        raise SceneError(f"parameters.dx: particle spacing must be > 0 m, not {values['dx']}")
    if values.get("dt") is not None and values.get("cfl") is not None:
        raise SceneError(
            f"parameters.cfl: sets the adaptive time step, which the fixed dt = {values['dt']} s replaces: "
            "give dt or cfl, not both"
        )
    for key in values:
        why = not_shaping(name, key, values, specs)
        if why is not None:
            raise SceneError(f"parameters.{key}: {why[1]}")
    own = {k: v for k, v in values.items() if k not in COMMON_PARAMETERS}
    try:
        scene = builder(**own)
    except SceneError:
        raise
    except ArithmeticError:
        raise SceneError(
            f"parameters: the values given are too large or too small to build preset {name!r} "
            "(a computation from them overflowed)"
        ) from None
    except Exception as exc:
        from .scene import format_validation_error

        # A model the preset builds refused a value at a field named as the parameter it
        # came from (a bearing's friction): name the parameter the user gave.
        errors = exc.errors() if hasattr(exc, "errors") else []
        last = str(errors[0]["loc"][-1]) if errors and errors[0].get("loc") else None
        if last in own:
            reason = str(errors[0].get("msg", "")).removeprefix("Value error, ")
            raise SceneError(f"parameters.{last}: {reason}, not {own[last]!r} (preset {name})") from None
        raise SceneError(
            f"parameters: preset {name} cannot be built from these values: {format_validation_error(exc)}"
        ) from None
    data = scene.model_dump()
    for key in _NUMERICS_KEYS:
        if key in values:
            data["numerics"][key] = values[key]
    for key in _OUTPUT_KEYS:
        if key in values:
            data["output"][key] = values[key]
    if values.get("t_end") is not None:  # none: the preset's own
        data["t_end"] = values["t_end"]
    try:
        return load_scene(data)
    except SceneError as exc:
        raise _as_parameter(exc, values) from None


def _as_parameter(exc: SceneError, values: dict) -> SceneError:
    """A common parameter refused at the scene field it sets (numerics.dt, output.*,
    t_end), renamed as the parameter the user gave (parameters.dt)."""
    field, _, reason = str(exc).partition(": ")
    for key in values:
        if field in (key, f"numerics.{key}", f"output.{key}"):
            return SceneError(f"parameters.{key}: {reason}, not {values[key]!r}")
    return exc
