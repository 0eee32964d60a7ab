"""The cost estimate against two real runs (issue 7: within a factor 2).

Each run goes in a fresh process so that its peak resident memory is its own; the
estimate (engine/estimate.py with the constants of engine/data/cost_model.json, fitted
by benchmarks/accuracy_cost.py --calibrate) must land within a factor 2 of the
measured steps, wall seconds of the whole run and peak memory. The still tank is the
case where the pressure solve has next to nothing to do (the estimate's scene at rest);
the dam break at a tight tolerance the case where it does the most of the three.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from engine import build_preset
from engine.estimate import estimate
from engine.step import Stepper

CHILD = """
import json, sys, time
from engine import build_preset, run
from engine.memory import peak_resident_bytes
preset, params = json.loads(sys.argv[1])
start = time.perf_counter()
summary = run(build_preset(preset, **params))
wall = time.perf_counter() - start
print(json.dumps({"status": summary.status, "steps": summary.steps, "wall": wall,
                  "peak": peak_resident_bytes(), "n_end": summary.n_particles,
                  "stage_seconds": summary.stage_seconds}))
"""

RUNS = [
    ("dam_break", {"dx": 0.146 / 10, "t_end": 0.3, "ppe_rtol": 1e-8}),
    ("bridge_washout", {"girder": "fixed", "t_end": 1.5}),
    ("hydrostatic_tank", {"t_end": 0.5}),
]


# The projection's own stages: those of a step with no effects (tests/unit/test_effects.py).
PROJECTION_STAGES = {name for name, _ in Stepper(build_preset("dam_break"), []).stages}


def _within_factor(estimated: float, measured: float, factor: float = 2.0) -> bool:
    return measured / factor <= estimated <= measured * factor


@pytest.mark.parametrize("preset,params", RUNS, ids=[r[0] for r in RUNS])
def test_estimate_within_a_factor_two(preset, params):
    guess = estimate(build_preset(preset, **params))
    done = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps([preset, params])],
        capture_output=True,
        text=True,
        check=True,
    )
    measured = json.loads(done.stdout.strip().splitlines()[-1])
    assert measured["status"] == "complete"
    report = (
        f"steps {guess.steps} vs {measured['steps']}, "
        f"wall {guess.wall_seconds:.1f} vs {measured['wall']:.1f} s, "
        f"memory {guess.memory_bytes / 1e6:.0f} vs {measured['peak'] / 1e6:.0f} MB"
    )
    assert _within_factor(guess.steps, measured["steps"]), report
    assert _within_factor(guess.wall_seconds, measured["wall"]), report
    assert _within_factor(guess.memory_bytes, measured["peak"]), report
    # The particles at t_end: those the inflow adds counted, those the outflow removes not,
    # so an upper bound that is close while the bore has not reached the outflow.
    assert measured["n_end"] <= guess.n_particles_end <= 1.1 * measured["n_end"], report
    assert (guess.n_added > 0) == (preset == "bridge_washout"), report
    # What each effect costs, from the study's mean shares: within 5 points of this run's own
    # (measured: 3.3 at most, the washout's viscosity 5.5% against 8.8%). The projection's own
    # stages move with the scene's size and walls (the L/10 dam break's neighbour search 29%
    # estimated, 12% measured) and are not held to it.
    total = sum(measured["stage_seconds"].values())
    assert set(guess.stage_shares) <= set(measured["stage_seconds"]), report
    for stage, share in guess.stage_shares.items():
        if stage not in PROJECTION_STAGES:
            assert abs(share - measured["stage_seconds"][stage] / total) <= 0.05, (stage, report)


def test_estimate_of_a_scene_with_a_light_body_before_any_body_state_exists():
    # The estimate's state has no body states yet; the step's projection density must
    # not expect them (a 0.5 rho0 box takes part in the projection with its own density).
    figures = estimate(build_preset("floating_box", density_ratio=0.5))
    assert figures.n_body > 0 and figures.steps > 0 and figures.wall_seconds > 0


def test_scene_at_rest_is_recognised_and_costs_fewer_iterations():
    still = estimate(build_preset("hydrostatic_tank"))
    assert still.at_rest and still.velocity_scale == 0.0
    for preset in ("dam_break", "bridge_washout", "floating_box"):
        assert not estimate(build_preset(preset)).at_rest, preset
    moving = estimate(build_preset("dam_break"))
    assert still.ppe_iterations < 0.2 * moving.ppe_iterations


def test_tighter_tolerance_costs_more_iterations_and_time():
    loose = estimate(build_preset("dam_break", ppe_rtol=1e-2))
    tight = estimate(build_preset("dam_break", ppe_rtol=1e-8))
    assert loose.steps == tight.steps
    assert tight.ppe_iterations == pytest.approx(4.0 * loose.ppe_iterations)  # log10(1/rtol): 8 against 2
    assert tight.wall_seconds > loose.wall_seconds


def test_estimate_is_finite_at_any_tolerance():
    """The expected iterations are finite however small the tolerance (through -log10
    rtol; 1/rtol overflowed to inf below 5.6e-309, which the service sent as null), and
    at the smallest ppe_rtol a scene accepts (1e-14) so is the estimate's wall time."""
    import math

    from engine.estimate import expected_ppe_iterations

    tiny = expected_ppe_iterations(2.2e-309, 0.01, False, 1.0, 0.0, 1.0)
    assert tiny == pytest.approx(308.66, abs=0.01)
    figures = estimate(build_preset("taylor_green", ppe_rtol=1e-14))
    assert math.isfinite(figures.wall_seconds) and figures.wall_seconds > 0


