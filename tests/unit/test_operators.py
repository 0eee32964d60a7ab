"""SPH operators on lattices (analytic fields) and on random clouds (brute-force sums)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.geometry import lattice
from engine.kernels import Kernel
from engine.neighbours import find_pairs
from engine.operators import (
    divergence,
    gradient,
    gradient_correction,
    kernel_sum,
    kernel_sum_gradient,
    laplacian,
    laplacian_coefficients,
    neighbour_count,
    pair_gradient,
    pair_kernel,
    plain_and_corrected_divergence,
    pressure_pair_forces,
    scatter_pair_forces,
    step_kernel,
)
from engine.presets import build_preset
from engine.run import lattice_kernel_sum
from engine.scene import load_scene

DX = 0.05
H_FACTOR = 1.3
SIDES = {2: 20, 3: 11}  # lattice cells per side


def _setup(dim, kernel_name="wendland_c2"):
    n = SIDES[dim]
    lo, hi = np.zeros(dim), np.full(dim, n * DX)
    x = lattice(lo, hi, DX)
    assert x.shape == (n**dim, dim)
    kernel = Kernel(kernel_name, dim, H_FACTOR * DX)
    pk = pair_kernel(find_pairs(x, kernel.support), kernel)
    volume = np.full(x.shape[0], DX**dim)
    interior = np.all((x > lo + kernel.support) & (x < hi - kernel.support), axis=1)
    assert interior.sum() >= 27
    return x, kernel, pk, volume, interior


@pytest.fixture(
    scope="module",
    params=[(2, "wendland_c2"), (3, "wendland_c2"), (2, "cubic_spline"), (3, "cubic_spline")],
    ids=["2d-wendland", "3d-wendland", "2d-cubic", "3d-cubic"],
)
def lat(request):
    return _setup(*request.param)


def test_gradient_of_linear_field_interior(lat):
    x, _kernel, pk, volume, interior = lat
    dim = x.shape[1]
    a = np.array([0.3, -1.2, 0.7][:dim])
    g = gradient(pk, x @ a + 4.0, volume)
    np.testing.assert_allclose(g[interior], np.broadcast_to(a, g[interior].shape), rtol=0.03)
    # The uncorrected sum is biased (not exact) but the same at every interior particle.
    assert np.ptp(g[interior], axis=0).max() < 1e-10


def test_gradient_of_constant_is_zero(lat):
    x, _kernel, pk, volume, _interior = lat
    g = gradient(pk, np.full(x.shape[0], 3.7), volume)
    np.testing.assert_array_equal(g, 0.0)


def test_corrected_gradient_exact_everywhere_not_identity(lat):
    x, _kernel, pk, volume, interior = lat
    dim = x.shape[1]
    a = np.array([0.3, -1.2, 0.7][:dim])
    C = gradient_correction(pk, volume)
    assert C.shape == (x.shape[0], dim, dim)
    identity = np.all(C == np.eye(dim), axis=(1, 2))
    # On a lattice every particle, corners included, has a usable moment matrix.
    assert not identity.any()
    g = np.einsum("nab,nb->na", C, gradient(pk, x @ a, volume))
    edge = ~interior
    assert edge.sum() > interior.sum() // 2
    want = np.broadcast_to(a, g.shape)
    np.testing.assert_allclose(g[interior], want[interior], rtol=0, atol=1e-10)
    np.testing.assert_allclose(g[edge], want[edge], rtol=0, atol=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_corrected_gradient_exact_on_disordered_cloud(dim):
    """Bonet-Lok correction is exact for linear fields on any particle arrangement."""
    rng = np.random.default_rng(dim)
    x, kernel, _pk, _volume, _interior = _setup(dim)
    x = x + rng.uniform(-0.2, 0.2, size=x.shape) * DX
    volume = DX**dim * rng.uniform(0.8, 1.2, size=x.shape[0])
    pk = pair_kernel(find_pairs(x, kernel.support), kernel)
    a = rng.normal(size=dim)
    C = gradient_correction(pk, volume)
    good = ~np.all(C == np.eye(dim), axis=(1, 2))
    assert good.mean() > 0.9
    g = np.einsum("nab,nb->na", C, gradient(pk, x @ a, volume))
    np.testing.assert_allclose(g[good], np.broadcast_to(a, g[good].shape), rtol=0, atol=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_corrected_divergence_exact_for_linear_flow_on_a_stretched_cloud(dim):
    """On a lattice stretched along x by 1.3 and squeezed along z by 1/1.3 (the particle
    arrangement round a stagnation point), jittered, with unequal volumes: the corrected
    divergence is exact for any linear u and zero for a solenoidal strain, which the plain
    sum reads as the divergence (M_xx - M_zz) du/dx, M the moment matrix; the plain sum
    returned alongside it is `divergence`'s."""
    rng = np.random.default_rng(10 + dim)
    x, kernel, _pk, _volume, _interior = _setup(dim)
    stretch = np.ones(dim)
    stretch[0], stretch[-1] = 1.3, 1 / 1.3
    x = x * stretch + rng.uniform(-0.1, 0.1, size=x.shape) * DX
    volume = DX**dim * rng.uniform(0.9, 1.1, size=x.shape[0])
    pk = pair_kernel(find_pairs(x, kernel.support), kernel)
    correction = gradient_correction(pk, volume)
    good = ~np.all(correction == np.eye(dim), axis=(1, 2))
    assert good.mean() > 0.9
    lo, hi = x.min(axis=0) + kernel.support, x.max(axis=0) - kernel.support
    inside = good & np.all((x > lo) & (x < hi), axis=1)
    assert inside.sum() >= 10

    gradient_tensor = rng.normal(size=(dim, dim))  # u_a = sum_b A_ab x_b
    u = x @ gradient_tensor.T + rng.normal(size=dim)
    plain, corrected = plain_and_corrected_divergence(pk, u, volume, correction)
    np.testing.assert_allclose(corrected[good], np.trace(gradient_tensor), rtol=0, atol=1e-9)
    np.testing.assert_allclose(plain, divergence(pk, u, volume), rtol=1e-12, atol=1e-9)

    strain = np.zeros((dim, dim))
    strain[0, 0], strain[-1, -1] = 1.0, -1.0  # du/dx = -dw/dz = 1 /s: no divergence
    plain, corrected = plain_and_corrected_divergence(pk, x @ strain.T, volume, correction)
    np.testing.assert_allclose(corrected[good], 0.0, rtol=0, atol=1e-9)
    moment = np.linalg.inv(correction[inside])
    anisotropy = moment[:, 0, 0] - moment[:, -1, -1]
    np.testing.assert_allclose(plain[inside], anisotropy, rtol=1e-9, atol=1e-9)
    assert np.abs(anisotropy).max() > 0.05  # the arrangement does read strain as divergence


