"""Rigid bodies in scenes: free fall, spin, Archimedes, bearings.

Sources: Newtonian mechanics (free fall z = -g t^2/2; torque-free rotation keeps the
angular momentum I omega), Archimedes (a body held in still water feels rho0 g V).
"""

import numpy as np
import pytest

from engine import build_preset, load_scene, run
from engine.effects.bodies import bearing_gives_way, settled_force, trimmed_window
from engine.forces import held_force_mean
from engine.geometry import BODY, build_particles, contains
from engine.rigid import rotation_matrix
from engine.scene import Bearing

G = 9.81


def _air_scene(dim, body, t_end=0.2):
    """A small tank with a puddle in one corner and a body high in the air."""
    dx = 0.02
    t = 3 * dx
    if dim == 2:
        domain = {"lo": [-t, -t], "hi": [1.0 + t, 2.0]}
        puddle = {"kind": "box", "lo": [0.0, 0.0], "hi": [0.1, 0.04]}
        walls = [{"name": "floor", "shape": {"kind": "box", "lo": [-t, -t], "hi": [1.0 + t, 0.0]}}]
    else:
        domain = {"lo": [-t, -t, -t], "hi": [0.6 + t, 0.6 + t, 2.0]}
        puddle = {"kind": "box", "lo": [0.0, 0.0, 0.0], "hi": [0.1, 0.1, 0.04]}
        walls = [
            {"name": "floor", "shape": {"kind": "box", "lo": [-t, -t, -t], "hi": [0.6 + t, 0.6 + t, 0.0]}}
        ]
    return load_scene(
        {
            "name": "air",
            "dim": dim,
            "domain": domain,
            "t_end": t_end,
            "blocks": [{"name": "puddle", "shape": puddle}],
            "walls": walls,
            "bodies": [body],
            "effects": [{"kind": "gravity", "g": G}],
            "numerics": {"dx": dx, "dt": 0.002},
        }
    )


def test_free_body_falls_as_g_t2_over_2():
    body = {"name": "box", "shape": {"kind": "box", "lo": [0.4, 1.5], "hi": [0.6, 1.7]}, "density": 800.0}
    summary = run(_air_scene(2, body, t_end=0.3))
    assert summary.status == "complete", summary.error
    h = summary.history
    t, dz = h["time"], h["bodies/box/displacement"][:, 2]
    # Semi-implicit Euler (velocity, then position) is first order: its error is g t dt/2.
    dt = 0.002
    assert np.all(np.abs(dz + 0.5 * G * t**2) <= 0.5 * G * t * dt * (1 + 1e-6) + 1e-12)
    assert abs(dz[-1] + 0.5 * G * t[-1] ** 2) / (0.5 * G * t[-1] ** 2) < 0.01
    assert np.abs(h["bodies/box/displacement"][:, 0]).max() < 1e-12


def test_spinning_body_keeps_its_angular_velocity_2d():
    body = {
        "name": "bar",
        "shape": {"kind": "box", "lo": [0.3, 1.5], "hi": [0.7, 1.6]},
        "density": 500.0,
        "angular_velocity": [0.0, 3.0, 0.0],
    }
    summary = run(_air_scene(2, body, t_end=0.2))
    assert summary.status == "complete", summary.error
    rotation = summary.history["bodies/bar/rotation"][:, 1]
    np.testing.assert_allclose(rotation, 3.0 * summary.history["time"], rtol=1e-6, atol=1e-9)
    state = summary.state
    idx = state.body_particles(0)
    # Particles stay rigid: distances to the centre unchanged.
    r_now = np.linalg.norm(state.x[idx] - state.bodies[0].centre, axis=1)
    r_body = np.linalg.norm(state.body_offset[idx], axis=1)
    np.testing.assert_allclose(r_now, r_body, atol=1e-10)