def test_the_inflow_adds_until_its_water_reaches_the_outflow_and_fills_no_more_than_the_lattice():
    """N(t) = min(N0 + sum_i A_i min(t/(f_i t_end), 1), C): a steady injection, until the water
    could reach the outflow (the washout's: 37 m past its reservoir at 10 m/s, 3.7 s), and no
    more than the domain's lattice points C without one; a washout run for 1e9 s is not
    counted as 1e12 particles."""
    from engine.estimate import particle_counts
    from engine.geometry import lattice_points

    assert particle_counts(100, [(50, 1.0)], 1000) == pytest.approx((125.0, 150))
    mean, end = particle_counts(100, [(1900, 1.0)], 1000)  # full after 900/1900 of the run
    assert end == 1000 and mean == pytest.approx(900 / 1900 * 550 + 1000 / 1900 * 1000)
    mean, end = particle_counts(100, [(50, 0.5)], 1000)  # an outflow takes them from half-way
    assert end == 150 and mean == pytest.approx(0.5 * 125 + 0.5 * 150)
    scene = build_preset("bridge_washout", dx=0.5, t_end=1e9)
    start = estimate(build_preset("bridge_washout", dx=0.5, t_end=1e-3)).n_particles
    three_seconds = estimate(build_preset("bridge_washout", dx=0.5, t_end=3.0)).n_added
    assert estimate(scene).n_added == three_seconds * 74 // 60  # columns of dx: 74 in 3.7 s, 60 in 3 s
    closed = scene.model_copy(update={"effects": [e for e in scene.effects if e.kind != "outflow"]})
    cost = estimate(closed)
    lattice = lattice_points(np.asarray(scene.domain.lo), np.asarray(scene.domain.hi), 0.5)
    assert cost.n_particles == start and cost.n_particles_end == int(lattice)
    assert cost.n_particles < cost.n_particles_mean < cost.n_particles_end


def test_stage_shares_cover_the_scenes_own_stages_and_follow_its_tolerance():
    """An absent effect has no share (and costs nothing); the pressure stage's share grows
    with the PPE iterations a tighter tolerance needs."""
    plain = estimate(build_preset("dam_break"))
    assert sum(plain.stage_shares.values()) == pytest.approx(1.0)
    assert "bodies" not in plain.stage_shares and "inflow" not in plain.stage_shares
    washout = estimate(build_preset("bridge_washout"))
    assert {"bodies", "inflow", "outflow"} <= set(washout.stage_shares)
    loose = estimate(build_preset("dam_break", ppe_rtol=1e-2)).stage_shares["pressure"]
    tight = estimate(build_preset("dam_break", ppe_rtol=1e-10)).stage_shares["pressure"]
    assert loose < plain.stage_shares["pressure"] < tight


def test_a_busy_machine_is_said_to_make_the_estimate_short():
    from engine.workers import BUSY_LOAD_PER_CORE, available_cores, busy_machine_note

    cores = available_cores()
    busy = busy_machine_note(lambda: (BUSY_LOAD_PER_CORE * cores + 0.5, 0.0, 0.0))
    assert busy is not None and f"on {cores} core(s)" in busy and "expect the run to take longer" in busy
    assert busy_machine_note(lambda: (BUSY_LOAD_PER_CORE * cores, 0.0, 0.0)) is None

    def unreadable():
        raise OSError("no load average here")

    assert busy_machine_note(unreadable) is None


def test_isph_estimate_warns_when_the_machine_is_busy(monkeypatch, capsys):
    import os

    from engine.cli import main

    monkeypatch.setattr(os, "getloadavg", lambda: (64.0, 64.0, 64.0))
    assert main(["estimate", "bridge_washout", "--set", "dx=1"]) == 0
    assert "warning: this machine is busy (load average 64.0" in capsys.readouterr().out
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert main(["estimate", "bridge_washout", "--set", "dx=1"]) == 0
    assert "this machine is busy" not in capsys.readouterr().out


def test_a_3d_scene_mostly_of_water_is_warned_that_the_estimate_may_be_short():
    """The 3D cost model was fitted to runs of at most 25% water; a user review measured the
    3D tank at dx 0.02 m (48% water) at 3.0-3.3 times its estimate. The 3D dam break at its
    default span (14%) and any 2D scene get no such warning."""
    mostly_water = estimate(build_preset("hydrostatic_tank", dim=3, dx=0.04, t_end=0.1))
    (warning,) = [w for w in mostly_water.warnings if w.startswith("estimate:")]
    assert "of this 3D scene's particles are water" in warning and "2 to 3 times" in warning
    for scene in (build_preset("dam_break", dim=3, dx=0.146 / 8), build_preset("hydrostatic_tank", dx=0.02)):
        assert not [w for w in estimate(scene).warnings if w.startswith("estimate:")]


def test_the_json_estimate_carries_the_busy_machine_warning_as_the_text_does(monkeypatch, capsys):
    """`isph estimate --json` had left out the warning that a busy machine will make the run
    take longer, which the text prints (a user review): it is under machine_warnings."""
    import json

    import engine.cli
    import engine.workers

    monkeypatch.setattr(engine.workers, "busy_machine_note", lambda: "the machine is busy (simulated)")
    assert engine.cli.main(["estimate", "dam_break", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["machine_warnings"] == ["the machine is busy (simulated)"]
    assert engine.cli.main(["estimate", "dam_break"]) == 0
    assert "warning: the machine is busy (simulated)" in capsys.readouterr().out
