"""Where a stability case's mechanical energy comes from: a per-step budget by stage and by
particle class, and the growth of kinetic energy under the frozen pressure projection.

    .venv/bin/python benchmarks/energy_budget.py CASE [--every 20] [--t-end T]
        [--projection-at T] [--iterations 60] [--power] [--ensemble CFLS --drop-speeds U]
        [--non-adjoint]

CASE is a case of tests/stability/cases.py. Every step, each stage of the step (and each
effect) is wrapped so that the change it makes to E = KE + PE of the moving particles is
summed under its name; each particle's energy change over the whole step (0.5 m (|u'|^2 -
|u|^2) + m g (z' - z), the work done on it) is summed by class: bodies, water next to a
body, free-surface particles, water whose kernel support holds a free-surface particle
(the cut support: the density term's exclusion, engine/step.py) and the rest. Printed
every `--every` steps, cumulative, in units of M g H (the harness's scale).

With `--non-adjoint`, also the work the step's pressure gradient does beyond the one that
is the negative adjoint of the SPH divergence (the symmetric pair form, Monaghan 1992),
for the same pressure (less the density part): with that form the pressure does no work
on a divergence-free motion, so what is printed is the energy the gradient's choice puts
in. Water: dt m u_mid . (a - a_adjoint), u_mid the mean of u* and the projected velocity;
moving bodies: dt (V_mid . (F - F_adjoint) + Omega_mid (M - M_adjoint)), F the pressure
force the rigid-body stage takes, F_adjoint the pair sum over the body's pairs with other
particles.

With `--projection-at T`, the case is run to T and the step's projection alone (no gravity,
no density term, positions frozen) is applied `--iterations` times to a random velocity
field (power iteration in the kinetic-energy norm): an exact projection never raises the
kinetic energy, so a growth factor above 1 per application is a mode the step amplifies
at every step whatever dt; its largest shares are printed.

With `--power`, the energy a step makes is written as dE = dt sum m a_p.u' - 1/2 sum m |u' - u|^2
(u' the corrected velocity, a_p the divergence pressure's acceleration; the second term never
adds energy), and the pressure power is split into the power of the divergence's negative
adjoint, -D^T p = -V_i sum_j V_j (p_i + p_j) grad_i W_ij with a wall pair taking p_i once (which
is sum V p div u': zero for an exact projection), and what the step's gradient adds to it: the
own-pressure term of the difference form (2 V_i p_i sum_j V_j grad_i W_ij) and the kernel
gradient correction (corrected minus difference), each by particle class, cumulative.

With `--ensemble`, the case is run under the stability watch for every cfl of CFLS and every
horizontal speed of U (m/s) given to the blocks after the first (the drops of isolated_spray),
and the watch's energy excess is printed: how far a figure at one cfl is luck.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "stability"))

import cases  # noqa: E402

from engine import load_scene  # noqa: E402
from engine.context import StepContext  # noqa: E402
from engine.effects import build_effects  # noqa: E402
from engine.operators import (  # noqa: E402
    pressure_pair_forces,
    scatter_pair_forces,
    touching,
)
from engine.rigid import moment_of  # noqa: E402
from engine.run import _start  # noqa: E402
from engine.step import Stepper  # noqa: E402


def energy(state, g: float, mask=None) -> float:
    moving = ~state.wall if mask is None else mask
    m = state.mass[moving]
    return float(0.5 * np.sum(m * np.sum(state.u[moving] ** 2, axis=1)) + g * np.sum(m * state.x[moving, -1]))


def classes(stepper: Stepper, state, pk) -> dict[str, np.ndarray]:
    fluid, body = state.fluid, state.body
    near_body = fluid & touching(pk, body)
    cut = fluid & ~stepper._density_rows(state, pk) & ~state.free_surface & ~near_body
    surface = fluid & state.free_surface & ~near_body
    return {
        "body": body,
        "water by body": near_body,
        "free surface": surface,
        "cut support": cut,
        "interior": fluid & ~near_body & ~surface & ~cut,
    }


def non_adjoint_work(stepper: Stepper, ctx: StepContext) -> tuple[np.ndarray, list[np.ndarray]]:
    """After the correct stage: the water's work per particle beyond the adjoint gradient,
    and per body the generalised force (force, moment) beyond the adjoint pair force."""
    state = ctx.state
    p = state.p if ctx.density_pressure is None else state.p - ctx.density_pressure
    a_step = stepper._pressure_acceleration(ctx, p)
    a_adjoint = stepper._symmetric_pressure_acceleration(ctx, p)
    middle = 0.5 * (ctx.u_star + state.u)
    work = ctx.dt * state.mass * np.einsum("nd,nd->n", middle, a_step - a_adjoint)
    work[~state.fluid] = 0.0
    rho = getattr(ctx, "rho", None)
    projected = (stepper.rho0 if rho is None else rho) * state.volume
    excess = projected[:, None] * (a_step - a_adjoint)  # internal pairs cancel in sums and moments
    bodies = []
    for k, body in enumerate(state.bodies):
        idx = state.body_particles(k)
        r = state.x[idx] - body.centre
        bodies.append(np.concatenate([excess[idx].sum(axis=0), moment_of(r, excess[idx])]))
    return work, bodies


def start_case(name: str):
    """A stability case at its start: (scene, g in m/s^2, state, stepper, M g H in J or J/m),
    M the water's mass and H its initial height, the harness's energy scale."""
    scene = getattr(cases, name)()
    g = next((e.g for e in scene.effects if e.kind == "gravity"), 0.0)
    state = _start(scene)
    z = state.x[state.fluid, -1]
    scale = g * float(state.mass[state.fluid].sum()) * float(z.max() - z.min())
    return scene, g, state, Stepper(scene, build_effects(scene)), scale


def budget(name: str, every: int, t_end: float | None, non_adjoint: bool = False) -> None:
    scene, g, state, stepper, scale = start_case(name)
    by_stage: dict[str, float] = {}
    by_class: dict[str, float] = {}
    start: dict[str, np.ndarray] = {}
    beyond: dict[str, float] = {}
    pending: dict[str, object] = {}

    def wrap(stage_name, fn):
        def wrapped(ctx):
            if stage_name == "neighbours":
                start["x"], start["u"] = ctx.state.x.copy(), ctx.state.u.copy()
            if non_adjoint and stage_name == "bodies":
                pending["before"] = [np.concatenate([b.velocity, b.omega]) for b in ctx.state.bodies]
            before = energy(ctx.state, g)
            fn(ctx)
            by_stage[stage_name] = by_stage.get(stage_name, 0.0) + energy(ctx.state, g) - before
            if non_adjoint and stage_name == "correct":
                work, pending["bodies"] = non_adjoint_work(stepper, ctx)
                for key, mask in classes(stepper, ctx.state, ctx.pk).items():
                    if key != "body":
                        beyond[key] = beyond.get(key, 0.0) + float(work[mask].sum())
            if non_adjoint and stage_name == "bodies":
                for k, body in enumerate(ctx.state.bodies):
                    if body.moves:
                        middle = 0.5 * (pending["before"][k] + np.concatenate([body.velocity, body.omega]))
                        work = ctx.dt * float(middle @ pending["bodies"][k])
                        beyond["body"] = beyond.get("body", 0.0) + work
            if stage_name == "checks" or (stage_name == "wall_guard" and ctx.state.n != start["x"].shape[0]):
                return
            if stage_name == "wall_guard":
                st = ctx.state
                m = st.mass
                work = 0.5 * m * (np.sum(st.u**2, 1) - np.sum(start["u"] ** 2, 1))
                work += m * g * (st.x[:, -1] - start["x"][:, -1])
                for key, mask in classes(stepper, st, ctx.pk).items():
                    by_class[key] = by_class.get(key, 0.0) + float(work[mask].sum())

        return wrapped

    stepper.stages = [(n, wrap(n, f)) for n, f in stepper.stages]
    t_end = scene.t_end if t_end is None else t_end
    print(f"{name}: M g H = {scale:.4g} J (/m in 2D); cumulative energy changes in M g H")
    with threadpool_limits(limits=1, user_api="blas"):
        while state.t < t_end * (1.0 - 1e-12):
            stepper.advance(state, stepper.choose_dt(state, scene.t_end))
            if state.step % every == 0 or state.t >= t_end * (1.0 - 1e-12):
                changed = {k: v for k, v in by_stage.items() if abs(v) > 1e-12 * scale}
                stages = " ".join(f"{k}={v / scale:+.2e}" for k, v in changed.items())
                kinds = " ".join(f"{k}={v / scale:+.2e}" for k, v in by_class.items())
                line = f"step {state.step} t={state.t:.3f} | stages: {stages} | work by class: {kinds}"
                if non_adjoint:
                    extra = " ".join(f"{k}={v / scale:+.2e}" for k, v in beyond.items())
                    line += f" | beyond the adjoint gradient: {extra}"
                print(line)


def projection_growth(name: str, t: float, iterations: int) -> None:
    scene, _g, state, stepper, _scale = start_case(name)
    data = scene.model_dump()
    data["effects"], data["numerics"]["alpha"] = [], 0.0
    bare = Stepper(load_scene(data), [])
    with threadpool_limits(limits=1, user_api="blas"):
        while state.t < t:
            stepper.advance(state, stepper.choose_dt(state, scene.t_end))
        moving = ~state.wall
        state.u[:] = 0.0
        state.u[moving] = np.random.default_rng(0).standard_normal((int(moving.sum()), state.dim))
        norm = lambda: float(np.sqrt(np.sum(state.mass[moving] * np.sum(state.u[moving] ** 2, 1))))  # noqa: E731
        growth = 1.0
        for _ in range(iterations):
            ctx = StepContext(state=state, dt=1e-3, moving=moving)
            for stage in (bare._neighbours, bare._density, bare._predict, bare._pressure, bare._correct):
                stage(ctx)
            growth = norm()
            state.u /= growth
        e = np.where(moving, 0.5 * state.mass * np.sum(state.u**2, 1), 0.0)
        print(f"{name} at t = {state.t:.3f} s: kinetic-energy-norm growth per projection {growth:.4f}")
        for key, mask in classes(bare, state, ctx.pk).items():
            print(f"  share of the mode in {key}: {e[mask].sum() / e.sum():.2f}")


def pressure_power(name: str, every: int, t_end: float | None) -> None:
    scene, g, state, stepper, scale = start_case(name)
    total: dict[str, float] = {}

    def add(key: str, value: float) -> None:
        total[key] = total.get(key, 0.0) + value

    correct = stepper._correct

    def watched_correct(ctx):
        correct(ctx)
        st, pk = ctx.state, ctx.pk
        p = st.p if ctx.density_pressure is None else st.p - ctx.density_pressure
        moving = ~st.wall
        mass = np.where(moving, st.mass, 0.0)[:, None]
        used = mass * stepper._pressure_acceleration(ctx, p)
        plain = mass * stepper._difference_pressure_acceleration(ctx, p)
        wall = st.wall
        p_i = np.where(wall[pk.i], 0.0, p[pk.i])
        p_j = np.where(wall[pk.j], 0.0, p[pk.j])
        adjoint = scatter_pair_forces(pk, pressure_pair_forces(pk, p_i, p_j, st.volume))
        adjoint = np.where(moving[:, None], adjoint, 0.0)
        power = {
            "adjoint": np.einsum("nd,nd->n", adjoint, st.u),
            "own pressure": np.einsum("nd,nd->n", plain - adjoint, st.u),
            "correction": np.einsum("nd,nd->n", used - plain, st.u),
        }
        for key, mask in classes(stepper, st, pk).items():
            for part, values in power.items():
                add(f"{part}/{key}", ctx.dt * float(values[mask].sum()))
        change = st.u - ctx.u_start
        add("dissipation", -0.5 * float(np.sum(mass[:, 0] * np.sum(change**2, axis=1))))

    stepper.stages = [(n, watched_correct if n == "correct" else f) for n, f in stepper.stages]
    t_end = scene.t_end if t_end is None else t_end
    print(f"{name}: pressure power of the correct stage, cumulative, in M g H = {scale:.4g} J")
    with threadpool_limits(limits=1, user_api="blas"):
        while state.t < t_end * (1.0 - 1e-12):
            stepper.advance(state, stepper.choose_dt(state, scene.t_end))
            if state.step % every == 0 or state.t >= t_end * (1.0 - 1e-12):
                parts = {}
                for key, value in total.items():
                    part = key.split("/")[0]
                    parts[part] = parts.get(part, 0.0) + value
                line = " ".join(f"{k}={v / scale:+.2e}" for k, v in parts.items())
                print(f"step {state.step} t={state.t:.3f} | {line}")
    for part in ("adjoint", "own pressure", "correction"):
        mine = {k.split("/")[1]: v for k, v in total.items() if k.startswith(part)}
        shares = " ".join(f"{k}={v / scale:+.2e}" for k, v in mine.items())
        print(f"  {part} by class: {shares}")


def ensemble(name: str, cfls: list[float], speeds: list[float]) -> None:
    from harness import watched_run

    scene = getattr(cases, name)()
    passed, figures = 0, []
    for cfl in cfls:
        row = []
        for speed in speeds:
            data = scene.model_dump()
            data["numerics"]["cfl"] = cfl
            for k, block in enumerate(data["blocks"][1:]):
                block["velocity"] = [speed * (-1) ** k] + [0.0] * (scene.dim - 1)
            case = next(c for c in cases.CASES if c.name == name)
            summary, watch = watched_run(load_scene(data), case.density_bound)
            try:
                assert summary.status == "complete", summary.error
                watch.verify()
                passed += 1
                row.append(f"{max(watch.max_energy_excess, 0.0):.1e}")
            except AssertionError:
                row.append(f"FAIL({max(watch.max_energy_excess, 0.0):.1e})")
            figures.append(watch.max_energy_excess)
        print(f"cfl {cfl}: " + " ".join(row), flush=True)
    print(f"{name}: {passed}/{len(figures)} pass, median energy excess {np.median(figures):.2e} M g H")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("case")
    parser.add_argument("--every", type=int, default=20)
    parser.add_argument("--t-end", type=float, default=None)
    parser.add_argument("--projection-at", type=float, default=None)
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--power", action="store_true")
    parser.add_argument("--ensemble", default=None, help="comma-separated cfl values")
    parser.add_argument("--drop-speeds", default="0,0.001,0.03,-0.07,0.12", help="m/s, comma-separated")
    parser.add_argument("--non-adjoint", action="store_true", help="the work beyond the adjoint gradient")
    args = parser.parse_args()
    if args.ensemble is not None:
        floats = lambda text: [float(v) for v in text.split(",")]  # noqa: E731
        ensemble(args.case, floats(args.ensemble), floats(args.drop_speeds))
    elif args.power:
        pressure_power(args.case, args.every, args.t_end)
    elif args.projection_at is not None:
        projection_growth(args.case, args.projection_at, args.iterations)
    else:
        budget(args.case, args.every, args.t_end, args.non_adjoint)


if __name__ == "__main__":
    main()
