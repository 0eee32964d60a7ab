"""PPE assembly and the AMG-preconditioned CG solver on 2D lattices."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import cg, spsolve

from engine.geometry import lattice
from engine.kernels import Kernel
from engine.neighbours import Periodicity, find_pairs
from engine.operators import divergence, laplacian, laplacian_coefficients, pair_kernel
from engine.pressure import PressureSolver, assemble_ppe

DX = 0.05
RHO0 = 1000.0
DT = 1e-3
NX, NZ = 24, 20


def _pk(x, periodicity=None):
    kernel = Kernel("wendland_c2", 2, 1.3 * DX)
    pk = pair_kernel(find_pairs(x, kernel.support, periodicity), kernel)
    volume = np.full(x.shape[0], DX**2)
    return pk, volume


def _manufactured_u(x):
    """A smooth velocity field with non-zero divergence."""
    return np.column_stack([np.sin(2.1 * x[:, 0]) * np.cos(1.3 * x[:, 1]), 0.4 * x[:, 1] ** 2])


def _tank(x=None, alpha=0.0, density_ratio=None, boundary=None):
    if x is None:
        x = lattice(np.zeros(2), np.array([NX * DX, NZ * DX]), DX)
    n = x.shape[0]
    pk, volume = _pk(x)
    c = laplacian_coefficients(pk, volume)
    div = divergence(pk, _manufactured_u(x), volume)
    top = x[:, 1] > (NZ - 1) * DX
    assert top.sum() == NX
    unknown = np.ones(n, dtype=bool)
    system = assemble_ppe(
        pk,
        c,
        div,
        np.ones(n) if density_ratio is None else density_ratio,
        unknown,
        top,
        np.zeros(n) if boundary is None else boundary,
        RHO0,
        DT,
        alpha,
    )
    return x, pk, volume, c, div, top, system


@pytest.fixture(scope="module")
def tank():
    return _tank()


def test_matrix_structure(tank):
    x, pk, _volume, _c, _div, top, system = tank
    A = system.matrix.tocsr()
    n = x.shape[0]
    assert A.shape == (n, n)
    np.testing.assert_array_equal(system.index, np.arange(n))
    np.testing.assert_array_equal(system.dirichlet, top)
    assert system.pinned == 0
    asym = sp.linalg.norm(A - A.T)
    assert asym <= 1e-14 * sp.linalg.norm(A)
    diag = A.diagonal()
    assert np.all(diag > 0.0)
    off = (A - sp.diags(diag)).tocoo()
    assert off.nnz > 0
    assert np.all(off.data <= 0.0)
    # Dirichlet rows: scale * identity, and their columns are empty too.
    rows = np.flatnonzero(top)
    dense_rows = A[rows].toarray()
    dense_cols = A[:, rows].toarray()
    scale = diag[rows[0]]
    np.testing.assert_allclose(diag[rows], scale, rtol=0)
    expected = np.zeros_like(dense_rows)
    expected[np.arange(rows.size), rows] = scale
    np.testing.assert_array_equal(dense_rows, expected)
    np.testing.assert_array_equal(dense_cols, expected.T)
    # the scale is the mean diagonal of the other rows (so the system is well scaled)
    assert scale == pytest.approx(diag[~top].mean(), rel=1e-12)
    np.testing.assert_array_equal(system.rhs[top], 0.0)


def test_matrix_is_minus_laplacian_with_zero_dirichlet(tank):
    """(A p)_i = -lap(p)_i on the non-Dirichlet rows for any p that vanishes on them,
    and the rows are weakly diagonally dominant (a graph Laplacian)."""
    x, pk, _volume, c, _div, top, system = tank
    rng = np.random.default_rng(0)
    p = rng.normal(size=x.shape[0])
    p[top] = 0.0
    Ap = system.matrix @ p
    lap = laplacian(pk, c, p)
    np.testing.assert_allclose(Ap[~top], -lap[~top], rtol=1e-10, atol=1e-10 * np.abs(lap).max())
    A = system.matrix.tocsr()
    diag = A.diagonal()
    off_sum = np.asarray(abs(A).sum(axis=1)).ravel() - diag
    assert np.all(off_sum[~top] <= diag[~top] * (1 + 1e-12))


def test_rhs(tank):
    x, _pk, _volume, _c, div, top, system = tank
    np.testing.assert_allclose(system.rhs[~top], -(RHO0 / DT) * div[~top], rtol=1e-13)


def test_rhs_density_and_boundary_terms():
    x = lattice(np.zeros(2), np.array([NX * DX, NZ * DX]), DX)
    rng = np.random.default_rng(5)
    ratio = 1.0 + 0.01 * rng.normal(size=x.shape[0])
    boundary = rng.normal(size=x.shape[0]) * 1e3
    alpha = 0.3
    *_, div, top, system = _tank(x, alpha=alpha, density_ratio=ratio, boundary=boundary)
    source = (RHO0 / DT) * div + alpha * RHO0 * (1.0 - ratio) / DT**2
    np.testing.assert_allclose(system.rhs[~top], -(source - boundary)[~top], rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(system.rhs[top], 0.0)


@pytest.mark.parametrize("method", ["smoothed_aggregation", "ruge_stuben"])
def test_solver_converges_and_matches_direct_solve(tank, method):
    *_, system = tank
    rtol = 1e-9
    solver = PressureSolver(method=method, rtol=rtol)
    p, report = solver.solve(system)
    assert report.converged
    assert report.residual <= rtol
    assert report.rebuilt_hierarchy
    assert 0 < report.iterations < 100
    b = system.rhs
    assert np.linalg.norm(b - system.matrix @ p) / np.linalg.norm(b) == pytest.approx(
        report.residual, rel=1e-6, abs=1e-15
    )
    direct = spsolve(system.matrix.tocsc(), b)
    assert np.linalg.norm(p - direct) <= 1e-5 * np.linalg.norm(direct)
    np.testing.assert_array_equal(p[system.dirichlet], 0.0)


def test_solver_rejects_unknown_method():
    with pytest.raises(ValueError, match="unknown method"):
        PressureSolver(method="jacobi")


def test_zero_rhs_gives_zero_pressure(tank):
    *_, system = tank
    zero = type(system)(system.matrix, np.zeros_like(system.rhs), system.index, system.dirichlet, 0)
    p, report = PressureSolver().solve(zero)
    np.testing.assert_array_equal(p, 0.0)
    assert report.converged and report.iterations == 0


def test_hierarchy_reused_on_perturbed_matrix():
    rng = np.random.default_rng(11)
    *_, first = _tank()
    solver = PressureSolver(method="smoothed_aggregation", rtol=1e-8)
    p1, r1 = solver.solve(first)
    assert r1.converged and r1.rebuilt_hierarchy
    x = lattice(np.zeros(2), np.array([NX * DX, NZ * DX]), DX)
    x = x + rng.uniform(-0.01, 0.01, size=x.shape) * DX
    *_, second = _tank(x)
    assert second.matrix.shape == first.matrix.shape
    assert sp.linalg.norm(second.matrix - first.matrix) > 0.0
    p2, r2 = solver.solve(second, x0=p1)
    assert not r2.rebuilt_hierarchy
    assert r2.converged and r2.residual <= 1e-8
    direct = spsolve(second.matrix.tocsc(), second.rhs)
    assert np.linalg.norm(p2 - direct) <= 1e-5 * np.linalg.norm(direct)


def test_hierarchy_rebuilt_when_size_changes():
    solver = PressureSolver(rtol=1e-8)
    *_, a = _tank()
    x = lattice(np.zeros(2), np.array([(NX - 2) * DX, NZ * DX]), DX)
    pk, volume = _pk(x)
    n = x.shape[0]
    top = x[:, 1] > (NZ - 1) * DX
    b = assemble_ppe(
        pk,
        laplacian_coefficients(pk, volume),
        divergence(pk, _manufactured_u(x), volume),
        np.ones(n),
        np.ones(n, dtype=bool),
        top,
        np.zeros(n),
        RHO0,
        DT,
        0.0,
    )
    solver.solve(a)
    _p, report = solver.solve(b)
    assert report.rebuilt_hierarchy and report.converged


# --- a closed periodic box: pure Neumann problem ------------------------------


def _periodic_system():
    L = 20 * DX
    x = lattice(np.zeros(2), np.array([L, L]), DX)
    per = Periodicity(lo=np.zeros(2), hi=np.array([L, L]), periodic=np.array([True, True]))
    pk, volume = _pk(x, per)
    n = x.shape[0]
    c = laplacian_coefficients(pk, volume)
    k = 2 * np.pi / L
    # periodic velocity with a divergence; plus an offset source so the rhs mean is not zero
    u = np.column_stack([np.sin(k * x[:, 0]) * np.cos(k * x[:, 1]), np.sin(k * x[:, 1])])
    div = divergence(pk, u, volume) + 0.5
    system = assemble_ppe(
        pk,
        c,
        div,
        np.ones(n),
        np.ones(n, dtype=bool),
        np.zeros(n, dtype=bool),
        np.zeros(n),
        RHO0,
        DT,
        0.0,
    )
    return x, pk, c, div, system


def test_periodic_box_pins_exactly_one_row_and_solves():
    x, pk, c, div, system = _periodic_system()
    assert system.pinned == 1
    assert system.dirichlet.sum() == 1
    A = system.matrix
    assert sp.linalg.norm(A - A.T) <= 1e-14 * sp.linalg.norm(A)
    k = int(np.flatnonzero(system.dirichlet)[0])
    # the pinned row's column is empty apart from its diagonal
    col = A[:, k].toarray().ravel()
    assert np.count_nonzero(col) == 1 and col[k] > 0
    for method in ("smoothed_aggregation", "ruge_stuben"):
        p, report = PressureSolver(method=method, rtol=1e-10).solve(system)
        assert report.converged and report.residual <= 1e-10
        assert p[k] == 0.0
        # p solves the Neumann problem -lap p = b - mean(b) on EVERY row, pinned one included
        b_full = -(RHO0 / DT) * div
        b_full = b_full - b_full.mean()
        residual = -laplacian(pk, c, p) - b_full
        assert np.abs(residual).max() <= 1e-7 * np.abs(b_full).max()


def test_two_floating_components_get_one_pin_each():
    """Two separate closed blobs of unknowns with no free surface: one pin per blob."""
    a = lattice(np.zeros(2), np.array([6 * DX, 6 * DX]), DX)
    b = a + np.array([1.0, 0.0])
    x = np.concatenate([a, b])
    pk, volume = _pk(x)
    n = x.shape[0]
    c = laplacian_coefficients(pk, volume)
    div = np.linspace(0.0, 1.0, n)
    system = assemble_ppe(
        pk,
        c,
        div,
        np.ones(n),
        np.ones(n, dtype=bool),
        np.zeros(n, dtype=bool),
        np.zeros(n),
        RHO0,
        DT,
        0.0,
    )
    assert system.pinned == 2
    pins = np.flatnonzero(system.dirichlet)
    assert (pins < a.shape[0]).sum() == 1 and (pins >= a.shape[0]).sum() == 1
    p, report = PressureSolver(rtol=1e-10).solve(system)
    assert report.converged
    # each blob's right-hand side had its own mean removed
    for blob in (slice(0, a.shape[0]), slice(a.shape[0], n)):
        b_full = -(RHO0 / DT) * div[blob]
        b_full = b_full - b_full.mean()
        res = -laplacian(pk, c, p)[blob] - b_full
        assert np.abs(res).max() <= 1e-7 * np.abs(b_full).max()


@pytest.mark.parametrize("method", ["ruge_stuben", "smoothed_aggregation"])
def test_v_cycle_is_pyamgs_v_cycle(method):
    """The preconditioner's V-cycle, with its direct Gauss-Seidel sweeps and dense coarsest
    solve, applies what pyamg's own V-cycle does (to round-off) on a 2D Poisson matrix."""
    import pyamg

    from engine.pressure import v_cycle

    A = pyamg.gallery.poisson((60, 60), format="csr")
    if method == "ruge_stuben":
        ml = pyamg.ruge_stuben_solver(A, max_coarse=200, coarse_solver="splu")
    else:
        ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric", max_coarse=200, coarse_solver="splu")
    assert len(ml.levels) >= 3  # the cycle goes through coarse levels
    rng = np.random.default_rng(5)
    for _ in range(3):
        b = rng.standard_normal(A.shape[0])
        want = ml.aspreconditioner("V").matvec(b)
        np.testing.assert_allclose(v_cycle(ml).matvec(b), want, rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize(
    "matrix",
    ["poisson_small", "poisson_large", "diagonal_large"],
)
def test_coarsest_solve_is_exact_and_a_large_level_gets_no_dense_inverse(matrix):
    """The coarsest level's solve is a direct one whatever its size; a level above
    COARSE_DENSE_LIMIT (a hierarchy that could not coarsen, such as all-Dirichlet rows at
    the start of a washout: 1248 rows, whose dense inverse took 120-140 ms a step) is
    factorised sparse, without an n x n array (traced peak below a tenth of n^2 doubles)."""
    import tracemalloc

    import pyamg

    from engine.pressure import COARSE_DENSE_LIMIT, _coarse_solve

    A = {
        "poisson_small": lambda: pyamg.gallery.poisson((12, 12), format="csr"),
        "poisson_large": lambda: pyamg.gallery.poisson((30, 30), format="csr"),
        "diagonal_large": lambda: sp.diags(np.linspace(1.0, 3.0, 1248), format="csr"),
    }[matrix]()
    n = A.shape[0]
    assert (n <= COARSE_DENSE_LIMIT) == (matrix == "poisson_small")
    tracemalloc.start()
    solve = _coarse_solve(A)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    b = np.random.default_rng(3).standard_normal(n)
    x = solve(b)
    np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-10 * np.abs(b).max())
    if n > COARSE_DENSE_LIMIT:
        assert peak < 0.1 * n * n * 8


