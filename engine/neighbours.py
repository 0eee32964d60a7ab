"""Neighbour pairs from scipy.spatial.cKDTree.

Pairs are stored once (i < j). `PairList.r_vec` is x_i - x_j with the minimum
image taken along periodic axes, so that kernel gradients are
grad_i W_ij = dW/dr * r_vec / r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def column_bounds(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest value of each column of x (n, d), as two (d,) arrays.

    Column by column: numpy reduces an (n, d) array along axis 0 some 25 times slower
    than it reduces d strided columns (3.5 ms against 0.13 ms at 100k particles in 2D)."""
    columns = x.T
    return np.array([c.min() for c in columns]), np.array([c.max() for c in columns])


@dataclass(frozen=True)
class Periodicity:
    """Which axes wrap, and the box [lo, hi) along each (m)."""

    lo: np.ndarray
    hi: np.ndarray
    periodic: np.ndarray  # bool per axis

    @property
    def length(self) -> np.ndarray:
        return self.hi - self.lo

    @property
    def any(self) -> bool:
        return bool(self.periodic.any())

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Positions wrapped into [lo, hi) along periodic axes (in place, returned)."""
        for axis in np.flatnonzero(self.periodic):
            L = self.length[axis]
            offset = np.mod(x[:, axis] - self.lo[axis], L)
            offset[offset >= L] = 0.0  # np.mod(-1e-17, 1.0) rounds to 1.0
            x[:, axis] = self.lo[axis] + offset
        return x

    def minimum_image(self, r_vec: np.ndarray) -> np.ndarray:
        for axis in np.flatnonzero(self.periodic):
            L = self.length[axis]
            r_vec[:, axis] -= L * np.round(r_vec[:, axis] / L)
        return r_vec


@dataclass(frozen=True)
class PairList:
    """Unique pairs within the cut-off: indices, separation vectors and distances."""

    i: np.ndarray  # (m,) int64
    j: np.ndarray  # (m,) int64
    r_vec: np.ndarray  # (m, dim) x_i - x_j, m
    r: np.ndarray  # (m,) |r_vec|, m
    n: int  # number of particles

    @property
    def count(self) -> int:
        return int(self.i.size)


def _pair_list(x: np.ndarray, i: np.ndarray, j: np.ndarray, periodicity: Periodicity | None) -> PairList:
    """The pair list of index arrays i, j (int64), with separations and distances."""
    r_vec = x.take(i, axis=0)
    r_vec -= x.take(j, axis=0)
    if periodicity is not None and periodicity.any:
        r_vec = periodicity.minimum_image(r_vec)
    r = np.einsum("md,md->m", r_vec, r_vec)
    np.sqrt(r, out=r)
    return PairList(i=i, j=j, r_vec=r_vec, r=r, n=x.shape[0])


class PairSearch:
    """Pairs within `cutoff` (m) but none between two fixed particles (walls): nothing
    the step computes for a wall particle is read, so those pairs were work for nothing
    (5% of the pairs of a 2D dam break, 69% of a 3D one, whose walls are 79% of its
    particles). The fixed particles do not move, so their KD-tree is built once and
    kept while their positions stay the same; the moving particles get a tree each step,
    queried for their pairs among themselves and with the fixed tree.

    With periodic axes the boxes of the two trees would have to agree whatever the data's
    extent, so there all pairs are searched (find_pairs) and the fixed-fixed ones dropped."""

    def __init__(self, cutoff: float, periodicity: Periodicity | None = None) -> None:
        self.cutoff = cutoff
        self.periodicity = periodicity
        self._fixed_x: np.ndarray | None = None
        self._fixed_tree: cKDTree | None = None

    def _tree_of_fixed(self, fixed_x: np.ndarray) -> cKDTree:
        if self._fixed_x is None or not np.array_equal(self._fixed_x, fixed_x):
            self._fixed_x = fixed_x.copy()
            self._fixed_tree = cKDTree(fixed_x, balanced_tree=False, compact_nodes=False)
        return self._fixed_tree

    def pairs(self, x: np.ndarray, fixed: np.ndarray) -> PairList:
        """Unique pairs (i < j) of the particles at x (n, d) within the cut-off, less those
        with both ends in `fixed` (bool per particle)."""
        if self.periodicity is not None and self.periodicity.any:
            every = find_pairs(x, self.cutoff, self.periodicity)
            if not fixed.any():
                return every
            keep = np.flatnonzero(~(fixed.take(every.i) & fixed.take(every.j)))
            return PairList(
                i=every.i.take(keep),
                j=every.j.take(keep),
                r_vec=every.r_vec.take(keep, axis=0),
                r=every.r.take(keep),
                n=every.n,
            )
        moving = np.flatnonzero(~fixed)
        still = np.flatnonzero(fixed)
        tree = cKDTree(x.take(moving, axis=0), balanced_tree=False, compact_nodes=False)
        among = tree.query_pairs(self.cutoff, output_type="ndarray")
        # `moving` is increasing, so local pairs a < b stay i < j
        i_parts, j_parts = [moving.take(among[:, 0])], [moving.take(among[:, 1])]
        if still.size and moving.size:
            across = tree.sparse_distance_matrix(
                self._tree_of_fixed(x.take(still, axis=0)), self.cutoff, output_type="ndarray"
            )
            mover, wall = moving.take(across["i"]), still.take(across["j"])
            i_parts.append(np.minimum(mover, wall))
            j_parts.append(np.maximum(mover, wall))
        i = np.concatenate(i_parts).astype(np.int64, copy=False)
        j = np.concatenate(j_parts).astype(np.int64, copy=False)
        return _pair_list(x, i, j, None)


def find_pairs(x: np.ndarray, cutoff: float, periodicity: Periodicity | None = None) -> PairList:
    """All pairs within `cutoff` (m), vectorised through cKDTree.query_pairs.

    Along periodic axes the tree gets a toroidal `boxsize`; along the others the
    coordinates are shifted to be positive and given a box far larger than the
    data, which cKDTree treats as non-periodic in effect.
    """
    n, dim = x.shape
    if periodicity is not None and periodicity.any:
        shifted = x - periodicity.lo
        low, high = column_bounds(x) if n else (np.zeros(dim), np.zeros(dim))
        span = np.maximum(high - low, periodicity.length)
        box = np.where(periodicity.periodic, periodicity.length, 4.0 * span + 4.0 * cutoff + 1.0)
        lowest = column_bounds(shifted)[0] if n else np.zeros(dim)
        shifted = np.where(periodicity.periodic, shifted, shifted - lowest + cutoff)
        tree = cKDTree(shifted, boxsize=box, balanced_tree=False, compact_nodes=False)
    else:
        # An unbalanced, non-compact tree builds twice as fast and queries no slower.
        tree = cKDTree(x, balanced_tree=False, compact_nodes=False)
    ij = np.array(tree.query_pairs(cutoff, output_type="ndarray").T, dtype=np.int64, order="C")
    return _pair_list(x, ij[0], ij[1], periodicity)
