"""Optional physics, one module per effect.

An effect is built from its scene entry and declares the stage it runs in:
`predict` effects add their acceleration to u* before the pressure solve;
`after_correct` effects act on the projected velocities (rigid bodies);
`after_move` effects act after the particles have moved (shifting, then the
effects that add or remove particles: inflow, outflow). The rigid-body stage, and
after the water's move the body guard that puts back water that entered a body, are
part of every scene that has bodies. An effect
may also bound the time step (`dt_limit`). The step calls only the effects a
scene lists; an absent effect is never called and costs nothing.
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from ..scene import Scene
from .bodies import BodyWaterGuard, RigidBodies
from .body_force import BodyForceEffect
from .gravity import GravityEffect
from .inflow import InflowEffect
from .outflow import OutflowEffect
from .shifting import ShiftingEffect
from .viscosity import ViscosityEffect


class EffectImpl(Protocol):
    name: str
    stage: str  # "predict" or "after_move"

    def __call__(self, ctx) -> None: ...

    def dt_limit(self, state) -> float: ...


REGISTRY: dict[str, Callable[..., EffectImpl]] = {
    "gravity": GravityEffect,
    "viscosity": ViscosityEffect,
    "body_force": BodyForceEffect,
    "shifting": ShiftingEffect,
    "inflow": InflowEffect,
    "outflow": OutflowEffect,
}

STAGES = ("predict", "after_correct", "after_move")


def build_effects(scene: Scene) -> list[EffectImpl]:
    """The effect implementations a scene calls for, in the order it lists them."""
    num = scene.numerics
    h = num.h_factor * num.dx
    g = next((config.g for config in scene.effects if config.kind == "gravity"), 0.0)
    effects = [
        REGISTRY[config.kind](config, dim=scene.dim, h=h, cfl=num.cfl, dx=num.dx, rho0=scene.fluid.rho0, g=g)
        for config in scene.effects
    ]
    if scene.bodies:
        gravity = np.zeros(scene.dim)
        for effect in effects:
            gravity += getattr(effect, "wall_acceleration", np.zeros(scene.dim))
        bodies = RigidBodies(scene, gravity)
        effects += [bodies, BodyWaterGuard(bodies)]
    return effects
