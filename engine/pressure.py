"""Pressure Poisson equation of stabilized ISPH (Asai et al. 2012; eq. 3 of the seed study):

    lap(p_i) = (rho0/dt) div(u*_i) + alpha (rho0 - rho_i)/dt**2

The last term is written over dt**2 so that it has the units of the first
(Pa/m^2); alpha = 1 is the density-invariant source of Shao & Lo (2003),
alpha = 0 plain divergence-free ISPH.

Unknowns are the pressures of the particles that move with the fluid step
(fluid, and body particles that take part in it). Fixed wall particles are not
unknowns: each pair (i, w) sees the wall's pressure extrapolated from i,
p_w = p_i + rho0 g.(x_w - x_i) (the hydrostatic extrapolation of Adami, Hu &
Adams 2012, J. Comput. Phys. 231, eq. 27, taken pairwise so that the matrix stays
symmetric), and the wall's velocity u_w + dt g in div(u*), so that a fluid at
rest on a wall feels exactly its weight and any velocity into a wall raises the
pressure that stops it. The wall pairs' Laplacian terms are then known and go to
the right-hand side.

The pressure gradient (engine/step.py, _wall_support) takes the ghost of
Marrone et al. (2011, Comput. Methods Appl. Mech. Eng. 200, 1526: the water's own
pressure at the mirror point, with the hydrostatic correction along the wall's
normal only), pairwise: the offset's part along the normal n, rho0 (g.n)(n.(x_w - x_i)),
always; its part along the wall, rho0 (g - (g.n) n).(x_w - x_i), times s_i in [0, 1],
the share of that hydrostatic gradient the water at i shows itself. Water at rest
has s = 1 (still water stays exact); a film or a few particles on a wall face, at
p ~ 0, have s ~ 0, where the whole offset held them up as if a column of water
stood below them (on a vertical face they fell at 0.51-0.89 g). Only water within a
kernel support of the free surface takes s; deeper water keeps s = 1, the offset
this solve assumes. The solve keeps the whole offset: along a straight wall the part
along the wall enters the pair Laplacian only through sum_w c_iw (x_w - x_i) along
the wall, which vanishes by symmetry, so that there the solve and the gradient see
the same wall. Water on a wall face whose kernel sum the wall lifts above the
free-surface threshold, in a set that reaches no free surface, is held at p = 0
as free surface (step.py, _hidden_surface): pinned instead, with the reference below
its pressure was hydrostatic and it hung on the wall.

The unknown is the pressure less a reference field whose Laplacian is exactly zero,
the hydrostatic pressure rho0 g.x (the stepper passes it as `reference`): the PPE is
linear, so lap p = lap(p - p_ref), and only the part of the pressure that differs
from hydrostatic goes through the discrete Laplacian. The Morris pair Laplacian is
exact for linear fields only on a regular lattice; applied to the hydrostatic
pressure on a disturbed arrangement it returns an error of order
rho0 g (disturbance)/dx, whose pressure pushes a disturbed particle further (the
first row under a still free surface paired with it at 4.7/s and a still tank
failed after 4.5-5.3 s). With the reference, hydrostatic pressure solves the
discrete problem exactly on any arrangement, and the wall pairs' known part B is
the reference's own, hence zero.

The Laplacian is the Morris/Shao-Lo pair form with symmetric coefficients, so
-L is symmetric positive semi-definite. Free-surface particles get Dirichlet rows
p = 0 (identity rows, zero columns); a connected set of unknowns with no Dirichlet
neighbour (a closed periodic box) gets one particle pinned to p = 0 so that the
matrix is non-singular. The system is solved by CG preconditioned with algebraic
multigrid (pyamg). The hierarchy is kept across steps while it stays effective; once it
is not, its transfers are kept and its coarse operators recomputed for each step's matrix
(Galerkin products, Hierarchy.galerkin): stale coarse operators, not stale transfers,
were what made a kept hierarchy need twice the iterations of a fresh one.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np
import pyamg
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg
from pyamg import amg_core
from pyamg.relaxation import relaxation
from scipy.sparse.linalg import LinearOperator, cg

from .operators import PairKernel


@dataclass(frozen=True)
class PPESystem:
    """The SPD system A p = b over the unknown particles `index` (global ids)."""

    matrix: sp.csr_matrix
    rhs: np.ndarray
    index: np.ndarray  # global particle id of each row
    dirichlet: np.ndarray  # bool per row, p = dirichlet_value there
    pinned: int  # rows pinned to remove a null space
    dirichlet_value: np.ndarray | None = None  # Pa, per row (0 on the free surface)
    density_rhs: np.ndarray | None = None  # the density term's own right-hand side (separate_density)


@dataclass(frozen=True)
class SolveReport:
    iterations: int
    residual: float  # ||b - A p|| / ||b||
    converged: bool
    rebuilt_hierarchy: bool


def assemble_ppe(
    pk: PairKernel,
    coefficients: np.ndarray,
    div_u_star: np.ndarray,
    density_ratio: np.ndarray,
    unknown: np.ndarray,
    free_surface: np.ndarray,
    boundary_laplacian: np.ndarray,
    rho0: float,
    dt: float,
    alpha: float,
    density_rows: np.ndarray | None = None,
    prescribed: tuple[np.ndarray, np.ndarray] | None = None,
    reference: np.ndarray | None = None,
    separate_density: bool = False,
    surface_ghost: tuple[np.ndarray, np.ndarray] | None = None,
) -> PPESystem:
    """Assemble -L q = -[(rho0/dt) div u* + alpha rho0 (1 - rho/rho0)/dt^2 - B] over the
    unknowns, where B_i = sum_w c_iw (q_w - q_i) is the known wall part (see module doc).

    q is the pressure less `reference` (Pa per particle, a field whose Laplacian is
    zero; none: q = p): Dirichlet rows (free surface, prescribed, pins) hold their
    pressure less the reference, and `boundary_laplacian` is the wall part of q alone
    (zero for the hydrostatic reference). With `separate_density` the density term is
    left out of `rhs` and returned alone, with homogeneous Dirichlet rows, as
    `density_rhs`, for the same matrix.

    `surface_ghost` (per particle: a diagonal c* >= 0, 1/m^2, and a right-hand side, Pa/m^2)
    adds the virtual neighbours of the free-surface conditions that keep the surface
    particles as unknowns (engine/free_surface.py): row i reads
    (sum_j c_ij + c*_i) q_i - sum_j c_ij q_j = b_i + ghost_rhs_i. A set of unknowns with a
    row of c* > 0 is anchored by it and needs no pin."""
    index = np.flatnonzero(unknown)
    m = index.size
    li, lj, c = _unknown_pairs(pk, coefficients, unknown, index)

    offset = np.zeros(m) if reference is None else reference[index]
    dirichlet = free_surface[index].copy()
    value = np.where(dirichlet, -offset, 0.0)
    if prescribed is not None:  # rows held at a known pressure (an inflow reservoir)
        held, held_value = prescribed
        dirichlet |= held[index]
        value = np.where(held[index], held_value[index] - offset, value)
    diag = np.bincount(li, c, minlength=m) + np.bincount(lj, c, minlength=m)
    ghost_diag = ghost_rhs = None
    if surface_ghost is not None:
        ghost_diag, ghost_rhs = (np.where(dirichlet, 0.0, part[index]) for part in surface_ghost)
        diag = diag + ghost_diag

    known, triplets = _split_pairs(li, lj, c, dirichlet, diag)
    # The pairs between unknowns are let go before the conversion to CSR, the step's peak
    # of memory (0.22 KB a particle in 2D); a scene that needs pins gathers them again.
    del li, lj, c
    matrix = _matrix(triplets, m)
    del triplets

    # Every connected set of unknowns needs a Dirichlet neighbour, else pin one of it.
    # Dirichlet rows have no off-diagonal entries, so the matrix's own graph gives the
    # components of the free rows (each Dirichlet row is a component of its own).
    n_comp, label = _components(matrix)
    toucher = np.concatenate([free_rows for free_rows, _, _ in known])  # has a Dirichlet neighbour
    anchored = np.zeros(n_comp, dtype=bool)
    anchored[label[toucher]] = True
    anchored[label[dirichlet]] = True  # a Dirichlet row's own component needs no pin
    if ghost_diag is not None:
        anchored[label[ghost_diag > 0.0]] = True  # held by its virtual neighbours
    floating = np.flatnonzero(~anchored)
    pinned = 0
    if floating.size:
        first = np.full(n_comp, -1)
        rows = np.arange(m)[::-1]
        first[label[rows]] = rows
        dirichlet[first[floating]] = True
        value[first[floating]] = -offset[first[floating]]  # the pinned pressure is 0
        pinned = int(floating.size)
        del matrix
        known, triplets = _split_pairs(*_unknown_pairs(pk, coefficients, unknown, index), dirichlet, diag)
        matrix = _matrix(triplets, m)
        del triplets

    in_floating = np.zeros(n_comp, dtype=bool)
    in_floating[floating] = True
    scale = _dirichlet_scale(diag, dirichlet)

    def right_hand_side(source: np.ndarray, held: np.ndarray) -> np.ndarray:
        b = -source
        if floating.size:
            # A component with no Dirichlet neighbour is a pure Neumann problem: its
            # right-hand side must have zero sum to be solvable, so remove its mean
            # (the pinned row then only fixes the free constant). This is done before the
            # pinned row's known value moves to its neighbours' right-hand side: that
            # part is what pinning the constant adds, not part of the Neumann data.
            sums = np.bincount(label, b, minlength=n_comp)
            counts = np.bincount(label, minlength=n_comp)
            b = np.where(in_floating[label], b - (sums / np.maximum(counts, 1))[label], b)
        # Known pressures of Dirichlet neighbours move to the right-hand side.
        if np.any(held != 0.0):
            for free_rows, held_rows, held_c in known:
                b = b + np.bincount(free_rows, held_c * held.take(held_rows), minlength=m)
        return np.where(dirichlet, scale * held, b)

    # The density term corrects the packing of water; rigid bodies keep their own.
    density_term = alpha * rho0 * (1.0 - density_ratio[index]) / dt**2
    if density_rows is not None:
        density_term = np.where(density_rows[index], density_term, 0.0)
    source = (rho0 / dt) * div_u_star[index] - boundary_laplacian[index]
    if ghost_rhs is not None:
        source = source - ghost_rhs  # b = -source
    density_rhs = None
    if separate_density:
        density_rhs = right_hand_side(density_term, np.zeros(m))
    else:
        source = source + density_term
    return PPESystem(
        matrix=matrix,
        rhs=right_hand_side(source, value),
        index=index,
        dirichlet=dirichlet,
        pinned=pinned,
        dirichlet_value=value,
        density_rhs=density_rhs,
    )


def _split_pairs(
    li: np.ndarray, lj: np.ndarray, c: np.ndarray, dirichlet: np.ndarray, diag: np.ndarray
) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], tuple]:
    """The pairs of rows split by their Dirichlet ends: the known pressures' shares in the
    free rows' equations (_known_pairs), and the COO triplets of -L (_triplets) from the
    pairs with neither end Dirichlet, with the diagonal `diag` (Dirichlet rows scaled)."""
    known_i, known_j, free_pair = _pair_ends(li, lj, dirichlet)
    known = _known_pairs(li, lj, c, known_i, known_j)
    del known_i, known_j
    scale = _dirichlet_scale(diag, dirichlet)
    return known, _triplets(li, lj, c, free_pair, np.where(dirichlet | (diag <= 0.0), scale, diag))


def _pair_ends(
    li: np.ndarray, lj: np.ndarray, dirichlet: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pair of rows: its i end alone Dirichlet, its j end alone Dirichlet, neither."""
    at_i, at_j = dirichlet.take(li), dirichlet.take(lj)
    either = at_i | at_j
    known_i = at_i & ~at_j
    known_j = either ^ at_i  # at_j & ~at_i
    np.logical_not(either, out=either)
    return known_i, known_j, either


