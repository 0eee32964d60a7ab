"""The grid convergence study of three spacings (engine/convergence.py) against the
worked example of Celik et al. (2008) and against exact power laws."""

from __future__ import annotations

import pytest

from engine.convergence import grid_convergence


def test_the_worked_example_of_celik_et_al_2008():
    """Celik et al. (2008), J. Fluids Eng. 130, 078001, Table 1, its first column: r21 = 1.5,
    r32 = 1.333, phi = 6.063, 5.972, 5.863 give p = 1.53, phi_ext = 6.1685 and GCI_fine =
    2.2% (the table's rounding)."""
    study = grid_convergence([1.0, 1.5, 2.0], [6.063, 5.972, 5.863])
    assert study.behaviour == "monotone" and study.in_asymptotic_range
    assert study.order == pytest.approx(1.53, abs=0.005)
    assert study.extrapolated == pytest.approx(6.1685, abs=5e-4)
    assert study.gci_fine == pytest.approx(0.022, abs=5e-4)


@pytest.mark.parametrize(
    ("spacings", "order"), [((0.25, 0.5, 1.0), 2.0), ((0.25, 0.5, 1.0), 1.0), ((1.0, 1.5, 3.0), 1.5)]
)
def test_an_exact_power_law_gives_its_order_and_limit(spacings, order):
    """f = 100 + 40 h^p: the observed order is p and the extrapolation 100, also for
    spacings in an uneven ratio (the iteration of Celik et al.'s eq. 3)."""
    values = [100.0 + 40.0 * h**order for h in spacings]
    study = grid_convergence(list(reversed(spacings)), list(reversed(values)))  # any order
    assert study.spacings == spacings
    assert study.order == pytest.approx(order, rel=1e-8)
    assert study.extrapolated == pytest.approx(100.0, rel=1e-10)
    r21 = spacings[1] / spacings[0]
    expected_gci = 1.25 * abs((values[1] - values[0]) / values[0]) / (r21**order - 1.0)
    assert study.gci_fine == pytest.approx(expected_gci, rel=1e-8)


def test_oscillating_diverging_and_unchanged_figures_get_no_gci():
    oscillating = grid_convergence([0.25, 0.5, 1.0], [110.0, 95.0, 120.0])
    assert oscillating.behaviour == "oscillating" and oscillating.gci_fine is None
    assert oscillating.spread == pytest.approx(25.0 / 110.0)
    assert "oscillates" in oscillating.describe("force", 1e3, "kN/m")

    diverging = grid_convergence([0.25, 0.5, 1.0], [130.0, 110.0, 100.0])  # 20 then 10: growing
    assert diverging.behaviour == "diverging" and diverging.gci_fine is None and diverging.order is None

    unchanged = grid_convergence([0.25, 0.5, 1.0], [5.0, 5.0, 4.0])
    assert unchanged.behaviour == "unchanged" and unchanged.gci_fine == 0.0


def test_an_implausible_order_is_said_to_be_outside_the_asymptotic_range():
    # differences 10 then 0.1: order log2(100) = 6.6, chance agreement of the two finest
    study = grid_convergence([0.25, 0.5, 1.0], [100.0, 100.1, 110.1])
    assert study.behaviour == "monotone" and study.order == pytest.approx(6.64, abs=0.01)
    assert not study.in_asymptotic_range and "not yet in the asymptotic range" in study.describe("f")


@pytest.mark.parametrize(
    ("spacings", "values", "words"),
    [
        ([0.5, 1.0], [1.0, 2.0], "three spacings"),
        ([0.5, 0.5, 1.0], [1.0, 2.0, 3.0], "distinct"),
        ([0.25, 0.5, 1.0], [1.0, float("nan"), 3.0], "finite"),
    ],
)
def test_bad_input_is_refused_saying_why(spacings, values, words):
    with pytest.raises(ValueError, match=words):
        grid_convergence(spacings, values)