def test_a_dropped_v_cycle_and_its_matrices_are_freed_at_once():
    """The cycle holds no reference to itself, so the hierarchy a replaced preconditioner
    used (its finest matrix is a whole PPE matrix) goes when the last reference does, not
    when the garbage collector next runs: a recursive closure kept 0.7 KB a particle of
    dead matrices alive after six steps of a 2D dam break."""
    import gc
    import weakref

    import pyamg

    from engine.pressure import Hierarchy, v_cycle

    A = pyamg.gallery.poisson((40, 40), format="csr")
    hierarchy = Hierarchy.of(pyamg.ruge_stuben_solver(A, max_coarse=200))
    cycle = v_cycle(hierarchy)
    b = np.ones(A.shape[0])
    assert np.isfinite(cycle.matvec(b)).all()
    finest = weakref.ref(hierarchy.matrices[0])
    gc.disable()
    try:
        del A, hierarchy, cycle
        assert finest() is None
    finally:
        gc.enable()


def test_the_set_up_matrix_is_kept_only_for_checkpoints(tank):
    """export() (a checkpoint) needs the matrix the hierarchy was set up from; a solver that
    was told no checkpoint is written keeps none and says so if asked to export."""
    *_, system = tank
    keeping = PressureSolver()
    keeping.solve(system)
    assert keeping.export()["data"].size == system.matrix.nnz
    lean = PressureSolver(keep_setup_matrix=False)
    assert lean.solve(system)[1].converged
    with pytest.raises(RuntimeError, match="keep_setup_matrix=False"):
        lean.export()


