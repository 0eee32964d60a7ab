"""SPH sums on pair arrays (pairs stored once, i < j).

With grad_i W_ij = dW/dr (x_i - x_j)/r and particle volumes V:

- kernel sum (Shepard):   sigma_i = V_i W(0) + sum_j V_j W_ij   (density rho_i = rho0 sigma_i)
- divergence:             div u_i = sum_j V_j (u_j - u_i) . grad_i W_ij
  (and plain_and_corrected_divergence: with the kernel gradient correction L_i, tr(L_i grad u_i))
- gradient:               grad f_i = sum_j V_j (f_j - f_i) grad_i W_ij
- Laplacian (Morris et al. 1997, J. Comput. Phys. 136, eq. 30; Shao & Lo 2003):
      lap f_i = sum_j c_ij (f_j - f_i),  c_ij = -2 V_ij (r_ij . grad_i W_ij) / (r_ij^2 + eta^2),
      V_ij = (V_i + V_j)/2 so that c is symmetric, eta^2 = 0.01 h^2.
- pairwise pressure force (symmetric form, conserves momentum exactly):
      F_ij = -V_i V_j (p_i + p_j) grad_i W_ij on i, and -F_ij on j.

All functions are pure; none loops over particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .kernels import Kernel
from .neighbours import PairList
from .workers import Workers

# Sums over at least this many pairs are made half in each of two threads (over_parts).
# Alone, the two threads took 0.65-0.89 of one thread's time at 925k pairs (100k
# particles of the 2D dam break), 0.59-0.73 at 9.7M, but 0.77-1.46 at 260k and
# 1.07-1.33 at 78k (benchmarks/pair_sums.py): the threads' overhead is worth it from
# about 50k particles in 2D, as for the pair search.
PARTS_MIN = 500_000


def max_speed(u: np.ndarray, mask: np.ndarray) -> float:
    """The largest |u| (m/s) over the particles of `mask` (bool per particle), 0 for none."""
    if not mask.any():
        return 0.0
    return math.sqrt(float(np.max(np.einsum("nd,nd->n", u, u), where=mask, initial=0.0)))


def rows(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """a[index] along the first axis (np.take: several times faster than fancy indexing
    of a 2D array with numpy 2)."""
    return a.take(index, axis=0)


@dataclass(frozen=True)
class PairKernel:
    """Kernel values on a pair list, computed once per step and shared by all operators."""

    pairs: PairList
    w: np.ndarray  # (m,) W_ij, 1/m^d
    eta2: float  # m^2, the Laplacian's regularisation eta^2 = 0.01 h^2
    w0: float
    dwdr_over_r: np.ndarray  # (m,) (dW/dr)/r, 1/m^(d+2): grad_i W_ij = dwdr_over_r (x_i - x_j)
    workers: Workers | None = None  # threads for the sums over its parts (over_parts)

    @property
    def i(self) -> np.ndarray:
        return self.pairs.i

    @property
    def j(self) -> np.ndarray:
        return self.pairs.j

    @property
    def n(self) -> int:
        return self.pairs.n

    @property
    def dim(self) -> int:
        return self.pairs.r_vec.shape[1]

    @property
    def grad_w(self) -> np.ndarray:
        """(m, d) grad_i W_ij = ((dW/dr)/r) (x_i - x_j), 1/m^(d+1), made at each use: held
        through the step it was 16 bytes a pair (0.15 KB a particle in 2D) of every stage's
        peak, and a sum over the parts (over_parts) makes only its part's."""
        return self.pairs.r_vec * self.dwdr_over_r[:, None]

    def grad_w_at(self, k: np.ndarray) -> np.ndarray:
        """grad_W of the pairs k only, (len(k), d)."""
        return self.pairs.r_vec.take(k, axis=0) * self.dwdr_over_r.take(k)[:, None]

    @cached_property
    def _ends(self) -> tuple[np.ndarray, np.ndarray]:
        """The (n, m) structure with a 1 at (i_k, k) and at (j_k, k), as CSC index arrays:
        row indices [i_0, j_0, i_1, j_1, ...] (int32, what scipy would convert them to)
        and column pointers 0, 2, 4, ..."""
        m = self.i.size
        rows = np.empty(2 * m, dtype=np.int32)
        rows[0::2] = self.i
        rows[1::2] = self.j
        return rows, np.arange(0, 2 * m + 1, 2, dtype=np.int32)

    @cached_property
    def parts(self) -> tuple[tuple[slice, PairKernel], ...]:
        """The pairs in as many contiguous parts as the workers have threads, each with its
        slice and a kernel of its own over it (views, without workers); () where the pairs
        are summed whole: no workers, one thread, or fewer than PARTS_MIN pairs."""
        spans = _spans(self.i.size, self.workers)
        if len(spans) < 2:
            return ()
        return tuple((span, self._part(span)) for span in spans)

    def _part(self, span: slice) -> PairKernel:
        whole = self.pairs
        r = None if whole.r is None else whole.r[span]
        pairs = PairList(i=whole.i[span], j=whole.j[span], r_vec=whole.r_vec[span], r=r, n=whole.n)
        return PairKernel(
            pairs=pairs,
            w=self.w[span],
            eta2=self.eta2,
            w0=self.w0,
            dwdr_over_r=self.dwdr_over_r[span],
        )

    def pair_matrix(self, on_i: np.ndarray | float, on_j: np.ndarray | float) -> sp.csc_matrix:
        """(n, m) matrix S with S[i_k, k] = on_i[k] and S[j_k, k] = on_j[k] (numbers or per
        pair): S @ v sums on_i v onto the pairs' i ends and on_j v onto their j ends, all
        d columns of an (m, d) v in one pass."""
        rows, columns = self._ends
        data = np.empty(rows.size)
        data[0::2] = on_i
        data[1::2] = on_j
        return sp.csc_matrix((data, rows, columns), shape=(self.n, self.i.size), copy=False)


