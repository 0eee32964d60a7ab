"""What a scene will cost before it runs: particles, steps, wall seconds, peak memory.

Particles are counted exactly (the scene's particles are built, which is cheap next to
the run). Steps come from the engine's own time-step rule applied to the initial state
with a velocity scale U = |u_inflow| + sqrt(2 g H), H the drop of the free surface (from
its highest to its lowest particle: a dam-break column's height, zero for still water,
whose step is then set by the long-wave limit), or the initial flow's largest speed,
whichever is larger; a fixed dt gives them exactly.
Wall seconds are steps * (c0 + c1 N + c2 N_u I): N particles, N_u the pressure solve's
unknowns (fluid and body particles), I the expected CG iterations per step,

    I = k log10(1/rtol) (1 + q alpha)    for a scene in motion,
    I = I_rest                           for water at rest (warm-started, nothing to solve),

rtol the PPE tolerance and alpha the stabilization; memory is m0 + m1 N. An inflow adds
particles at a steady rate (a column each time its water travels dx), A by t_end, or by the
time its water could reach an outflow downstream, after which the outflow takes about what
it adds (`inflow_particles`), and up to the domain's lattice points C: N(t) =
min(N0 + A t/t_end, C) (`particle_counts`). The time takes the means of N and N_u over the
run, the memory N at t_end (the washout's 2005 particles at dx 0.5 end at 2641 by t = 3 s
against 2725 counted). The
constants are calibrated on this engine by the accuracy-cost study (`benchmarks/accuracy_cost.py
--calibrate` writes them to `engine/data/cost_model.json`, read by `cost_figures`): c0, c1,
m0, m1 per dimension, k, q, I_rest and c2 over both.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from functools import cache
from importlib import resources

import numpy as np

from .advice import scene_warnings
from .effects import build_effects
from .geometry import BODY, FLUID, WALL, build_particles, lattice_points
from .memory import gigabytes, physical_memory_bytes
from .scene import Scene, SceneError, load_scene, surface_speed_scale
from .state import initial_state
from .step import Stepper


@dataclass(frozen=True)
class CostFigures:
    """Cost constants of one dimension (module doc): wall = steps (step_seconds +
    particle_step_seconds N + iteration_seconds N_u I), memory = base_bytes + particle_bytes N,
    I from `ppe_iterations`."""

    step_seconds: float
    particle_step_seconds: float
    base_bytes: float
    particle_bytes: float
    iteration_seconds: float = 0.0  # one CG iteration, per unknown (s)
    ppe_iterations_per_decade: float = 0.0  # k: iterations per factor 10 of the tolerance
    ppe_alpha_factor: float = 0.0  # q: the density term's extra iterations per unit alpha
    ppe_iterations_at_rest: float = 0.0
    # Each stage's seconds per particle-step over the study's runs that have it (measured), and
    # the CG iterations per particle-step (unknowns x expected iterations) within its pressure.
    stage_particle_step_seconds: dict[str, float] = field(default_factory=dict)
    stage_iterations_per_particle_step: float = 0.0
    # The pressure stage's measured seconds per unknown and CG iteration (the study's slope;
    # 0: not calibrated, iteration_seconds stands in), which moves a scene's pressure share.
    pressure_iteration_seconds: float = 0.0

    def stage_shares(self, stages: list[str], iterations_per_particle_step: float) -> dict[str, float]:
        """The fractions of a step's time that `stages` take, by the study's measured seconds
        per particle-step of each, the pressure stage's CG part (iteration_seconds per unknown
        and iteration) moved from the study's mean iterations to this scene's: a rough guide
        to what each effect costs, not this scene's own figures. Stages the study never ran
        are left out."""
        known = {
            s: self.stage_particle_step_seconds[s] for s in stages if s in self.stage_particle_step_seconds
        }
        if "pressure" in known:
            cg_change = iterations_per_particle_step - self.stage_iterations_per_particle_step
            per_iteration = self.pressure_iteration_seconds or self.iteration_seconds
            known["pressure"] = max(known["pressure"] + per_iteration * cg_change, 0.0)
        total = sum(known.values())
        return {s: v / total for s, v in known.items()} if total > 0 else {}

    def ppe_iterations(self, rtol: float, alpha: float, at_rest: bool) -> float:
        return expected_ppe_iterations(
            rtol,
            alpha,
            at_rest,
            self.ppe_iterations_per_decade,
            self.ppe_alpha_factor,
            self.ppe_iterations_at_rest,
        )


def expected_ppe_iterations(
    rtol: float,
    alpha: float,
    at_rest: bool,
    per_decade: float,
    alpha_factor: float,
    at_rest_iterations: float,
) -> float:
    """Expected CG iterations per step (module doc): I = k log10(1/rtol) (1 + q alpha) in motion,
    k = per_decade and q = alpha_factor, or at_rest_iterations at rest."""
    if at_rest:
        return at_rest_iterations
    return per_decade * -math.log10(rtol) * (1.0 + alpha_factor * alpha)  # not 1/rtol: inf below 5.6e-309


@cache
def cost_figures() -> dict[int, CostFigures]:
    """The calibrated cost constants per dimension, from `engine/data/cost_model.json`."""
    text = resources.files("engine.data").joinpath("cost_model.json").read_text()
    dims = json.loads(text)["dims"]
    fields = CostFigures.__dataclass_fields__
    return {
        int(dim): CostFigures(
            **{k: float(v) for k, v in values.items() if k in fields and not isinstance(v, dict)},
            stage_particle_step_seconds={
                s: float(v) for s, v in values.get("stage_particle_step_seconds", {}).items()
            },
        )
        for dim, values in dims.items()
    }


@dataclass(frozen=True)
class Estimate:
    n_particles: int  # at the start
    n_fluid: int
    n_wall: int
    n_body: int
    dt: float
    steps: int
    t_end: float
    wall_seconds: float
    memory_bytes: float
    velocity_scale: float
    at_rest: bool  # nothing drives a flow: the pressure solve has next to nothing to do
    ppe_iterations: float  # expected CG iterations per step
    n_particles_end: int  # at t_end, with what an inflow adds (module doc)
    n_particles_mean: float  # over the run (module doc)
    stage_shares: dict[str, float] = field(default_factory=dict)  # CostFigures.stage_shares
    # What the settings weaken in the answer, each naming its field (engine/advice.py)
    warnings: tuple[str, ...] = ()

    @property
    def n_added(self) -> int:
        """Particles an inflow adds by t_end (up to what the domain holds)."""
        return self.n_particles_end - self.n_particles

    def as_dict(self) -> dict:
        return asdict(self) | {"n_added": self.n_added, "warnings": list(self.warnings)}

    def describe_stages(self, largest: int = 8) -> str:
        """The stages' shares of the time, largest first (CostFigures.stage_shares)."""
        ranked = sorted(self.stage_shares.items(), key=lambda item: -item[1])
        shown = [f"{name} {share:.0%}" for name, share in ranked[:largest] if share >= 0.005]
        rest = sum(share for _, share in ranked[len(shown) :])
        if rest >= 0.005:
            shown.append(f"the other {len(ranked) - len(shown)} {rest:.0%}")
        return ", ".join(shown)

    def describe(self) -> str:
        return (
            f"{self.n_particles} particles ({self.n_fluid} fluid, {self.n_wall} wall, {self.n_body} body"
            + (f"; about {self.n_particles_end} by t_end with the inflow's" if self.n_added else "")
            + "), "
            f"about {self.steps} step{'s' if self.steps != 1 else ''} of {self.dt:.3g} s to t = "
            f"{self.t_end:g} s with about {self.ppe_iterations:.2g} PPE iterations each, "
            f"about {format_seconds(self.wall_seconds)} and {self.memory_bytes / 1e6:.0f} MB"
        )