def test_a_new_set_up_lets_go_of_the_hierarchy_it_replaces_first(tank, monkeypatch):
    """The set-up is a peak of the step's memory: the hierarchy it replaces, its cycle and
    the matrix it was set up from (kept for checkpoints) are let go before pyamg starts,
    and the old coarse levels are freed then, not after."""
    import gc
    import weakref

    import pyamg

    *_, system = tank
    solver = PressureSolver(method="ruge_stuben", rebuild_interval=1)
    solver.solve(system)
    assert solver._built_from is system.matrix
    old_coarse = weakref.ref(solver._hierarchy.matrices[1])
    seen = []
    set_up = pyamg.ruge_stuben_solver

    def watched(matrix, **options):
        seen.append((solver._hierarchy, solver._preconditioner, solver._built_from, old_coarse()))
        return set_up(matrix, **options)

    monkeypatch.setattr(pyamg, "ruge_stuben_solver", watched)
    gc.disable()
    try:
        _p, report = solver.solve(system)
    finally:
        gc.enable()
    assert report.rebuilt_hierarchy and report.converged
    assert seen == [(None, None, None, None)]
    assert solver._built_from is system.matrix


def test_galerkin_levels_are_the_hierarchys_own_and_follow_a_new_matrix():
    """Hierarchy.galerkin over the matrix the hierarchy was built from gives pyamg's own
    coarse operators; over a changed matrix (same rows) each coarse operator is
    R_k A_k P_k of the new one, and the V-cycle over it is still a preconditioner CG
    converges with (symmetric: forward sweeps before, backward after)."""
    import pyamg

    from engine.pressure import POSTSMOOTHER, PRESMOOTHER, Hierarchy, v_cycle

    A = pyamg.gallery.poisson((40, 40), format="csr")
    ml = pyamg.ruge_stuben_solver(A, max_coarse=100, presmoother=PRESMOOTHER, postsmoother=POSTSMOOTHER)
    hierarchy = Hierarchy.of(ml)
    assert hierarchy.galerkin_ready and len(hierarchy.matrices) >= 3
    for mine, theirs in zip(hierarchy.galerkin(A).matrices, hierarchy.matrices):
        assert sp.linalg.norm(mine - theirs) <= 1e-12 * sp.linalg.norm(theirs)

    rng = np.random.default_rng(3)
    changed = (A + sp.diags(rng.uniform(0.0, 0.5, A.shape[0]))).tocsr()
    kept = hierarchy.galerkin(changed)
    coarse = changed
    for k, level in enumerate(kept.matrices[1:]):
        coarse = hierarchy.restrictions[k] @ coarse @ hierarchy.prolongations[k]
        assert sp.linalg.norm(level - coarse) <= 1e-12 * sp.linalg.norm(coarse)
    M = v_cycle(kept)
    x, y = rng.standard_normal((2, A.shape[0]))
    assert x @ M.matvec(y) == pytest.approx(y @ M.matvec(x), rel=1e-10)
    b = rng.standard_normal(A.shape[0])
    p, info = cg(changed, b, rtol=1e-10, atol=0.0, M=M, maxiter=60)
    assert info == 0 and np.linalg.norm(b - changed @ p) <= 1e-10 * np.linalg.norm(b)


