"""Hydrostatic tank in 3D (coarse: H/dx = 12, 300 steps) against p = rho0 g (H_s - z),
with H_s = H - dx/2, the height of the top particle row where the free-surface
condition p = 0 is applied. Tolerance 2% of rho0 g H; particles at rest within 0.5%
of sqrt(g H); density error below 3%.
"""

import math

import numpy as np

from engine import build_preset, run

H, DX, G = 0.6, 0.05, 9.81


def test_hydrostatic_tank_3d():
    scene = build_preset("hydrostatic_tank", dim=3, dx=DX, width=0.4, depth=H, t_end=100.0, cfl=0.1)
    summary = run(scene, max_steps=300)
    assert summary.status == "complete", summary.error
    state = summary.state
    fluid = state.fluid
    z, p = state.x[fluid, -1], state.p[fluid]
    deep = z < H - 3 * DX
    error = np.abs(p[deep] - 1000.0 * G * (H - 0.5 * DX - z[deep])).max() / (1000.0 * G * H)
    assert error < 0.02, f"pressure error {error:.4f} of rho0 g H"
    assert summary.history["diagnostics/max_speed"].max() < 0.005 * math.sqrt(G * H)
    assert summary.history["diagnostics/density_error"].max() < 0.03
