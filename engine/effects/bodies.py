"""Rigid bodies coupled to the water, and the bearings that hold a girder.

Body particles take part in the fluid step as if they were water (they are PPE
unknowns and get u* = v + dt g), which gives each of them a fluid force

    F_k = rho0 V_k ((u_k - v_k)/dt - g)                      (pressure + viscous)

whose sum is the pressure and viscous stress integrated over the body's volume
(Gauss: the surface integral of -p n + tau n). A moving body then takes the step
with its own mass, v_k + dt (g + F_k/m_k), projected onto a rigid motion
(engine/rigid.py, seed eqs. 5-7), and its particles are placed rigidly from its
centre and orientation.

A body lighter than the water it displaces made this explicit exchange unstable when it
took part in the projection as water (the added-mass instability of partitioned coupling,
Foerster, Wall & Ramm 2007, CMAME 196: the pressure was solved for the inertia of water,
rho0 V, and then applied to a body of a fifth of it, and the error grew every step). Such
a body now takes part in the projection with its own density, as in the fictitious-domain
method of Sharma & Patankar (2005, J. Comput. Phys. 205, 439): the pressure solve sees its
inertia (engine/step.py), its particles' projected velocities are then made rigid by the
momentum-conserving projection, and F_k = m_k ((u_k - v_k)/dt - g). The body's energy then
changes by the work the pressure does on it: within 0.5% by t = 0.46 s for the 0.2 rho0
box rising from deep, where taking part as water with the lagged artificial added mass
this replaces gave 26% more by t = 0.23 s, and the box ran 8.6 mm ahead of the water it
had been projected with by t = 0.29 s. Bodies at least as dense as the water still take part as water, rho0 V.

A second estimate of the force, the pair sum
-sum V_k V_j (p_k + p_j) grad W_kj over the body's surface pairs with water, is
kept as `force_surface` for comparison.
"""

from __future__ import annotations

import math

import numpy as np

from ..forces import held_force_mean
from ..geometry import contains, grown, push_outside
from ..rigid import (
    advance_orientation,
    centre_of_mass,
    cross,
    inertia,
    moment_of,
    moment_to_xyz,
    project_rigid,
    rotation_matrix,
)
from ..scene import Scene, shape_bounds
from ..state import BodyState, ParticleState


def init_bodies(scene: Scene, state: ParticleState) -> None:
    """Set each body's centre, mass, inertia and its particles' body-frame offsets."""
    dim = scene.dim
    state.bodies = []
    for b, body in enumerate(scene.bodies):
        idx = state.body_particles(b)
        m = state.mass[idx]
        centre = centre_of_mass(state.x[idx], m)
        offsets = state.x[idx] - centre
        state.body_offset[idx] = offsets
        free = body.motion == "free"
        velocity = np.array(body.velocity, float) if free and body.velocity is not None else np.zeros(dim)
        spin = np.array(body.angular_velocity, float) if free and body.angular_velocity else np.zeros(3)
        omega = np.array([-spin[1]]) if dim == 2 else spin  # 2D: ccw in the x-z view is -y
        state.u[idx] = velocity + cross(omega, offsets)
        state.bodies.append(
            BodyState(
                name=body.name,
                mode=body.motion,
                mass=float(m.sum()),
                inertia=inertia(offsets, m),
                centre0=centre.copy(),
                centre=centre.copy(),
                velocity=velocity,
                orientation=np.zeros(1) if dim == 2 else np.array([1.0, 0.0, 0.0, 0.0]),
                omega=omega,
                force=np.zeros(dim),
                force_surface=np.zeros(dim),
                moment=np.zeros(1 if dim == 2 else 3),
            )
        )


def sliding_capacity(weight, uplift, friction: float, shear_capacity: float):
    """What bearings hold against a horizontal force, mu max(W - F_up, 0) + S (N, or N/m in
    2D), for a weight W and uplift F_up given as numbers or arrays (the figures' rows)."""
    return friction * np.maximum(weight - uplift, 0.0) + shear_capacity


