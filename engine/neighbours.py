"""Neighbour pairs from scipy.spatial.cKDTree.

Pairs are stored once (i < j). `PairList.r_vec` is x_i - x_j with the minimum
image taken along periodic axes, so that kernel gradients are
grad_i W_ij = dW/dr * r_vec / r.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from .workers import Workers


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
    r: np.ndarray | None  # (m,) |r_vec|, m; None once no longer needed (without_distances)
    n: int  # number of particles

    @property
    def count(self) -> int:
        return int(self.i.size)

    def without_distances(self) -> PairList:
        """The same pairs without r, for a step that has made its kernel from them."""
        return replace(self, r=None)


def _pair_list(x: np.ndarray, i: np.ndarray, j: np.ndarray, periodicity: Periodicity | None) -> PairList:
    """The pair list of index arrays i, j (int64), with separations and distances."""
    r_vec = np.empty((i.size, x.shape[1]))
    r = np.empty(i.size)
    if periodicity is not None and periodicity.any:
        _differences(x, i, j, r_vec)
        _lengths(periodicity.minimum_image(r_vec), r)
    else:
        _separations(x, i, j, r_vec, r)
    return PairList(i=i, j=j, r_vec=r_vec, r=r, n=x.shape[0])


def _differences(x: np.ndarray, i: np.ndarray, j: np.ndarray, r_vec: np.ndarray) -> None:
    """r_vec = x_i - x_j (m), written into r_vec (an array or a slice of one)."""
    np.take(x, i, axis=0, out=r_vec)
    r_vec -= x.take(j, axis=0)


def _lengths(r_vec: np.ndarray, r: np.ndarray) -> None:
    """r = |r_vec| row by row, written into r."""
    np.einsum("md,md->m", r_vec, r_vec, out=r)
    np.sqrt(r, out=r)


def _separations(x: np.ndarray, i: np.ndarray, j: np.ndarray, r_vec: np.ndarray, r: np.ndarray) -> None:
    """x_i - x_j and its length, into r_vec and r: one thread's share of the pairs."""
    _differences(x, i, j, r_vec)
    _lengths(r_vec, r)


def _tree(x: np.ndarray) -> cKDTree:
    # An unbalanced, non-compact tree builds twice as fast and queries no slower.
    return cKDTree(x, balanced_tree=False, compact_nodes=False)


@dataclass(frozen=True)
class _SlabPairs:
    """Pairs found in one slab of the moving particles (global indices, i < j): those
    between two moving particles, and those with a fixed one."""

    among_i: np.ndarray
    among_j: np.ndarray
    fixed_i: np.ndarray
    fixed_j: np.ndarray


@dataclass(frozen=True)
class _Cut:
    """A plane x[axis] = at splitting particles into those below it and the rest."""

    axis: int
    at: float  # m


