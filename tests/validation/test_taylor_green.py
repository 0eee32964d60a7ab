"""Taylor-Green vortex (periodic, L = U = 1, Re = 100) against the analytic decay
E(t)/E(0) = exp(2 b t), b = -8 pi^2 nu/L^2.

Target: within 20% at every recorded time at dx = 1/32. Not met (measured 23%:
the lattice start reorganises into a transient that first slows, then speeds up
the decay); kept as a strict expected failure; see docs/validation.md.
"""

import numpy as np
import pytest

from engine import build_preset, run
from engine.validation import taylor_green_energy_ratio


@pytest.fixture(scope="module")
def vortex():
    summary = run(build_preset("taylor_green", dx=1.0 / 32))
    assert summary.status == "complete", summary.error
    return summary.history


@pytest.mark.xfail(strict=True, reason="measured 23% at dx = 1/32")
def test_energy_decays_as_analytic(vortex):
    t = vortex["time"]
    energy = vortex["diagnostics/kinetic_energy"]
    exact = taylor_green_energy_ratio(t, nu=0.01, length=1.0)
    relative = np.abs(energy / energy[0] - exact) / exact
    assert relative.max() < 0.20, f"max relative energy error {relative.max():.3f}"


def test_energy_decreases_overall(vortex):
    energy = vortex["diagnostics/kinetic_energy"]
    assert energy[-1] < 0.7 * energy[0]