def format_seconds(seconds: float) -> str:
    """A duration as a user reads it: s (two figures below 10 s: a short run is not "0 s"),
    min, h or days."""
    if seconds < 10:
        return f"{seconds:.2g} s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.3g} days"


def at_rest(scene: Scene, scale: float) -> bool:
    """Nothing drives a flow: no speed in the scene (surface_speed_scale zero: a level free surface,
    no inflow, no initial velocity), no bodies and no body force."""
    return scale == 0.0 and not scene.bodies and not any(e.kind == "body_force" for e in scene.effects)


def particle_counts(n_start: int, inflows: list[tuple[float, float]], capacity: float) -> tuple[float, float]:
    """(mean over the run, count at t_end) of N(t) = min(n_start + sum_i A_i min(t/(f_i t_end), 1),
    capacity): inflows that each add A_i particles at a steady rate over the first fraction
    f_i of the run (`inflow_particles`), up to what the domain can hold (module doc). The mean
    is taken over 1001 evenly spaced times by trapezoids (exact for the linear pieces)."""
    cap = max(float(capacity), float(n_start))
    t = np.linspace(0.0, 1.0, 1001)
    count = np.full(t.shape, float(n_start))
    for added, fraction in inflows:
        count += added * np.minimum(t / max(fraction, 1e-12), 1.0)
    count = np.minimum(count, cap)
    mean = float(np.sum(0.5 * (count[1:] + count[:-1])) / (t.size - 1))
    return mean, float(count[-1])


