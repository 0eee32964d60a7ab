"""Taylor-Green vortex (periodic, L = U = 1, Re = 100) against the analytic decay
E(t)/E(0) = exp(2 b t), b = -8 pi^2 nu/L^2.

Target: within 20% at every recorded time at dx = 1/32. Measured 8.6% (8.3% at 1/64),
with the kernel-corrected divergence in the PPE source; with the plain divergence it was
23% (63% at 1/64): around the stagnation points the particles are stretched one way and
squeezed the other, the plain divergence reads the solenoidal strain as a divergence,
and the projection that removes it puts energy in (docs/validation.md).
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


def test_energy_decays_as_analytic(vortex):
    t = vortex["time"]
    energy = vortex["diagnostics/kinetic_energy"]
    exact = taylor_green_energy_ratio(t, nu=0.01, length=1.0)
    relative = np.abs(energy / energy[0] - exact) / exact
    assert relative.max() < 0.20, f"max relative energy error {relative.max():.3f}"


def test_energy_decreases_overall(vortex):
    energy = vortex["diagnostics/kinetic_energy"]
    assert energy[-1] < 0.7 * energy[0]


def test_vortex_at_alpha_1_does_not_gain_energy():
    """The closed periodic box at the strongest density correction (alpha = 1, dx 1/32,
    ppe_rtol 1e-6) keeps decaying: its kinetic energy never exceeds 1.5 times its start.
    The density term's pressure is one V-cycle of the solver's hierarchy; with
    forward-then-backward sweeps (CG's preconditioner) as that operator the energy went to
    1000 times its start here (1.4 at ppe_rtol 1e-7), and with coarse operators recomputed
    for this pinned (pure Neumann) system to 262 times at dx 1/64; with symmetric sweeps
    over a hierarchy set up for it, at most 1.00 here and 1.07 at 1e-7."""
    summary = run(build_preset("taylor_green", dx=1 / 32, alpha=1.0, ppe_rtol=1e-6))
    assert summary.status == "complete", summary.error
    energy = np.asarray(summary.history["diagnostics/kinetic_energy"])
    ratio = energy.max() / energy[0]
    assert ratio <= 1.5, f"kinetic energy reached {ratio:.3g} of its start"
    assert energy[-1] < energy[0]


def test_vortex_at_alpha_1_and_dx_1_64_decays_as_analytic():
    """At alpha = 1 and dx 1/64 the vortex ran away near t = 0.15 s (820 times its kinetic
    energy by 0.157 s, later stopped there by the runaway guard) while CG started each
    step from the last whole pressure, whose density part the main system's solution
    does not hold. Started from the pressure less that part, it decays within the same 20%
    of the analytic decay as at the default alpha (10.4% measured; at ppe_rtol 1e-5 and
    1e-6 it completes too, and at 1e-4, with 0.18 of its energy left at t = 0.5 s against
    0.45)."""
    summary = run(build_preset("taylor_green", dx=1 / 64, alpha=1.0))
    assert summary.status == "complete", summary.error
    t = summary.history["time"]
    energy = summary.history["diagnostics/kinetic_energy"]
    exact = taylor_green_energy_ratio(t, nu=0.01, length=1.0)
    relative = np.abs(energy / energy[0] - exact) / exact
    assert relative.max() < 0.20, f"max relative energy error {relative.max():.3f}"
