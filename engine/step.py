"""One projection step, assembled once from the fixed skeleton and the scene's effects.

    neighbours -> density -> predict [+ predict effects] -> pressure -> correct
    [+ after_correct effects: bodies] -> move [+ after_move effects: shifting, then
    inflow/outflow, which add or remove particles] -> wall_guard -> checks

1. u* = u + dt (nu lap u + b)                               (predict and its effects)
2. lap p = (rho0/dt) div u* + alpha (rho0 - rho)/dt^2       (pressure, see pressure.py and below)
3. u = u* - dt grad(p)/rho ;  x += dt u                     (correct, move)

The PPE is solved for p - p_h, p_h = rho0 g.x the hydrostatic pressure (harmonic, so
not passed through the pair Laplacian: pressure.py), with the divergence term alone.
The density term's pressure p_rho, one V-cycle of the same matrix's multigrid applied to
alpha (rho0 - rho)/dt^2 (PressureSolver.density_pressure), corrects the particles'
packing: particles move by dt u with p_div + p_rho, the velocity they keep has p_div
only, and rigid bodies take no force from p_rho. Kept in the velocity, its
non-solenoidal remainder (the pair Laplacian is not div grad) built up step after step
next to walls: the wall column's zig-zag in a still tank grew by 0.12% a step at
alpha = 0.01, whatever dt. Positions corrected for density and velocities for
divergence is the split of the fractional step of Hu & Adams (2007, J. Comput. Phys.
227, 264). The density term applies only where the kernel support holds no
free-surface particle: nearer the surface the kernel sum is below 1 because the
support is cut, not because the water has expanded.

In scenes that shift their particles, div u* in step 2 is the kernel-gradient-corrected
one, tr(L grad u) (Bonet & Lok 1999, CMAME 180, eq. 41; operators.plain_and_corrected_divergence),
exact for linear u, in open water: fluid whose kernel support holds no free-surface, wall
or body particle. The plain sum is tr(M grad u) for a linear u, M the kernel moment
matrix, I only on an isotropic arrangement; where the flow stretches the particles one
way and squeezes them the other (around the stagnation points of the Taylor-Green
vortex), a solenoidal strain reads as a divergence (M_xx - M_zz) du/dx, and the
projection that removes it puts energy into the flow: the vortex's energy error is 8.6%
at dx = 1/32 and 8.3% at 1/64 with the corrected sum, 23% and 63% with the plain one.
Elsewhere the plain sum stays: next to a free surface the corrected one sped the
dam-break front up, and next to bodies it let a 3 rho0 cylinder entering at 6 m/s
compress the water under it past the stability bound. Without shifting the particles
line up in open water and the corrected sum amplifies what the plain one damps: a dam
break with an outflow and no shifting blew up at t = 0.22 s (also with the correction's
eigenvalues clipped to 2 or 1.2), so there the plain sum stays everywhere.

Particles of a moving body lighter than the water take part in the projection with their
own density rho (fictitious domain, Sharma & Patankar 2005, J. Comput. Phys. 205, 439;
engine/effects/bodies.py): step 2 becomes div((rho0/rho) grad p) = (rho0/dt) div u* + ...,
the variable-density PPE of Cummins & Rudman (1999, J. Comput. Phys. 152, 584) and
Shao & Lo (2003, Adv. Water Resour. 26, 787), whose pair factor 8 m_j/(rho_i + rho_j)^2 is
taken here in its symmetric form, c_ij 2 rho0/(rho_i + rho_j), so that the matrix stays
symmetric; and step 3 divides by the particle's own rho. Everything else has rho = rho0.

Walls (pressure.py): the pressure solve takes each wall ghost's whole hydrostatic offset;
the pressure gradient keeps its part along the wall's normal and scales its part along
the wall by the share of it that the water near the free surface shows itself
(_wall_support, the mirror-point ghost of Marrone et al. 2011 taken pairwise), and
water on a wall face whose free surface the wall hides from the kernel sum is held at
p = 0 (_hidden_surface).

Each stage and each effect is timed under its own name in `stage_seconds`.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .advice import cfl_dt
from .context import StepContext
from .effects import EffectImpl
from .errors import SimulationError
from .free_surface import (
    GhostRows,
    full_support_coefficient,
    full_support_moment,
    ghost_gradient,
    ghost_terms,
    missing_moment,
    surface_profile,
)
from .geometry import BODY, FLUID, WALL, contains, push_outside, wall_normals
from .kernels import Kernel
from .neighbours import PairList, PairSearch, Periodicity, column_bounds
from .operators import (
    divergence,
    kernel_sum,
    max_speed,
    pair_gradient,
    plain_and_corrected_divergence,
    pressure_pair_forces,
    scatter_pair_forces,
    step_kernel,
    touching,
)
from .pressure import PressureSolver, assemble_ppe
from .scene import Scene, speed_scale, surface_speed_scale
from .state import ParticleState
from .workers import Workers

Stage = tuple[str, Callable[[StepContext], None]]


def _all_pairs(state: ParticleState, pairs: PairList) -> tuple[PairList, None]:
    """Without bodies every pair is kept, and there are no body pairs."""
    return pairs, None


def _without_body_wall_pairs(state: ParticleState, pairs: PairList) -> tuple[PairList, np.ndarray]:
    """The pairs less those between a body and a wall, and the positions of the pairs
    with a body end among them. Bodies and walls do not interact through the water's
    operators: a girder resting on its pier would otherwise be held up by a 'pressure' as
    if it were water, which would be counted as fluid force. Their contact is the
    rigid-body stage's constraint."""
    kind = state.kind
    # FLUID, WALL, BODY = 0, 1, 2: only a wall and a body add up to 3.
    ends = kind.take(pairs.i) + kind.take(pairs.j)
    body_wall = ends == WALL + BODY
    if body_wall.any():
        keep = np.flatnonzero(~body_wall)
        pairs = PairList(
            i=pairs.i.take(keep),
            j=pairs.j.take(keep),
            r_vec=pairs.r_vec.take(keep, axis=0),
            r=pairs.r.take(keep),
            n=pairs.n,
        )
    body = state.kind == BODY
    with_body = np.flatnonzero(body.take(pairs.i) | body.take(pairs.j))
    return pairs, with_body