class PairSearch:
    """Pairs within `cutoff` (m) but none between two fixed particles (walls): nothing
    the step computes for a wall particle is read, so those pairs were work for nothing
    (5% of the pairs of a 2D dam break, 69% of a 3D one, whose walls are 79% of its
    particles). The fixed particles do not move, so their KD-tree is built once and
    kept while their positions stay the same; the moving particles get a tree each step,
    queried for their pairs among themselves and with the fixed tree.

    With two or more `workers` threads and at least `split_min` moving particles, the moving particles
    are cut at the median of their widest axis into two slabs, each searched (tree,
    pairs among its particles, pairs with the fixed tree) in a thread of its own, and
    the pairs' separations are computed half in each thread: the KD-tree and numpy
    release the GIL. Alone, with the other core free, the search takes 0.45-0.6 of one
    thread's time at 100k particles (benchmarks/pair_search.py; 0.52 at 1M), but inside
    the step only 0.8-0.9 of it (the neighbour stage of the developed 100k dam break 71-82
    ms against 85-91), and at 10k particles it took longer than one thread (11.3-12.3 ms
    against 9.3-10.3), hence `split_min`. The pairs across the cut lie between the
    particles within a cut-off of it on either side, a strip searched apart. The pairs are
    the same set as one tree's, in another order, so that results differ only by rounding
    between one thread and two.

    With periodic axes the boxes of the two trees would have to agree whatever the data's
    extent, so there all pairs are searched (find_pairs) and the fixed-fixed ones dropped."""

    def __init__(
        self,
        cutoff: float,
        periodicity: Periodicity | None = None,
        workers: Workers | None = None,
        split_min: int = 50_000,
    ) -> None:
        self.cutoff = cutoff
        self.periodicity = periodicity
        self.workers = Workers() if workers is None else workers
        self.split_min = split_min
        self._fixed_x: np.ndarray | None = None
        self._fixed_tree: cKDTree | None = None

    def _tree_of_fixed(self, fixed_x: np.ndarray) -> cKDTree:
        if self._fixed_x is None or not np.array_equal(self._fixed_x, fixed_x):
            self._fixed_x = fixed_x.copy()
            self._fixed_tree = _tree(fixed_x)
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
        moving_x = x.take(moving, axis=0)
        fixed_tree = self._tree_of_fixed(x.take(still, axis=0)) if still.size and moving.size else None
        ends = _Ends(moving, still)
        split = self._split(moving_x)
        if split is None:
            found = [self._search_slab(moving_x, None, fixed_tree, ends)]
            i, j = _joined(found)
            return _pair_list(x, i, j, None)
        cut, slabs = split
        futures = [self.workers.submit(self._search_slab, moving_x, slab, fixed_tree, ends) for slab in slabs]
        across = self._across_cut(moving_x, cut, slabs, ends)
        i, j = _joined([future.result() for future in futures] + [across])
        # The separations too, half of the pairs in each thread (numpy releases the GIL).
        r_vec, r = np.empty((i.size, x.shape[1])), np.empty(i.size)
        half = i.size // 2
        halves = [slice(0, half), slice(half, i.size)]
        self.workers.map(lambda h: _separations(x, i[h], j[h], r_vec[h], r[h]), halves)
        return PairList(i=i, j=j, r_vec=r_vec, r=r, n=x.shape[0])

    def _split(self, moving_x: np.ndarray) -> tuple[_Cut, list[np.ndarray]] | None:
        """Where to cut the moving particles in two, and the two slabs (their local
        indices, increasing, both non-empty); None to search them whole."""
        if not self.workers.parallel or moving_x.shape[0] < self.split_min:
            return None
        low, high = column_bounds(moving_x)
        axis = int(np.argmax(high - low))
        coordinate = moving_x[:, axis]
        cut = _Cut(axis, float(np.median(coordinate)))
        below = coordinate < cut.at
        first, second = np.flatnonzero(below), np.flatnonzero(~below)
        if first.size == 0 or second.size == 0:  # all on one coordinate
            return None
        return cut, [first, second]

    def _search_slab(
        self, moving_x: np.ndarray, slab: np.ndarray | None, fixed_tree: cKDTree | None, ends: _Ends
    ) -> _SlabPairs:
        """The pairs among one slab's particles (moving-local indices; None: all of them)
        and between them and the fixed ones."""
        tree = _tree(moving_x if slab is None else moving_x.take(slab, axis=0))
        among = tree.query_pairs(self.cutoff, output_type="ndarray")
        a, b = among[:, 0], among[:, 1]
        if slab is not None:  # slab is increasing, so a < b within it stays a < b
            a, b = slab.take(a), slab.take(b)
        fixed_i = fixed_j = np.empty(0, dtype=np.int64)
        if fixed_tree is not None:
            found = tree.sparse_distance_matrix(fixed_tree, self.cutoff, output_type="ndarray")
            mover = found["i"] if slab is None else slab.take(found["i"])
            fixed_i, fixed_j = ends.moving_and_fixed(mover, found["j"])
        return _SlabPairs(*ends.moving_pair(a, b), fixed_i, fixed_j)

    def _across_cut(
        self, moving_x: np.ndarray, cut: _Cut, slabs: list[np.ndarray], ends: _Ends
    ) -> _SlabPairs:
        """Pairs with one end in each slab: both ends lie within a cut-off of the cut."""
        first, second = slabs
        near_first = first[moving_x[first, cut.axis] >= cut.at - self.cutoff]
        near_second = second[moving_x[second, cut.axis] <= cut.at + self.cutoff]
        empty = np.empty(0, dtype=np.int64)
        if near_first.size == 0 or near_second.size == 0:
            return _SlabPairs(empty, empty, empty, empty)
        found = _tree(moving_x.take(near_first, axis=0)).sparse_distance_matrix(
            _tree(moving_x.take(near_second, axis=0)), self.cutoff, output_type="ndarray"
        )
        a, b = near_first.take(found["i"]), near_second.take(found["j"])
        return _SlabPairs(*ends.moving_pair(np.minimum(a, b), np.maximum(a, b)), empty, empty)


@dataclass(frozen=True)
class _Ends:
    """Global indices of the moving and of the fixed particles, both increasing."""

    moving: np.ndarray
    fixed: np.ndarray

    def moving_pair(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global (i, j) of moving-local a < b (`moving` is increasing: i < j)."""
        return self.moving.take(a), self.moving.take(b)

    def moving_and_fixed(self, mover: np.ndarray, fixed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global (i, j), i < j, of moving-local and fixed-local ends."""
        m, f = self.moving.take(mover), self.fixed.take(fixed)
        return np.minimum(m, f), np.maximum(m, f)


def _joined(found: list[_SlabPairs]) -> tuple[np.ndarray, np.ndarray]:
    """All pairs' i and j (int64): the moving-moving pairs first, then those with a fixed end."""
    i = np.concatenate([part.among_i for part in found] + [part.fixed_i for part in found])
    j = np.concatenate([part.among_j for part in found] + [part.fixed_j for part in found])
    return i.astype(np.int64, copy=False), j.astype(np.int64, copy=False)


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
        tree = _tree(x)
    ij = np.array(tree.query_pairs(cutoff, output_type="ndarray").T, dtype=np.int64, order="C")
    return _pair_list(x, ij[0], ij[1], periodicity)
