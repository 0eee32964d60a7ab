"""Neighbour pairs from scipy.spatial.cKDTree.

Pairs are stored once (i < j). `PairList.r_vec` is x_i - x_j with the minimum
image taken along periodic axes, so that kernel gradients are
grad_i W_ij = dW/dr * r_vec / r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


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


def find_pairs(x: np.ndarray, cutoff: float, periodicity: Periodicity | None = None) -> PairList:
    """All pairs within `cutoff` (m), vectorised through cKDTree.query_pairs.

    Along periodic axes the tree gets a toroidal `boxsize`; along the others the
    coordinates are shifted to be positive and given a box far larger than the
    data, which cKDTree treats as non-periodic in effect.
    """
    n, dim = x.shape
    if periodicity is not None and periodicity.any:
        shifted = x - periodicity.lo
        extent = np.ptp(x, axis=0) if n else np.zeros(dim)
        span = np.maximum(extent, periodicity.length)
        box = np.where(periodicity.periodic, periodicity.length, 4.0 * span + 4.0 * cutoff + 1.0)
        shifted = np.where(periodicity.periodic, shifted, shifted - shifted.min(axis=0) + cutoff)
        tree = cKDTree(shifted, boxsize=box, balanced_tree=False, compact_nodes=False)
    else:
        # An unbalanced, non-compact tree builds twice as fast and queries no slower.
        tree = cKDTree(x, balanced_tree=False, compact_nodes=False)
    ij = np.array(tree.query_pairs(cutoff, output_type="ndarray").T, dtype=np.int64, order="C")
    i, j = ij[0], ij[1]
    r_vec = x.take(i, axis=0)
    r_vec -= x.take(j, axis=0)
    if periodicity is not None and periodicity.any:
        r_vec = periodicity.minimum_image(r_vec)
    r = np.einsum("md,md->m", r_vec, r_vec)
    np.sqrt(r, out=r)
    return PairList(i=i, j=j, r_vec=r_vec, r=r, n=n)
