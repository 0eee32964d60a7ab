"""Kernels: normalisation, monotonicity, derivative consistency, compact support."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from engine.kernels import KERNEL_NAMES, Kernel

CASES = [(name, dim) for name in ("wendland_c2", "cubic_spline") for dim in (2, 3)]
H_VALUES = (0.013, 1.0, 2.7)


def _scalar_w(kernel: Kernel):
    return lambda r: float(kernel.w(np.array([r]))[0])


@pytest.mark.parametrize("h", H_VALUES)
@pytest.mark.parametrize("name,dim", CASES)
def test_kernel_integrates_to_one(name, dim, h):
    kernel = Kernel(name, dim, h)
    w = _scalar_w(kernel)
    if dim == 2:
        integrand = lambda r: 2.0 * np.pi * r * w(r)  # noqa: E731
    else:
        integrand = lambda r: 4.0 * np.pi * r * r * w(r)  # noqa: E731
    # Split at q = 1 where the cubic spline changes polynomial piece.
    total = 0.0
    for a, b in ((0.0, h), (h, 2.0 * h)):
        value, _err = quad(integrand, a, b, epsabs=1e-13, epsrel=1e-13, limit=200)
        total += value
    assert total == pytest.approx(1.0, abs=1e-8)


@pytest.mark.parametrize("name,dim", CASES)
def test_support_is_two_h(name, dim):
    h = 0.37
    kernel = Kernel(name, dim, h)
    assert kernel.support == pytest.approx(2.0 * h)
    r = np.linspace(2.0 * h, 10.0 * h, 200)
    w, dwdr = kernel.w_and_dwdr(r)
    np.testing.assert_array_equal(w, 0.0)
    np.testing.assert_array_equal(dwdr, 0.0)
    np.testing.assert_array_equal(kernel.w(r), 0.0)
    # ... but positive just inside the support.
    assert kernel.w(np.array([2.0 * h * (1 - 1e-3)]))[0] > 0.0


@pytest.mark.parametrize("name,dim", CASES)
def test_derivative_non_positive_and_matches_finite_difference(name, dim):
    h = 0.5
    kernel = Kernel(name, dim, h)
    r = np.linspace(1e-4, 2.0 * h - 1e-4, 997)
    w, dwdr = kernel.w_and_dwdr(r)
    assert np.all(dwdr <= 0.0)
    assert np.all(dwdr[(r > 1e-2) & (r < 2.0 * h - 1e-2)] < 0.0)
    np.testing.assert_allclose(w, kernel.w(r), rtol=0, atol=0)
    # W is non-increasing.
    assert np.all(np.diff(w) <= 0.0)
    # Central finite difference of W (both kernels are at least C1).
    eps = 1e-6 * h
    fd = (kernel.w(r + eps) - kernel.w(r - eps)) / (2.0 * eps)
    scale = np.abs(dwdr).max()
    np.testing.assert_allclose(dwdr, fd, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("name,dim", CASES)
def test_w0_and_scaling_with_h(name, dim):
    """W(0) is the normalisation constant over h^dim; W(r; h) = W(r/h; 1)/h^dim."""
    sigma = {
        ("wendland_c2", 2): 7.0 / (4.0 * np.pi),
        ("wendland_c2", 3): 21.0 / (16.0 * np.pi),
        ("cubic_spline", 2): 10.0 / (7.0 * np.pi),
        ("cubic_spline", 3): 1.0 / np.pi,
    }[(name, dim)]
    h = 0.2
    kernel = Kernel(name, dim, h)
    assert kernel.w0() == pytest.approx(sigma / h**dim, rel=1e-14)
    unit = Kernel(name, dim, 1.0)
    q = np.linspace(0.0, 2.5, 51)
    np.testing.assert_allclose(kernel.w(q * h), unit.w(q) / h**dim, rtol=1e-12, atol=0)


def test_known_names():
    assert set(KERNEL_NAMES) == {"wendland_c2", "cubic_spline"}


@pytest.mark.parametrize("name", ["gaussian", "", "Wendland_C2"])
def test_unknown_name_rejected(name):
    with pytest.raises(ValueError, match="unknown kernel"):
        Kernel(name, 2, 1.0)


@pytest.mark.parametrize("dim", [0, 1, 4])
def test_bad_dimension_rejected(dim):
    with pytest.raises(ValueError, match="dimension"):
        Kernel("wendland_c2", dim, 1.0)