def inflow_particles(effects: list, t_end: float) -> list[tuple[int, float]]:
    """(particles added, fraction of the run over which they are added) for each of the scene's
    inflows (module doc): each adds at its steady rate until its water could reach an outflow
    downstream (the gap from the inflow zone's downstream end to the outflow zone, at the
    inflow's speed); from then on the outflow takes about what the inflow adds."""
    outflow_starts = [float(e.zone.lo[0]) for e in effects if e.name == "outflow"]
    inflows = []
    for effect in effects:
        if not hasattr(effect, "particles_added"):
            continue
        duration = t_end
        end, speed = float(effect.zone.hi[0]), float(effect.velocity[0])
        gaps = [start - end for start in outflow_starts if start > end]
        if gaps and speed > 0:
            duration = min(duration, min(gaps) / speed)
        inflows.append((effect.particles_added(duration), duration / t_end))
    return inflows


def counts_over_the_run(scene: Scene, n_start: int, effects: list) -> tuple[float, int]:
    """(mean, count at t_end) of the scene's particles over its run, from `n_start` with what
    its inflows add (particle_counts, inflow_particles; the domain's lattice the limit), once
    the count at t_end is known to fit in this machine's memory (check_memory_fits)."""
    capacity = lattice_points(np.asarray(scene.domain.lo), np.asarray(scene.domain.hi), scene.numerics.dx)
    mean, end = particle_counts(n_start, inflow_particles(effects, scene.t_end), capacity)
    check_memory_fits(scene.dim, int(end), int(end) - n_start)
    return mean, int(end)


def check_memory_fits(dim: int, n_particles: int, n_added: int = 0) -> None:
    """Refuse (SceneError naming numerics.dx) a run of `n_particles` (`n_added` of them from an
    inflow) whose peak memory, even at half the estimate's (within a factor 2 over the
    accuracy-cost study), is above this machine's: it would be killed for memory or swap for
    hours, not fail with a message."""
    figures = cost_figures()[dim]
    need = figures.base_bytes + figures.particle_bytes * n_particles
    memory = physical_memory_bytes()
    if memory is not None and 0.5 * need > memory:
        counted = f"{n_particles} particles"
        advice = "use a larger dx"
        if n_added:
            counted += f" ({n_added} of them from the inflow by t_end)"
            advice = "use a larger dx or a shorter t_end"
        raise SceneError(
            f"numerics.dx: {counted} need about {gigabytes(need)} at the peak by the cost model (at "
            f"least {gigabytes(0.5 * need)}), more than this machine's {gigabytes(memory)}; {advice}"
        )


