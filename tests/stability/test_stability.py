"""The stability suite: hard cases that must stay numerically stable, checked every step
(see harness.py for the invariants and their tolerances), and the guards that stop a run
that cannot go on with a clear message.

Each case's measured figures (steps, density error, energy, speed) are printed with
`pytest -s` and listed in docs/stability.md. Cases marked slow run in `make test-all`.
The cases in KNOWN_FAILURES fail today and are strict xfails, so that a fix shows up: see their reasons.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from cases import CASES, isolated_spray, thin_layer_over_a_floor
from harness import watched_run

from engine import build_preset, load_scene, run
from engine.errors import SimulationError
from engine.state import ParticleState
from engine.step import Stepper

KNOWN_FAILURES = {
    "light_body_rising_from_deep": (
        "stable since light bodies take part in the projection with their own density (it rises at up "
        "to 1 m/s and breaks the surface), but the mechanical energy rises to 7.8e-3 M g H above the energy "
        "released (bound 1e-3): the corrected pressure gradient is not the adjoint of the divergence, and "
        "the box's force from it does 3.4e-2 M g H more work by t = 0.68 s than the adjoint pair force "
        "(energy_budget.py --non-adjoint), blind to the gap the water leaves under it"
    ),
    "isolated_spray": (
        "after the drops land, the pressure step at the disturbed surface makes energy (the frozen "
        "projection raises kinetic energy 12% per application at t = 0.29 s, on near-surface particles "
        "not held at p = 0): +1.75e-3 M g H (bound 1e-3 M g H)"
    ),
    "thin_layer_over_a_floor": (
        "the wall no longer holds water up along it (the ghosts take the water's own share of the "
        "hydrostatic offset near the free surface, spray on a wall face is free surface): the pair that "
        "climbed the end wall at 1.2 m/s and left the top at 0.33 s now falls back, and the run completes; "
        "but the energy excess passes the bound at t = 0.055 s (0.059 s before), in the run-up, whatever "
        "the offset along the wall (+0.013 M g H at 0.06 s, +0.015 with none at all), and reaches "
        "+1.06 M g H (+0.90 before the corrected divergence in open water; +0.84 of that the work of "
        "the fluid pairs' pressure in the pile-up, the walls' +0.06)"
    ),
}


def _param(case):
    marks = [pytest.mark.slow] if case.slow else []
    if case.name in KNOWN_FAILURES:
        marks.append(pytest.mark.xfail(reason=KNOWN_FAILURES[case.name], strict=True))
    return pytest.param(case, id=case.name, marks=marks)


@pytest.mark.parametrize("case", [_param(c) for c in CASES])
def test_hard_case_stays_stable(case):
    summary, watch = watched_run(case.scene(), case.density_bound)
    print(f"\n{case.name}: {summary.status}, {watch.summary()}, {summary.wall_seconds:.1f} s")
    assert summary.status == "complete", summary.error
    watch.verify()


def test_long_still_tank_stays_at_rest():
    """5000 steps of still water; spurious speeds stay below 2% of sqrt(g H)."""
    scene = build_preset("hydrostatic_tank", dx=0.02, depth=0.6, t_end=10.0, cfl=0.1)
    summary, watch = watched_run(scene, density_bound=0.05, max_steps=5000)
    speed = watch.max_speed / math.sqrt(9.81 * 0.6)
    print(f"\nlong still tank: {summary.status}, {watch.summary()}, max speed {speed:.3g} sqrt(g H)")
    assert summary.status == "complete" and summary.steps == 5000, summary.error
    watch.verify()
    assert watch.max_speed < 0.02 * math.sqrt(9.81 * 0.6), watch.max_speed


def test_a_fixed_dt_that_is_too_large_stops_with_the_dt_that_would_do():
    """The dt advised is made for the scene's speed scale, not only for the fastest particle
    when the run stopped (1.07 m/s at t = 0.05 s, which had advised 0.0022 s: at that dt the
    run stops again at t = 0.27 s, its fastest particle at 5.1 m/s): a run with it goes to
    the end."""
    summary = run(build_preset("dam_break", dx=0.146 / 20, t_end=0.3, dt=0.01))
    assert summary.status == "failed"
    assert "CFL violated" in summary.error and "fixed dt = 0.01 s" in summary.error
    assert "step" in summary.error and "at the scene's speed scale" in summary.error
    assert re.search(r"the fastest particle \(1\.07 m/s; particle \d+ at \[[-0-9., e]+\] m\)", summary.error)
    advised = float(re.search(r"use dt <= ([0-9.e-]+) s", summary.error).group(1))
    assert advised < 0.0015
    again = run(build_preset("dam_break", dx=0.146 / 20, t_end=0.3, dt=advised))
    assert again.status == "complete", again.error


def test_an_adaptive_step_that_fails_is_retried_with_half_the_dt(monkeypatch):
    scene = build_preset("hydrostatic_tank", dx=0.05, t_end=0.05)
    summary = run(scene, max_steps=1)  # a state to step from
    state: ParticleState = summary.state
    stepper = Stepper(scene, [])
    real_checks, calls = stepper._checks, []

    def flaky_checks(ctx):
        calls.append(ctx.dt)
        if len(calls) < 3:
            raise SimulationError("non-finite value (simulated)", retryable=True)
        real_checks(ctx)

    monkeypatch.setattr(stepper, "_checks", flaky_checks)
    stepper.stages = [(n, flaky_checks if n == "checks" else f) for n, f in stepper.stages]
    x_before, t_before = state.x.copy(), state.t
    ctx = stepper.advance(state, 1e-3)
    assert ctx.report["retries"] == 2 and calls == pytest.approx([1e-3, 5e-4, 2.5e-4])
    assert state.t == pytest.approx(t_before + 2.5e-4) and state.step == 2
    assert np.abs(state.x - x_before).max() < 1e-3  # stepped once from the restored start


def test_retries_are_bounded_and_then_the_run_stops_saying_so(monkeypatch):
    scene = build_preset("hydrostatic_tank", dx=0.05, t_end=0.05)
    state = run(scene, max_steps=1).state
    stepper = Stepper(scene, [])

    def always_bad(ctx):
        raise SimulationError("pressure solve did not converge (simulated)", retryable=True)

    stepper.stages = [(n, always_bad if n == "checks" else f) for n, f in stepper.stages]
    with pytest.raises(SimulationError, match=r"after 3 retries down to dt = 0\.000125 s"):
        stepper.advance(state, 1e-3)


def test_retries_are_recorded_in_the_diagnostics(tmp_path):
    import zarr

    run(build_preset("hydrostatic_tank", dx=0.05, t_end=0.02), out=tmp_path)
    retries = zarr.open_group(str(tmp_path / "results.zarr"), mode="r")["diagnostics/retries"]
    assert retries.attrs["units"] == "1" and np.all(retries[:] == 0)


def test_a_runaway_flow_stops_with_where_and_what_to_change():
    """The thin layer over a floor at cfl 0.1 runs away from t = 0.29 s (docs/stability.md,
    its third look): the adaptive dt follows the fastest particle down, so neither the CFL
    check nor the collapse of dt catches it. The runaway guard stops it when a particle
    passes 10 times the scene's speed scale (3.16 m/s here), at t = 0.350 s with 36.6 m/s,
    keeping the history rows written so far.
    (The Taylor-Green vortex at alpha = 1 and dx = 1/64, this test's case until CG's warm
    start left out the density term's pressure, now decays as it should:
    tests/validation/test_taylor_green.py.)"""
    summary = run(thin_layer_over_a_floor(cfl=0.1))
    assert summary.status == "failed"
    assert "the flow has become unstable" in summary.error and "speed scale 3.16 m/s" in summary.error
    assert "particle" in summary.error and "try a lower cfl" in summary.error
    time = np.asarray(summary.history["time"])
    assert time.size == summary.steps + 1 and 0.29 < time[-1] < 0.4
    speed = np.asarray(summary.history["diagnostics/max_speed"])
    assert speed.max() < 10.0 * 3.163  # the rows kept end before the step that ran away


def _with_ghost_surface(scene):
    data = scene.model_dump()
    data["numerics"]["free_surface_condition"] = "ghost"
    return load_scene(data)


def test_isolated_spray_keeps_to_the_energy_bound_with_the_ghost_surface():
    """With numerics.free_surface_condition = "ghost" (engine/free_surface.py) the spray case,
    a strict xfail with the default condition (+1.7e-3 M g H against the bound 1e-3), passes
    every invariant of the watch: its energy excess was 0, and over 6 cfl numbers times 8
    drop speeds 48 of 48 runs passed (25 of 48 with the default; docs/stability.md)."""
    summary, watch = watched_run(_with_ghost_surface(isolated_spray()), 0.5)
    print(f"\nisolated spray, ghost surface: {summary.status}, {watch.summary()}")
    assert summary.status == "complete", summary.error
    watch.verify()


def test_thin_layer_at_cfl_0_1_completes_with_the_ghost_surface():
    """The thin layer at cfl 0.1, which runs away with the default condition (the runaway
    guard's test above), completes with the ghost surface and no particle past the speed
    scale; its energy excess (+0.34 M g H measured) is still above the bound, so the
    thin layer stays a known failure of the suite."""
    summary = run(_with_ghost_surface(thin_layer_over_a_floor(cfl=0.1)))
    assert summary.status == "complete", summary.error
    assert np.asarray(summary.history["diagnostics/max_speed"]).max() < 3.163


def _held_box_in_still_water(as_wall: bool, t_end: float = 0.5):
    """floating_box with its box held (motion = fixed) where it is placed, piercing the still
    surface (0.06 m of its 0.2 m under water); as_wall: the same box as a wall instead,
    the water laid out round it."""
    data = build_preset("floating_box", motion="fixed", t_end=t_end).model_dump()
    if as_wall:
        box = data["bodies"].pop(0)["shape"]
        (x0, z0), (x1, _) = box["lo"], box["hi"]
        data["walls"].append({"name": "box", "shape": box})
        water = data["blocks"][0]["shape"]
        (w0, _), (w1, surface) = water["lo"], water["hi"]
        outline = [[w0, 0.0], [w1, 0.0], [w1, surface], [x1, surface], [x1, z0], [x0, z0], [x0, surface]]
        data["blocks"][0]["shape"] = {"kind": "polygon", "vertices": outline + [[w0, surface]]}
        data["effects"] = [e for e in data["effects"] if e["kind"] != "bodies"]
        data["probes"] = []
    return load_scene(data)


# 2% of sqrt(g H), the long still tank's bound, H the floating_box preset's depth 0.5 m
STILL_SPEED_BOUND = 0.02 * math.sqrt(9.81 * 0.5)


def test_a_wall_piercing_still_water_leaves_it_at_rest():
    """The held box of the case below, as a wall: the water round it stays at rest
    (measured 4.4e-7 m/s by t = 0.5 s)."""
    scene = _held_box_in_still_water(as_wall=True)
    summary = run(scene)
    assert summary.status == "complete", summary.error
    assert np.asarray(summary.history["diagnostics/max_speed"]).max() < 1e-3 * STILL_SPEED_BOUND


@pytest.mark.xfail(
    strict=True,
    reason=(
        "a held body takes part in the projection as water (fictitious domain): its part above "
        "the surface, at p = 0 on its dry faces, is a column the solve lets fall, and its pressure "
        "under the box is 313 Pa where the water needs the hydrostatic 590. The water under the box "
        "sinks at 0.03 m/s by t = 0.03 s, the contact line runs off at 0.08 m/s, and the kinetic "
        "energy grows (0.026 J/m at 0.05 s, 0.19 at 1 s, 3.0 at 3 s; a user review). As a wall "
        "(the test above) the same box leaves the water at rest"
    ),
)
def test_a_held_body_piercing_still_water_leaves_it_at_rest():
    """Still water round a held box that pierces its surface stays at rest: spurious speeds
    below 2% of sqrt(g H), as in the long still tank. Measured 0.11 m/s at t = 0.05 s and 0.31
    by t = 0.5 s against the bound 0.044."""
    scene = _held_box_in_still_water(as_wall=False)
    summary = run(scene)
    assert summary.status == "complete", summary.error
    assert np.asarray(summary.history["diagnostics/max_speed"]).max() < STILL_SPEED_BOUND


def test_a_particle_that_goes_through_a_wall_is_not_told_to_enlarge_the_domain():
    """At ppe_rtol 0.9 the dam break's corner does not hold its water: a particle leaves the
    domain through the floor at t = 0.051 s. The stop said "enlarge the domain" (a user
    review); it names the wall and what to tighten."""
    summary = run(build_preset("dam_break", ppe_rtol=0.9))
    assert summary.status == "failed"
    assert "left the domain" in summary.error and "went through wall 'floor'" in summary.error
    assert "tighter ppe_rtol" in summary.error and "enlarge the domain" not in summary.error