def line_reactions(weight, force_x, force_z, pitch, lever: float, spacing: float):
    """The vertical reactions (upward on the body; N, or N/m in 2D) of the upstream line of
    bearings, at x_c - B/2, and the downstream one, at x_c + B/2, under a body of weight W
    whose centre of mass x_c stands `lever` h (m) above their seat, loaded by the fluid
    force (F_x, F_z) and its moment tau_y about +y through the centre (right-handed, as the
    store's moment; N m or N m/m), the horizontal force held at the seat:

        R_up = (W - F_z)/2 - (tau_y + h F_x)/B,    R_down = (W - F_z)/2 + (tau_y + h F_x)/B

    (vertical balance and moments about the centre of a body on two supports B = `spacing`
    apart). A streamwise push above the seat or a lift under the upstream edge unloads the
    upstream line: the girder tips about its downstream bearings. Numbers or arrays."""
    share = 0.5 * (weight - force_z)
    shift = (pitch + lever * force_x) / spacing
    return share - shift, share + shift


def lift_share(weight, force_x, force_z, pitch, lever: float, uplift_capacity: float, spacing: float | None):
    """The largest share, over the lines of bearings, of what holds a line down that the
    fluid's load takes off it: (W/2 - R)/((W + U)/2) for each line's reaction R
    (line_reactions), U the uplift capacity the two lines share; 0 with no load, 1 where a
    line lifts (R = -U/2), 0 also where the load presses a line down harder, inf where a
    lifting load meets no hold at all. Without a bearing `spacing` both lines carry half
    the load, and this is F_z/(W + U), the net uplift criterion. Numbers or arrays (N, or
    N/m in 2D)."""
    if spacing is None:
        demand = np.asarray(force_z, dtype=float)
    else:
        upstream, downstream = line_reactions(weight, force_x, force_z, pitch, lever, spacing)
        demand = weight - 2.0 * np.minimum(upstream, downstream)
    hold = weight + uplift_capacity
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(demand > 0, demand / hold, 0.0)


def bearing_gives_way(
    force: np.ndarray, weight: float, bearing, pitch: float = 0.0, lever: float = 0.0
) -> str | None:
    """Release criterion for the force F the bearings answer to (settled_force) and its
    moment tau_y about +y through the centre (`pitch`, N m or N m/m): "sliding" where
    |F_h| > mu max(W - F_up, 0) + shear capacity, "lifting" where F_up - W > uplift capacity
    (without a bearing spacing) or both lines of bearings lift, "overturning" where one line
    lifts (line_reactions: its reaction pulls more than half the uplift capacity); None while
    they hold. `lever`: the centre's height above the bearings' seat (m)."""
    horizontal = float(np.linalg.norm(force[:-1]))
    uplift = float(force[-1])
    holding = float(sliding_capacity(weight, uplift, bearing.friction, bearing.shear_capacity))
    if horizontal > holding:
        return "sliding"
    if bearing.spacing is None:
        return "lifting" if uplift - weight > bearing.uplift_capacity else None
    lifted = [
        reaction < -0.5 * bearing.uplift_capacity
        for reaction in line_reactions(weight, float(force[0]), uplift, pitch, lever, bearing.spacing)
    ]
    if all(lifted):
        return "lifting"
    return "overturning" if any(lifted) else None


# A body within this many spacings of a wall (beyond the half spacing its particles stand
# inside their surfaces) touches it, for friction: twice the 1e-3 dx that _keep_out_of_walls
# leaves between a body it pushed out and the wall, which a body at rest then falls by g dt^2
# in a step, less than that at the steps used (0.49 mm at dt 7 ms against 0.5 mm at dx 0.5
# m), so that a body resting on its cap would otherwise slide free of friction on such steps.
CONTACT_BAND = 2e-3


def settled_force(window_rows: np.ndarray, window: float) -> np.ndarray:
    """The load the bearings answer to at the last of `window_rows` (one row [t, F..., tau_y]
    per step, oldest first; N or N/m, N m or N m/m): the mean of the fluid force and its
    moment over the last `window` seconds, both taken linear between steps
    (engine.forces.held_force_mean, which the body's figures read from its history rows with
    the same window); the last row's for window 0."""
    return held_force_mean(window_rows[:, 0], window_rows[:, 1:], window)[-1]