def end_volumes(pk: PairKernel, volume: np.ndarray) -> tuple[np.ndarray | float, np.ndarray | float]:
    """(V_i, V_j) per pair; one number each where every particle has the same volume (as
    on a lattice of one spacing, the usual case), which spares two gathers over the pairs."""
    if volume.size and volume.min() == volume.max():
        return float(volume[0]), float(volume[0])
    return volume.take(pk.i), volume.take(pk.j)


def _spans(count: int, workers: Workers | None) -> list[slice]:
    """`count` pairs cut into one contiguous slice per worker thread, or one slice of all."""
    if workers is None or not workers.parallel or count < PARTS_MIN:
        return [slice(0, count)]
    bounds = np.linspace(0, count, workers.threads + 1).astype(int)
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def over_parts(pk: PairKernel, task):
    """A sum over the pairs, task(kernel, span), as the sum of the task over pk.parts made
    in the workers' threads (numpy's loops and gathers and scipy's sparse products release
    the GIL), or task(pk, slice(None)) where pk has no parts. `span` is the part's slice
    of the pairs, for the task to take its share of per-pair arrays. The task returns an
    array or a tuple of arrays, summed element by element: results differ from one
    thread's by rounding only."""
    if not pk.parts:
        return task(pk, slice(None))
    results = pk.workers.map(lambda part: task(part[1], part[0]), pk.parts)
    total = results[0]
    for more in results[1:]:
        if isinstance(total, tuple):
            for into, add in zip(total, more):
                into += add
        else:
            total += more
    return total


def pair_kernel(pairs: PairList, kernel: Kernel, workers: Workers | None = None) -> PairKernel:
    """W and (dW/dr)/r on every pair (grad W from them where used: PairKernel.grad_w;
    coincident particles, r = 0, have no direction and a zero grad W through r_vec); with
    workers, half the pairs in each thread."""
    spans = _spans(pairs.i.size, workers)
    if len(spans) == 1:
        w, dwdr_over_r = kernel.w_and_dwdr_over_r(pairs.r)
    else:
        w, dwdr_over_r = np.empty(pairs.i.size), np.empty(pairs.i.size)

        def fill(span: slice) -> None:
            w[span], dwdr_over_r[span] = kernel.w_and_dwdr_over_r(pairs.r[span])

        workers.map(fill, spans)
    return PairKernel(
        pairs=pairs,
        w=w,
        eta2=eta_squared(kernel),
        w0=kernel.w0(),
        dwdr_over_r=dwdr_over_r,
        workers=workers,
    )