def test_galerkin_refuses_smoothers_that_keep_the_old_matrix():
    """A weighted Jacobi smoother keeps a weight set from the spectral radius of the
    matrix it was set up with: its levels cannot take a new matrix."""
    import pyamg

    from engine.pressure import Hierarchy

    A = pyamg.gallery.poisson((30, 30), format="csr")
    hierarchy = Hierarchy.of(pyamg.smoothed_aggregation_solver(A, max_coarse=50, presmoother="jacobi"))
    assert not hierarchy.galerkin_ready
    with pytest.raises(ValueError, match="plain Gauss-Seidel"):
        hierarchy.galerkin(A)


def _system_of(matrix: sp.csr_matrix, rhs: np.ndarray, dirichlet: np.ndarray):
    from engine.pressure import PPESystem

    m = matrix.shape[0]
    return PPESystem(matrix, rhs, np.arange(m), dirichlet, 0, np.zeros(m))


def _cg_iterations(system, preconditioner, rtol: float = 1e-8) -> int:
    count = [0]

    def tick(_):
        count[0] += 1

    cg(system.matrix, system.rhs, rtol=rtol, atol=0.0, M=preconditioner, callback=tick)
    return count[0]


def _moving_surface(seed: int = 7):
    """A 2D Poisson matrix with 5% Dirichlet rows, and the system for any set of Dirichlet
    rows: a free surface that moves changes which rows are held."""
    import pyamg

    A = pyamg.gallery.poisson((50, 50), format="csr")
    m = A.shape[0]
    rng = np.random.default_rng(seed)
    b = rng.standard_normal(m)
    surface = rng.random(m) < 0.05

    def system_with(rows):
        keep = sp.diags((~rows).astype(float))
        matrix = (keep @ A @ keep).tolil()
        matrix.setdiag(np.where(rows, 4.0, A.diagonal()))
        return _system_of(matrix.tocsr(), np.where(rows, 0.0, b), rows)

    return surface, system_with