def test_spinning_body_keeps_its_angular_momentum_3d():
    body = {
        "name": "brick",
        "shape": {"kind": "box", "lo": [0.2, 0.25, 1.4], "hi": [0.4, 0.35, 1.46]},
        "density": 700.0,
        "angular_velocity": [1.0, 2.0, 0.5],
    }
    scene = _air_scene(3, body, t_end=0.1)
    from engine.rigid import inertia

    summary = run(scene)
    assert summary.status == "complete", summary.error
    state = summary.state
    idx = state.body_particles(0)
    b = state.bodies[0]
    r = state.x[idx] - b.centre
    L_end = inertia(r, state.mass[idx]) @ b.omega
    L_start = b.inertia @ np.array([1.0, 2.0, 0.5])
    np.testing.assert_allclose(L_end, L_start, rtol=2e-3)


@pytest.fixture(scope="module")
def held_box():
    scene = build_preset("floating_box", motion="fixed", initial_draft=1.5, t_end=10.0)
    return run(scene, max_steps=200)


def test_held_body_feels_archimedes(held_box):
    assert held_box.status == "complete", held_box.error
    fz = held_box.history["bodies/box/force"][-50:, 2].mean()
    expected = 1000.0 * G * 0.4 * 0.2  # rho0 g V of the 0.4 m x 0.2 m box, fully submerged
    assert abs(fz - expected) / expected < 0.03, f"Fz = {fz:.1f} N/m, rho0 g V = {expected:.1f} N/m"
    # The surface pair sum agrees with the volume integral within 5%.
    fs = held_box.history["bodies/box/force_surface"][-50:, 2].mean()
    assert abs(fs - fz) / fz < 0.05


def _bearing_box(uplift_capacity, friction=0.6, shear=0.0, steps=60, window=None):
    scene = build_preset("floating_box", motion="fixed", initial_draft=1.5, density_ratio=0.5, t_end=10.0)
    data = scene.model_dump()
    data["bodies"][0]["motion"] = "bearing"
    data["bodies"][0]["bearing"] = {
        "friction": friction,
        "shear_capacity": shear,
        "uplift_capacity": uplift_capacity,
    } | ({} if window is None else {"release_window": window})
    return run(load_scene(data), max_steps=steps)


def test_bearing_with_huge_capacity_never_moves():
    summary = _bearing_box(uplift_capacity=1e9, shear=1e9)
    assert summary.status == "complete", summary.error
    h = summary.history
    assert h["bodies/box/released"].max() == 0.0
    assert np.abs(h["bodies/box/displacement"]).max() == 0.0
    assert summary.release_times == {"box": None}


def test_bearing_without_capacity_lets_go_at_once_and_rises():
    summary = _bearing_box(uplift_capacity=0.0)
    h = summary.history
    released = h["bodies/box/released"]
    first = int(np.argmax(released > 0))
    assert first in (1, 2)  # on the first step or the one after
    assert h["bodies/box/displacement"][-1, 2] > 0.0  # a 0.5 rho0 box released under water rises


@pytest.mark.parametrize("window", [0.0, 0.05])
def test_release_happens_when_the_settled_force_first_breaks_the_criterion(window):
    # Net uplift of this box is 0.5 rho0 g V = 392 N/m; with a capacity just below it the
    # bearing gives way exactly when the force it answers to, the recorded force's mean over
    # its release window (each step's force for window 0), first crosses the criterion.
    bearing = Bearing(friction=0.6, shear_capacity=0.0, uplift_capacity=380.0, release_window=window)
    summary = _bearing_box(uplift_capacity=380.0, steps=80, window=window)
    h = summary.history
    weight = 500.0 * G * 0.4 * 0.2
    settled = held_force_mean(h["time"], h["bodies/box/force"][:, [0, 2]], window)
    broken = np.array([bearing_gives_way(f, weight, bearing) is not None for f in settled])
    broken[0] = False  # the first row is the start, before any step
    released = h["bodies/box/released"] > 0
    assert broken.any(), "the force never reached the criterion"
    assert int(np.argmax(released)) == int(np.argmax(broken))
    assert not released[: int(np.argmax(broken))].any()


