"""Start-up plane Poiseuille flow against the series solution (Morris et al. 1997, eq. 21),
plates L = 1 mm apart, nu = 1e-6 m^2/s, F = 1e-4 m/s^2 (u_max = F L^2/(8 nu) = 12.5 um/s).

Tolerance: RMS velocity error within 5% of the analytic maximum at t = 0.1 s and
0.5 s (measured 1.6% and 3.2% at dx = L/20).
"""

import numpy as np
import pytest

from engine import build_preset, run
from engine.validation import poiseuille_velocity

GAP, NU, FORCE = 1.0e-3, 1.0e-6, 1.0e-4


@pytest.mark.parametrize("t_end", [0.1, 0.5])
def test_profile_matches_series(t_end):
    summary = run(build_preset("poiseuille", t_end=t_end))
    assert summary.status == "complete", summary.error
    state = summary.state
    fluid = state.fluid
    z, u = state.x[fluid, -1], state.u[fluid, 0]
    exact = poiseuille_velocity(z, summary.t, GAP, NU, FORCE)
    rms = np.sqrt(np.mean((u - exact) ** 2)) / exact.max()
    assert rms < 0.05, f"RMS error {rms:.4f} of u_max at t = {t_end} s"
    assert np.abs(state.u[fluid, 1]).max() < 0.05 * exact.max()