def test_kept_hierarchy_follows_the_new_matrix_on_its_finest_level():
    """A kept hierarchy takes each new matrix as its finest level (Hierarchy.with_finest):
    when 1% of the rows change between Dirichlet and free, CG with it needs fewer
    iterations than with the hierarchy kept as it was set up (10-12 against 19, measured),
    without a new set-up or recomputed coarse operators, and the cycle stays symmetric."""
    import pyamg

    from engine.pressure import POSTSMOOTHER, PRESMOOTHER, Hierarchy, v_cycle

    surface, system_with = _moving_surface()
    first = system_with(surface)
    solver = PressureSolver(method="ruge_stuben", rtol=1e-8)
    _p, fresh = solver.solve(first)
    assert fresh.rebuilt_hierarchy
    as_built = Hierarchy.of(
        pyamg.ruge_stuben_solver(
            first.matrix, max_coarse=200, presmoother=PRESMOOTHER, postsmoother=POSTSMOOTHER
        )
    )
    rng = np.random.default_rng(7)
    for _ in range(3):
        system = system_with(surface ^ (rng.random(surface.size) < 0.01))
        _p, followed = solver.solve(system)
        assert followed.converged and not followed.rebuilt_hierarchy and not solver.export()["recompute"]
        assert followed.iterations < _cg_iterations(system, v_cycle(as_built))
    followed_cycle = v_cycle(as_built.with_finest(system.matrix))
    x, y = rng.standard_normal((2, surface.size))
    assert x @ followed_cycle.matvec(y) == pytest.approx(y @ followed_cycle.matvec(x), rel=1e-10)