def test_a_one_step_spike_does_not_release_bearings_that_the_settled_force_leaves_holding():
    """A force history that breaks the criterion for one step of 5 ms only (a spike 3 times
    the capacity) leaves the bearings holding with a 0.1 s window, and releases them with
    none: the runtime's incremental mean is the figures' held_force_mean."""
    bearing = Bearing(friction=0.5, shear_capacity=0.0, uplift_capacity=1e9)
    weight, steps = 1000.0, 60
    force = np.zeros((steps, 2))
    force[:, 0] = 300.0  # 0.6 of the capacity mu W = 500
    force[30, 0] = 1500.0
    t = 0.005 * np.arange(steps + 1)
    history = np.vstack([np.zeros((1, 2)), force])  # the first row: the start, no force yet
    for window, expected in ((0.1, False), (0.0, True)):
        bearing = bearing.model_copy(update={"release_window": window})
        rows, gave_way, settled = np.array([[0.0, 0.0, 0.0]]), False, []
        for k in range(1, steps + 1):
            rows = trimmed_window(np.vstack([rows, np.concatenate([[t[k]], history[k]])]), window)
            settled.append(settled_force(rows, window))
            gave_way |= bearing_gives_way(settled[-1], weight, bearing) is not None
        assert gave_way is expected, window
        np.testing.assert_allclose(settled, held_force_mean(t, history, window)[1:], rtol=1e-12)
    # the spike, linear to its neighbours, adds 1200 N/m over 2 x 5 ms / 2 to the 0.1 s mean
    means = held_force_mean(t, history, 0.1)
    assert means[25:, 0].max() == pytest.approx(300.0 + 1200.0 * 0.005 / 0.1)


def test_half_density_box_placed_at_half_draft_stays_there():
    # Archimedes for a free body: a 0.5 rho0 box floats with half its height submerged.
    # Started there it must stay within 5% of its height of that draft. (Started away
    # from it, its heave does not die out yet: see docs/validation.md.)
    summary = run(build_preset("floating_box", density_ratio=0.5, initial_draft=0.5, t_end=1.5))
    assert summary.status == "complete", summary.error
    draft = 0.5 - summary.history["bodies/box/displacement"][:, 2] / 0.2
    assert np.abs(draft - 0.5).max() < 0.05, f"draft ranged {draft.min():.3f}-{draft.max():.3f}"
    assert np.abs(summary.history["bodies/box/rotation"][:, 1]).max() < 0.05


def test_half_density_box_released_away_from_equilibrium_floats_at_half_draft():
    # Archimedes for a free body released at 0.3 of its height submerged: it heaves
    # about half draft (in a closed 1.2 m tank its radiated waves come back, so the heave
    # dies out slowly) and its mean draft over 1.5-3 s, measured against the water level
    # at the tank's gauges (which rises as the box sinks in), is 0.5 within 5% of its height.
    scene = build_preset("floating_box", density_ratio=0.5, t_end=3.0)
    bottom0, height = scene.bodies[0].shape.lo[1], 0.2
    summary = run(scene)
    assert summary.status == "complete", summary.error
    t = summary.history["time"]
    level = np.nanmean(summary.history["gauges/level"], axis=1)
    draft = (level - (bottom0 + summary.history["bodies/box/displacement"][:, 2])) / height
    late = t >= 1.5
    mean_draft = np.average(draft[late], weights=np.diff(t, prepend=0.0)[late])
    assert abs(mean_draft - 0.5) < 0.05, f"mean draft {mean_draft:.3f} of the height"
    assert draft[late].min() > 0.0 and draft[late].max() < 1.0  # neither jumps out nor sinks


def test_body_histories_follow_the_store_contract(tmp_path):
    import xarray as xr

    run(build_preset("floating_box", t_end=0.01), out=tmp_path)
    store = tmp_path / "results.zarr"
    root = xr.open_zarr(store, consolidated=False)
    body = xr.open_zarr(store, group="bodies/box", consolidated=False)
    n = root.sizes["time"]
    for name in ("displacement", "rotation", "velocity", "force", "moment"):
        assert body[name].dims == ("time", "component"), name
        assert body[name].shape == (n, 3), name
        assert body[name].attrs["units"], name
    assert body["released"].dims == ("time",)
    assert list(root["component"].values) == [0, 1, 2]


