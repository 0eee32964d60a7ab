"""Optional physics, one module per effect.

An effect is built from its scene entry and declares the stage it runs in:
`predict` effects add their acceleration to u* before the pressure solve;
`after_move` effects act on positions after the particles have moved. An effect
may also bound the time step (`dt_limit`). The step calls only the effects a
scene lists; an absent effect is never called and costs nothing.
"""

from __future__ import annotations

from typing import Callable, Protocol

from ..scene import Scene
from .body_force import BodyForceEffect
from .gravity import GravityEffect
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
}

STAGES = ("predict", "after_move")


def build_effects(scene: Scene) -> list[EffectImpl]:
    """The effect implementations a scene calls for, in the order it lists them."""
    num = scene.numerics
    h = num.h_factor * num.dx
    return [REGISTRY[config.kind](config, dim=scene.dim, h=h, cfl=num.cfl) for config in scene.effects]