def test_kept_hierarchy_recomputes_its_coarse_operators_once_it_falls_behind():
    """When 10% of the rows change between Dirichlet and free, the kept hierarchy falls
    behind even with its finest level followed (17 iterations against 7 fresh, measured),
    and from then on the solver recomputes its coarse operators for every matrix of the
    same size, which keeps CG within a few iterations of a fresh hierarchy's (9-10)
    without a new set-up."""
    surface, system_with = _moving_surface()
    solver = PressureSolver(method="ruge_stuben", rtol=1e-8)
    _p, fresh = solver.solve(system_with(surface))
    assert fresh.rebuilt_hierarchy and not solver.export()["recompute"]
    _p, same = solver.solve(system_with(surface))  # the same rows again: kept
    assert not same.rebuilt_hierarchy and not solver.export()["recompute"]
    assert same.iterations <= fresh.iterations + 1
    rng = np.random.default_rng(11)
    moved = [surface ^ (rng.random(surface.size) < 0.1) for _ in range(4)]
    _p, behind = solver.solve(system_with(moved[0]))
    assert behind.converged and not behind.rebuilt_hierarchy
    assert behind.iterations > 1.5 * fresh.iterations + 5  # it fell behind ...
    assert solver.export()["recompute"]  # ... so its coarse operators are recomputed from now on
    for rows in moved[1:]:
        system = system_with(rows)
        _p, recomputed = solver.solve(system)
        assert recomputed.converged and not recomputed.rebuilt_hierarchy
        new = PressureSolver(method="ruge_stuben", rtol=1e-8).solve(system)[1]
        assert recomputed.iterations <= new.iterations + 4 < behind.iterations


