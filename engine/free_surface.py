"""The "ghost" free-surface condition of the pressure solve, which keeps the surface particles' continuity.

The default ("dirichlet") holds a free-surface particle (kernel sum sigma below the
threshold) at p = 0: its divergence is not constrained, and the row beneath it sees p = 0
one spacing away rather than at the surface. The ghost condition keeps such particles as
unknowns and fills the part of their kernel support that lies outside the water with
virtual particles whose pressure is given, a kernel-deficiency (ghost-fluid) Dirichlet
condition. For the pair Laplacian lap f_i = sum_j c_ij (f_j - f_i) (operators.py) the
missing neighbours k add sum_k c_k (p_k - p_i). Writing, over the present neighbours j
(water, bodies and walls alike),

    C_i = sum_j c_ij,   m_i = -sum_j c_ij (x_j - x_i)   (1/m^2, 1/m),

m_i is the c-weighted first moment of the missing neighbours wherever the full support
would be a regular lattice (whose first moment vanishes), and points out of the water.
With the virtual pressures a linear function of the distance along n_i = m_i/|m_i| that
vanishes at a distance d_i from the particle,

    sum_k c_k (p_k - p_i) = -c*_i p_i,   c*_i = |m_i| / d_i,

and in the unknown of the solve, q = p - p_ref (p_ref = rho0 a.(x - lo), pressure.py),
sum_k c_k (q_k - q_i) = -c*_i (q_i + p_ref_i) - rho0 a.m_i: row i of -L q = b gains c*_i
on its diagonal and -c*_i p_ref_i - rho0 a.m_i on its right-hand side. Still water keeps
q constant (at rest) exactly when every such row puts p = 0 at the same height.

The distance d_i: p = 0 at the free surface, d_i its distance estimated from the
particle's kernel sum by the profile under a flat lattice surface (top row sigma_0 at
dx/2, the next at 3 dx/2, ..., whole support at the support radius), so that the rows
whose support is cut (the free surface and the particles next to it with a kernel sum
below 0.99, step.py GHOST_SIGMA) put p = 0 on the same surface. (Tried and dropped: p = 0
at the virtual particles themselves, c*_i = C_full - C_i with C_full the sum over a whole
lattice support, on the free-surface rows only: the row beneath them then puts its p = 0
elsewhere, and a still tank ran away at step 1850; docs/stability.md.)

Particles with sigma below a lower bound (isolated spray, with few or no neighbours and
so no direction) keep p = 0.

The pressure gradient of these rows sees the same virtual neighbours (ghost_gradient):
without them a still tank ran away at step 677. Wall particles in the air (a tank's side
wall above the water, engine/step.py _air_walls) count as missing, else they tilt n in
the corner and put its surface too high. Measured against the default: docs/stability.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import Kernel
from .operators import PairKernel, eta_squared, over_parts, radial_laplacian_weight


@dataclass(frozen=True)
class GhostRows:
    """The rows with virtual neighbours, as the pressure gradient needs them (ghost_gradient)."""

    index: np.ndarray  # (k,) particle ids
    moment: np.ndarray  # (k, d, d) their present moment matrices M_i
    normal: np.ndarray  # (k, d) n_i = m_i/|m_i|, out of the water
    distance: np.ndarray  # (k,) m, where the virtual neighbours put p = 0 along n_i


def _lattice_support(kernel: Kernel, dx: float, dim: int) -> np.ndarray:
    """Lattice offsets (m) within the kernel support of the origin, the origin included."""
    reach = int(np.ceil(kernel.support / dx))
    axis = np.arange(-reach, reach + 1) * dx
    grids = np.meshgrid(*([axis] * dim), indexing="ij")
    points = np.stack([g.ravel() for g in grids], axis=1)
    return points[np.linalg.norm(points, axis=1) < kernel.support]


def full_support_coefficient(kernel: Kernel, dx: float, dim: int) -> float:
    """C_full = sum_k c_0k over a whole lattice support (1/m^2), with the pair coefficient of
    operators.laplacian_coefficients for particles of volume dx^dim (the scale below which
    a row's missing moment is round-off, step.py GHOST_MOMENT)."""
    points = _lattice_support(kernel, dx, dim)
    r = np.linalg.norm(points, axis=1)
    points, r = points[r > 0], r[r > 0]
    _w, dwdr_over_r = kernel.w_and_dwdr_over_r(r)
    weight = radial_laplacian_weight(r, dwdr_over_r, eta_squared(kernel))
    return float(dx**dim * weight.sum())


def surface_profile(kernel: Kernel, dx: float, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Kernel sums (normalised by the whole lattice's) of the rows under a flat free surface
    of the lattice, k = 0, 1, ... from the top while the support is cut, with their
    distances to the surface (k + 1/2) dx, and last (1, support radius): increasing
    arrays for np.interp (the "ghost" condition's d from sigma)."""
    points = _lattice_support(kernel, dx, dim)
    w, _ = kernel.w_and_dwdr_over_r(np.linalg.norm(points, axis=1))
    whole = float(w.sum())
    sigma, depth = [], []
    k = 0
    while k * dx < kernel.support:
        s = float(w[points[:, -1] <= k * dx + 1e-12 * dx].sum()) / whole
        if s >= 1.0 - 1e-12:
            break
        sigma.append(s)
        depth.append((k + 0.5) * dx)
        k += 1
    return np.array(sigma + [1.0]), np.array(depth + [kernel.support])


def missing_moment(pk: PairKernel, coefficients: np.ndarray) -> np.ndarray:
    """m_i = -sum_j c_ij (x_j - x_i) over every pair (1/m, (n, d); r_vec = x_i - x_j on
    the pair's i end): the missing neighbours' c-weighted first moment (module doc)."""

    def pair_sum(part: PairKernel, span: slice) -> np.ndarray:
        c = coefficients[span]
        return part.pair_matrix(c, -c) @ part.pairs.r_vec

    return over_parts(pk, pair_sum)


def ghost_terms(
    rows: np.ndarray,
    c_star: np.ndarray,
    moment: np.ndarray,
    reference: np.ndarray,
    wet: np.ndarray,
    rho0: float,
    acceleration: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The rows' diagonal c*_i (1/m^2) and right-hand side -c*_i p_ref_i - rho0 a.m_i
    (Pa/m^2; the virtual part of the reference only where the water's reference applies),
    zero elsewhere (module doc)."""
    diag = np.where(rows, c_star, 0.0)
    tilt = rho0 * (moment @ acceleration)
    rhs = np.where(rows, -diag * reference - np.where(wet, tilt, 0.0), 0.0)
    return diag, rhs


def full_support_moment(kernel: Kernel, dx: float, dim: int) -> float:
    """mu, the lattice's moment matrix mu I = sum_k V (x_k - x_0) (x) grad W_0k over a whole
    support (operators.moment_matrix; about 0.97 for Wendland C2 at h = 1.3 dx)."""
    points = _lattice_support(kernel, dx, dim)
    r = np.linalg.norm(points, axis=1)
    _w, dwdr_over_r = kernel.w_and_dwdr_over_r(r)
    return float(-(dx**dim) * np.sum(dwdr_over_r * points[:, 0] ** 2))


def ghost_gradient(
    raw: np.ndarray,
    corrected: np.ndarray,
    p: np.ndarray,
    moment: np.ndarray,
    normal: np.ndarray,
    distance: np.ndarray,
    mu: float,
) -> np.ndarray:
    """The pressure gradient of the ghost rows (k, d) with the solve's virtual neighbours.

    They hold p_k = p_i + gamma_i.(x_k - x_i) with, along n_i, the solve's slope -p_i/d_i
    (p = 0 at distance d_i) and, across it, the tangential part of the particle's own
    corrected gradient G_i (`corrected`): gamma = G - (G.n) n - (p_i/d_i) n. Across n the
    pair Laplacian does not see gamma (m_i is along n), so the solve and the gradient see
    the same ghosts. With them the support is whole: the difference sum `raw`
    (sum_j V_j (p_j - p_i) grad W_ij over the present neighbours, walls' ghosts included)
    gains sum_k V_k (p_k - p_i) grad W_ik = (mu I - M_i) gamma, M_i the present moment
    matrix, and the gradient is (raw + (mu I - M_i) gamma) / mu. Exact for still water (a
    linear p that vanishes where the solve puts p = 0, whatever n), and free of the inverse
    of a cut support's near-singular moment matrix."""
    tangential = corrected - np.einsum("kd,kd->k", corrected, normal)[:, None] * normal
    gamma = tangential - (p / distance)[:, None] * normal
    missing = mu * gamma - np.einsum("kab,kb->ka", moment, gamma)
    return (raw + missing) / mu