class Stepper:
    """Advances a ParticleState by one step; holds what persists between steps
    (kernel, periodicity, the AMG hierarchy) and the per-stage timings."""

    DT_COLLAPSE = 1e-3  # an adaptive step this far below the first one means blow-up
    # A particle this many times faster than the scene's speed scale (scene.speed_scale, for
    # a fall through the domain's height) means blow-up: kinetic
    # energy 100 times what the scene can release. Splashes and impact jets stay within a
    # few times U (the stability suite's bore: 22 m/s against U = 27 m/s).
    RUNAWAY_FACTOR = 10.0

    def __init__(self, scene: Scene, effects: list[EffectImpl], threads: int | None = None) -> None:
        num = scene.numerics
        self.scene = scene
        self.dim = scene.dim
        self.dx = num.dx
        self.kernel = Kernel(num.kernel, scene.dim, num.h_factor * num.dx)
        self.rho0 = scene.fluid.rho0
        self.alpha = num.alpha
        self.periodicity = Periodicity(
            lo=np.asarray(scene.domain.lo, dtype=float),
            hi=np.asarray(scene.domain.hi, dtype=float),
            periodic=np.asarray(scene.periodic, dtype=bool),
        )
        self.solver = PressureSolver(
            method=num.amg,
            rtol=num.ppe_rtol,
            maxiter=num.ppe_maxiter,
            rebuild_interval=num.amg_rebuild_interval,
            keep_setup_matrix=scene.output.checkpoint_interval is not None,  # export() needs it
        )
        self.effects = effects
        # The part of the body acceleration that walls mirror into their ghost
        # pressure and predicted velocity (gravity): see pressure.py.
        self.wall_acceleration = np.zeros(scene.dim)
        for effect in effects:
            self.wall_acceleration += getattr(effect, "wall_acceleration", np.zeros(scene.dim))
        # The hydrostatic reference of the pressure solve, along the axes that are not
        # periodic (a hydrostatic pressure cannot be periodic); along a periodic axis the
        # walls' hydrostatic part stays a known boundary term.
        self.reference_acceleration = np.where(self.periodicity.periodic, 0.0, self.wall_acceleration)
        self.boundary_acceleration = self.wall_acceleration - self.reference_acceleration
        self._wet = self._wet_by_components if scene.bodies else self._wet_everywhere
        # Bodies lighter than the water take part in the projection with their own density
        # (module doc); without them the pressure solve is the water's alone.
        self._light_bodies = frozenset(k for k, b in enumerate(scene.bodies) if b.density < self.rho0)
        self._projection_coefficients = (
            self._variable_density_coefficients if self._light_bodies else self._water_coefficients
        )
        self.walls = [w.shape for w in scene.walls]
        # Walls that mirror an acceleration (gravity) split its offset along their normal
        # (_wall_offsets); their outward normals are computed once, when first needed.
        self._mirrors_gravity = bool(np.any(self.wall_acceleration != 0.0)) and bool(self.walls)
        self._normals: np.ndarray | None = None
        # The walls each wall touches, for the wall guard's way out (geometry.push_outside).
        self._other_walls = [tuple(self.walls[:k] + self.walls[k + 1 :]) for k in range(len(self.walls))]
        self.stage_seconds: dict[str, float] = {}
        self._pressure_sources = [e for e in effects if hasattr(e, "prescribed_pressure")]
        self._pair_filter = _without_body_wall_pairs if scene.bodies else _all_pairs
        # Threads for the pair search and the sums over the pairs (engine/workers.py).
        self.workers = Workers(threads)
        self._pair_search = PairSearch(self.kernel.support, self.periodicity, self.workers)
        self._first_dt: float | None = None
        # m/s; 0: no check. The scale's fall is through the domain's whole height.
        height = float(scene.domain.hi[-1] - scene.domain.lo[-1])
        self.runaway_speed = self.RUNAWAY_FACTOR * speed_scale(scene, height)
        self.stages: list[Stage] = (
            [
                ("neighbours", self._neighbours),
                ("density", self._density),
                ("predict", self._predict),
            ]
            + [(e.name, e) for e in effects if e.stage == "predict"]
            + [("pressure", self._pressure), ("correct", self._correct)]
            + [(e.name, e) for e in effects if e.stage == "after_correct"]
            + [("move", self._move)]
            + [(e.name, e) for e in effects if e.stage == "after_move" and not getattr(e, "resizes", False)]
            + [(e.name, e) for e in effects if e.stage == "after_move" and getattr(e, "resizes", False)]
            + [("wall_guard", self._wall_guard), ("checks", self._checks)]
        )
        self._pressure_acceleration = {
            "corrected": self._corrected_pressure_acceleration,
            "difference": self._difference_pressure_acceleration,
            "symmetric": self._symmetric_pressure_acceleration,
        }[num.pressure_gradient]
        # The PPE source takes its divergence with the pressure gradient's kernel correction
        # in open water when particle shifting keeps the arrangement regular (module doc).
        shifts = any(e.name == "shifting" for e in effects)
        self._source_divergence = (
            self._open_water_source_divergence
            if num.pressure_gradient == "corrected" and shifts
            else self._plain_source_divergence
        )
        self.clamp_negative = num.clamp_negative_pressure
        self.open_top = scene.domain.open_top
        self.surface_threshold = num.free_surface_threshold
        # The free-surface condition of the pressure solve (engine/free_surface.py).
        self._surface_condition = (
            self._ghost_surface if num.free_surface_condition == "ghost" else self._dirichlet_surface
        )
        self.surface_dirichlet_below = num.free_surface_dirichlet_below
        self._full_support = full_support_coefficient(self.kernel, self.dx, self.dim)
        self._surface_profile = surface_profile(self.kernel, self.dx, self.dim)
        self._full_moment = full_support_moment(self.kernel, self.dx, self.dim)

    # --- what a checkpoint keeps -------------------------------------------------

    def export(self) -> dict:
        """The stepper's own state (the first dt of the collapse guard, the pressure
        solver's hierarchy), for a checkpoint."""
        return {"first_dt": self._first_dt, "solver": self.solver.export()}

    def restore(self, saved: dict) -> None:
        self._first_dt = saved["first_dt"]
        self.solver.restore(saved["solver"])

    # --- time step -------------------------------------------------------------

    def effect_dt_limits(self, state: ParticleState) -> dict[str, float]:
        """Each effect's own stable dt (s) in `state`, by effect name, where it sets one (the
        adaptive rule takes the least; the cost estimate warns of a fixed dt above it)."""
        limits: dict[str, float] = {}
        for effect in self.effects:  # two effects of one kind (two inflows): the lesser
            limit = float(effect.dt_limit(state))
            if math.isfinite(limit):
                limits[effect.name] = min(limit, limits.get(effect.name, math.inf))
        return limits

    def stable_dt(self, state: ParticleState, u_max: float) -> float:
        """The adaptive time-step rule, min(CFL h/u_max, effect limits, dt_max), for a
        fastest speed u_max (m/s); also used by the cost estimate before a run."""
        num = self.scene.numerics
        limits = [num.cfl * self.kernel.h / u_max if u_max > 0 else math.inf]
        limits += list(self.effect_dt_limits(state).values())
        if num.dt_max is not None:
            limits.append(num.dt_max)
        dt = min(limits)
        if not math.isfinite(dt):
            dt = num.cfl * self.kernel.h / 1.0  # nothing moves and nothing drives: 1 m/s scale
        return dt

    def free_surface(self, state: ParticleState) -> np.ndarray:
        """Particles the step would hold at p = 0 in `state`, by its own neighbours and
        density stages (they set state.sigma and state.free_surface); used by the cost
        estimate before a run."""
        ctx = StepContext(state=state, dt=0.0, moving=~state.wall)
        self._neighbours(ctx)
        self._density(ctx)
        return state.free_surface

    def choose_dt(self, state: ParticleState, t_end: float) -> float:
        """Fixed dt, or the adaptive rule (stable_dt) at the state's fastest speed; never past t_end."""
        num = self.scene.numerics
        if num.dt is not None:
            dt = num.dt
        else:
            moving = state.fluid
            u_max = max_speed(state.u, moving)
            if state.bodies:
                u_max = max(u_max, max(float(np.linalg.norm(b.velocity)) for b in state.bodies))
            dt = self.stable_dt(state, u_max)
            if self._first_dt is None:
                self._first_dt = dt
            elif dt < self.DT_COLLAPSE * self._first_dt:
                raise SimulationError(
                    f"time step collapsed to {dt:.3g} s at step {state.step}, t = {state.t:.6g} s "
                    f"(first step {self._first_dt:.3g} s; fastest fluid particle {u_max:.3g} m/s): "
                    "the flow has become unstable; try a smaller dx, a lower cfl or a lower alpha"
                )
        remaining = t_end - state.t
        if dt >= remaining * (1.0 - 1e-9):
            dt = remaining
        elif dt > 0.5 * remaining:
            dt = 0.5 * remaining  # avoid a sliver of a last step
        return dt

    # --- the step ----------------------------------------------------------------

    MAX_RETRIES = 3  # each halves dt
    CFL_LIMIT = 1.0  # no particle may move more than this many smoothing lengths in a step

    def advance(self, state: ParticleState, dt: float) -> StepContext:
        """One step; with an adaptive dt, a step that fails in a way a smaller step can
        cure (see SimulationError.retryable) is taken again from its start with dt/2, up
        to MAX_RETRIES times. `ctx.report["retries"]` says how many it took."""
        adaptive = self.scene.numerics.dt is None
        saved = state.copy() if adaptive else None
        for attempt in range(self.MAX_RETRIES + 1):
            try:
                ctx = self.step(state, dt)
            except SimulationError as exc:
                if saved is None or not exc.retryable or attempt == self.MAX_RETRIES:
                    if saved is not None and exc.retryable:
                        raise SimulationError(
                            f"{exc} (after {attempt} retries down to dt = {dt:.3g} s)", retryable=False
                        ) from None
                    raise
                state.restore(saved)
                dt *= 0.5
                continue
            ctx.report["retries"] = attempt
            return ctx
        raise AssertionError("unreachable")

    def step(self, state: ParticleState, dt: float) -> StepContext:
        ctx = StepContext(state=state, dt=dt, moving=~state.wall)
        seconds = self.stage_seconds
        for name, stage in self.stages:
            start = time.perf_counter()
            stage(ctx)
            seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - start
        state.t += dt
        state.step += 1
        return ctx

    def _neighbours(self, ctx: StepContext) -> None:
        state = ctx.state
        pairs, ctx.body_pairs = self._pair_filter(state, self._pair_search.pairs(state.x, state.wall))
        ctx.pk, ctx.lap_coefficients = step_kernel(pairs, self.kernel, state.volume, self.workers)
        wall = state.wall
        # The pairs with a wall end, where the pressure seen is a ghost's (_pair_pressures):
        # exactly one end, as the search finds no wall-wall pairs (neighbours.PairSearch).
        # Their offset rho0 g.(x_i - x_j) has a part along each wall (_wall_offsets) that
        # the pressure gradient scales by the water's own support.
        walled = np.flatnonzero(wall.take(pairs.i) | wall.take(pairs.j))
        ends_i, ends_j = pairs.i.take(walled), pairs.j.take(walled)
        ctx.wall_pairs = walled
        ctx.wall_at_i = wall.take(ends_i)
        ctx.wall_pair_wall = np.where(ctx.wall_at_i, ends_i, ends_j)
        ctx.wall_pair_water = np.where(ctx.wall_at_i, ends_j, ends_i)
        ctx.walled_hydrostatic = self.rho0 * (pairs.r_vec.take(walled, axis=0) @ self.wall_acceleration)
        if self._mirrors_gravity:
            self._wall_offsets(ctx)

    def _wall_offsets(self, ctx: StepContext) -> None:
        """The part of the wall pairs' offset rho0 a.(x_i - x_j) along the wall,
        rho0 (a - (a.n) n).(x_i - x_j) with
        n the wall particle's outward normal (Pa); the rest, rho0 (a.n) n.(x_i - x_j), is the
        hydrostatic correction along the normal of the mirror-point ghost (Marrone et al.
        2011, Comput. Methods Appl. Mech. Eng. 200, 1526, sec. 3)."""
        state, pairs = ctx.state, ctx.pk.pairs
        rank = np.cumsum(state.wall) - 1  # position of each wall particle in state.x[state.wall]
        n = self._wall_normals(state).take(rank[ctx.wall_pair_wall], axis=0)
        a = self.wall_acceleration
        along = a[None, :] - (n @ a)[:, None] * n
        offsets = pairs.r_vec.take(ctx.wall_pairs, axis=0)
        ctx.tangential_hydrostatic = self.rho0 * np.einsum("kd,kd->k", along, offsets)

    def _wall_normals(self, state: ParticleState) -> np.ndarray:
        """Outward unit normals of the wall particles, in the order of state.x[state.wall]
        (geometry.wall_normals); the walls do not move and keep their particles, so once."""
        count = int(state.wall.sum())
        if self._normals is None or self._normals.shape[0] != count:
            lo, hi, reach = self.periodicity.lo, self.periodicity.hi, self.kernel.support + self.dx
            self._normals = wall_normals(self.walls, state.x[state.wall], lo, hi, self.dx, self.dim, reach)
        return self._normals

    def _density(self, ctx: StepContext) -> None:
        state = ctx.state
        state.sigma = kernel_sum(ctx.pk, state.volume) / state.sigma_ref
        # A wall particle has no pairs with other walls (neighbours.PairSearch): its kernel
        # sum is not computed, and it keeps the lattice's value (snapshots show rho0).
        state.sigma[state.wall] = 1.0
        state.free_surface = ~state.wall & (state.sigma < self.surface_threshold)
        # Held pressures depend on positions alone, which do not change before the solve.
        ctx.prescribed = self._prescribed_pressure(state)
        ctx.hidden_surface = None
        if self._mirrors_gravity:
            ctx.hidden_surface = self._hidden_surface(ctx)
            state.free_surface |= ctx.hidden_surface
        # The free surface is final here; the pressure and the correction stages both ask.
        ctx.near_surface = touching(ctx.pk, state.free_surface)
        ctx.rho = self._projection_density(state)

    def _hidden_surface(self, ctx: StepContext) -> np.ndarray:
        """Water on a wall face that the kernel sum does not see as free surface: a connected
        set of particles next to walls (with a wall pair) and neither at nor next to a free
        surface (or a prescribed pressure), whose pairs lead to no other moving particle.
        The wall fills its kernel sum (two particles on a face have 0.92-0.98, above the
        threshold 0.9), so that as unknowns with no Dirichlet neighbour they were pinned, and
        the hydrostatic reference made their pressure hydrostatic, which held them up on the
        wall. They are spray and are held at p = 0 like the free surface. Water that reaches
        beyond the walls' kernel support (a vessel filled to its lid) keeps its pin."""
        state, pk = ctx.state, ctx.pk
        anchor = state.free_surface.copy()
        if ctx.prescribed is not None:
            anchor |= ctx.prescribed[0]
        hidden = np.zeros(state.n, dtype=bool)
        if not anchor.any():
            return hidden
        candidate = np.zeros(state.n, dtype=bool)
        candidate[ctx.wall_pair_water] = True
        candidate &= ~anchor
        # Only the pairs of candidates matter; those next to an anchor are anchored.
        near = np.flatnonzero(candidate[pk.i] | candidate[pk.j])
        i, j = pk.i[near], pk.j[near]
        candidate[i[anchor[j]]] = False
        candidate[j[anchor[i]]] = False
        members = np.flatnonzero(candidate)
        if members.size == 0:
            return hidden
        local = np.full(state.n, -1)
        local[members] = np.arange(members.size)
        inside = candidate[i] & candidate[j]
        graph = sp.csr_matrix(
            (np.ones(int(inside.sum()), dtype=np.int8), (local[i[inside]], local[j[inside]])),
            shape=(members.size, members.size),
        )
        count, label = connected_components(graph, directed=False)
        # A set with a pair to a moving particle outside the candidates is the edge of more water.
        moving = ~state.wall
        leaks = np.zeros(count, dtype=bool)
        leaks[label[local[i[candidate[i] & moving[j] & ~candidate[j]]]]] = True
        leaks[label[local[j[candidate[j] & moving[i] & ~candidate[i]]]]] = True
        hidden[members[~leaks[label]]] = True
        return hidden

    def _projection_density(self, state: ParticleState) -> np.ndarray:
        """The density each particle has in the projection, kg/m^3: its own (m/V) for the
        particles of a moving body lighter than the water, rho0 for the water and every
        other body (module doc)."""
        rho = np.full(state.n, self.rho0)
        # A state that has not started (the cost estimate's) has no body states yet.
        for k, body in enumerate(state.bodies):
            if k in self._light_bodies and body.moves:
                idx = state.body_particles(k)
                rho[idx] = np.minimum(state.mass[idx] / state.volume[idx], self.rho0)
        return rho

    def _predict(self, ctx: StepContext) -> None:
        state = ctx.state
        ctx.u_start = state.u.copy()
        ctx.u_star = state.u.copy()
        ctx.u_star[state.wall] += ctx.dt * self.wall_acceleration

    def _pair_pressures(
        self,
        ctx: StepContext,
        p: np.ndarray | None = None,
        hydrostatic: bool = True,
        support: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pressures seen at both ends of every pair: a wall end takes the ghost value
        p_w = p_other + rho0 g.(x_w - x_other) (pressure.py), whose part along the wall is
        scaled by `support` (per particle, of the water end; none: 1); without
        `hydrostatic` (a pressure that is not the water's weight: the density part)
        p_w = p_other."""
        state, pk = ctx.state, ctx.pk
        p = state.p if p is None else p
        p_i, p_j = p.take(pk.i), p.take(pk.j)
        if ctx.wall_pairs.size == 0:
            return p_i, p_j
        hydro = ctx.walled_hydrostatic if hydrostatic else 0.0
        if hydrostatic and support is not None:
            hydro = hydro - (1.0 - support[ctx.wall_pair_water]) * ctx.tangential_hydrostatic
        # The water end keeps its own pressure; the wall end takes the ghost's.
        at_water = p.take(ctx.wall_pair_water)
        wall_at_i = ctx.wall_at_i
        p_i[ctx.wall_pairs] = np.where(wall_at_i, at_water + hydro, at_water)
        p_j[ctx.wall_pairs] = np.where(wall_at_i, at_water, at_water - hydro)
        return p_i, p_j

    def _raw_pressure_gradient(self, ctx: StepContext, p=None, hydrostatic=True) -> np.ndarray:
        """sum_j V_j (p_j - p_i) grad_i W_ij with the wall ghosts of _pair_pressures, their
        offset along the wall scaled by the water's own support (_wall_support)."""
        state, pk = ctx.state, ctx.pk
        p_i, p_j = self._pair_pressures(ctx, p, hydrostatic)
        raw = pair_gradient(pk, p_i, p_j, state.volume)
        if hydrostatic and self._mirrors_gravity:
            support, along = self._wall_support(ctx, raw)
            raw = raw - (1.0 - support)[:, None] * along
        return raw

    def _wall_support(self, ctx: StepContext, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """s_i in [0, 1] per particle, the share of each wall ghost's offset along the wall
        that the water at particle i shows itself, and `along` (n, d), what those offsets add
        to the difference sums `raw` (sum_j V_j (p_j - p_i) grad_i W_ij with whole offsets),
        so that raw - (1 - s) along are the sums with the offsets along the walls scaled by s.

        The ghost of Marrone et al. (2011, Comput. Methods Appl. Mech. Eng. 200, 1526,
        sec. 3) takes the water's own pressure at the wall particle's mirror point and adds
        the hydrostatic correction along the wall's normal only, so that along a wall the
        ghost varies as the water does. Taken pairwise, as here (the matrix of the pressure
        solve stays symmetric), it is
            p_w = p_i + rho0 (a.n)(n.(x_w - x_i)) + s_i rho0 (a - (a.n) n).(x_w - x_i),
        with s_i the share of the hydrostatic gradient along a that particle i's corrected
        gradient has when its walls vary so: the solution of
            a.L_i (raw_n + s raw_t) = s rho0 |a|^2,
        raw_n the sums with the normal offsets alone, raw_t what the offsets along the
        walls add. Water at rest has s = 1 and keeps the whole offset of Adami, Hu & Adams
        (2012, J. Comput. Phys. 231, eq. 27), on any arrangement: s is taken as 1 from
        0.95 up (the still tank's pressure breathes by 2e-4 of hydrostatic with the solve
        and the density term), and never above (an impact's gradient is the water's own;
        the wall adds no more than a column of water would). A sheet or a few particles on
        a wall face, at p ~ 0, have s ~ 0: the wall no longer holds them up as if a column
        of water stood below them.

        Only water within a kernel support of the free surface (the free surface and the
        particles whose support holds one: the cut support of the density term) takes s_i;
        films, jets and spray on a wall face are all there. Deeper water keeps s = 1, the
        offset its pressure solve assumed (its wall rows take the ghost as the hydrostatic
        reference's own): taken everywhere, s raised the density error of the released
        girder from 0.20-0.51 to 0.50-0.71 over five runs at perturbed cfl and tolerance,
        and the light body's energy excess from 1.1e-2 to 1.8e-2 M g H, where the water
        that runs down the tank's side walls behind it is not hydrostatic."""
        state, pk = ctx.state, ctx.pk
        n = state.n
        support = np.ones(n)
        surface = state.free_surface | ctx.near_surface
        pick = np.flatnonzero(surface[ctx.wall_pair_water])
        if pick.size == 0:
            return support, np.zeros_like(raw)
        k, water = ctx.wall_pairs[pick], ctx.wall_pair_water[pick]
        # What the offsets along the walls add to the sums, on the water end.
        pair = -(state.volume[ctx.wall_pair_wall[pick]] * ctx.tangential_hydrostatic[pick])[:, None]
        pair = pair * pk.grad_w_at(k)
        along = np.stack([np.bincount(water, pair[:, d], minlength=n) for d in range(self.dim)], axis=1)
        rows = np.flatnonzero(np.bincount(water, minlength=n))
        correction = ctx.gradient_correction().take(rows, axis=0)
        a = self.wall_acceleration
        weight = self.rho0 * float(a @ a)
        full = np.einsum("kab,kb->ka", correction, raw.take(rows, axis=0)) @ a
        walls = np.einsum("kab,kb->ka", correction, along.take(rows, axis=0)) @ a
        share = (full - walls) / np.maximum(weight - walls, 0.05 * weight)
        support[rows] = np.clip(share / 0.95, 0.0, 1.0)
        return support, along

    def _wet_everywhere(self, ctx: StepContext, unknown: np.ndarray) -> np.ndarray:
        """Without bodies every unknown is water."""
        return unknown

    def _wet_by_components(self, ctx: StepContext, unknown: np.ndarray) -> np.ndarray:
        """Unknowns in a connected set that holds water: a body alone in the air keeps
        p = 0, not the pressure of water it is not in."""
        state, pk = ctx.state, ctx.pk
        # Bodies are connected sets of particles, so the graph that decides is small: one
        # node per body and one for all the water, joined where a pair of unknowns joins them.
        count = len(state.bodies)
        node = np.where(state.body, state.group, count)
        k = ctx.body_pairs
        i, j = pk.i.take(k), pk.j.take(k)
        joined = unknown.take(i) & unknown.take(j)
        graph = sp.coo_matrix(
            (np.ones(int(joined.sum()), dtype=np.int8), (node.take(i[joined]), node.take(j[joined]))),
            shape=(count + 1, count + 1),
        )
        _count, label = connected_components(graph.tocsr(), directed=False)
        wet_node = label == label[count]  # the water's node is wet; a body's if joined to it
        return unknown & wet_node[node]

    def _hydrostatic_reference(self, ctx: StepContext, unknown: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The reference p_h = rho0 g.(x - lo) over the wet unknowns (pressure.py), Pa, and
        the known wall part of the Laplacian that is left, B_i = sum_w c_iw rho0 a.(x_w - x_i)
        with a the wall acceleration along periodic axes (zero without them)."""
        state, pk = ctx.state, ctx.pk
        wet = self._wet(ctx, unknown)
        height = (state.x - self.periodicity.lo) @ self.reference_acceleration  # m^2/s^2
        reference = np.where(wet, self.rho0 * height, 0.0)
        boundary = np.zeros(state.n)
        if np.any(self.boundary_acceleration != 0.0):
            wall = state.wall
            pair = ctx.lap_coefficients * self.rho0 * (pk.pairs.r_vec @ self.boundary_acceleration)
            on_i = np.where(wall[pk.j] & unknown[pk.i], -pair, 0.0)
            on_j = np.where(wall[pk.i] & unknown[pk.j], pair, 0.0)
            boundary = np.bincount(pk.i, on_i, minlength=pk.n) + np.bincount(pk.j, on_j, minlength=pk.n)
        return reference, boundary

    def _density_rows(self, state: ParticleState, near_surface: np.ndarray) -> np.ndarray:
        """Fluid whose kernel support holds no free-surface particle: elsewhere a kernel
        sum below 1 is the cut support, not expanded water. `near_surface`: the particles
        touching the free surface (the density stage's ctx.near_surface)."""
        return state.fluid & ~state.free_surface & ~near_surface

    def _plain_source_divergence(self, ctx: StepContext, density_rows: np.ndarray) -> np.ndarray:
        return divergence(ctx.pk, ctx.u_star, ctx.state.volume)

    def _open_water_source_divergence(self, ctx: StepContext, density_rows: np.ndarray) -> np.ndarray:
        """The corrected divergence in open water, the density term's rows whose support
        also holds no wall or body particle (module doc); the plain one elsewhere."""
        state, pk = ctx.state, ctx.pk
        open_water = density_rows & ~touching(pk, ~state.fluid)
        if not open_water.any():
            return divergence(pk, ctx.u_star, state.volume)
        correction = ctx.gradient_correction()
        plain, corrected = plain_and_corrected_divergence(pk, ctx.u_star, state.volume, correction)
        return np.where(open_water, corrected, plain)

    def _water_coefficients(self, ctx: StepContext, unknown, reference, boundary):
        """The PPE's pair coefficients and known wall part when every particle has rho0."""
        return ctx.lap_coefficients, boundary

    def _variable_density_coefficients(self, ctx: StepContext, unknown, reference, boundary):
        """The pair coefficients of div((rho0/rho) grad p), c_ij 2 rho0/(rho_i + rho_j) (the
        harmonic mean of 1/rho at the pair's midpoint, module doc), and the known part the
        reference then leaves: harmonic for the water alone, where 1/rho jumps
        div((rho0/rho) grad p_h) is not zero."""
        pk = ctx.pk
        jump = 2.0 * self.rho0 / (ctx.rho[pk.i] + ctx.rho[pk.j]) - 1.0
        if not jump.any():  # no light body moving yet
            return ctx.lap_coefficients, boundary
        step_of_reference = reference[pk.j] - reference[pk.i]
        pair = np.where(unknown[pk.i] & unknown[pk.j], ctx.lap_coefficients * jump * step_of_reference, 0.0)
        known = np.bincount(pk.i, pair, minlength=pk.n) - np.bincount(pk.j, pair, minlength=pk.n)
        return ctx.lap_coefficients * (1.0 + jump), boundary + known

    def _pressure(self, ctx: StepContext) -> None:
        try:
            self._solve_pressure(ctx)
        finally:
            # The rest of the step and the next one's first stages, or the step taken again
            # after a failure, need no PPE matrix: held by the kept hierarchy, the solved one
            # was 0.23 KB a particle of their peaks in 2D (PressureSolver.release_finest).
            self.solver.release_finest()

    def _solve_pressure(self, ctx: StepContext) -> None:
        state = ctx.state
        pk = ctx.pk
        unknown = ~state.wall
        reference, boundary = self._hydrostatic_reference(ctx, unknown)
        density_rows = self._density_rows(state, ctx.near_surface)
        div_u_star = self._source_divergence(ctx, density_rows)
        separate = self.alpha > 0.0 and bool(density_rows.any())
        coefficients, boundary = self._projection_coefficients(ctx, unknown, reference, boundary)
        held, ghost = self._surface_condition(ctx, unknown, coefficients, reference)
        system = assemble_ppe(
            pk,
            coefficients,
            div_u_star,
            state.sigma,
            unknown,
            held,
            boundary,
            self.rho0,
            ctx.dt,
            self.alpha,
            density_rows=density_rows,
            prescribed=ctx.prescribed,
            reference=reference,
            separate_density=separate,
            surface_ghost=ghost,
        )
        rows = system.index
        # CG starts from the last step's pressure less the part its density term gave:
        # this system's solution holds none of that part (it is solved for apart), and
        # starting with it took 7.7 iterations a step instead of 5.5 (developed dam break,
        # 100k particles, T 0.5-0.6).
        q_rows, report = self.solver.solve(system, x0=(state.water_pressure - reference)[rows])
        p_rows = q_rows + reference[rows]
        state.p_density = np.zeros(state.n)
        if separate:
            state.p_density[rows] = self.solver.density_pressure(system)
            p_rows = p_rows + state.p_density[rows]  # state.p is the whole pressure
        ctx.density_pressure = state.p_density if separate else None
        if self.clamp_negative:
            p_rows = np.maximum(p_rows, 0.0)
        state.p = np.zeros(state.n)
        state.p[rows] = p_rows
        ctx.report.update(
            ppe_iterations=report.iterations,
            ppe_residual=report.residual,
            ppe_converged=report.converged,
            ppe_rebuilt=report.rebuilt_hierarchy,
            ppe_pinned=system.pinned,
        )

    GHOST_MOMENT = 5e-3  # |m| below this times C_full dx: a whole support, no ghost row
    GHOST_SIGMA = 0.99  # "ghost" rows: kernel sum below this (a lattice surface's second row: 0.995)

    def _dirichlet_surface(self, ctx: StepContext, unknown, coefficients, reference):
        """The rows held at p = 0 (the free surface), and no virtual neighbours."""
        return ctx.state.free_surface, None

    def _ghost_surface(self, ctx: StepContext, unknown, coefficients, reference):
        """The rows held at p = 0, the virtual neighbours' diagonal and right-hand side of the
        others (engine/free_surface.py), and ctx.surface_ghost for the correction stage's
        gradient. Ghost rows: every unknown at or next to the free surface whose support is
        cut (kernel sum below GHOST_SIGMA, walls in the air not counted: _without_air_walls),
        with c* = |m_i| / d(sigma_i). Rows with a moment |m| of round-off have no direction
        and keep their plain row. Spray below free_surface_dirichlet_below and water hidden on
        a wall face (_hidden_surface) stay at p = 0.

        GHOST_SIGMA leaves out the rows whose support is barely cut: with the second row of
        a lattice surface (kernel sum 0.995, c* 1.7% of C_full) as ghost rows too, a still
        tank's second row grew a mode by about 0.5% a step from step 400 (5.6e-6 to 3.2e-3
        m/s by step 1400); without them it stays at 5e-8 m/s after 1400 steps."""
        state = ctx.state
        held = state.free_surface & (state.sigma < self.surface_dirichlet_below)
        if ctx.hidden_surface is not None:
            held |= ctx.hidden_surface
        moment = missing_moment(ctx.pk, coefficients)
        surface_sigma, moment = self._without_air_walls(ctx, coefficients, moment)
        cut = surface_sigma < self.GHOST_SIGMA  # a support cut by the surface
        rows = (state.free_surface | ctx.near_surface) & cut & unknown & ~held
        distance = np.interp(surface_sigma, *self._surface_profile)
        length = np.linalg.norm(moment, axis=1)
        c_star = length / distance
        # A whole support leaves a moment of round-off, and no direction: not a ghost row.
        rows &= (c_star > 0.0) & (length > self.GHOST_MOMENT * self._full_support * self.dx)
        wet = self._wet(ctx, unknown)
        ghost = ghost_terms(rows, c_star, moment, reference, wet, self.rho0, self.reference_acceleration)
        k = np.flatnonzero(rows)
        normal = moment[k] / length[k, None]
        ctx.surface_ghost = GhostRows(k, ctx.moment_matrix()[k], normal, distance[k])
        return held, ghost

    def _air_walls(self, ctx: StepContext, moment: np.ndarray) -> np.ndarray:
        """The wall pairs (bool over ctx.wall_pairs) whose wall particle is in the air for the
        "ghost" condition: further from the water particle along n = m/|m| (m the missing
        moment, free_surface.missing_moment) than d - dx/2, d the distance its kernel sum
        gives (which the wall lifts: on a lattice this keeps the wall rows below the surface
        and drops those above, also with n tilted away from the wall). A tank's side wall
        above the water filled the kernel sum of the water in the corner (0.83 against 0.79
        along the surface) and tilted its n by 16 degrees: its surface was 0.2 dx higher
        than its neighbours', then 2.5% of its pressure lower, and still water moved."""
        state = ctx.state
        water, wall = ctx.wall_pair_water, ctx.wall_pair_wall
        at_water = moment[water]  # only the wall pairs' water ends are asked
        length = np.linalg.norm(at_water, axis=1)
        normal = at_water / np.where(length > 0.0, length, 1.0)[:, None]
        reach = np.interp(state.sigma[water], *self._surface_profile) - 0.5 * self.dx
        along = np.einsum("kd,kd->k", normal, state.x[wall] - state.x[water])
        return along > reach

    def _without_air_walls(self, ctx: StepContext, coefficients, moment) -> tuple[np.ndarray, np.ndarray]:
        """The kernel sum and the missing moment with the walls in the air (_air_walls)
        counted as missing: sigma less their V_w W_iw / sigma_ref, m plus their
        c_iw (x_w - x_i). Their pairs add nothing to the solve's rows (q_w = q_i there), so
        the virtual neighbours take their place."""
        state, pk = ctx.state, ctx.pk
        if ctx.wall_pairs.size == 0:
            return state.sigma, moment
        air = self._air_walls(ctx, moment)
        k, water, wall = ctx.wall_pairs[air], ctx.wall_pair_water[air], ctx.wall_pair_wall[air]
        lifted = np.bincount(water, state.volume[wall] * pk.w[k], minlength=state.n)
        offset = coefficients[k, None] * (state.x[wall] - state.x[water])
        filled = np.stack(
            [np.bincount(water, offset[:, a], minlength=state.n) for a in range(self.dim)], axis=1
        )
        return state.sigma - lifted / state.sigma_ref, moment + filled

    def _prescribed_pressure(self, state: ParticleState):
        """Rows held at a known pressure by effects (an inflow reservoir), or None."""
        if not self._pressure_sources:
            return None
        held = np.zeros(state.n, dtype=bool)
        value = np.zeros(state.n)
        for effect in self._pressure_sources:
            mask, pressure = effect.prescribed_pressure(state)
            held |= mask
            value = np.where(mask, pressure, value)
        return held, value

    def _symmetric_pressure_acceleration(self, ctx: StepContext, p=None, hydrostatic=True) -> np.ndarray:
        state, pk = ctx.state, ctx.pk
        support = None
        if hydrostatic and self._mirrors_gravity:
            # s from the difference sums with whole offsets, as the other forms take it
            whole = pair_gradient(pk, *self._pair_pressures(ctx, p, hydrostatic), state.volume)
            support, _along = self._wall_support(ctx, whole)
        p_i, p_j = self._pair_pressures(ctx, p, hydrostatic, support)
        pair_force = pressure_pair_forces(pk, p_i, p_j, state.volume)
        # Per unit of the mass the particle has in the projection, rho V (ctx.rho).
        return scatter_pair_forces(pk, pair_force) / (ctx.rho * state.volume)[:, None]

    def _difference_pressure_acceleration(self, ctx: StepContext, p=None, hydrostatic=True) -> np.ndarray:
        return -self._raw_pressure_gradient(ctx, p, hydrostatic) / ctx.rho[:, None]

    def _corrected_pressure_acceleration(self, ctx: StepContext, p=None, hydrostatic=True) -> np.ndarray:
        correction = ctx.gradient_correction()
        raw = self._difference_pressure_acceleration(ctx, p, hydrostatic)
        acc = np.einsum("nab,nb->na", correction, raw)
        if ctx.surface_ghost is not None:
            # Rows with the solve's virtual neighbours: their support is whole with them
            # (free_surface.ghost_gradient).
            ghost = ctx.surface_ghost
            k = ghost.index
            p = ctx.state.p if p is None else p
            rho = ctx.rho[k, None]
            grad = ghost_gradient(
                -rho * raw[k],
                -rho * acc[k],
                p[k],
                ghost.moment,
                ghost.normal,
                ghost.distance,
                self._full_moment,
            )
            acc[k] = -grad / rho
        return acc

    def _correct(self, ctx: StepContext) -> None:
        state = ctx.state
        acc = self._pressure_acceleration(ctx)
        moving = ctx.moving[:, None]  # whole-array selections: faster than masked gathers
        state.u = np.where(moving, ctx.u_star + ctx.dt * acc, state.u)
        ctx.density_velocity = None
        if ctx.density_pressure is not None:
            # The density part corrects the water's packing: it is not kept in any
            # particle's velocity (so a rigid body takes no force from it), and moves the water.
            ctx.density_velocity = ctx.dt * self._pressure_acceleration(ctx, ctx.density_pressure, False)
            state.u = np.where(moving, state.u - ctx.density_velocity, state.u)

    def _move(self, ctx: StepContext) -> None:
        state = ctx.state
        # Bodies are placed rigidly by their own stage, walls stay; the whole arrays are
        # added with those rows zeroed, which is faster than masked gathers and stores.
        velocity = state.u if ctx.density_velocity is None else state.u + ctx.density_velocity
        displacement = velocity * ctx.dt
        displacement[~state.fluid] = 0.0
        state.x += displacement

    def _wall_guard(self, ctx: StepContext) -> None:
        """Put back any fluid particle whose centre entered a wall and remove its
        velocity into the wall; counted in diagnostics as `wall_corrections`."""
        state = ctx.state
        if self.periodicity.any:
            self.periodicity.wrap(state.x)
        moved = 0
        fluid_idx = np.flatnonzero(state.fluid)
        gap = 1e-3 * self.dx
        fluid_x = state.x.take(fluid_idx, axis=0)  # gathered again only after a wall put some back
        for k, shape in enumerate(self.walls):
            inside = fluid_idx[contains(shape, fluid_x, self.dim)]
            if inside.size == 0:
                continue
            new_x, normal = push_outside(
                shape, state.x[inside], self.dim, gap, self.periodicity.periodic, others=self._other_walls[k]
            )
            state.x[inside] = new_x
            u_n = np.einsum("kd,kd->k", state.u[inside], normal)
            into = u_n < 0
            state.u[inside[into]] -= u_n[into, None] * normal[into]
            moved += inside.size
            fluid_x = state.x.take(fluid_idx, axis=0)  # the next wall sees the corrected positions
        ctx.report["wall_corrections"] = moved

    def _checks(self, ctx: StepContext) -> None:
        state = ctx.state
        where = f"step {state.step + 1}, t = {state.t + ctx.dt:.6g} s"
        # non-finite values first: a NaN makes the pressure solve fail too, not the other way
        if not (np.isfinite(state.x).all() and np.isfinite(state.u).all() and np.isfinite(state.p).all()):
            bad = ~np.isfinite(state.x).all(axis=1) | ~np.isfinite(state.u).all(axis=1)
            bad |= ~np.isfinite(state.p)
            k = int(np.flatnonzero(bad)[0])
            raise SimulationError(
                f"non-finite value at {where}: particle {k} ({bad.sum()} in all); "
                "try a smaller dt or cfl or a smaller dx",
                retryable=True,
            )
        if not ctx.report.get("ppe_converged", True):
            raise SimulationError(
                f"pressure solve did not converge at {where}: relative residual "
                f"{ctx.report['ppe_residual']:.3g} after {ctx.report['ppe_iterations']} iterations "
                f"(tolerance {self.solver.rtol:g}); try a smaller dt or cfl, a larger "
                "ppe_maxiter, or a looser ppe_rtol",
                retryable=True,
            )
        fastest = self._fastest(ctx.state)
        self._check_cfl(ctx, where, fastest)
        self._check_runaway(ctx, where, fastest)
        lo, hi = self.periodicity.lo, self.periodicity.hi
        if self.open_top:
            spray = state.fluid & (state.x[:, -1] > hi[-1])
            if spray.any():
                state.keep(~spray)
                state.counters["escaped"] = state.counters.get("escaped", 0) + int(spray.sum())
        if state.n == 0:
            return
        low, high = column_bounds(state.x)
        if np.all(low >= lo) and np.all(high <= hi):
            return
        outside = np.any((state.x < lo) | (state.x > hi), axis=1)
        carried = outside & (state.kind == BODY)
        if carried.any():
            k = int(np.flatnonzero(carried)[0])
            body = state.bodies[int(state.group[k])]
            moved = np.round(body.centre - body.centre0, 3).tolist()
            raise SimulationError(
                f"body {body.name!r} reached the edge of the domain at {where} (a particle of it at "
                f"{np.round(state.x[k], 3).tolist()} m; its centre moved {moved} m from the start): "
                "the girder was carried out of the simulated region; lengthen the domain or end earlier"
            )
        if outside.any():
            k = int(np.flatnonzero(outside)[0])
            # Where the domain's edge next to it is a wall's, it went through that wall.
            edge = np.clip(state.x[k : k + 1], lo, hi)
            through = [w.name for w in self.scene.walls if contains(w.shape, edge, self.scene.dim)[0]]
            advice = (
                f"it went through wall {through[0]!r}, which did not hold it: try a tighter ppe_rtol, "
                "a lower cfl or a smaller dx"
                if through
                else "enlarge the domain, or lower cfl if the flow is not meant to leave"
            )
            raise SimulationError(
                f"particle {k} left the domain at {where}, at position "
                f"{np.round(state.x[k], 6).tolist()} m ({outside.sum()} outside); {advice}",
                retryable=True,
            )

    @staticmethod
    def _fastest(state: ParticleState) -> tuple[float, int]:
        """The fastest moving (non-wall) particle's speed (m/s) and index; (0, -1) for none."""
        moving = ~state.wall
        if not moving.any():
            return 0.0, -1
        speed2 = np.einsum("nd,nd->n", state.u, state.u)
        speed2[~moving] = 0.0
        k = int(np.argmax(speed2))
        return math.sqrt(float(speed2[k])), k

    def _fixed_dt_advice(self, state: ParticleState, u_max: float) -> str:
        """The dt to use instead of a fixed one too large: CFL h / U at the larger of the
        fastest particle's speed and the scene's speed scale over its free surface now
        (scene.surface_speed_scale, as the cost estimate's warning takes it at t = 0), so
        that a run stopped early in its flow is not told a dt the flow soon outgrows."""
        scale = surface_speed_scale(self.scene, state.x[state.free_surface & (state.kind == FLUID), -1])
        speed, which = (
            (u_max, "the fastest particle's") if u_max >= scale else (scale, "the scene's speed scale")
        )
        advised = cfl_dt(self.scene, speed, self.kernel.h)
        return f"use dt <= {advised:.3g} s (cfl {self.scene.numerics.cfl:g} at {which} {speed:.3g} m/s)"

    @staticmethod
    def _particle(state: ParticleState, k: int) -> str:
        """Particle k for a message: its index, the body it belongs to if any, its position."""
        body = f" of body {state.bodies[int(state.group[k])].name!r}" if state.kind[k] == BODY else ""
        return f"particle {k}{body} at {np.round(state.x[k], 6).tolist()} m"

    def _check_runaway(self, ctx: StepContext, where: str, fastest: tuple[float, int]) -> None:
        """Stop a run whose flow has run away: a particle RUNAWAY_FACTOR times faster than
        anything the scene drives (scene.speed_scale). The adaptive dt follows such a
        particle down, so neither the CFL check nor the collapse of dt need catch it (a
        Taylor-Green vortex at alpha = 1, dx = 1/64, reached 820 times its kinetic energy
        with dt 30 times below its first)."""
        u_max, k = fastest
        if self.runaway_speed == 0.0 or u_max <= self.runaway_speed:
            return
        scale = self.runaway_speed / self.RUNAWAY_FACTOR
        raise SimulationError(
            f"the flow has become unstable at {where}: {self._particle(ctx.state, k)} moves at "
            f"{u_max:.3g} m/s, more than "
            f"{self.RUNAWAY_FACTOR:g} times the scene's speed scale {scale:.3g} m/s (inflow plus a fall "
            "through the domain's height, or the initial velocities); try a lower cfl, a lower alpha, "
            "a tighter ppe_rtol or a smaller dx"
        )

    def _check_cfl(self, ctx: StepContext, where: str, fastest: tuple[float, int]) -> None:
        """No particle may have moved more than CFL_LIMIT smoothing lengths in the step:
        beyond that the neighbour lists the step was built on no longer hold."""
        u_max, k = fastest
        if k < 0:
            return
        courant = u_max * ctx.dt / self.kernel.h
        if courant <= self.CFL_LIMIT:
            return
        if self.scene.numerics.dt is not None:
            raise SimulationError(
                f"CFL violated at {where}: the fastest particle ({u_max:.3g} m/s; "
                f"{self._particle(ctx.state, k)}) moves {courant:.2f} "
                f"smoothing lengths per step with the fixed dt = {ctx.dt:.3g} s; "
                f"{self._fixed_dt_advice(ctx.state, u_max)} or leave dt unset (adaptive)"
            )
        raise SimulationError(
            f"CFL violated at {where}: the fastest particle ({u_max:.3g} m/s; "
            f"{self._particle(ctx.state, k)}) moves {courant:.2f} "
            "smoothing lengths per step; try a lower cfl or a smaller dx",
            retryable=True,
        )