def test_components_are_scipys():
    """The PPE's connected sets (pressure._components, pyamg's search) are those of
    scipy.sparse.csgraph, on a random cloud in blobs with pairs from the kernel's support."""
    from scipy.sparse.csgraph import connected_components

    from engine.pressure import _components

    rng = np.random.default_rng(3)
    centres = rng.uniform(0.0, 3.0, size=(25, 2))
    x = np.concatenate([c + rng.uniform(0.0, 0.12, size=(rng.integers(1, 40), 2)) for c in centres])
    pairs = find_pairs(x, 0.06)
    n = x.shape[0]
    i, j = pairs.i, pairs.j
    rows = np.concatenate([i, j, np.arange(n)])
    cols = np.concatenate([j, i, np.arange(n)])
    matrix = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    count, label = _components(matrix)
    expected_count, expected = connected_components(matrix, directed=False)
    assert count == expected_count > 25
    # the same partition: each label of one is one label of the other
    assert len(set(zip(label.tolist(), expected.tolist()))) == count


def test_releasing_the_finest_matrix_between_solves_frees_it_and_changes_nothing():
    """release_finest lets the last system's matrix go before the next is assembled (the
    step's peak of memory) and the next solve is the same, to the last bit, as without
    it: the hierarchy then takes the new matrix as its finest level as it would have, and
    its coarse operators too once recomputed. A pinned system after a release gets a set-up."""
    import gc
    import weakref

    surface, system_with = _moving_surface()
    rng = np.random.default_rng(3)
    systems = [
        system_with(surface ^ (rng.random(surface.size) < fraction)) for fraction in (0, 0.01, 0.1, 0.1, 0.01)
    ]
    plain = PressureSolver(method="ruge_stuben", rtol=1e-8, keep_setup_matrix=False)
    lean = PressureSolver(method="ruge_stuben", rtol=1e-8, keep_setup_matrix=False)
    for number, system in enumerate(systems):
        p_plain, report_plain = plain.solve(system)
        lean.release_finest()
        if number > 0:
            previous = weakref.ref(systems[number - 1].matrix)
            gc.disable()
            try:
                systems[number - 1] = None
                assert previous() is None  # nothing of the solver holds it
            finally:
                gc.enable()
        p_lean, report_lean = lean.solve(system)
        assert np.array_equal(p_lean, p_plain) and report_lean == report_plain
    assert plain._recompute and lean._recompute  # the 10% steps fell behind: coarse operators recomputed

    pinned = systems[-1]
    pinned = type(pinned)(
        pinned.matrix, pinned.rhs, pinned.index, pinned.dirichlet, 1, pinned.dirichlet_value
    )
    lean.release_finest()
    assert lean.solve(pinned)[1].rebuilt_hierarchy


def test_a_non_finite_right_hand_side_is_not_iterated_on(tank):
    """A NaN upstream (a velocity, a density) reaches the right-hand side: CG would spend
    its maxiter on it, four times with the step's retries, before the step's checks say
    the value is not finite; the solve returns at once, not converged."""
    *_, system = tank
    poisoned = type(system)(
        system.matrix, np.where(np.arange(system.rhs.size) == 3, np.nan, system.rhs), system.index,
        system.dirichlet, system.pinned, system.dirichlet_value,
    )  # fmt: skip
    p, report = PressureSolver().solve(poisoned)
    assert report.iterations == 0 and not report.converged and np.isnan(p).all()


def test_ppe_maxiter_caps_the_solves_iterations_in_all():
    """numerics.ppe_maxiter is the CG iterations before a solve counts as not converged
    (docs/scenes.md), also where a stale hierarchy is rebuilt and CG goes on: at 3 the dam
    break had run to its end at up to 6 iterations a step (a user review); now its first
    solve stops at 3 and the run says so."""
    from engine import build_preset, load_scene, run

    data = build_preset("dam_break", t_end=0.1).model_dump()
    data["numerics"]["ppe_maxiter"] = 3
    summary = run(load_scene(data))
    assert np.max(summary.history["diagnostics/ppe_iterations"]) <= 3
    assert summary.status == "failed" and "after 3 iterations" in summary.error
