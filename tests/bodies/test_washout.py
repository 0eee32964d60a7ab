"""The bridge-washout preset end to end (coarse 2D, dx = 0.5 m), and a water entry.

What is checked is what the product promises a user: the run reaches its end, the
streamwise force on a fixed girder is positive and finite after impact, a girder on
bearings is released and carried downstream (against its bearings' friction) without
entering the pier, and a
cylinder entering water slows down without blowing up.
"""

import numpy as np
import pytest

from engine import build_preset, run
from engine.body_figures import describe
from engine.geometry import contains


@pytest.fixture(scope="module")
def fixed():
    return run(build_preset("bridge_washout", dx=0.5, girder="fixed"))


@pytest.fixture(scope="module")
def bearing():
    scene = build_preset("bridge_washout", dx=0.5, girder="bearing")
    return scene, run(scene)


def test_fixed_girder_feels_a_positive_streamwise_force(fixed):
    assert fixed.status == "complete", fixed.error
    fx = fixed.history["bodies/girder/force"][:, 0]
    assert np.isfinite(fx).all()
    before = fx[fixed.history["time"] < 1.0]
    assert np.abs(before).max() < 1.0  # no force before the bore arrives (N/m)
    hit = np.flatnonzero(fx > 1e4)
    assert hit.size, "the bore never reached the girder"
    after = fx[hit[0] :]
    assert after.mean() > 0
    assert after.max() < 2e6  # bounded: rho0 U^2 times the girder height is 2.5e5 N/m
    np.testing.assert_array_equal(fixed.history["bodies/girder/displacement"], 0.0)


def test_bearing_gives_way_and_girder_moves_downstream_outside_the_pier(bearing):
    scene, summary = bearing
    assert summary.status == "complete", summary.error
    assert summary.release_times["girder"] is not None
    # at dx 0.5 m the girder's particles weigh 1.22 times its section: the figures carry the
    # verdict with the section's weight, and the line says it without being handed it
    state = summary.state.bodies[0]
    check = summary.bodies["girder"]["shape_weight"]
    assert check["weight_ratio"] == pytest.approx(state.mass / (scene.bodies[0].density * 7.36), rel=1e-9)
    assert "against the shape's weight (the run's is 1.22 times it)" in describe(
        "girder", summary.bodies["girder"], 2
    )
    h = summary.history
    released = h["bodies/girder/released"]
    assert released[0] == 0 and released[-1] == 1
    slid = h["bodies/girder/displacement"][-1, 0]
    expected = _coulomb_slide(h, scene.bodies[0].bearing.friction, summary.state.bodies[0].mass)
    # downstream, as far as Coulomb friction lets the recorded force carry it (measured:
    # 0.034 m against 0.032 at cfl 0.25, 0.130 against 0.110 at cfl 0.3)
    assert slid > 0.0 and abs(slid - expected) <= 0.25 * expected + 0.005, (slid, expected)
    state = summary.state
    girder = state.body_particles(0)
    for wall in scene.walls:
        assert not contains(wall.shape, state.x[girder], 2).any(), wall.name


def _coulomb_slide(history, friction, mass) -> float:
    """The girder's slide along x after its release (m) by Coulomb's law from its recorded
    rows: it accelerates at (F_x - mu max(W - F_z, 0)) / M while sliding or while F_x is above
    mu N, and sticks when its speed comes to 0 (W = M g, M the run's mass of it, kg/m)."""
    t, force = history["time"], history["bodies/girder/force"]
    first = int(np.argmax(history["bodies/girder/released"] == 1.0))
    weight = mass * 9.81
    x, u = history["bodies/girder/displacement"][first, 0], 0.0
    for k in range(first + 1, t.size):
        dt, normal = t[k] - t[k - 1], max(weight - force[k, 2], 0.0)
        if u > 0.0 or force[k, 0] > friction * normal:
            u = max(u + dt * (force[k, 0] - friction * normal) / mass, 0.0)
        x += u * dt
    return x


def test_a_girder_on_lower_friction_bearings_gives_way_sooner_slides_further_and_falls_off(bearing):
    """The released girder slides on its cap against the bearings' friction (Coulomb,
    engine/effects/bodies.py), so with friction 0.3 instead of 0.6 it gives way sooner and
    ends further downstream; by t = 3.5 s it has slid past its cap's edge and fallen, which
    the figures call its unseating (measured: 3.26 s, the girder then 0.6 m lower), while
    the girder on friction 0.6 stays on its seat."""
    scene, grippy = bearing
    slippery = run(build_preset("bridge_washout", dx=0.5, girder="bearing", friction=0.3, t_end=3.5))
    assert slippery.status == "complete", slippery.error
    assert slippery.release_times["girder"] < grippy.release_times["girder"]
    far = slippery.history["bodies/girder/displacement"][-1, 0]
    near = grippy.history["bodies/girder/displacement"][-1, 0]
    assert far > near + 0.5, (far, near)

    dx = scene.numerics.dx
    assert grippy.bodies["girder"]["unseated_time"] is None
    fell = slippery.bodies["girder"]["unseated_time"]
    assert fell is not None and slippery.release_times["girder"] < fell < 3.5
    t, drop = slippery.history["time"], -slippery.history["bodies/girder/displacement"][:, 2]
    assert drop[t < fell].max() <= dx < drop[t == fell][0]
    assert "it fell off its seat at t = " in describe("girder", slippery.bodies["girder"], 2, t_end=3.5)

    # It gave way 0.058 s into its impact: every 0.1 s window holds dry time, and its mean
    # peak (76 kN/m) is below the impact mean (129), which the verdict says to read instead;
    # the girder on friction 0.6 (an impact of 0.101 s) gets no such note.
    held = slippery.bodies["girder"]
    assert held["impact_end"] - held["impact_time"] < 0.1
    assert held["smoothed_peak_force_x"] < held["impact_mean_force_x"]
    assert "less than the 0.1 s window" in describe("girder", held, 2, t_end=3.5)
    assert "less than the 0.1 s window" not in describe("girder", grippy.bodies["girder"], 2, t_end=3.0)


def test_water_entry_is_stable_and_the_cylinder_slows():
    summary = run(build_preset("water_entry", t_end=0.15))
    assert summary.status == "complete", summary.error
    h = summary.history
    speed = np.linalg.norm(h["bodies/cylinder/velocity"], axis=1)
    assert speed[-1] < speed[0]
    assert h["diagnostics/max_speed"].max() < 4 * 2.955
