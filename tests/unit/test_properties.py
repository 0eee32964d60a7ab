"""Properties that must hold for any input (Hypothesis): operators exact on linear fields
for any particle arrangement, and the PPE matrix symmetric and positive definite
(the system is -L p = -rhs with L the SPH Laplacian, so -L has a positive diagonal,
non-positive off-diagonals and positive eigenvalues once a Dirichlet row anchors it).
Pair search against brute force and the momentum of the rigid projection are checked
the same way in test_neighbours.py and test_rigid.py."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.geometry import lattice
from engine.kernels import Kernel
from engine.neighbours import find_pairs
from engine.operators import (
    divergence,
    gradient,
    gradient_correction,
    laplacian,
    laplacian_coefficients,
    pair_kernel,
)
from engine.pressure import assemble_ppe

DX = 0.05


@st.composite
def clouds(draw):
    """A jittered lattice with uneven volumes, 2D or 3D."""
    dim = draw(st.sampled_from([2, 3]))
    side = draw(st.integers(8, 14)) if dim == 2 else draw(st.integers(6, 8))
    seed = draw(st.integers(0, 2**31 - 1))
    jitter = draw(st.floats(0.0, 0.3))
    kernel_name = draw(st.sampled_from(["wendland_c2", "cubic_spline"]))
    rng = np.random.default_rng(seed)
    x = lattice(np.zeros(dim), np.full(dim, side * DX), DX)
    x = x + rng.uniform(-jitter, jitter, size=x.shape) * DX
    volume = DX**dim * rng.uniform(0.8, 1.2, size=x.shape[0])
    kernel = Kernel(kernel_name, dim, 1.3 * DX)
    pk = pair_kernel(find_pairs(x, kernel.support), kernel)
    slope = np.asarray(draw(st.lists(st.floats(-10, 10), min_size=dim, max_size=dim)))
    offset = draw(st.floats(-100, 100))
    return x, volume, pk, slope, offset


@settings(max_examples=30, deadline=None)
@given(clouds())
def test_corrected_gradient_of_any_linear_field_is_exact(cloud):
    x, volume, pk, slope, offset = cloud
    C = gradient_correction(pk, volume)
    corrected = ~np.all(C == np.eye(x.shape[1]), axis=(1, 2))  # isolated corners fall back to identity
    g = np.einsum("nab,nb->na", C, gradient(pk, offset + x @ slope, volume))
    scale = 1.0 + np.abs(slope).max()
    np.testing.assert_allclose(g[corrected], np.broadcast_to(slope, g[corrected].shape), atol=1e-8 * scale)


@settings(max_examples=30, deadline=None)
@given(clouds())
def test_operators_vanish_on_constant_fields(cloud):
    x, volume, pk, slope, offset = cloud
    dim = x.shape[1]
    constant = np.full(x.shape[0], offset)
    np.testing.assert_allclose(gradient(pk, constant, volume), 0.0, atol=1e-9 * (1 + abs(offset)) / DX)
    np.testing.assert_allclose(divergence(pk, np.tile(slope, (x.shape[0], 1)), volume), 0.0, atol=1e-8 / DX)
    coefficients = laplacian_coefficients(pk, volume)
    np.testing.assert_allclose(
        laplacian(pk, coefficients, constant), 0.0, atol=1e-8 * (1 + abs(offset)) / DX**2
    )
    assert dim in (2, 3)


@settings(max_examples=30, deadline=None)
@given(clouds(), st.floats(0.0, 1.0), st.floats(1e-5, 1e-2))
def test_ppe_matrix_is_symmetric_positive_definite(cloud, alpha, dt):
    x, volume, pk, _slope, _offset = cloud
    n = x.shape[0]
    coefficients = laplacian_coefficients(pk, volume)
    top = x[:, -1] >= x[:, -1].max() - 0.5 * DX  # a free surface: Dirichlet rows anchor it
    system = assemble_ppe(
        pk, coefficients, np.zeros(n), np.ones(n), np.ones(n, dtype=bool), top, np.zeros(n), 1000.0, dt, alpha
    )
    A = sp.csr_matrix(system.matrix)
    assert abs(A - A.T).max() <= 1e-12 * abs(A).max()
    diagonal = A.diagonal()
    assert np.all(diagonal > 0)
    off = A - sp.diags(diagonal)
    assert off.data.size == 0 or off.data.max() <= 1e-12 * diagonal.max()
    smallest = np.linalg.eigvalsh(A.toarray())[0] if n <= 900 else sp.linalg.eigsh(A, 1, which="SA")[0][0]
    assert smallest > 0
