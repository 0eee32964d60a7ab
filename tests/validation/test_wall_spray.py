"""Water on a vertical wall face, in the air, falls at g: a frictionless wall exerts no
force along itself (docs/validation.md, "Method choices": walls).

Scene: the hydrostatic tank (dx = 0.02 m, 0.6 m wide) with its water lowered to 0.1 m
and a blob of water at rest on the inside face of its right wall, 0.3 m up. Tolerance:
the blob's mean vertical velocity after 0.15 s within 1% of the free fall's (measured:
0.07% for blobs of 1 x 2 to 3 x 6 particles, and for two particles pressed onto the
face). With the whole hydrostatic offset in the wall ghosts, as if a column of water
stood below the blob, the wall held it up: it fell at 0.51 g (1 x 2) to 0.89 g (3 x 6),
and the two particles on the face, whose kernel sum the wall lifts above the free-surface
threshold, were pinned with a hydrostatic pressure and hung still.
"""

import numpy as np
import pytest

from engine import build_preset, load_scene
from engine.effects import build_effects
from engine.run import _start
from engine.step import Stepper

DX, G, T = 0.02, 9.81, 0.15


def _fall(nx, nz, on_face=False):
    data = build_preset("hydrostatic_tank", dx=DX, width=0.6, depth=0.3, t_end=T).model_dump()
    data["blocks"][0]["shape"]["hi"][-1] = 0.1
    blob = {"kind": "box", "lo": [0.6 - nx * DX, 0.3], "hi": [0.6, 0.3 + nz * DX]}
    data["blocks"].append({"name": "blob", "shape": blob})
    scene = load_scene(data)
    state = _start(scene)
    stepper = Stepper(scene, build_effects(scene))
    blob = np.flatnonzero(state.fluid & (state.group == 1))
    if on_face:
        # Where the wall guard leaves a particle that reached the wall: on its face, where
        # the wall's share of the kernel sum hides the free surface.
        state.x[blob, 0] = 0.6 - 1e-3 * DX
    while state.t < T * (1.0 - 1e-12):
        ctx = stepper.advance(state, stepper.choose_dt(state, T))
    return float(state.u[blob, -1].mean()), state.t, state.free_surface[blob], ctx


@pytest.mark.parametrize("nx, nz", [(1, 2), (2, 4), (3, 6)])
def test_a_blob_on_a_wall_face_falls_freely(nx, nz):
    w, t, _, _ = _fall(nx, nz)
    assert w == pytest.approx(-G * t, rel=0.01)


def test_two_particles_pressed_onto_the_face_fall_freely():
    w, t, surface, _ = _fall(1, 2, on_face=True)
    assert w == pytest.approx(-G * t, rel=0.01)
    assert surface.all()  # held at p = 0: their free surface is hidden by the wall