def estimate(scene: Scene | dict) -> Estimate:
    """The cost of running `scene` to its t_end (see the module docstring)."""
    scene = scene if isinstance(scene, Scene) else load_scene(scene)
    particles = build_particles(scene)
    body_density = np.array([b.density for b in scene.bodies], dtype=float)
    state = initial_state(particles, scene.numerics.dx, scene.fluid.rho0, body_density)
    stepper = Stepper(scene, build_effects(scene))
    n_mean, n_end = counts_over_the_run(scene, state.n, stepper.effects)  # before the pairs below
    z_surface = state.x[stepper.free_surface(state) & (state.kind == FLUID), -1]
    with np.errstate(over="ignore", invalid="ignore"):  # absurd speeds and forces are refused below
        scale = surface_speed_scale(scene, z_surface)
        dt = scene.numerics.dt if scene.numerics.dt is not None else stepper.stable_dt(state, scale)
    if not (math.isfinite(dt) and dt > 0) or scene.t_end / dt > 1e12:
        raise SceneError(
            f"numerics: the time-step rule gives dt = {dt:.3g} s (velocity scale {scale:.3g} m/s), "
            f"so t_end = {scene.t_end:g} s cannot be reached; check the scene's speeds and forces"
        )
    steps = max(1, math.ceil(scene.t_end / dt - 1e-9))
    figures = cost_figures()[scene.dim]
    n = state.n
    n_fluid, n_body = int((state.kind == FLUID).sum()), int((state.kind == BODY).sum())
    still = at_rest(scene, scale)
    iterations = figures.ppe_iterations(scene.numerics.ppe_rtol, scene.numerics.alpha, still)
    unknowns_mean = n_fluid + n_body + n_mean - n  # what the inflow adds is water
    step_seconds = (
        figures.step_seconds
        + figures.particle_step_seconds * n_mean
        + figures.iteration_seconds * unknowns_mean * iterations
    )
    return Estimate(
        n_particles=n,
        n_fluid=n_fluid,
        n_wall=int((state.kind == WALL).sum()),
        n_body=n_body,
        dt=float(dt),
        steps=int(steps),
        t_end=float(scene.t_end),
        wall_seconds=float(steps * step_seconds),
        memory_bytes=float(figures.base_bytes + figures.particle_bytes * n_end),
        velocity_scale=float(scale),
        at_rest=still,
        ppe_iterations=float(iterations),
        n_particles_end=n_end,
        n_particles_mean=float(n_mean),
        stage_shares=figures.stage_shares(
            [name for name, _ in stepper.stages], unknowns_mean * iterations / n_mean
        ),
        warnings=scene_warnings(
            scene,
            state,
            scale,
            stepper.kernel.h,
            stepper.CFL_LIMIT,
            float(dt),
            stepper.effect_dt_limits(state),
        )
        + tuple(water_share_warnings(scene.dim, unknowns_mean / n_mean)),
    )


# The largest share of water (and body) particles among the accuracy-cost study's 3D runs
# (the 3D tank at dx 0.05 m; its dam breaks and washouts hold 6-17%), which fit the one cost
# per particle-step: a 3D water particle has some 70 neighbours to a wall particle's few.
STUDY_3D_WATER_SHARE = 0.25


def water_share_warnings(dim: int, water_share: float) -> list[str]:
    """A 3D scene whose particles are more water than any the cost model was fitted to: a
    user review measured such runs at 2.1-3.3 times their estimate (the 3D tank at dx
    0.02 m, 48% water, 3.0-3.3; the washout over its default 12.2 m span at dx 0.5 m, 35%,
    2.4; the dam break 0.3 m wide, 32%, 2.1)."""
    if dim != 3 or water_share <= STUDY_3D_WATER_SHARE:
        return []
    return [
        f"estimate: {water_share:.0%} of this 3D scene's particles are water, more than in any run "
        f"the cost model was fitted to (at most {STUDY_3D_WATER_SHARE:.0%}); such runs have taken 2 "
        "to 3 times the estimated wall time (docs/performance.md, the cost model)"
    ]
