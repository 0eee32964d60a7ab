"""Lattice filling of shapes, wall layers, and the point-in-solid tests the wall guard uses.

Particles sit on one global lattice, lo + (k + 1/2) dx along every axis, so that
fluid and solids fill their regions without gaps or overlaps. A solid keeps only
the layers within the kernel support of open (non-solid) space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.path import Path
from scipy import ndimage
from scipy.spatial import cKDTree

from .memory import gigabytes, physical_memory_bytes
from .scene import Box, Circle, Polygon, Scene, SceneError, polygon_signed_area, shape_bounds

FLUID, WALL, BODY = 0, 1, 2


def _plane(points: np.ndarray, dim: int) -> np.ndarray:
    """The x-z coordinates of points (2D scenes are already x-z)."""
    return points if dim == 2 else points[:, [0, 2]]


def _in_span(points: np.ndarray, shape: Polygon | Circle, dim: int) -> np.ndarray:
    if dim == 2:
        return np.ones(points.shape[0], dtype=bool)
    y0, y1 = shape.span
    return (points[:, 1] >= y0) & (points[:, 1] <= y1)


def contains(shape: Box | Polygon | Circle, points: np.ndarray, dim: int) -> np.ndarray:
    """Boolean mask of points inside the shape (boundary counts as inside)."""
    if isinstance(shape, Box):
        lo, hi = shape.lo, shape.hi
        # Axis by axis: a reduction along the short axis of (n, d) is ten times slower.
        inside = (points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0])
        for axis in range(1, points.shape[1]):
            inside &= (points[:, axis] >= lo[axis]) & (points[:, axis] <= hi[axis])
        return inside
    plane = _plane(points, dim)
    if isinstance(shape, Polygon):
        inside = Path(np.asarray(shape.vertices)).contains_points(plane, radius=1e-12)
        inside |= Path(np.asarray(shape.vertices)[::-1]).contains_points(plane, radius=1e-12)
    else:
        offset = plane - np.asarray(shape.centre)
        inside = np.einsum("nd,nd->n", offset, offset) <= shape.radius**2
    return inside & _in_span(points, shape, dim)


def shape_measure(shape: Box | Polygon | Circle, dim: int) -> float:
    """The shape's exact area (m^2, 2D) or volume (m^3, 3D: a polygon or circle over its y
    span): the shoelace formula for a polygon, pi r^2 for a circle."""
    if isinstance(shape, Box):
        return float(np.prod(np.asarray(shape.hi[:dim]) - np.asarray(shape.lo[:dim])))
    if isinstance(shape, Polygon):
        area = abs(polygon_signed_area(shape.vertices))
    else:
        area = math.pi * shape.radius**2
    return area if dim == 2 else area * (shape.span[1] - shape.span[0])


def grown(shape: Box | Polygon | Circle, margin: float) -> Box | Polygon | Circle:
    """The shape with its boundary moved out by `margin` (m): a box's faces, a circle's
    radius, a polygon's edges (each moved along its outward normal and joined to its
    neighbours where they meet, which holds while `margin` is small beside the edges)."""
    if isinstance(shape, Box):
        return Box(lo=[v - margin for v in shape.lo], hi=[v + margin for v in shape.hi])
    if isinstance(shape, Circle):
        return shape.model_copy(update={"radius": shape.radius + margin})
    vertices = np.asarray(shape.vertices, dtype=float)
    turning = 1.0 if polygon_signed_area(vertices) > 0 else -1.0
    edges = np.roll(vertices, -1, axis=0) - vertices  # edge k runs from vertex k to k + 1
    normals = turning * np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # outward for either turning
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    before, after = np.roll(normals, 1, axis=0), normals  # the edges meeting at each vertex
    bisector = before + after
    # Moving both edges out by margin moves their corner by margin / cos(half the turn).
    scale = margin / np.maximum(np.einsum("kd,kd->k", bisector, after), 1e-12)
    moved = vertices + bisector * scale[:, None]
    return shape.model_copy(update={"vertices": moved.tolist()})


def push_outside(
    shape: Box | Polygon | Circle,
    points: np.ndarray,
    dim: int,
    gap: float,
    periodic: np.ndarray | None = None,
    others: tuple = (),
) -> tuple[np.ndarray, np.ndarray]:
    """For points inside a shape: the nearest point a distance `gap` outside it, and the
    outward unit normal there. Arrays of shape (k, dim). A box's faces across a
    `periodic` axis are not walls (the box continues past them) and are never chosen.

    A box's face that leads into one of the `others` (solids it touches: the floor under
    a side wall) is not a way out: the nearest face whose exit point is outside them all
    is taken, and the nearest face only when every face leads into one."""
    if isinstance(shape, Box):
        lo, hi = np.asarray(shape.lo), np.asarray(shape.hi)
        depth = np.concatenate([points - lo, hi - points], axis=1)  # (k, 2 dim)
        if periodic is not None and np.any(periodic):
            depth[:, np.concatenate([periodic, periodic])] = np.inf
        rows = np.arange(points.shape[0])
        if others:
            exits = np.repeat(points[:, None, :], 2 * dim, axis=1)  # (k, 2 dim, dim)
            for face in range(2 * dim):
                axis = face % dim
                exits[:, face, axis] = hi[axis] + gap if face >= dim else lo[axis] - gap
            flat = exits.reshape(-1, dim)
            blocked = np.zeros(flat.shape[0], dtype=bool)
            for other in others:
                blocked |= contains(other, flat, dim)
            blocked = blocked.reshape(-1, 2 * dim)
            usable = np.where(blocked, np.inf, depth)
            depth = np.where(np.isfinite(usable).any(axis=1)[:, None], usable, depth)
        face = np.argmin(depth, axis=1)
        axis = face % dim
        upper = face >= dim
        moved = points.copy()
        moved[rows, axis] = np.where(upper, hi[axis] + gap, lo[axis] - gap)
        normal = np.zeros_like(points)
        normal[rows, axis] = np.where(upper, 1.0, -1.0)
        return moved, normal
    plane = _plane(points, dim)
    if isinstance(shape, Circle):
        offset = plane - np.asarray(shape.centre)
        dist = np.linalg.norm(offset, axis=1)
        unit2 = np.where(dist[:, None] > 0, offset / np.maximum(dist, 1e-300)[:, None], [1.0, 0.0])
        target2 = np.asarray(shape.centre) + unit2 * (shape.radius + gap)
        depth2 = shape.radius - dist
    else:
        verts = np.asarray(shape.vertices, dtype=float)
        a, b = verts, np.roll(verts, -1, axis=0)
        edge = b - a
        area = polygon_signed_area(verts)
        outward = np.stack([edge[:, 1], -edge[:, 0]], axis=1) * (1.0 if area > 0 else -1.0)
        outward /= np.linalg.norm(outward, axis=1)[:, None]
        rel = plane[:, None, :] - a[None, :, :]  # (k, e, 2)
        t = np.clip(np.einsum("ked,ed->ke", rel, edge) / np.sum(edge**2, axis=1), 0.0, 1.0)
        foot = a[None] + t[..., None] * edge[None]
        dist = np.linalg.norm(plane[:, None, :] - foot, axis=2)
        nearest = np.argmin(dist, axis=1)
        rows = np.arange(points.shape[0])
        unit2 = outward[nearest]
        target2 = foot[rows, nearest] + unit2 * gap
        depth2 = dist[rows, nearest]
    if dim == 2:
        return target2, unit2
    moved = points.copy()
    moved[:, 0], moved[:, 2] = target2[:, 0], target2[:, 1]
    normal = np.zeros_like(points)
    normal[:, 0], normal[:, 2] = unit2[:, 0], unit2[:, 1]
    y0, y1 = shape.span
    cap_lo, cap_hi = points[:, 1] - y0, y1 - points[:, 1]
    use_lo = (cap_lo < depth2) & (cap_lo <= cap_hi)
    use_hi = (cap_hi < depth2) & ~use_lo
    for use, y, sign in ((use_lo, y0 - gap, -1.0), (use_hi, y1 + gap, 1.0)):
        moved[use] = points[use]
        moved[use, 1] = y
        normal[use] = 0.0
        normal[use, 1] = sign
    return moved, normal


def wall_normals(
    shapes: list, points: np.ndarray, lo: np.ndarray, hi: np.ndarray, dx: float, dim: int, reach: float
) -> np.ndarray:
    """Outward unit normals (k, dim) at wall particles `points` (points of the global lattice
    lo + (k + 1/2) dx): towards the nearest lattice points that lie in no wall, within
    `reach` (m; build_particles keeps the wall layers within the kernel support of open
    space), averaged over those equally near. On a face that is the face normal; at a
    corner the diagonal (a floor particle under a side wall: to the inner corner, where
    the nearest face of push_outside would lead into the other wall or out of the domain;
    a box's outer corner: between its two faces). Where open space is as near on
    opposite sides (the middle layer of a thin wall) one of the two is taken: the wall
    ghosts' offsets (engine/step.py) do not depend on the normal's sign."""
    counts = np.floor((hi - lo) / dx + 1e-9).astype(int)
    cell = np.clip(np.rint((points - lo) / dx - 0.5).astype(int), 0, counts - 1)
    occupied = np.zeros(tuple(counts), dtype=bool)
    occupied[tuple(cell.T)] = True
    # The lattice points within `reach` of a wall particle along every axis; of those, the
    # ones in no wall are the candidates (far fewer than the domain's lattice).
    size = 2 * int(np.ceil(reach / dx)) + 1
    near = ndimage.maximum_filter(occupied, size=size, mode="constant") & ~occupied
    candidates = lo + (np.argwhere(near) + 0.5) * dx
    solid = np.zeros(candidates.shape[0], dtype=bool)
    for shape in shapes:
        solid |= contains(shape, candidates, dim)
    if solid.all():
        raise SceneError(
            f"numerics.dx: at dx = {dx:g} m no lattice point next to the walls is open; the walls "
            "leave no room for water: use a smaller dx"
        )
    return _towards_nearest(candidates[~solid], points)


def _towards_nearest(open_points: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Unit vectors from each point to the nearest of `open_points` (at least one), averaged
    over ties among the 8 nearest (all of them where there are fewer)."""
    distance, nearest = cKDTree(open_points).query(points, k=min(8, open_points.shape[0]))
    if distance.ndim == 1:  # query with k = 1 drops the neighbour axis
        distance, nearest = distance[:, None], nearest[:, None]
    tie = distance <= distance[:, :1] * (1.0 + 1e-9)
    offset = open_points[nearest] - points[:, None, :]  # (k, 8, dim)
    unit = offset / distance[:, :, None]
    mean = np.sum(np.where(tie[:, :, None], unit, 0.0), axis=1)
    length = np.linalg.norm(mean, axis=1)
    opposite = length < 0.5  # opposite faces as near: take the first
    mean[opposite] = unit[opposite, 0]
    return mean / np.linalg.norm(mean, axis=1)[:, None]


# build_particles' traced peak per lattice point it lays out, the least of 75 (2D dam break,
# 647k points), 80 (2D washout, 830k) and 104 B (3D dam break, 325k): the points and the
# wall, block and body index of each are laid out before any is kept.
LATTICE_POINT_BYTES = 75


def _axis_counts(lo: np.ndarray, hi: np.ndarray, dx: float) -> list[float]:
    """Lattice points along each axis of [lo, hi] at spacing dx (floats: see lattice_points)."""
    return [float(np.floor((b - a) / dx + 1e-9)) for a, b in zip(lo, hi)]


def lattice_points(lo: np.ndarray, hi: np.ndarray, dx: float) -> float:
    """How many points `lattice(lo, hi, dx)` lays out, counted without laying them (a float:
    a dx typed a thousand times too small must not overflow)."""
    return math.prod(_axis_counts(lo, hi, dx))


def lattice(lo: np.ndarray, hi: np.ndarray, dx: float) -> np.ndarray:
    """Cell-centred lattice points lo + (k + 1/2) dx inside [lo, hi] (m)."""
    axes = [a + (np.arange(int(count)) + 0.5) * dx for a, count in zip(lo, _axis_counts(lo, hi, dx))]
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def shape_index_ranges(scene: Scene) -> list[list[tuple[int, int]]]:
    """For each wall, block and body, the index range [k0, k1) along each axis of the domain's
    lattice (`lattice`) that its bounds take in; a wall's padded by the kernel support and
    2 dx, since whether a wall particle is kept depends on the open points that near it
    (build_particles). Points outside every range are in no shape and near no wall."""
    dx = scene.numerics.dx
    lo = np.asarray(scene.domain.lo)
    counts = _axis_counts(lo, np.asarray(scene.domain.hi), dx)
    wall_pad = 2.0 * scene.numerics.h_factor * dx + 2.0 * dx
    shapes = [(w.shape, wall_pad) for w in scene.walls]
    shapes += [(b.shape, dx) for b in scene.blocks] + [(b.shape, dx) for b in scene.bodies]
    ranges = []
    for shape, pad in shapes:
        shape_lo, shape_hi = shape_bounds(shape, scene.dim)
        axes = []
        for a, count, s_lo, s_hi in zip(lo, counts, shape_lo, shape_hi):
            k0 = max(0.0, math.floor((s_lo - pad - a) / dx - 0.5)) if math.isfinite(s_lo) else 0.0
            k1 = min(count, math.ceil((s_hi + pad - a) / dx + 0.5)) if math.isfinite(s_hi) else count
            axes.append((int(k0), int(max(k0, k1))))
        ranges.append(axes)
    return ranges


def shape_lattice_points(scene: Scene) -> float:
    """How many points `shape_lattice` lays out at most (the domain's lattice, or the sum of
    the shapes' ranges where that is fewer), counted without laying them."""
    domain = lattice_points(np.asarray(scene.domain.lo), np.asarray(scene.domain.hi), scene.numerics.dx)
    return min(domain, _points_in(shape_index_ranges(scene)))


def _points_in(ranges: list[list[tuple[int, int]]]) -> float:
    """The lattice points the index ranges hold, those in two counted twice (a float)."""
    return sum(math.prod(float(k1 - k0) for k0, k1 in axes) for axes in ranges)


def shape_lattice(scene: Scene) -> np.ndarray:
    """The points of the domain's lattice (`lattice`) in the shapes' index ranges
    (shape_index_ranges), in the lattice's own order and bit for bit its coordinates: a
    domain left mostly empty (the washout's room for spray above a fast bore) is not laid out."""
    dx = scene.numerics.dx
    lo, hi = np.asarray(scene.domain.lo), np.asarray(scene.domain.hi)
    counts = [int(c) for c in _axis_counts(lo, hi, dx)]
    ranges = shape_index_ranges(scene)
    if math.prod(counts) <= 8 * _points_in(ranges):  # a mask of the lattice costs less than indices
        mask = np.zeros(counts, dtype=bool)
        for axes in ranges:
            mask[tuple(slice(k0, k1) for k0, k1 in axes)] = True
        flat = np.flatnonzero(mask)
    else:
        parts = []
        for axes in ranges:
            grids = np.meshgrid(*[np.arange(k0, k1) for k0, k1 in axes], indexing="ij")
            parts.append(np.ravel_multi_index([g.ravel() for g in grids], counts))
        flat = np.sort(np.concatenate(parts))  # np.unique's hashing took 6 s on 5M points
        flat = flat[np.concatenate(([True], flat[1:] != flat[:-1]))]
    index = np.unravel_index(flat, counts)
    return np.stack([a + (k + 0.5) * dx for a, k in zip(lo, index)], axis=1)


def check_lattice_fits(scene: Scene) -> None:
    """Refuse (SceneError naming numerics.dx) a scene whose lattice (shape_lattice) would take
    more than this machine's memory to lay out alone, before allocating any of it."""
    dx = scene.numerics.dx
    lo, hi = np.asarray(scene.domain.lo), np.asarray(scene.domain.hi)
    count = shape_lattice_points(scene)
    memory = physical_memory_bytes()
    if memory is not None and count * LATTICE_POINT_BYTES > memory:
        raise SceneError(
            f"numerics.dx: {dx:g} m puts {count:.3g} lattice points in the shapes of the domain of "
            f"{' x '.join(f'{b - a:.3g}' for a, b in zip(lo, hi))} m, which take at least "
            f"{gigabytes(count * LATTICE_POINT_BYTES)} to lay out, more than this machine's "
            f"{gigabytes(memory)}; use a larger dx or smaller shapes"
        )


@dataclass(frozen=True)
class ParticleSet:
    """Initial particles: positions (m), velocities (m/s), kind and owning group index."""

    x: np.ndarray
    u: np.ndarray
    kind: np.ndarray  # int8: FLUID, WALL, BODY
    group: np.ndarray  # index into the scene's blocks (fluid) or walls (wall particles)


def build_particles(scene: Scene) -> ParticleSet:
    """Fill the scene's blocks and walls on the global lattice.

    Raises SceneError when a fluid block overlaps a wall or holds no particle.
    """
    dim = scene.dim
    dx = scene.numerics.dx
    check_lattice_fits(scene)
    points = shape_lattice(scene)
    support = 2.0 * scene.numerics.h_factor * dx

    wall_of = np.full(points.shape[0], -1)
    for k, wall in enumerate(scene.walls):
        wall_of[(wall_of < 0) & contains(wall.shape, points, dim)] = k
    block_of = np.full(points.shape[0], -1)
    for k, block in enumerate(scene.blocks):
        inside = contains(block.shape, points, dim)
        clash = inside & (wall_of >= 0)
        if clash.any():
            wall = scene.walls[wall_of[np.flatnonzero(clash)[0]]]
            raise SceneError(
                f"blocks[{k}] ({block.name}): overlaps wall {wall.name!r} at "
                f"{np.round(points[np.flatnonzero(clash)[0]], 6).tolist()}; fluid and solids "
                "must not share space"
            )
        block_of[(block_of < 0) & inside] = k
        if not inside.any():
            raise SceneError(
                f"blocks[{k}] ({block.name}): holds no particle at dx = {dx} m; make it larger or dx smaller"
            )

    body_of = np.full(points.shape[0], -1)
    for k, body in enumerate(scene.bodies):
        inside = contains(body.shape, points, dim)
        clash = inside & ((wall_of >= 0) | (body_of >= 0))
        if clash.any():
            first = np.flatnonzero(clash)[0]
            other = (
                f"wall {scene.walls[wall_of[first]].name!r}"
                if wall_of[first] >= 0
                else f"body {scene.bodies[body_of[first]].name!r}"
            )
            raise SceneError(
                f"bodies[{k}] ({body.name}): overlaps {other} at "
                f"{np.round(points[first], 6).tolist()}; bodies must not share space"
            )
        if not inside.any():
            raise SceneError(
                f"bodies[{k}] ({body.name}): holds no particle at dx = {dx} m; make it larger or dx smaller"
            )
        body_of[inside] = k
    block_of[body_of >= 0] = -1  # bodies displace the water they are placed in

    solid = wall_of >= 0
    keep_wall = np.zeros(points.shape[0], dtype=bool)
    if solid.any() and (~solid).any():
        open_tree = cKDTree(points[~solid])
        dist, _ = open_tree.query(points[solid], distance_upper_bound=support + 0.51 * dx)
        keep_wall[np.flatnonzero(solid)[np.isfinite(dist)]] = True

    fluid = block_of >= 0
    in_body = body_of >= 0
    x = np.concatenate([points[fluid], points[keep_wall], points[in_body]])
    kind = np.concatenate(
        [
            np.full(fluid.sum(), FLUID, dtype=np.int8),
            np.full(keep_wall.sum(), WALL, dtype=np.int8),
            np.full(in_body.sum(), BODY, dtype=np.int8),
        ]
    )
    group = np.concatenate([block_of[fluid], wall_of[keep_wall], body_of[in_body]])
    u = np.zeros_like(x)
    for k, block in enumerate(scene.blocks):
        if block.velocity is not None:
            u[(kind == FLUID) & (group == k)] = block.velocity
    for k, body in enumerate(scene.bodies):
        if body.velocity is not None and body.motion == "free":
            u[(kind == BODY) & (group == k)] = body.velocity
    if scene.initial_flow is not None:
        flow = scene.initial_flow
        sel = kind == FLUID
        px, pz = x[sel, 0], x[sel, -1]
        k2 = 2.0 * np.pi / flow.L
        u[sel, 0] = -flow.U * np.cos(k2 * px) * np.sin(k2 * pz)
        u[sel, -1] = flow.U * np.sin(k2 * px) * np.cos(k2 * pz)
    for k, effect in enumerate(scene.effects):
        if effect.kind == "inflow" and not contains(effect.zone, x[kind == FLUID], dim).any():
            raise SceneError(f"effects[{k}].zone (inflow): holds no water at t = 0")
    return ParticleSet(x=x, u=u, kind=kind, group=group)