def trimmed_window(window_rows: np.ndarray, window: float) -> np.ndarray:
    """The rows a window of `window` seconds ending at the last row still needs: those at or
    after its start, and the one before it (the force is linear between them)."""
    t = window_rows[:, 0]
    first = max(int(np.searchsorted(t, t[-1] - window, side="right")) - 1, 0)
    return window_rows[first:]


def contact_friction(body) -> float:
    """A body's Coulomb friction on walls: its own contact_friction, else its bearings'
    friction (the girder slides on the concrete it stood on), else 0 (frictionless)."""
    if body.contact_friction is not None:
        return float(body.contact_friction)
    return float(body.bearing.friction) if body.bearing is not None else 0.0


def slide_with_friction(
    T: np.ndarray, normal: np.ndarray, load: np.ndarray, mass: float, friction: float, dt: float
) -> np.ndarray:
    """The body's velocity T (m/s) after a step of Coulomb friction on a wall of outward
    `normal` n: its sliding velocity T_s = T - (T.n) n slows by at most mu N dt / M, with
    N = max(-load.n, 0) the load pressing it onto the wall (load = M g + F, F the fluid
    force: N or N/m). That is the bearings' own friction capacity mu max(W - F_up, 0) on a
    level wall, so a released girder slides on its cap against the friction that held it.
    The friction acts on the translation only (its moment about the centre is left out)."""
    sliding = T - float(T @ normal) * normal
    speed = float(np.linalg.norm(sliding))
    pressing = max(-float(load @ normal), 0.0)
    if speed <= 0.0 or pressing <= 0.0:
        return T
    slowing = min(speed, friction * pressing * dt / mass)
    return T - slowing * sliding / speed


