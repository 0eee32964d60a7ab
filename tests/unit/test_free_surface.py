"""The free-surface conditions that keep the surface particles as unknowns
(engine/free_surface.py): their lattice constants, and still water at rest under them."""

import math

import numpy as np
import pytest

from engine import build_preset, load_scene, run
from engine.free_surface import full_support_coefficient, full_support_moment, surface_profile
from engine.kernels import Kernel


def test_lattice_profile_and_constants():
    dx = 0.02
    kernel = Kernel("wendland_c2", 2, 1.3 * dx)
    sigma, depth = surface_profile(kernel, dx, 2)
    assert sigma == pytest.approx([0.7856, 0.9951, 1.0], abs=1e-4)
    assert depth == pytest.approx([0.5 * dx, 1.5 * dx, kernel.support])
    assert full_support_coefficient(kernel, dx, 2) * dx**2 == pytest.approx(2.6599, abs=1e-4)
    assert full_support_moment(kernel, dx, 2) == pytest.approx(0.9739, abs=1e-4)


@pytest.mark.parametrize("condition", ["ghost"])
def test_still_tank_stays_at_rest_with_p_zero_at_the_surface(condition):
    scene = build_preset("hydrostatic_tank", dx=0.05, depth=0.6, t_end=100.0, cfl=0.1)
    data = scene.model_dump()
    data["numerics"]["free_surface_condition"] = condition
    summary = run(load_scene(data), max_steps=300)
    assert summary.status == "complete", summary.error
    state = summary.state
    z, p = state.x[state.fluid, -1], state.p[state.fluid]
    # p = 0 at the surface H, not at the top row (the default's), everywhere to round-off
    assert np.abs(p - 1000.0 * 9.81 * (0.6 - z)).max() < 1e-6 * 1000.0 * 9.81 * 0.6
    assert summary.history["diagnostics/max_speed"].max() < 1e-6 * math.sqrt(9.81 * 0.6)
