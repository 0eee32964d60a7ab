"""Hydrostatic tank against p = rho0 g (H - z) (analytic), over 2000 steps.

Tolerances: pressure within 3% of rho0 g H below the top three layers; the
fastest particle below 0.5% of sqrt(g H); density error below 3% at every step.
Run at cfl = 0.1 (dt about 1.1 ms): see docs/validation.md for the slow growth of
surface-corner motions that appears after about 4.5 s of simulated time.
"""

import math

import numpy as np
import pytest

from engine import build_preset, run

RHO0, G, H, DX = 1000.0, 9.81, 0.6, 0.02
STEPS = 2000


@pytest.fixture(scope="module")
def settled():
    scene = build_preset("hydrostatic_tank", dx=DX, depth=H, t_end=100.0, cfl=0.1)
    summary = run(scene, max_steps=STEPS)
    return summary


def test_runs_the_steps(settled):
    assert settled.status == "complete", settled.error
    assert settled.steps == STEPS


def test_pressure_is_hydrostatic(settled):
    state = settled.state
    fluid = state.fluid
    z = state.x[fluid, -1]
    p = state.p[fluid]
    deep = z < H - 3 * DX
    exact = RHO0 * G * (H - z[deep])
    error = np.abs(p[deep] - exact).max() / (RHO0 * G * H)
    assert error < 0.03, f"max pressure error {error:.4f} of rho0 g H"


def test_particles_stay_at_rest(settled):
    speed = settled.history["diagnostics/max_speed"]
    assert speed.max() < 0.005 * math.sqrt(G * H), f"max speed {speed.max():.3g} m/s"


def test_density_error_bounded(settled):
    density_error = settled.history["diagnostics/density_error"]
    assert density_error.max() < 0.03, f"density error reached {density_error.max():.4f}"