def eta_squared(kernel: Kernel) -> float:
    """The Laplacian's regularisation eta^2 = 0.01 h^2 (m^2; module doc)."""
    return 0.01 * kernel.h**2


def radial_laplacian_weight(r: np.ndarray, dwdr_over_r: np.ndarray, eta2: float) -> np.ndarray:
    """-2 (r . grad W)/(r^2 + eta^2) = -2 r^2 ((dW/dr)/r)/(r^2 + eta^2) at distances r
    (1/m^(d+2), >= 0): the Laplacian's pair weight, before the volumes."""
    r2 = r * r
    weight = dwdr_over_r * r2
    weight *= -2.0
    r2 += eta2
    weight /= r2
    return weight


def laplacian_weight(pk: PairKernel) -> np.ndarray:
    """radial_laplacian_weight of every pair, made where it is used rather than held
    through the step with the pair kernel."""
    return radial_laplacian_weight(pk.pairs.r, pk.dwdr_over_r, pk.eta2)


def _scatter(pk: PairKernel, on_i: np.ndarray, on_j: np.ndarray) -> np.ndarray:
    """Sum per-pair scalars onto both ends: result[i] += on_i, result[j] += on_j (vector
    sums go through PairKernel.pair_matrix, which needs no (m, d) products)."""
    return np.bincount(pk.i, on_i, minlength=pk.n) + np.bincount(pk.j, on_j, minlength=pk.n)


def touching(pk: PairKernel, mask: np.ndarray) -> np.ndarray:
    """Particles with a pair to a particle of `mask` (bool per particle): its kernel-support
    neighbours, not counting the particles of `mask` themselves unless they pair with one."""
    near = np.zeros(pk.n, dtype=bool)
    near[pk.i[mask[pk.j]]] = True
    near[pk.j[mask[pk.i]]] = True
    return near


def kernel_sum(pk: PairKernel, volume: np.ndarray) -> np.ndarray:
    """sigma_i = sum_j V_j W_ij including the particle itself (dimensionless, 1 in the bulk)."""

    def pair_sum(part: PairKernel, _span: slice) -> np.ndarray:
        v_i, v_j = end_volumes(part, volume)
        return _scatter(part, v_j * part.w, v_i * part.w)

    return volume * pk.w0 + over_parts(pk, pair_sum)


def neighbour_count(pk: PairKernel) -> np.ndarray:
    ones = np.ones(pk.i.size)
    return _scatter(pk, ones, ones).astype(np.int64)


def divergence(pk: PairKernel, u: np.ndarray, volume: np.ndarray) -> np.ndarray:
    """div u_i = sum_j V_j (u_j - u_i) . grad_i W_ij (1/s for u in m/s)."""

    def pair_sum(part: PairKernel, _span: slice) -> np.ndarray:
        du_dot = np.einsum("md,md->m", rows(u, part.j) - rows(u, part.i), part.grad_w)
        # For the j end grad_j W_ji = -grad_i W_ij and u_i - u_j = -(u_j - u_i): same product.
        v_i, v_j = end_volumes(part, volume)
        return _scatter(part, v_j * du_dot, v_i * du_dot)

    return over_parts(pk, pair_sum)


def gradient(pk: PairKernel, f: np.ndarray, volume: np.ndarray) -> np.ndarray:
    """grad f_i = sum_j V_j (f_j - f_i) grad_i W_ij (difference form; on a lattice about 2.6%
    low for h = 1.3 dx, exact for linear f after `gradient_correction`)."""
    return over_parts(pk, lambda part, _span: _pair_gradient(part, f.take(part.i), f.take(part.j), volume))