def test_heavy_box_sinks_to_the_floor_and_rests_there():
    """A 2 rho0 box sinks and rests on the floor: its lowest particles end half a spacing
    above the floor's surface, never closer, as the floor's top particles stand half a
    spacing below it (the two layers a spacing apart, as the lattice laid them); it does
    not roll, and in its last 0.2 s stays there (vertical speed below 0.05 m/s: at most
    0.021-0.035 m/s in 12 runs differing only below the PPE tolerance, six either side of
    the change below).

    Its horizontal speed is not a test of rest: the contact is frictionless and the tank
    still sloshes from the box's fall, so the box goes with the water, and its speed in
    the last row was 0.006-0.084 m/s over 11 such runs of the engine before the multigrid's
    coarse operators were recomputed each step and 0.011-0.081 m/s over 12 after."""
    scene = build_preset("floating_box", density_ratio=2.0, initial_draft=0.25, t_end=1.2)
    particles = build_particles(scene)
    lowest = float(particles.x[particles.kind == BODY, -1].min())  # the floor's surface is z = 0
    summary = run(scene)
    assert summary.status == "complete", summary.error
    h = summary.history
    low = lowest + h["bodies/box/displacement"][:, 2]
    dx = 0.02
    assert abs(low[-1] - 0.5 * dx) < 0.25 * dx, f"lowest particles end {low[-1]:.4f} m above the floor"
    assert low.min() > 0.25 * dx  # never into the floor's particles' spacing
    assert np.abs(h["bodies/box/rotation"][:, 1]).max() < 0.05
    time = np.asarray(h["time"])
    last = time >= time[-1] - 0.2
    assert np.abs(low[last] - 0.5 * dx).max() < 0.5 * dx  # on the floor for the whole window
    assert np.abs(h["bodies/box/velocity"][last, 2]).max() < 0.05


def test_a_body_carried_out_of_the_domain_stops_the_run_naming_it():
    scene = build_preset("floating_box", dx=0.05, t_end=0.5).model_dump()
    scene["walls"] = [w for w in scene["walls"] if w["name"] != "right"]  # nothing holds it back
    scene["blocks"][0]["shape"]["hi"] = [0.6, 0.3]
    scene["bodies"][0]["velocity"] = [8.0, 0.0]
    summary = run(load_scene(scene))
    assert summary.status == "failed"
    assert "body 'box' reached the edge of the domain" in summary.error
    assert "lengthen the domain" in summary.error


def test_no_water_inside_a_body_after_any_step():
    """A 0.2 rho0 box released 3.5 of its heights deep rises through the water at up to
    1 m/s: after every step no fluid particle's centre is inside it (tested in the box's own
    frame). Without the body guard after the water's move, the move carried water into the
    box in 3 of these 180 steps (2 particles at most), the rigid-body stage having kept
    water out of the box's new place only before the water moved."""
    scene = build_preset("floating_box", dx=0.04, density_ratio=0.2, depth=0.8, initial_draft=3.5, t_end=0.8)
    shape = scene.bodies[0].shape
    inside_counts = []

    def watch(info):
        state = info["state"]
        body = state.bodies[0]
        R = rotation_matrix(body.orientation, state.dim)
        local = body.centre0 + (state.x[state.fluid] - body.centre) @ R
        inside_counts.append(int(contains(shape, local, state.dim).sum()))

    summary = run(scene, progress=watch)
    assert summary.status == "complete", summary.error
    assert len(inside_counts) == summary.steps > 100
    assert max(inside_counts) == 0, f"water inside the box after {sum(c > 0 for c in inside_counts)} steps"