def test_gradient_correction_falls_back_to_identity_when_isolated():
    """Particles with no neighbour (singular moment matrix) get the identity."""
    kernel = Kernel("wendland_c2", 2, H_FACTOR * DX)
    x = np.array([[0.0, 0.0], [DX, 0.0], [10.0, 10.0]])
    pk = pair_kernel(find_pairs(x, kernel.support), kernel)
    C = gradient_correction(pk, np.full(3, DX**2))
    np.testing.assert_array_equal(C, np.broadcast_to(np.eye(2), (3, 2, 2)))


def test_laplacian_of_quadratic_interior(lat):
    x, _kernel, pk, volume, interior = lat
    dim = x.shape[1]
    c = laplacian_coefficients(pk, volume)
    assert np.all(c >= 0.0)
    lap = laplacian(pk, c, np.sum(x**2, axis=1))
    np.testing.assert_allclose(lap[interior], 2.0 * dim, rtol=0.05)


def test_laplacian_of_linear_field_vanishes_interior(lat):
    x, _kernel, pk, volume, interior = lat
    dim = x.shape[1]
    c = laplacian_coefficients(pk, volume)
    lap = laplacian(pk, c, x @ np.array([1.0, 2.0, -3.0][:dim]))
    np.testing.assert_allclose(lap[interior], 0.0, atol=1e-9)