class RigidBodies:
    """The `bodies` stage: forces, bearings and rigid motion of every body in the scene."""

    stage = "after_correct"
    name = "bodies"

    def __init__(self, scene: Scene, gravity: np.ndarray) -> None:
        self.scene = scene
        self.dim = scene.dim
        self.rho0 = scene.fluid.rho0
        self.gravity = gravity
        self.g = float(np.linalg.norm(gravity))
        # A body's particles stand half a spacing inside its surface, as the walls' do:
        # they meet a wall's surface half a spacing out from it, where the lattice first
        # put them, not at its surface itself (which let a released girder sink dx/2 into
        # its pier cap and onto the ground).
        self.walls = [grown(w.shape, 0.5 * scene.numerics.dx) for w in scene.walls]
        self.contact_bands = [grown(w.shape, (0.5 + CONTACT_BAND) * scene.numerics.dx) for w in scene.walls]
        self.shapes = [b.shape for b in scene.bodies]
        self.bearings = [b.bearing for b in scene.bodies]
        # Where a held body's bearings seat it: its shape's underside (it does not move while held).
        self.seats = [shape_bounds(b.shape, self.dim)[0][-1] for b in scene.bodies]
        self.contact_friction = [contact_friction(b) for b in scene.bodies]
        self.dx = scene.numerics.dx

    def dt_limit(self, state) -> float:
        return math.inf

    def __call__(self, ctx) -> None:
        state, dt = ctx.state, ctx.dt
        surface = self._surface_forces(ctx)
        for b, body in enumerate(state.bodies):
            idx = state.body_particles(b)
            projected = ctx.rho[idx] * state.volume[idx]  # the particles' mass in the projection
            forces = projected[:, None] * ((state.u[idx] - ctx.u_start[idx]) / dt - self.gravity)
            r = state.x[idx] - body.centre
            body.force = forces.sum(axis=0)
            body.moment = moment_of(r, forces)
            body.force_surface = surface[b]
            if body.mode == "bearing" and not body.released:
                self._hold_or_release(state, body, self.bearings[b], body.centre[-1] - self.seats[b], dt)
            if body.moves:
                self._move(state, body, idx, forces, ctx.u_start[idx], dt, self.contact_friction[b])
                self._keep_out_of_walls(state, body, idx)
            else:
                state.u[idx] = 0.0
            self.keep_water_out(state, b, body)

    def _hold_or_release(self, state, body: BodyState, bearing, lever: float, dt: float) -> None:
        """Add this step's force and moment about y to the bearings' window and release the
        body when the settled load breaks the criterion (`lever`: the centre's height above
        the bearings' seat, m)."""
        if body.force_window is None:  # from the load the history's first row holds: none
            body.force_window = np.zeros((1, body.force.size + 2))
            body.force_window[0, 0] = state.t
        pitch = moment_to_xyz(body.moment, self.dim)[1]
        row = np.concatenate([[state.t + dt], body.force, [pitch]])[None, :]
        body.force_window = trimmed_window(np.vstack([body.force_window, row]), bearing.release_window)
        settled = settled_force(body.force_window, bearing.release_window)
        cause = bearing_gives_way(settled[:-1], body.mass * self.g, bearing, float(settled[-1]), lever)
        if cause is not None:
            body.released = True
            body.release_time = state.t + dt
            body.release_cause = cause
            body.force_window = None

    def _surface_forces(self, ctx) -> list[np.ndarray]:
        state, pk = ctx.state, ctx.pk
        fluid = state.fluid
        body_of = np.where(state.body, state.group, -1)
        k = ctx.body_pairs  # only pairs with a body end can be body-fluid pairs
        i, j = pk.i.take(k), pk.j.take(k)
        # Not the density term's part of p, which the water's velocity does not keep either:
        # else the momentum the water gives would not be the momentum the body takes.
        p = state.water_pressure
        coef = -state.volume.take(i) * state.volume.take(j) * (p.take(i) + p.take(j))
        pair = coef[:, None] * pk.grad_w_at(k)  # force on i from j
        body_i, body_j, fluid_i, fluid_j = body_of.take(i), body_of.take(j), fluid.take(i), fluid.take(j)
        out = []
        for b in range(len(state.bodies)):
            on_i = (body_i == b) & fluid_j
            on_j = (body_j == b) & fluid_i
            out.append(pair[on_i].sum(axis=0) - pair[on_j].sum(axis=0))
        return out

    def _move(self, state, body: BodyState, idx, forces, u_start, dt, friction: float) -> None:
        m = state.mass[idx]
        v = u_start + dt * (self.gravity + forces / m[:, None])
        r = state.x[idx] - body.centre
        T, omega, _ = project_rigid(r, v, m)
        omega = np.atleast_1d(omega)
        T, omega = self._stop_at_walls(state, body, idx, T, omega, dt, friction)
        body.velocity = T
        body.omega = omega
        body.centre = body.centre + dt * T
        body.orientation = advance_orientation(body.orientation, body.omega, dt)
        R = rotation_matrix(body.orientation, self.dim)
        state.x[idx] = body.centre + state.body_offset[idx] @ R.T
        if self.dim == 3:
            # Keep the angular momentum through the rotation: omega = I(t+dt)^-1 I(t) omega.
            momentum = inertia(r, m) @ body.omega
            body.omega = np.linalg.solve(inertia(state.x[idx] - body.centre, m), momentum)
        state.u[idx] = T + cross(body.omega, state.x[idx] - body.centre)

    def _stop_at_walls(self, state, body: BodyState, idx, T, omega, dt, friction: float):
        """Inelastic contact with Coulomb friction. If the step would carry body particles
        into a wall or within CONTACT_BAND of it (the gap _keep_out_of_walls leaves is half
        of it), apply where they touch it (their centroid r, the normal n of the deepest)
        the impulse j that stops its motion into the wall there,
        j = -(v_c . n) / (1/M + (r x n) . I^-1 (r x n)), to both T and omega: at a flat face
        resting on its support the centroid lies under the centre and the impulse does not
        rock the body, at a corner it is the corner; a body at rest on a wall stays there
        instead of dropping through the gap every other step. Then, with `friction` mu > 0,
        slow its sliding once (slide_with_friction) along the normal of the contact that the
        load M g + F presses on most (the deepest if it presses on none): a 3D girder on its
        piers also touches the side walls at its ends, within round-off as deep, and friction
        taken along such a wall's normal (pressed only by the small F_y) had let it slide
        free on 4 of 109 steps after its release."""
        m = state.mass[idx]
        touching, touching_depth = None, -math.inf
        normals = []
        for band in self.contact_bands:
            R = rotation_matrix(advance_orientation(body.orientation, omega, dt), self.dim)
            predicted = body.centre + dt * T + state.body_offset[idx] @ R.T
            near = np.flatnonzero(contains(band, predicted, self.dim))
            if near.size == 0:
                continue
            moved, normal = push_outside(band, predicted[near], self.dim, 0.0)
            depth = np.einsum("kd,kd->k", moved - predicted[near], moved - predicted[near])
            deepest = int(np.argmax(depth))
            n = normal[deepest]
            normals.append(n)
            if depth[deepest] > touching_depth:
                touching, touching_depth = n, float(depth[deepest])
            r = (state.x[idx[near]].mean(axis=0) - body.centre)[None, :]
            v_contact = T + cross(omega, r)[0]
            into = float(v_contact @ n)
            if into >= 0.0:
                continue
            I = inertia(state.x[idx] - body.centre, m)
            arm = moment_of(r, n[None, :])  # r x n
            turn = np.linalg.solve(I, arm)
            j = -into / (1.0 / body.mass + float(arm @ turn))
            T = T + (j / body.mass) * n
            omega = omega + j * turn
        if friction > 0.0 and touching is not None:
            load = body.mass * self.gravity + body.force
            pressing = [-float(load @ n) for n in normals]
            if max(pressing) > 0.0:
                touching = normals[int(np.argmax(pressing))]
            T = slide_with_friction(T, touching, load, body.mass, friction, dt)
        return T, omega

    def _keep_out_of_walls(self, state, body: BodyState, idx) -> None:
        """Translate a body back out of any wall it entered and stop its motion into it."""
        for shape in self.walls:
            inside = contains(shape, state.x[idx], self.dim)
            if not inside.any():
                continue
            moved, normal = push_outside(shape, state.x[idx][inside], self.dim, 1e-3 * self.dx)
            shift = moved - state.x[idx][inside]
            deepest = int(np.argmax(np.einsum("kd,kd->k", shift, shift)))
            delta, n = shift[deepest], normal[deepest]
            body.centre = body.centre + delta
            state.x[idx] += delta
            v_n = float(body.velocity @ n)
            if v_n < 0.0:
                body.velocity = body.velocity - v_n * n
            state.u[idx] = body.velocity + cross(body.omega, state.x[idx] - body.centre)
            state.counters["body_wall_contacts"] = state.counters.get("body_wall_contacts", 0) + 1

    def keep_water_out(self, state, b: int, body: BodyState) -> None:
        """Put back water whose centre entered the body (tested in the body's own frame)."""
        fluid = np.flatnonzero(state.fluid)
        R = rotation_matrix(body.orientation, self.dim)
        local = body.centre0 + (state.x[fluid] - body.centre) @ R  # R^T (x - X) + X0
        inside = contains(self.shapes[b], local, self.dim)
        if not inside.any():
            return
        moved, normal = push_outside(self.shapes[b], local[inside], self.dim, 1e-3 * self.dx)
        hit = fluid[inside]
        state.x[hit] = body.centre + (moved - body.centre0) @ R.T
        n_world = normal @ R.T
        body_velocity = body.velocity + cross(body.omega, state.x[hit] - body.centre)
        relative = np.einsum("kd,kd->k", state.u[hit] - body_velocity, n_world)
        into = relative < 0
        state.u[hit[into]] -= relative[into, None] * n_world[into]


class BodyWaterGuard:
    """The `body_guard` stage, after the water has moved (and been shifted): water whose
    centre entered a body is put back outside it, as the wall guard does for walls, so
    that the next step's kernel sums and pressure solve never see water inside a body.
    The rigid-body stage keeps water out of the body's new place before the water moves;
    without this guard the water's own move carried particles into a girder sliding over
    the ground (kernel sums up to 1.5 there, the stability suite's bound 0.5 exceeded in
    4 of 10 runs differing only in cfl and solver tolerance)."""

    stage = "after_move"
    name = "body_guard"

    def __init__(self, bodies: RigidBodies) -> None:
        self.bodies = bodies

    def dt_limit(self, state) -> float:
        return math.inf

    def __call__(self, ctx) -> None:
        state = ctx.state
        for b, body in enumerate(state.bodies):
            self.bodies.keep_water_out(state, b, body)