@pytest.mark.parametrize("friction", [0.0, 0.5])
def test_a_box_sliding_on_the_floor_stops_as_coulomb_friction_says(friction):
    """A box on the floor in air, started at 1 m/s along it: with contact_friction mu it
    slows at mu g and stops after v^2 / (2 mu g) (0.102 m for mu 0.5), within 5%; without
    friction it keeps its speed within 1%."""
    v0 = 1.0
    body = {
        "name": "box",
        "shape": {"kind": "box", "lo": [0.3, 0.0], "hi": [0.5, 0.1]},
        "density": 800.0,
        "velocity": [v0, 0.0],
        "contact_friction": friction,
    }
    summary = run(_air_scene(2, body, t_end=0.3))
    assert summary.status == "complete", summary.error
    h = summary.history
    slid = h["bodies/box/displacement"][-1, 0]
    speed = h["bodies/box/velocity"][-1, 0]
    if friction == 0.0:
        assert abs(speed - v0) < 0.01 * v0, speed
    else:
        assert abs(slid - v0**2 / (2 * friction * G)) < 0.05 * v0**2 / (2 * friction * G), slid
        assert speed == 0.0
    assert np.abs(h["bodies/box/displacement"][:, 2]).max() < 0.25 * 0.02  # it stays on the floor


@pytest.mark.parametrize("dim", [2, 3])
def test_the_store_gives_the_centre_the_moment_is_taken_about(tmp_path, dim):
    """The moment is about the body's centre of mass as it moves; the store's root attribute
    `bodies` gives that centre at t = 0 (x, y, z), so that a user can move the moment to a
    bearing line: here a brick whose particles' centroid is its box's centre."""
    import zarr

    span = (
        {"lo": [0.2, 1.4], "hi": [0.4, 1.46]}
        if dim == 2
        else {"lo": [0.2, 0.24, 1.4], "hi": [0.4, 0.36, 1.46]}
    )
    body = {"name": "brick", "shape": {"kind": "box", **span}, "density": 700.0}
    run(_air_scene(dim, body, t_end=0.004), out=tmp_path)
    attrs = zarr.open_group(tmp_path / "results.zarr", mode="r").attrs["bodies"]["brick"]
    expected = [0.3, 0.0, 1.43] if dim == 2 else [0.3, 0.3, 1.43]
    np.testing.assert_allclose(attrs["centre"], expected, atol=1e-9)
    assert attrs["units"]["centre"] == "m"


def test_a_3d_box_sliding_between_side_walls_it_touches_stops_as_coulomb_friction_says():
    """A 3D box on the floor whose ends touch two side walls (as the 3D washout's girder
    touches the channel's), started at 1 m/s along them: friction acts on the floor's load,
    mu g, every step, so it stops after v^2 / (2 mu g) within 5%. Friction taken along the
    deepest contact's normal had picked a side wall (within round-off as deep, pressed by
    nothing) on some steps and let the box slide free on them."""
    v0, friction, t = 1.0, 0.5, 0.06
    body = {
        "name": "box",
        "shape": {"kind": "box", "lo": [0.1, 0.0, 0.0], "hi": [0.3, 0.2, 0.1]},
        "density": 800.0,
        "velocity": [v0, 0.0, 0.0],
        "contact_friction": friction,
    }
    data = _air_scene(3, body, t_end=0.3).model_dump(mode="json")
    data["blocks"][0]["shape"] = {"kind": "box", "lo": [0.4, 0.4, 0.0], "hi": [0.5, 0.5, 0.04]}  # clear of it
    data["walls"] += [
        {"name": "side_a", "shape": {"kind": "box", "lo": [0.0, -t, 0.0], "hi": [0.6 + t, 0.0, 0.3]}},
        {"name": "side_b", "shape": {"kind": "box", "lo": [0.0, 0.2, 0.0], "hi": [0.6 + t, 0.2 + t, 0.3]}},
    ]
    summary = run(load_scene(data))
    assert summary.status == "complete", summary.error
    h = summary.history
    stop = v0**2 / (2 * friction * G)
    slid = h["bodies/box/displacement"][-1, 0]
    assert abs(slid - stop) < 0.05 * stop, slid
    assert h["bodies/box/velocity"][-1, 0] == 0.0