def test_laplacian_vector_field_is_componentwise(lat):
    x, _kernel, pk, volume, _interior = lat
    c = laplacian_coefficients(pk, volume)
    f = np.column_stack([np.sin(3 * x[:, 0]), x[:, -1] ** 2])
    lap = laplacian(pk, c, f)
    for axis in range(2):
        single = laplacian(pk, c, f[:, axis])
        np.testing.assert_allclose(lap[:, axis], single, rtol=1e-13, atol=1e-12)


def test_divergence_of_position_interior(lat):
    x, _kernel, pk, volume, interior = lat
    dim = x.shape[1]
    d = divergence(pk, x, volume)
    np.testing.assert_allclose(d[interior], dim, rtol=0.03)
    # divergence of a uniform velocity is zero everywhere
    u = np.broadcast_to(np.array([1.0, -2.0, 0.5][:dim]), x.shape).copy()
    np.testing.assert_allclose(divergence(pk, u, volume), 0.0, atol=1e-12)


def test_kernel_sum_interior(lat):
    x, kernel, pk, volume, interior = lat
    dim = x.shape[1]
    s = kernel_sum(pk, volume)
    assert np.ptp(s[interior]) < 1e-12
    assert abs(s[interior][0] - 1.0) < 0.02
    # every particle near the edge has a cut support: a smaller kernel sum
    assert np.all(s[~interior] < s[interior][0] + 1e-12)
    # and the run's reference value is the same full-support lattice sum
    data = build_preset("hydrostatic_tank", dx=DX, dim=dim).model_dump()
    data["numerics"]["kernel"] = kernel.name
    scene = load_scene(data)
    assert scene.numerics.h_factor == H_FACTOR
    assert lattice_kernel_sum(scene) == pytest.approx(s[interior][0], rel=1e-12, abs=0)


def test_neighbour_count_interior(lat):
    x, kernel, pk, _volume, interior = lat
    counts = neighbour_count(pk)
    r = np.linalg.norm(x[interior][0] - x, axis=1)
    expected = int(np.sum((r > 0) & (r < kernel.support)))
    np.testing.assert_array_equal(counts[interior], expected)


# --- brute force on a random cloud --------------------------------------------


@pytest.fixture(scope="module", params=[2, 3], ids=["2d", "3d"])
def cloud(request):
    dim = request.param
    rng = np.random.default_rng(42 + dim)
    n = 150 if dim == 2 else 200
    x = rng.uniform(0.0, 1.0, size=(n, dim))
    kernel = Kernel("cubic_spline", dim, 0.12 if dim == 2 else 0.2)
    pk = pair_kernel(find_pairs(x, kernel.support), kernel)
    volume = rng.uniform(0.5, 1.5, size=n) / n
    return x, kernel, pk, volume, rng


def _loops(x, kernel, volume):
    """Per-particle sums over every other particle, written out directly."""
    n, dim = x.shape
    d = x[:, None, :] - x[None, :, :]  # x_i - x_j
    r = np.linalg.norm(d, axis=-1)
    w, dwdr = kernel.w_and_dwdr(r)
    with np.errstate(invalid="ignore", divide="ignore"):
        grad = np.where(r[..., None] > 0, dwdr[..., None] * d / r[..., None], 0.0)
    np.fill_diagonal(w, 0.0)
    return d, r, w, dwdr, grad