def plain_and_corrected_divergence(
    pk: PairKernel, u: np.ndarray, volume: np.ndarray, correction: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The plain `divergence` tr(G_i) and the corrected one sum_ab L_i,ab G_i,ab (1/s), with
    G_i,ab = sum_j V_j (u_a,j - u_a,i) d_b W_ij and L_i the kernel gradient correction
    (`gradient_correction`; Bonet & Lok 1999, CMAME 180, eq. 41): the trace of the
    corrected velocity gradient, exact for linear u on any arrangement.

    The plain sum is, for a linear u, sum_ab M_i,ab d_a u_b with M_i = sum_j V_j
    (x_j - x_i) (x) grad_i W_ij the moment matrix (L_i^-1), I only on an isotropic
    arrangement: where the particles are stretched one way and squeezed the other
    (M_xx != M_zz), a solenoidal strain (du/dx = -dw/dz) reads as a divergence
    (M_xx - M_zz) du/dx.

    L is symmetric, so only G's diagonal and the sums G_ab + G_ba are needed: d(d+1)/2
    columns summed in one pass over the pairs, which give both divergences (summing only
    the pairs with an end where the corrected one is used cost as much, in 2D and 3D)."""
    sums = over_parts(pk, lambda part, _span: _velocity_gradient_sums(part, u, volume))
    d = u.shape[1]
    upper = [(a, b) for a in range(d) for b in range(a, d)]
    plain = np.zeros(pk.n)
    corrected = np.zeros(pk.n)
    for k, (a, b) in enumerate(upper):
        if a == b:
            plain += sums[:, k]
        corrected += correction[:, a, b] * sums[:, k]
    return plain, corrected


def _velocity_gradient_sums(pk: PairKernel, u: np.ndarray, volume: np.ndarray) -> np.ndarray:
    """(n, d(d+1)/2): G_i,aa and G_i,ab + G_i,ba (a < b) of plain_and_corrected_divergence."""
    d = u.shape[1]
    du = rows(u, pk.j) - rows(u, pk.i)
    g = pk.grad_w
    upper = [(a, b) for a in range(d) for b in range(a, d)]
    products = np.empty((du.shape[0], len(upper)))  # (m, d(d+1)/2), written in place
    for k, (a, b) in enumerate(upper):
        np.multiply(du[:, a], g[:, b], out=products[:, k])
        if a != b:
            products[:, k] += du[:, b] * g[:, a]
    # the j end: sum_i V_i (u_i - u_j) grad_j W_ji = V_i (u_j - u_i) grad_i W_ij, the same product
    v_i, v_j = end_volumes(pk, volume)
    return pk.pair_matrix(v_j, v_i) @ products


def kernel_sum_gradient(pk: PairKernel, volume: np.ndarray) -> np.ndarray:
    """grad sigma_i = sum_j V_j grad_i W_ij: points towards denser packing (1/m)."""

    def pair_sum(part: PairKernel, _span: slice) -> np.ndarray:
        v_i, v_j = end_volumes(part, volume)
        return part.pair_matrix(v_j, -v_i) @ part.grad_w

    return over_parts(pk, pair_sum)


def moment_matrix(pk: PairKernel, volume: np.ndarray) -> np.ndarray:
    """M_i = sum_j V_j (x_j - x_i) (x) grad_i W_ij, (n, d, d), symmetric: the difference-form
    gradient of a linear f is M_i grad f (gradient_correction inverts it)."""
    d = pk.dim
    upper = [(a, b) for a in range(d) for b in range(a, d)]
    summed = over_parts(pk, lambda part, _span: _moment_sums(part, volume))
    moment = np.empty((pk.n, d, d))
    for k, (a, b) in enumerate(upper):
        moment[:, a, b] = moment[:, b, a] = summed[:, k]
    return moment


def _moment_sums(pk: PairKernel, volume: np.ndarray) -> np.ndarray:
    """(n, d(d+1)/2): the upper triangle of moment_matrix, row by row."""
    d = pk.dim
    # grad_i W_ij is parallel to x_i - x_j, so the moment matrix is symmetric:
    # M_ab = -sum_j V_j (dW/dr / r) r_a r_b; only its upper triangle is summed.
    vol_i, vol_j = end_volumes(pk, volume)
    v_j = -vol_j * pk.dwdr_over_r
    v_i = -vol_i * pk.dwdr_over_r
    upper = [(a, b) for a in range(d) for b in range(a, d)]
    r_vec = pk.pairs.r_vec
    products = np.empty((r_vec.shape[0], len(upper)))  # (m, components), written in place
    for k, (a, b) in enumerate(upper):
        np.multiply(r_vec[:, a], r_vec[:, b], out=products[:, k])
    # The volume weights go into the pair matrix's data rather than into two more
    # (m, components) arrays: in 3D those were 0.3 GB at 84k particles.
    return pk.pair_matrix(v_j, v_i) @ products


def gradient_correction(
    pk: PairKernel, volume: np.ndarray, min_eigenvalue: float = 0.2, moment: np.ndarray | None = None
) -> np.ndarray:
    """Kernel gradient correction (Bonet & Lok 1999, CMAME 180, eq. 41), (n, d, d):

        L_i = [sum_j V_j (x_j - x_i) (x) grad_i W_ij]^-1

    so that L_i sum_j V_j (f_j - f_i) grad_i W_ij is exact for linear f even where the
    support is cut by a free surface. Where the moment matrix is near singular (its
    smallest eigenvalue below `min_eigenvalue`, e.g. spray with few neighbours) the
    identity is used instead. `moment`: the pairs' moment_matrix where already made.
    """
    d = pk.dim
    moment = moment_matrix(pk, volume) if moment is None else moment
    if d == 2:
        a, b, c, e = moment[:, 0, 0], moment[:, 0, 1], moment[:, 1, 0], moment[:, 1, 1]
        off = 0.5 * (b + c)
        smallest = 0.5 * (a + e) - np.sqrt((0.5 * (a - e)) ** 2 + off**2)
        det = a * e - b * c
        good = (smallest > min_eigenvalue) & (np.abs(det) > 1e-12)
        correction = np.zeros_like(moment)
        inv_det = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0)
        correction[:, 0, 0] = np.where(good, e * inv_det, 1.0)
        correction[:, 1, 1] = np.where(good, a * inv_det, 1.0)
        correction[:, 0, 1] = -b * inv_det
        correction[:, 1, 0] = -c * inv_det
        return correction
    good = smallest_eigenvalue_3x3(moment) > min_eigenvalue
    correction = np.broadcast_to(np.eye(d), (pk.n, d, d)).copy()
    if good.any():
        correction[good] = inverse_3x3(moment[good])
    return correction


def smallest_eigenvalue_3x3(a: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue of each symmetric 3x3 matrix of a (n, 3, 3), in closed form
    (Smith 1961, Commun. ACM 4, 168: the trigonometric solution of the characteristic
    cubic); several times faster than np.linalg.eigvalsh on many small matrices."""
    q = (a[:, 0, 0] + a[:, 1, 1] + a[:, 2, 2]) / 3.0
    off = a[:, 0, 1] ** 2 + a[:, 0, 2] ** 2 + a[:, 1, 2] ** 2
    spread = np.sqrt(
        ((a[:, 0, 0] - q) ** 2 + (a[:, 1, 1] - q) ** 2 + (a[:, 2, 2] - q) ** 2 + 2.0 * off) / 6.0
    )
    scale = np.where(spread > 0.0, 1.0 / np.where(spread > 0.0, spread, 1.0), 0.0)
    b = (a - q[:, None, None] * np.eye(3)) * scale[:, None, None]
    half_det = 0.5 * (
        b[:, 0, 0] * (b[:, 1, 1] * b[:, 2, 2] - b[:, 1, 2] ** 2)
        - b[:, 0, 1] * (b[:, 0, 1] * b[:, 2, 2] - b[:, 1, 2] * b[:, 0, 2])
        + b[:, 0, 2] * (b[:, 0, 1] * b[:, 1, 2] - b[:, 1, 1] * b[:, 0, 2])
    )
    phi = np.arccos(np.clip(half_det, -1.0, 1.0)) / 3.0
    return q + 2.0 * spread * np.cos(phi + 2.0 * np.pi / 3.0)


def inverse_3x3(a: np.ndarray) -> np.ndarray:
    """Inverse of each symmetric 3x3 matrix of a (k, 3, 3) by its cofactors."""
    c00 = a[:, 1, 1] * a[:, 2, 2] - a[:, 1, 2] ** 2
    c01 = a[:, 0, 2] * a[:, 1, 2] - a[:, 0, 1] * a[:, 2, 2]
    c02 = a[:, 0, 1] * a[:, 1, 2] - a[:, 0, 2] * a[:, 1, 1]
    c11 = a[:, 0, 0] * a[:, 2, 2] - a[:, 0, 2] ** 2
    c12 = a[:, 0, 1] * a[:, 0, 2] - a[:, 0, 0] * a[:, 1, 2]
    c22 = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] ** 2
    inv_det = 1.0 / (a[:, 0, 0] * c00 + a[:, 0, 1] * c01 + a[:, 0, 2] * c02)
    rows = [[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]
    return np.stack([np.stack(row, axis=1) for row in rows], axis=1) * inv_det[:, None, None]


def laplacian_coefficients(pk: PairKernel, volume: np.ndarray) -> np.ndarray:
    """Symmetric c_ij >= 0 of lap f_i = sum_j c_ij (f_j - f_i) (1/m^2)."""
    v_i, v_j = end_volumes(pk, volume)
    weight = laplacian_weight(pk)
    weight *= 0.5 * (v_i + v_j)
    return weight


def step_kernel(
    pairs: PairList, kernel: Kernel, volume: np.ndarray, workers: Workers | None = None
) -> tuple[PairKernel, np.ndarray]:
    """The step's pair kernel and its laplacian_coefficients, the kernel over the pairs
    without their distances: nothing after the coefficients needs them, and held through
    the step they were 8 bytes a pair (0.07 KB a particle in 2D) of every stage's peak."""
    pk = pair_kernel(pairs, kernel, workers)
    coefficients = laplacian_coefficients(pk, volume)
    return replace(pk, pairs=pairs.without_distances()), coefficients


def laplacian(pk: PairKernel, coefficients: np.ndarray, f: np.ndarray) -> np.ndarray:
    """lap f_i = sum_j c_ij (f_j - f_i) for scalar (n,) or vector (n, d) fields."""

    def pair_sum(part: PairKernel, span: slice) -> np.ndarray:
        c = coefficients[span]
        df = rows(f, part.j) - rows(f, part.i)
        if df.ndim == 2:  # on i: c (f_j - f_i); on j: c (f_i - f_j)
            return part.pair_matrix(c, -c) @ df
        contrib = c * df
        return _scatter(part, contrib, -contrib)

    return over_parts(pk, pair_sum)


def pressure_pair_forces(pk: PairKernel, p_i: np.ndarray, p_j: np.ndarray, volume: np.ndarray) -> np.ndarray:
    """Per-pair force on i, F_ij = -V_i V_j (p_i + p_j) grad_i W_ij (N, or N/m in 2D), with
    the pressures seen at each end of the pair given per pair."""
    v_i, v_j = end_volumes(pk, volume)
    coef = -(v_i * v_j) * (p_i + p_j)
    force = pk.grad_w
    force *= coef[:, None]
    return force


def scatter_pair_forces(pk: PairKernel, pair_force: np.ndarray) -> np.ndarray:
    """Total force per particle from antisymmetric pair forces (+F on i, -F on j)."""
    return over_parts(pk, lambda part, span: part.pair_matrix(1.0, -1.0) @ pair_force[span])


def pair_gradient(pk: PairKernel, f_i: np.ndarray, f_j: np.ndarray, volume: np.ndarray) -> np.ndarray:
    """Difference-form gradient with per-pair end values: sum_j V_j (f_j - f_i) grad_i W_ij."""
    return over_parts(pk, lambda part, span: _pair_gradient(part, f_i[span], f_j[span], volume))


def _pair_gradient(pk: PairKernel, f_i: np.ndarray, f_j: np.ndarray, volume: np.ndarray) -> np.ndarray:
    df = f_j - f_i
    v_i, v_j = end_volumes(pk, volume)
    return pk.pair_matrix(v_j * df, v_i * df) @ pk.grad_w