def _known_pairs(
    li: np.ndarray, lj: np.ndarray, c: np.ndarray, known_i: np.ndarray, known_j: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(free row, Dirichlet row, coefficient) of the pairs with a Dirichlet j end, then of
    those with a Dirichlet i end: the known pressures' shares in the free rows' equations."""
    at_j, at_i = np.flatnonzero(known_j), np.flatnonzero(known_i)
    return [(li.take(at_j), lj.take(at_j), c.take(at_j)), (lj.take(at_i), li.take(at_i), c.take(at_i))]


def _components(matrix: sp.csr_matrix) -> tuple[int, np.ndarray]:
    """The connected components of a structurally symmetric matrix's graph: their count
    and each row's label. pyamg's amg_core.connected_components (a search over the CSR
    arrays) took 4.7 ms where scipy.sparse.csgraph.connected_components took 25 (92k rows
    of a developed dam break's PPE, the same 647 components); it needs the symmetric
    structure, which the PPE matrix has."""
    label = np.empty(matrix.shape[0], dtype=matrix.indices.dtype)
    indptr = matrix.indptr.astype(label.dtype, copy=False)
    amg_core.connected_components(matrix.shape[0], indptr, matrix.indices, label)
    return (int(label.max()) + 1 if label.size else 0), label


def _unknown_pairs(
    pk: PairKernel, coefficients: np.ndarray, unknown: np.ndarray, index: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row numbers (positions in `index`, int32: what the matrix's indices are) of both
    ends of the pairs between two unknowns, and their coefficients. Gathered as int32 and
    selected by a mask, they and their temporaries take half the bytes of int64 pair
    indices: this is held until the matrix is made, the step's peak of memory."""
    local = np.full(pk.n, -1, dtype=np.int32)
    local[index] = np.arange(index.size, dtype=np.int32)
    both = unknown.take(pk.i) & unknown.take(pk.j)
    return local.take(pk.i).compress(both), local.take(pk.j).compress(both), coefficients.compress(both)


def _dirichlet_scale(diag: np.ndarray, dirichlet: np.ndarray) -> float:
    """The diagonal given to Dirichlet rows: the mean free diagonal, so that the
    identity rows do not spoil the matrix's conditioning (1/m^2)."""
    positive = diag[~dirichlet]
    return float(positive.mean()) if positive.size and positive.mean() > 0 else 1.0


def _matrix(triplets: tuple[np.ndarray, tuple[np.ndarray, np.ndarray]], m: int) -> sp.csr_matrix:
    """-L over the m unknowns from its COO triplets (_triplets): off-diagonals -c_ij
    between free rows, the diagonal sum of c, and scaled identity rows (and zero
    columns) for Dirichlet rows."""
    coo = sp.coo_matrix(triplets, shape=(m, m))
    # Pairs are unique, so there are no duplicates to sum: skipping that pass (a sort of
    # every row) halves the conversion. Rows stay unsorted; pyamg sorts what it needs.
    coo.has_canonical_format = True
    return coo.tocsr()


def _triplets(
    li: np.ndarray, lj: np.ndarray, c: np.ndarray, free_pair: np.ndarray, diag: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """(values, (rows, cols)) of -L: -c_ij at (i, j) and (j, i) of the free pairs, then the
    diagonal. Rows and columns are int32 (what scipy would convert them to); the free
    pairs are written into them in place, without a gathered copy, since this is held
    through the conversion to CSR that follows, the step's peak of memory."""
    free, m = int(np.count_nonzero(free_pair)), diag.size
    rows = np.empty(2 * free + m, dtype=np.int32)
    cols = np.empty_like(rows)
    values = np.empty(rows.size)
    ends_i, ends_j = slice(0, free), slice(free, 2 * free)
    np.compress(free_pair, li, out=rows[ends_i])
    np.compress(free_pair, lj, out=rows[ends_j])
    cols[ends_i], cols[ends_j] = rows[ends_j], rows[ends_i]
    rows[2 * free :] = cols[2 * free :] = np.arange(m, dtype=np.int32)
    np.compress(free_pair, c, out=values[ends_i])
    np.negative(values[ends_i], out=values[ends_i])
    values[ends_j] = values[ends_i]
    values[2 * free :] = diag
    return values, (rows, cols)


# Coarsest levels up to this size are solved by a dense inverse, larger ones by a sparse LU
# (_coarse_solve): measured on the PPE matrices of small dam breaks with one BLAS thread,
# the inverse's set-up (Cholesky, then n right-hand sides) against splu's was 1.9 against
# 1.1 ms at 242 rows and 101 against 6.9 at 1152, each application 13.5 against 19 us and
# 202 against 96; with 10-20 applications a step and a set-up every step or every 20, the
# two cost the same near 300 rows. pyamg stops coarsening at 200 rows (max_coarse), so
# only a hierarchy that could not coarsen (a single level: still water that is all free
# surface, a scene of a few hundred unknowns) has more.
COARSE_DENSE_LIMIT = 300

# Pre-smoothing by a forward Gauss-Seidel sweep and post-smoothing by a backward one keep
# the V-cycle symmetric (the post-smoother is the pre-smoother's adjoint), as CG needs,
# for half the sweeps of pyamg's default symmetric sweeps before and after: on 80 PPE
# systems of a developed dam break (9.8k unknowns) 8.0 CG iterations instead of 7.0 and
# 12.2 ms a solve instead of 15.5.
PRESMOOTHER = ("gauss_seidel", {"sweep": "forward"})
POSTSMOOTHER = ("gauss_seidel", {"sweep": "backward"})


def _direct_smoother(smoother, A: sp.csr_matrix):
    """pyamg's Gauss-Seidel smoother as direct amg_core sweeps over A's arrays: the
    wrapper checks and converts its arguments on every call (about 30 us of a 110 us
    symmetric sweep on 5k rows, three times per symmetric sweep), which on the small
    levels of a hierarchy is most of the cost. Any other smoother is returned as it is."""
    if not (
        _is_plain_gauss_seidel(smoother)
        and sp.issparse(A)
        and A.format == "csr"
        and A.dtype == np.float64
        and A.indices.dtype == np.int32
        and A.indptr.dtype == np.int32
    ):
        return smoother
    n = A.shape[0]
    forward, backward = (0, n, 1), (n - 1, -1, -1)
    sweep = smoother.keywords.get("sweep", "forward")
    passes = {"forward": [forward], "backward": [backward], "symmetric": [forward, backward]}[sweep]
    passes = passes * int(smoother.keywords.get("iterations", 1))
    indptr, indices, data = A.indptr, A.indices, A.data

    def relax(_A, x, b):
        for start, stop, step in passes:
            amg_core.gauss_seidel(indptr, indices, data, x, b, start, stop, step)

    return relax


def _is_plain_gauss_seidel(smoother) -> bool:
    """Whether a pyamg level smoother is plain Gauss-Seidel, which keeps nothing of the
    matrix it was set up with (it takes A at each call): such a smoother stays right
    when the level's matrix is replaced."""
    return (
        isinstance(smoother, functools.partial)
        and smoother.func is relaxation.gauss_seidel
        and set(smoother.keywords) <= {"iterations", "sweep"}
    )


def _coarse_solve(A: sp.csr_matrix):
    """The coarsest level's solve: its dense inverse (by Cholesky, the level being SPD)
    applied as a matrix product when the level is small, about 5 us against pyamg's
    sparse LU behind a wrapper at about 100 us for 155 unknowns; a sparse LU of its own
    when the level is large (COARSE_DENSE_LIMIT) or not positive definite."""
    if A.shape[0] <= COARSE_DENSE_LIMIT:
        try:
            factor = scipy.linalg.cho_factor(A.toarray(), check_finite=False)
        except np.linalg.LinAlgError:
            factor = None
        if factor is not None:
            inverse = scipy.linalg.cho_solve(factor, np.eye(A.shape[0]), check_finite=False)
            return lambda b: inverse @ b
    return scipy.sparse.linalg.splu(sp.csc_matrix(A)).solve


@dataclass(frozen=True)
class Hierarchy:
    """The levels of an AMG hierarchy: each level's operator A_k, restriction R_k and
    prolongation P_k (A_{k+1} = R_k A_k P_k), and pyamg's smoothers per level."""

    matrices: tuple
    restrictions: tuple
    prolongations: tuple
    presmoothers: tuple
    postsmoothers: tuple

    @classmethod
    def of(cls, ml: pyamg.multilevel.MultilevelSolver) -> Hierarchy:
        levels = ml.levels
        return cls(
            matrices=tuple(level.A for level in levels),
            restrictions=tuple(level.R for level in levels[:-1]),
            prolongations=tuple(level.P for level in levels[:-1]),
            presmoothers=tuple(level.presmoother for level in levels[:-1]),
            postsmoothers=tuple(level.postsmoother for level in levels[:-1]),
        )

    @property
    def galerkin_ready(self) -> bool:
        """Whether `galerkin` may replace the levels' matrices: the smoothers keep no
        state of the matrices they were set up with."""
        return all(map(_is_plain_gauss_seidel, self.presmoothers + self.postsmoothers))

    @functools.cached_property
    def coarse_solve(self):
        """The coarsest level's solve (_coarse_solve), made once per hierarchy: CG's
        preconditioner and the density term's cycle over the same levels share it."""
        return _coarse_solve(self.matrices[-1])

    @functools.cached_property
    def symmetric_cycle(self) -> LinearOperator:
        """A V-cycle with symmetric Gauss-Seidel sweeps before and after the coarse
        correction (the density term's operator, PressureSolver.density_pressure), made
        once per hierarchy. A followed hierarchy is a new one each step: following it and
        making both cycles took 0.57 ms at 92k unknowns (6 levels), its coarsest solve
        shared."""
        return v_cycle(self, sweeps=("symmetric", "symmetric"))

    @property
    def rows(self) -> int:
        """The finest level's rows (also once its matrix is let go, `without_finest`)."""
        if self.prolongations:
            return self.prolongations[0].shape[0]
        return self.matrices[0].shape[0]

    def without_finest(self) -> Hierarchy:
        """The same levels with the finest matrix let go (None), for a hierarchy that will
        take a new one (with_finest, galerkin) before it is used again; the coarsest solve
        is shared. Only for two or more levels: a single level's finest is its coarsest."""
        if len(self.matrices) < 2:
            raise ValueError("Hierarchy.without_finest: a single level keeps its matrix")
        return self._under_finest(None)

    def _under_finest(self, matrix: sp.csr_matrix | None) -> Hierarchy:
        """These levels with `matrix` as the finest level's; the coarsest solve shared where
        there are coarse levels (the coarsest matrix is then the same object)."""
        replaced = dataclasses.replace(self, matrices=(matrix,) + self.matrices[1:])
        if len(self.matrices) > 1:
            replaced.__dict__["coarse_solve"] = self.coarse_solve  # functools.cached_property's slot
        return replaced

    def _check_finest(self, matrix: sp.csr_matrix, caller: str) -> None:
        """A new finest matrix must have the old one's rows, and the smoothers must keep
        nothing of the matrices they were set up with."""
        if not self.galerkin_ready:
            raise ValueError(f"Hierarchy.{caller} needs plain Gauss-Seidel smoothers on every level")
        if matrix.shape != (self.rows, self.rows):
            shapes = f"matrix {matrix.shape}, hierarchy {(self.rows, self.rows)}"
            raise ValueError(f"Hierarchy.{caller}: {shapes}")

    def with_finest(self, matrix: sp.csr_matrix) -> Hierarchy:
        """The same transfers and coarse operators under a new finest matrix (same rows),
        for nothing: the finest level's smoother and residual then act on the matrix CG
        solves, the coarse correction on the set-up's coarse operators.

        A kept hierarchy went stale mostly through its finest level: on 19 consecutive
        PPE systems of a developed dam break (92k unknowns, engine fb75aff) CG took 8
        iterations with a fresh hierarchy, 10-15 (12.1 on average) with the same
        hierarchy kept for up to 18 steps, and 8 on every one with only its finest
        matrix replaced, as many as with every coarse operator recomputed (galerkin,
        about 55 ms a step there). The cycle stays a symmetric positive definite
        preconditioner: Gauss-Seidel forward before and backward after on the matrix
        itself, and a coarse correction with a symmetric positive definite coarse
        operator. The coarsest solve is shared, not made again, while there are coarse
        levels."""
        self._check_finest(matrix, "with_finest")
        return self._under_finest(matrix)

    def galerkin(self, matrix: sp.csr_matrix) -> Hierarchy:
        """The same transfers over a new finest matrix (same rows), with every coarse
        operator its Galerkin product again, A_{k+1} = (R_k A_k) P_k.

        In a developed dam break (9.8k unknowns) CG took 7 iterations with a fresh
        hierarchy and 15-19 with the last step's as it was, but 7-8 with the last step's
        transfers under the new matrix and its coarse operators recomputed, for up to 40
        steps; the products cost about 9 ms against 33 ms for a new set-up. Most of that
        was the finest level: at 92k unknowns with_finest, which costs nothing, did as
        well as the products (its doc), so they are made only once a followed hierarchy
        falls behind (PressureSolver). (R A) P is cheaper than R (A P) here: R has fewer
        rows than A has columns."""
        self._check_finest(matrix, "galerkin")
        matrices = [matrix]
        for restriction, prolongation in zip(self.restrictions, self.prolongations):
            matrices.append(((restriction @ matrices[-1]) @ prolongation).tocsr())
        return dataclasses.replace(self, matrices=tuple(matrices))


def v_cycle(
    hierarchy: Hierarchy | pyamg.multilevel.MultilevelSolver, sweeps: tuple[str, str] | None = None
) -> LinearOperator:
    """One multigrid V-cycle from a zero guess, as a CG preconditioner.

    `sweeps` (directions "forward", "backward" or "symmetric", before and after the
    coarse correction) replaces the hierarchy's own smoothers by one Gauss-Seidel sweep
    each on every level.

    The same cycle as pyamg's `ml.aspreconditioner("V")`, whose `solve(maxiter=1)` also
    computes the residual norm before and after the cycle: two extra fine-level matrix
    products and three norms per CG iteration, about a third of the solve's time here.
    Its Gauss-Seidel sweeps and coarsest solve are called directly (_direct_smoother,
    _coarse_solve): in a developed dam break of 4.6k particles the hierarchy's coarse
    levels had taken as long as the finest, mostly in wrappers.
    """
    if not isinstance(hierarchy, Hierarchy):
        hierarchy = Hierarchy.of(hierarchy)
    matrices, restrictions = hierarchy.matrices, hierarchy.restrictions
    prolongations = hierarchy.prolongations
    presmoothers, postsmoothers = hierarchy.presmoothers, hierarchy.postsmoothers
    if sweeps is not None:
        presmoothers, postsmoothers = (
            [functools.partial(relaxation.gauss_seidel, iterations=1, sweep=direction)] * len(restrictions)
            for direction in sweeps
        )
    pre = [_direct_smoother(s, A) for s, A in zip(presmoothers, matrices)]
    post = [_direct_smoother(s, A) for s, A in zip(postsmoothers, matrices)]
    coarsest = hierarchy.coarse_solve
    levels = len(matrices) - 1

    # Down and up in two loops, not a recursive closure: a closure that calls itself is a
    # reference cycle, which kept every replaced cycle and its finest matrix alive until
    # the garbage collector ran (0.7 KB a particle after 6 steps of a 2D dam break).
    def apply(b: np.ndarray) -> np.ndarray:
        b = np.ravel(b)
        smoothed, rights = [], []
        for level in range(levels):  # pre-smooth from zero, restrict the residual
            x = np.zeros_like(b)
            pre[level](matrices[level], x, b)
            smoothed.append(x)
            rights.append(b)
            b = restrictions[level] @ (b - matrices[level] @ x)
        coarse_x = coarsest(b)
        for level in reversed(range(levels)):  # correct, post-smooth
            x = smoothed[level]
            x += prolongations[level] @ coarse_x
            post[level](matrices[level], x, rights[level])
            coarse_x = x
        return coarse_x

    return LinearOperator(matrices[0].shape, matvec=apply, dtype=float)


class PressureSolver:
    """AMG-preconditioned CG, keeping its multigrid hierarchy across steps.

    A new hierarchy is set up when the system size changes or after `rebuild_interval`
    solves. A kept one takes each step's matrix as its finest level
    (Hierarchy.with_finest, for nothing), keeping its transfers and coarse operators;
    once CG with it needs more than `rebuild_growth` times the iterations it needed
    right after the set-up, plus 5 (or misses the tolerance), its coarse operators are
    recomputed for each step's matrix too (Hierarchy.galerkin) until the next set-up,
    and if CG still needs that many, the hierarchy is set up anew. The products cost
    about five CG iterations (55 ms against 10-11 ms per iteration at 92k unknowns), so
    they are made only where a kept hierarchy has shown it needs them. With the finest
    level followed, a developed dam break at 92k unknowns took 8 iterations a step for
    18 steps after a set-up, as with a fresh hierarchy (10-15 with the hierarchy kept
    as it was, before the finest level was followed).

    Systems with pinned rows (a closed box with no free surface, a pure Neumann problem
    held by one pin per component) keep the hierarchy as it was set up (no level
    followed), and so does a later system without pins over a hierarchy set up for one:
    in the Taylor-Green vortex at alpha = 1 (dx 1/32), where voids open and the box gets
    free-surface rows after about 19 steps, following the finest level there made 3 of
    13 runs (ppe_rtol 4e-7 to 5e-6) run away, none as it was; since CG starts from the
    pressure less its density part, 5 of 13, and 7 of the other 8 lost 95% of their
    energy. They are set up anew instead of recomputed: in the Taylor-Green vortex at
    alpha = 1 (dx 1/64) the density term's V-cycle over recomputed coarse operators
    drove the kinetic energy to 262 times its start, where with the hierarchy set up anew
    or kept as it is the vortex decays as it should (to 0.44-0.49 of its energy).

    `keep_setup_matrix`: keep the matrix each hierarchy was set up from, which `export`
    needs (a checkpoint) and which is otherwise a whole PPE matrix held for nothing
    (0.23 KB a particle in 2D).
    """

    def __init__(
        self,
        method: str = "smoothed_aggregation",
        rtol: float = 1e-7,
        maxiter: int = 500,
        rebuild_interval: int = 20,
        rebuild_growth: float = 1.5,
        keep_setup_matrix: bool = True,
    ) -> None:
        if method not in ("smoothed_aggregation", "ruge_stuben"):
            raise ValueError(f"numerics.amg: unknown method {method!r}")
        self.method = method
        self.rtol = rtol
        self.maxiter = maxiter
        self.rebuild_interval = rebuild_interval
        self.rebuild_growth = rebuild_growth
        self.keep_setup_matrix = keep_setup_matrix
        self._hierarchy: Hierarchy | None = None
        self._preconditioner = None
        self._built_from: sp.csr_matrix | None = None
        self._size = -1
        self._age = 0
        self._fresh_iterations = 0
        self._recompute = False  # recompute the kept hierarchy's coarse operators each solve
        self._built_pinned = False  # the hierarchy was set up for a system with pinned rows

    def _build(self, matrix: sp.csr_matrix, pinned: bool = False) -> None:
        # The set-up is a peak of the step's memory (pyamg's strength and interpolation
        # copy the matrix): the hierarchy it replaces, and the matrix that one was set up
        # from, are let go first (0.15 KB a particle in 2D, 0.23 more with checkpoints).
        self._hierarchy = self._preconditioner = self._built_from = None
        smoothers = dict(presmoother=PRESMOOTHER, postsmoother=POSTSMOOTHER)
        if self.method == "smoothed_aggregation":
            ml = pyamg.smoothed_aggregation_solver(matrix, symmetry="symmetric", max_coarse=200, **smoothers)
        else:
            ml = pyamg.ruge_stuben_solver(matrix, max_coarse=200, **smoothers)
        self._hierarchy = Hierarchy.of(ml)
        self._preconditioner = v_cycle(self._hierarchy)
        if self.keep_setup_matrix:  # not copied: a new matrix is assembled each step
            self._built_from = matrix
        self._size = matrix.shape[0]
        self._age = 0
        self._recompute = False
        self._built_pinned = pinned

    def _galerkin(self, matrix: sp.csr_matrix) -> None:
        self._hierarchy = self._hierarchy.galerkin(matrix)
        self._preconditioner = v_cycle(self._hierarchy)

    def release_finest(self) -> None:
        """Let go of the last system's matrix, which the kept hierarchy holds as its finest
        level, before the next system is assembled: assembly is the step's peak of memory,
        and that matrix was 0.23 KB a particle of it in 2D (docs/performance.md, tenth
        round). The next solve follows the hierarchy to its own matrix, as it would have.
        Kept: a hierarchy set up for a system with pinned rows (it is used as it was set
        up, class doc), a single-level one (its finest level is its coarsest), and the
        set-up matrix that `keep_setup_matrix` holds anyway."""
        hierarchy = self._hierarchy
        if (
            hierarchy is None
            or self._built_pinned
            or len(hierarchy.matrices) < 2
            or hierarchy.matrices[0] is None
            or hierarchy.matrices[0] is self._built_from
        ):
            return
        self._hierarchy = hierarchy.without_finest()
        self._preconditioner = None  # its cycle holds the matrix too; _follow makes the next

    def _cannot_take(self, system: PPESystem) -> bool:
        """Whether the kept hierarchy cannot serve this system at all: none yet, another
        size, or a pinned system after the finest level was let go (release_finest), which a
        hierarchy set up without pins cannot take as its finest (class doc)."""
        return (
            self._hierarchy is None
            or self._size != system.matrix.shape[0]
            or (system.pinned > 0 and self._hierarchy.matrices[0] is None)
        )

    def _needs_setup(self, system: PPESystem) -> bool:
        """A new hierarchy for this system: the kept one cannot take it, or is old enough."""
        return self._cannot_take(system) or self._age >= self.rebuild_interval

    def _follow(self, system: PPESystem) -> None:
        """Bring the kept hierarchy to this step's matrix: its coarse operators too once
        it has fallen behind, else its finest level only; neither for a system with
        pinned rows, nor the finest level over a hierarchy set up for one (class doc)."""
        matrix = system.matrix
        if system.pinned or self._hierarchy.matrices[0] is matrix:
            return
        if self._recompute:
            self._galerkin(matrix)
        elif not self._built_pinned:
            self._hierarchy = self._hierarchy.with_finest(matrix)
            self._preconditioner = v_cycle(self._hierarchy)

    def export(self) -> dict:
        """What restore() needs to go on exactly as this solver would: the matrix the
        hierarchy was built from (setup is deterministic) and the rebuild bookkeeping."""
        if self._hierarchy is not None and self._built_from is None:
            raise RuntimeError("PressureSolver.export: keep_setup_matrix=False keeps no set-up matrix")
        out = {
            "age": self._age,
            "size": self._size,
            "fresh_iterations": self._fresh_iterations,
            "recompute": int(self._recompute),
            "built_pinned": int(self._built_pinned),
        }
        if self._built_from is not None:
            matrix = self._built_from.tocsr()
            out.update(
                data=matrix.data, indices=matrix.indices, indptr=matrix.indptr, shape=np.array(matrix.shape)
            )
        return out

    def restore(self, saved: dict) -> None:
        if "data" in saved:
            shape = tuple(int(n) for n in saved["shape"])
            matrix = sp.csr_matrix((saved["data"], saved["indices"], saved["indptr"]), shape=shape)
            self._build(matrix, bool(saved.get("built_pinned", 0)))
        self._age = int(saved["age"])
        self._size = int(saved["size"])
        self._fresh_iterations = int(saved["fresh_iterations"])
        self._recompute = bool(saved.get("recompute", 0))

    def _cg(self, system: PPESystem, x0: np.ndarray, maxiter: int | None = None) -> tuple[np.ndarray, int]:
        """CG from x0 for at most `maxiter` iterations (default self.maxiter): p and the count."""
        count = [0]

        def tick(_):
            count[0] += 1

        p, _info = cg(
            system.matrix,
            system.rhs,
            x0=x0,
            rtol=self.rtol,
            atol=0.0,
            maxiter=self.maxiter if maxiter is None else maxiter,
            M=self._preconditioner,
            callback=tick,
        )
        return p, count[0]

    def solve(self, system: PPESystem, x0: np.ndarray | None = None) -> tuple[np.ndarray, SolveReport]:
        """Pressures of the system's rows; x0 (same rows) warm-starts CG."""
        b = system.rhs
        b_norm = float(np.linalg.norm(b))
        if not np.isfinite(b_norm):  # NaN or inf upstream: CG would spend maxiter on it
            return np.full_like(b, np.nan), SolveReport(0, float("nan"), False, False)
        if b_norm == 0.0:
            return np.zeros_like(b), SolveReport(0, 0.0, True, False)
        known = np.zeros_like(b) if system.dirichlet_value is None else system.dirichlet_value
        x0 = known.copy() if x0 is None else np.where(system.dirichlet, known, x0)
        rebuilt = False
        if self._needs_setup(system):
            self._build(system.matrix, system.pinned > 0)
            rebuilt = True
        else:
            self._follow(system)
        p, iterations = self._cg(system, x0)
        residual = float(np.linalg.norm(b - system.matrix @ p)) / b_norm
        limit = self.rebuild_growth * max(self._fresh_iterations, 1) + 5
        if not rebuilt and (residual > self.rtol or iterations > limit):
            if self._recompute or system.pinned:  # stale transfers, or a closed box (class doc)
                self._build(system.matrix, system.pinned > 0)
                rebuilt = True
            else:
                self._galerkin(system.matrix)
                self._recompute = True
            if residual > self.rtol and iterations < self.maxiter:  # maxiter caps the solve's total
                p, more = self._cg(system, p, self.maxiter - iterations)
                iterations += more
                residual = float(np.linalg.norm(b - system.matrix @ p)) / b_norm
        if rebuilt:
            self._fresh_iterations = iterations
        self._age += 1
        converged = bool(np.isfinite(residual) and residual <= self.rtol * 1.0001)
        return p, SolveReport(iterations, residual, converged, rebuilt)

    def density_pressure(self, system: PPESystem) -> np.ndarray:
        """The density term's pressure p_rho ~ A^-1 b_rho (b_rho = `system.density_rhs`) as
        one V-cycle of the hierarchy `solve` has just used, with symmetric Gauss-Seidel
        sweeps before and after: B b_rho, zero on Dirichlet rows. (CG's preconditioner
        sweeps forward, then backward; as the density term's operator that cycle drove
        the Taylor-Green vortex at alpha = 1, dx 1/32, to 1000 times its kinetic energy,
        where the symmetric sweeps keep it decaying.)

        p_rho corrects the particles' packing, which does not need it to the solve's
        tolerance: B is spectrally equivalent to A^-1 (the eigenvalues of B A were
        0.31-1.43 in a dam break at L/40), so each mode of the density error relaxes at
        0.3-1.4 times the rate alpha sets, for the cost of one CG iteration; solving
        it exactly took 12-15 iterations a step, as many as the whole system."""
        b = system.density_rhs
        if self._cannot_take(system):
            self._build(system.matrix, system.pinned > 0)
        else:
            self._follow(system)  # solve() returned early (zero right-hand side)
        return np.where(system.dirichlet, 0.0, self._hierarchy.symmetric_cycle.matvec(b))