def test_operators_match_direct_sums(cloud):
    x, kernel, pk, volume, rng = cloud
    n, dim = x.shape
    d, r, w, dwdr, grad = _loops(x, kernel, volume)
    f = rng.normal(size=n)
    u = rng.normal(size=(n, dim))
    V = volume[None, :]
    sigma = volume * kernel.w0() + np.sum(V * w, axis=1)
    np.testing.assert_allclose(kernel_sum(pk, volume), sigma, rtol=1e-12)
    df = f[None, :] - f[:, None]  # f_j - f_i
    grad_f = np.sum((V * df)[..., None] * grad, axis=1)
    np.testing.assert_allclose(gradient(pk, f, volume), grad_f, rtol=1e-10, atol=1e-10)
    du = u[None, :, :] - u[:, None, :]
    div_u = np.sum(V * np.einsum("ijd,ijd->ij", du, grad), axis=1)
    np.testing.assert_allclose(divergence(pk, u, volume), div_u, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(
        kernel_sum_gradient(pk, volume), np.sum(V[..., None] * grad, axis=1), rtol=1e-10, atol=1e-10
    )
    eta2 = 0.01 * kernel.h**2
    vij = 0.5 * (volume[:, None] + volume[None, :])
    cij = -2.0 * vij * r * dwdr / (r**2 + eta2)
    np.fill_diagonal(cij, 0.0)
    lap = np.sum(cij * df, axis=1)
    coeff = laplacian_coefficients(pk, volume)
    np.testing.assert_allclose(laplacian(pk, coeff, f), lap, rtol=1e-10, atol=1e-8)
    # pairwise pressure forces: F_i = sum_j -V_i V_j (p_i + p_j) grad_i W_ij
    p = rng.uniform(0.0, 10.0, size=n)
    force = -np.sum((volume[:, None] * V * (p[:, None] + p[None, :]))[..., None] * grad, axis=1)
    pair_force = pressure_pair_forces(pk, p[pk.i], p[pk.j], volume)
    total = scatter_pair_forces(pk, pair_force)
    np.testing.assert_allclose(total, force, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(total.sum(axis=0), 0.0, atol=1e-10 * np.abs(total).max())
    # pair_gradient with the particles' own values is the ordinary gradient
    pair_grad = pair_gradient(pk, f[pk.i], f[pk.j], volume)
    np.testing.assert_allclose(pair_grad, grad_f, rtol=1e-10, atol=1e-10)


def test_the_steps_kernel_holds_no_distances_and_gives_the_same_sums(cloud):
    """step_kernel: the kernel over the pairs without r (8 bytes a pair less through the
    step) and no grad W array (made at each use), with the Laplacian coefficients made
    before r went, and every sum the same to the last bit."""
    x, kernel, pk, volume, rng = cloud
    stepped, coefficients = step_kernel(find_pairs(x, kernel.support), kernel, volume)
    assert stepped.pairs.r is None and pk.pairs.r is not None
    assert "grad_w" not in vars(stepped)
    assert np.array_equal(coefficients, laplacian_coefficients(pk, volume))
    assert np.array_equal(stepped.grad_w, pk.grad_w)
    k = rng.choice(pk.i.size, size=25, replace=False)
    assert np.array_equal(stepped.grad_w_at(k), pk.grad_w[k])
    u = rng.normal(size=x.shape)
    p = rng.uniform(0.0, 10.0, size=x.shape[0])
    for a, b in [
        (divergence(stepped, u, volume), divergence(pk, u, volume)),
        (kernel_sum_gradient(stepped, volume), kernel_sum_gradient(pk, volume)),
        (gradient_correction(stepped, volume), gradient_correction(pk, volume)),
        (
            pressure_pair_forces(stepped, p[pk.i], p[pk.j], volume),
            pressure_pair_forces(pk, p[pk.i], p[pk.j], volume),
        ),
    ]:
        assert np.array_equal(a, b)


def test_kernel_sum_gradient_is_derivative_of_kernel_sum(cloud):
    """sum_j V_j grad_i W_ij is d sigma_i / d x_i (finite difference of the kernel sum)."""
    x, kernel, pk, volume, _rng = cloud
    n, dim = x.shape
    analytic = kernel_sum_gradient(pk, volume)
    eps = 1e-7
    for i in (0, n // 2, n - 1):
        fd = np.empty(dim)
        for a in range(dim):
            xp, xm = x.copy(), x.copy()
            xp[i, a] += eps
            xm[i, a] -= eps
            sp_ = kernel_sum(pair_kernel(find_pairs(xp, kernel.support), kernel), volume)[i]
            sm_ = kernel_sum(pair_kernel(find_pairs(xm, kernel.support), kernel), volume)[i]
            fd[a] = (sp_ - sm_) / (2 * eps)
        np.testing.assert_allclose(analytic[i], fd, rtol=1e-5, atol=1e-5 * np.abs(analytic).max())


def test_laplacian_conserves_with_uniform_volumes(cloud):
    """Symmetric c_ij: sum_i V_i lap f_i = 0 with equal volumes (no source)."""
    x, kernel, pk, _volume, rng = cloud
    volume = np.full(x.shape[0], 1.0 / x.shape[0])
    lap = laplacian(pk, laplacian_coefficients(pk, volume), rng.normal(size=x.shape[0]))
    assert abs(lap.sum()) < 1e-9 * np.abs(lap).sum()


def test_closed_form_3x3_eigenvalue_and_inverse_match_numpy():
    from engine.operators import inverse_3x3, smallest_eigenvalue_3x3

    rng = np.random.default_rng(7)
    base = rng.normal(size=(500, 3, 3))
    sym = base @ np.swapaxes(base, 1, 2) + 0.1 * np.eye(3)  # symmetric positive definite
    special = np.stack([np.eye(3), 2.0 * np.eye(3), np.diag([1.0, 1.0, 3.0]), np.diag([0.5, 2.0, 2.0])])
    matrices = np.concatenate([sym, special])
    # Near a repeated eigenvalue the trigonometric solution keeps about half the digits
    # (arccos has an infinite slope at +-1): 1e-7, against a threshold of 0.2 in use.
    np.testing.assert_allclose(
        smallest_eigenvalue_3x3(matrices), np.linalg.eigvalsh(matrices)[:, 0], rtol=1e-7, atol=1e-12
    )
    np.testing.assert_allclose(inverse_3x3(matrices), np.linalg.inv(matrices), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_sums_in_two_threads_equal_one_threads(dim, monkeypatch):
    """Every sum over the pairs made in parts on two worker threads (operators.over_parts)
    equals the whole sum in one thread to rounding, on a random cloud with uneven volumes."""
    import engine.operators as operators
    from engine.free_surface import missing_moment
    from engine.operators import moment_matrix
    from engine.workers import Workers

    rng = np.random.default_rng(7)
    x = rng.uniform(0.0, 1.0, size=(600 if dim == 2 else 900, dim))
    kernel = Kernel("wendland_c2", dim, 0.06 if dim == 2 else 0.12)
    pairs = find_pairs(x, kernel.support)
    volume = rng.uniform(0.5, 1.5, x.shape[0]) * 1e-3
    u = rng.normal(size=x.shape)
    f = rng.normal(size=x.shape[0])
    one = pair_kernel(pairs, kernel)
    monkeypatch.setattr(operators, "PARTS_MIN", 1)
    two = pair_kernel(pairs, kernel, Workers(2))
    assert len(two.parts) == 2 and not one.parts
    assert sum(part.i.size for _span, part in two.parts) == pairs.count > 100
    for name in ("w", "grad_w", "dwdr_over_r"):
        assert np.array_equal(getattr(one, name), getattr(two, name))
    coefficients = laplacian_coefficients(one, volume)
    p_i, p_j = f.take(pairs.i), f.take(pairs.j)
    correction = gradient_correction(one, volume)
    sums = {
        "kernel_sum": lambda pk: kernel_sum(pk, volume),
        "divergence": lambda pk: divergence(pk, u, volume),
        "corrected divergence": lambda pk: np.stack(
            plain_and_corrected_divergence(pk, u, volume, correction)
        ),
        "gradient": lambda pk: gradient(pk, f, volume),
        "kernel_sum_gradient": lambda pk: kernel_sum_gradient(pk, volume),
        "moment_matrix": lambda pk: moment_matrix(pk, volume),
        "laplacian of a scalar": lambda pk: laplacian(pk, coefficients, f),
        "laplacian of a vector": lambda pk: laplacian(pk, coefficients, u),
        "pair_gradient": lambda pk: pair_gradient(pk, p_i, p_j, volume),
        "pair forces": lambda pk: scatter_pair_forces(pk, pressure_pair_forces(pk, p_i, p_j, volume)),
        "missing_moment": lambda pk: missing_moment(pk, coefficients),
    }
    for name, total in sums.items():
        whole, halves = total(one), total(two)
        scale = np.abs(whole).max()
        assert scale > 0, name
        np.testing.assert_allclose(halves, whole, rtol=0, atol=1e-12 * scale, err_msg=name)
