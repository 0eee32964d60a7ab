"""Warnings given with the estimate (engine/advice.py), the exact measure of shapes they
compare a body's particles with, and the figures `isph run` prints of each body."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import pytest

from engine import build_preset
from engine.advice import setting_warnings
from engine.estimate import estimate
from engine.geometry import shape_measure
from engine.presets import PRESETS, girder_section
from engine.scene import Box, Circle, Polygon, SceneError, load_scene


def test_shape_measures_are_exact():
    assert shape_measure(Box(lo=[0, 0], hi=[2, 3]), 2) == pytest.approx(6.0)
    assert shape_measure(Box(lo=[0, 0, 0], hi=[2, 3, 4]), 3) == pytest.approx(24.0)
    assert shape_measure(Circle(centre=[1, 1], radius=0.5), 2) == pytest.approx(math.pi / 4)
    assert shape_measure(Circle(centre=[1, 1], radius=0.5, span=(0, 2)), 3) == pytest.approx(math.pi / 2)
    # the washout's pi section: a 10 x 0.4 m slab on two 0.8 x 2.1 m webs
    section = Polygon(vertices=girder_section(62.0, 5.0, 10.0, 2.5, 0.4, 0.8))
    assert shape_measure(section, 2) == pytest.approx(10 * 0.4 + 2 * 0.8 * 2.1)
    # clockwise vertices give the same area
    assert shape_measure(Polygon(vertices=section.vertices[::-1]), 2) == pytest.approx(7.36)


def _body_warning(warnings) -> str | None:
    return next((w for w in warnings if w.startswith("bodies[0]")), None)


def test_a_body_its_particles_misrepresent_is_warned_with_its_weight():
    coarse = estimate(build_preset("bridge_washout", dx=1.0, t_end=0.1))
    warning = _body_warning(coarse.warnings)
    assert warning is not None
    # 14 particles of 1 m^2 against the section's 7.36 m^2: 1.90 times its weight at 2500 kg/m^3
    for needle in ("girder", "dx = 1 m", "14 m^2", "7.36 m^2", "+90%", "343 kN/m", "1.90 times", "friction"):
        assert needle in warning, warning
    # a disc at a fine spacing covers its shape within 5%: nothing to say
    assert _body_warning(estimate(build_preset("water_entry", t_end=0.01)).warnings) is None


def test_a_fixed_dt_the_cfl_check_will_stop_is_warned_and_a_safe_one_is_not():
    scene = build_preset("bridge_washout", dx=1.0, t_end=0.1, dt=0.5)
    (warning,) = [w for w in estimate(scene).warnings if w.startswith("numerics.dt")]
    assert "0.5 s" in warning and "leave dt unset" in warning
    safe = build_preset("bridge_washout", dx=1.0, t_end=0.1, dt=1e-3)
    assert not [w for w in estimate(safe).warnings if w.startswith("numerics.dt")]


def test_a_history_that_skips_steps_of_a_scene_with_bodies_is_warned():
    thinned = estimate(build_preset("bridge_washout", dx=1.0, t_end=1.0, history_interval=0.1))
    (warning,) = [w for w in thinned.warnings if "leaves out the steps" in w]
    assert warning.startswith("output.history_interval: one row every 0.1 s") and "unset" in warning
    every_step = estimate(build_preset("bridge_washout", dx=1.0, t_end=1.0))
    assert not [w for w in every_step.warnings if w.startswith("output.history_interval")]


def test_a_history_of_too_few_rows_is_warned():
    sparse = estimate(build_preset("dam_break", dx=0.02, t_end=0.3, history_interval=0.1))
    (warning,) = [w for w in sparse.warnings if w.startswith("output.history_interval")]
    assert "3 history row(s)" in warning and "0.015 s" in warning
    dense = estimate(build_preset("dam_break", dx=0.02, t_end=0.3, history_interval=0.01))
    assert dense.warnings == ()
    assert dense.as_dict()["warnings"] == []


@pytest.mark.parametrize(
    "parameters, field",
    [
        ({"slab": 3.0}, "parameters.slab"),
        ({"web": 6.0}, "parameters.web"),
        ({"slab": -0.1}, "parameters.slab"),
        ({"inflow_velocity": -10.0}, "parameters.inflow_velocity"),
        ({"inflow_velocity": 0.0}, "parameters.inflow_velocity"),
        ({"friction": -1.0}, "parameters.friction"),  # refused by the Bearing model it sets
    ],
)
def test_a_washout_section_or_bore_that_cannot_be_is_refused(parameters, field):
    with pytest.raises(SceneError, match=field):
        build_preset("bridge_washout", **parameters)


def test_isph_run_prints_each_bodys_figures_and_the_store_keeps_its_mass(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "engine.cli", "run", "bridge_washout", "--set", "dx=1", "--set", "t_end=1.6",
         "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    girder = report["bodies"]["girder"]
    assert girder["motion"] == "bearing" and girder["peak_force_x"] > 0
    assert girder["impact_time"] < girder["impact_end"] <= 1.6 + 1e-9
    assert "warning: bodies[0] (girder)" in proc.stderr
    assert "girder: streamwise force peak" in proc.stderr and "bearings" in proc.stderr
    # the girder's 14 particles weigh 1.90 times its shape: the verdict says what the shape's weight gives
    assert "against the shape's weight (the run's is 1.90 times it)" in proc.stderr
    assert "run quality: bulk density error" in proc.stderr
    # what it took against the estimate printed before it, in time and memory
    took = re.search(r"cost: (\S+) s \(estimate (\S+) s, (\S+) times it\), peak memory (\d+) MB", proc.stderr)
    estimated = re.search(r"estimate: .* about (\S+) s and (\d+) MB", proc.stderr)
    assert took and estimated, proc.stderr
    assert float(took[1]) == pytest.approx(report["wall_seconds"], rel=6e-3, abs=2e-3)  # to 3 digits
    assert float(took[3]) == pytest.approx(float(took[1]) / float(took[2]), rel=0.02)
    assert int(took[4]) == round(report["peak_memory_bytes"] / 1e6) > 50

    from engine.results import open_store

    root = open_store(out)
    assert root.attrs["peak_memory_bytes"] == report["peak_memory_bytes"]
    density = root["diagnostics/density_error"][1:]
    assert report["quality"]["density_error_max"] == density.max() and report["quality"]["rows"] > 10
    masses = root.attrs["bodies"]["girder"]
    assert masses["mass"] == pytest.approx(14 * 2500.0)  # 14 particles of 1 m^2
    assert masses["shape_mass"] == pytest.approx(7.36 * 2500.0)
    assert masses["units"] == {"mass": "kg/m", "measure": "m^2", "centre": "m", "seat": "m"}
    assert len(masses["centre"]) == 3 and masses["centre"][1] == 0.0  # x, y, z; y = 0 in 2D
    # the girder's underside, the soffit at its default 5 m, below its centre of mass
    assert masses["seat"] == pytest.approx(5.0) and masses["centre"][2] > masses["seat"]


class _Store(dict):
    """What run_quality reads of a results store: arrays by path, and the root's attributes."""

    def __init__(self, arrays: dict, scene: dict) -> None:
        super().__init__(time=arrays.pop("time"), diagnostics=arrays)
        self.attrs = {"scene": json.dumps(scene)}


def test_run_quality_counts_what_the_numerics_missed():
    import numpy as np

    from engine.run_quality import describe, run_quality

    rows = {
        "time": np.array([0.0, 0.1, 0.2, 0.3, 0.4]),
        "density_error": np.array([0.5, 0.01, 0.03, 0.02, 0.2]),  # the first row (the lattice) left out
        "density_error_median": np.array([0.4, 0.001, 0.004, 0.002, 0.003]),
        "ppe_residual": np.array([0.0, 1e-8, 3e-7, 1e-7, 2e-7]),
        "escaped": np.array([0.0, 0.0, 1.0, 1.0, 4.0]),  # a counter
        "retries": np.array([0.0, 1.0, 0.0, 2.0, 0.0]),  # per step
        "wall_corrections": np.array([0.0, 3.0, 0.0, 0.0, 1.0]),
    }
    quality = run_quality(_Store(rows, {"numerics": {"ppe_rtol": 1e-7}}))
    assert quality == {
        "rows": 5,
        "bulk_density_error": pytest.approx(0.0025),
        "bulk_density_error_max": 0.004,
        "density_error_max": 0.2,
        "ppe_rows_above_tolerance": 2,
        "escaped": 4,
        "retries": 3,
        "wall_corrections": 4,
    }
    line = describe(quality)
    assert "bulk density error 0.25% (at most 0.40%)" in line and "missed its tolerance on 2 row(s)" in line
    assert "4 particle(s) left as spray" in line and "3 step(s) retried" in line
    assert "not an error bar on the figures" in line and "WARNING" not in line
    # a pocket of water squeezed to 2.5 rho0 (a user review: 149%, under a bulk line of 1.19%)
    squeezed = describe(quality | {"density_error_max": 1.49})
    assert squeezed.startswith("run quality: WARNING: the density error reached 149%")


def test_bearing_utilisation_is_the_release_criterions_demand_over_capacity():
    import numpy as np

    from engine.body_figures import bearing_utilisation

    bearing = {"friction": 0.5, "shear_capacity": 10.0, "uplift_capacity": 0.0}
    # W = 100: capacity 0.5 max(100 - F_z, 0) + 10; at F = (50, 0, 20) exactly 50 (1.0)
    force = np.array([[10.0, 0.0, 0.0], [50.0, 0.0, 20.0], [-30.0, 0.0, 100.0]])
    assert bearing_utilisation(force[:2], 100.0, bearing, ("x", "z")) == pytest.approx(1.0)
    # lifted off (W - F_z = 0): only the shear capacity holds, 30 of 10
    assert bearing_utilisation(force, 100.0, bearing, ("x", "z")) == pytest.approx(3.0)
    # 3D: the horizontal force is |(F_x, F_y)|
    assert bearing_utilisation(
        np.array([[30.0, 40.0, 0.0]]), 100.0, bearing, ("x", "y", "z")
    ) == pytest.approx(50.0 / 60.0)
    assert bearing_utilisation(np.zeros((0, 3)), 100.0, bearing, ("x", "z")) is None


# --- values that are valid but likely mistyped or unintended (setting_warnings) ------


def _washout(edit=None, **params) -> list[str]:
    """The setting warnings of the coarse 2D washout (dx = 1 m), edited as plain data."""
    data = build_preset("bridge_washout", dx=1.0, **params).model_dump(mode="json")
    if edit is not None:
        edit(data)
    return setting_warnings(load_scene(data))


def _set(*path_and_value):
    *path, key, value = path_and_value

    def edit(data):
        target = data
        for part in path:
            target = target[part]
        target[key] = value

    return edit


@pytest.mark.parametrize(
    "scene",
    [pytest.param((name, {}), id=name) for name in PRESETS]
    + [
        pytest.param(("bridge_washout", {"dim": 3, "dx": 0.5}), id="bridge_washout-3d-dx0.5"),
        pytest.param(("bridge_washout", {"girder": "fixed"}), id="bridge_washout-fixed"),
        pytest.param(("bridge_washout", {"girder": "free"}), id="bridge_washout-free"),
    ],
)
def test_no_preset_at_its_defaults_gets_a_setting_warning(scene):
    name, params = scene
    assert setting_warnings(build_preset(name, **params)) == []


def test_a_bearing_body_lighter_than_the_water_is_warned_that_it_floats():
    (warning,) = _washout(_set("bodies", 0, "density", 800.0))
    assert warning.startswith("bodies[0] (girder).density: 800 kg/m^3 is below the fluid's rho0 = 1000")
    assert "floats" in warning
    assert _washout(_set("bodies", 0, "density", 1000.0)) == []


def test_a_density_in_the_wrong_units_is_warned():
    warnings = _washout(_set("bodies", 0, "density", 2.5))  # t/m^3
    assert len(warnings) == 2 and "floats" in warnings[0]
    assert warnings[1] == (
        "bodies[0] (girder).density: 2.5 kg/m^3 is below 100 kg/m^3: did you give t/m^3 or g/cm^3? "
        "densities are kg/m^3 (water 1000, concrete about 2400)"
    )
    (warning,) = _washout(_set("fluid", "rho0", 1.0))  # g/cm^3 (the girder is heavier still)
    assert warning.startswith("fluid.rho0: 1 kg/m^3 is below 100 kg/m^3: did you give t/m^3")
    # a free body lighter than the water floats, as the floating box is meant to: no warning
    floating = build_preset("floating_box", density_ratio=0.2)
    assert setting_warnings(floating) == []


def test_a_gravity_off_by_more_than_two_percent_is_warned():
    (warning,) = _washout(_set("effects", 0, "g", 9.0))
    assert warning == (
        "effects[0] (gravity).g: 9 m/s^2 differs from the standard 9.81 m/s^2 by 8%; g is in m/s^2, "
        "check the value"
    )
    assert "by 100%" in _washout(_set("effects", 0, "g", 0.0))[0]
    assert _washout(_set("effects", 0, "g", 9.7)) == []  # 1.1%


def test_a_bearing_friction_above_one_and_a_half_is_warned():
    (warning,) = _washout(friction=2.0)
    assert warning.startswith("bodies[0] (girder).bearing.friction: 2 is unusual for a friction coefficient")
    assert "0.1-0.7" in warning
    assert _washout(friction=1.5) == []


def test_a_bearing_body_with_no_wall_under_it_is_warned():
    def lower_pier(by):
        def edit(data):
            data["probes"] = []  # the cap's underside probe would be in the lowered cap
            pier = next(w for w in data["walls"] if w["name"] == "pier")["shape"]
            pier["lo"][1] -= by
            pier["hi"][1] -= by

        return edit

    (warning,) = _washout(lower_pier(2.0))  # 2 m below the soffit, more than 1.5 dx
    assert warning.startswith(
        "bodies[0] (girder): motion 'bearing' with no wall within 1.5 dx (1.5 m) below its lowest point "
        "(z = 5 m)"
    ), warning
    assert "mid-air" in warning
    assert _washout(lower_pier(1.0)) == []
    # a wall that only touches the girder's horizontal extent (x 62-72 m) does not hold it
    assert len(_washout(_set("walls", 2, "shape", "lo", 0, 72.0))) == 1
    # nor does a girder that is fixed need one
    assert _washout(lower_pier(2.0), girder="fixed") == []


def test_an_inflow_without_a_water_level_above_its_water_is_warned():
    (warning,) = _washout(_set("effects", 3, "water_level", None))
    assert warning == (
        "effects[3] (inflow).water_level: not given, so the injected water reaches the zone's top, "
        "z = 8 m, 2 m above the top of blocks[0] (reservoir) at z = 6 m, and the bore's depth follows it; "
        "give water_level (m) or check the zone's top"
    )

    def level_with_zone_top_within_dx(data):
        data["effects"][3]["water_level"] = None
        data["effects"][3]["zone"]["hi"][1] = 6.5

    assert _washout(level_with_zone_top_within_dx) == []


def test_an_inflow_faster_or_slower_than_its_blocks_water_is_warned():
    (warning,) = _washout(_set("blocks", 0, "velocity", [9.0, 0.0]))
    assert warning.startswith(
        "effects[3] (inflow).velocity: [10.0, 0.0] m/s differs from the initial velocity [9.0, 0.0] m/s "
        "of blocks[0] (reservoir)"
    ), warning
    assert "more than 5%" in warning
    assert len(_washout(_set("blocks", 0, "velocity", None))) == 1  # at rest
    assert _washout(_set("blocks", 0, "velocity", [9.8, 0.0])) == []  # 2%


def test_setting_warnings_are_given_with_the_estimate():
    scene = build_preset("bridge_washout", dx=1.0, t_end=0.1, friction=2.0)
    assert any(w.startswith("bodies[0] (girder).bearing.friction") for w in estimate(scene).warnings)


def test_a_run_that_ended_early_gives_no_verdict_on_bearings_that_had_held():
    from engine.body_figures import describe, empty_figures

    row = empty_figures("bearing", ("x", "z")) | {
        "peak_force_x": 2e3,
        "smoothed_peak_force_x": 1e3,
        "impact_time": 1.11,
        "impact_end": 1.24,
        "impact_mean_force_x": 1.5e3,
        "bearing_utilisation": 0.01,
        "final_displacement": {"x": 0.0, "z": 0.0},
        "final_speed": 0.0,
    }
    stopped = describe("girder", row, 2, t_end=1.24, complete=False)
    assert "no verdict" in stopped and "bearings held" not in stopped
    assert "bearings held through 0.13 s of impact" in describe("girder", row, 2, t_end=1.24)


def test_bearings_that_held_while_their_load_still_rose_are_said_to_need_a_longer_run():
    from engine.body_figures import describe, empty_figures

    row = empty_figures("bearing", ("x", "z")) | {
        "peak_force_x": 9e4,
        "smoothed_peak_force_x": 8e4,
        "impact_time": 2.0,
        "impact_end": 3.0,
        "impact_mean_force_x": 6e4,
        "bearing_utilisation": 0.7,
        "final_displacement": {"x": 0.0, "z": 0.0},
        "final_speed": 0.0,
    }
    rising = describe("girder", row | {"bearing_utilisation_time": 2.98}, 2, t_end=3.0)
    assert "still rising at the end of the run" in rising
    settled = describe("girder", row | {"bearing_utilisation_time": 2.3}, 2, t_end=3.0)
    assert "still rising" not in settled and "bearings held through 1.00 s of impact" in settled


def test_a_body_still_moving_is_told_to_run_longer_only_when_the_run_completed():
    from engine.body_figures import describe, empty_figures

    row = empty_figures("bearing", ("x", "z")) | {
        "peak_force_x": 9e4,
        "release_time": 1.6,
        "unseated_time": 3.26,
        "final_displacement": {"x": 23.2, "z": -4.9},
        "final_speed": 9.0,
    }
    complete = describe("girder", row, 2, t_end=6.0)
    assert "it fell off its seat at t = 3.26 s" in complete and "(run longer)" in complete
    # a run that failed (the girder carried to the domain's edge): its error says what to change
    failed = describe("girder", row, 2, t_end=6.0, complete=False)
    assert "still moving at 9.00 m/s when the run ended early" in failed and "run longer" not in failed


def test_the_girder_is_unseated_when_its_centre_drops_more_than_a_spacing():
    import numpy as np

    from engine.body_figures import unseated_time

    time = np.array([1.0, 1.1, 1.2, 1.3])
    assert unseated_time(time, np.array([0.0, 0.002, -0.001, 0.3]), dx=0.5) is None  # slid, rocked
    assert unseated_time(time, np.array([0.0, 0.2, 0.6, 1.5]), dx=0.5) == 1.2
    assert unseated_time(time[:0], np.zeros(0), dx=0.5) is None


def _bearing_row(**figures):
    from engine.body_figures import empty_figures

    return (
        empty_figures("bearing", ("x", "z"))
        | {
            "peak_force_x": 2e5,
            "smoothed_peak_force_x": 9e4,
            "impact_time": 1.47,
            "impact_end": 3.0,
            "impact_mean_force_x": 5e4,
            "bearing_utilisation": 0.43,
            "bearing_utilisation_time": 2.0,
            "final_displacement": {"x": 0.0, "z": 0.0},
            "final_speed": 0.0,
        }
        | figures
    )


def test_a_bearing_verdict_on_a_body_whose_weight_is_off_says_what_its_shapes_weight_gives():
    from engine.body_figures import describe

    held = _bearing_row()
    check = {"weight_ratio": 1.9, "utilisation": 0.84, "crossing_time": None}
    line = describe("girder", held | {"shape_weight": check}, 2, t_end=3.0)
    assert (
        "at most 43% of their sliding capacity; against the shape's weight (the run's is 1.90 times it), "
        "at most 84% of their capacity against sliding or lifting, whichever came nearer" in line
    )
    crossed = describe(
        "girder", held | {"shape_weight": check | {"utilisation": 1.2, "crossing_time": 1.6}}, 2, t_end=3.0
    )
    assert "bearings held" in crossed and "they would have given way at t = 1.600 s" in crossed
    gave_way = held | {"release_time": 1.667, "release_force_x": 1.23e5, "bearing_utilisation": 0.99}
    lighter = {"weight_ratio": 0.94, "utilisation": 0.95, "crossing_time": None}
    line = describe("girder", gave_way | {"shape_weight": lighter}, 2, t_end=3.0)
    assert "bearings gave way at t = 1.667 s" in line
    assert (
        "the water's load on a girder that stays put is at least that (a run with it fixed gives it)" in line
    )
    assert (
        "they would still have held up to the release (at most 95% of their capacity against sliding or "
        "lifting, whichever came nearer); this run cannot say" in line
    )
    # a body within 5% of its shape's weight has no check, and the line is as before
    assert "shape's weight" not in describe("girder", held, 2, t_end=3.0)


def test_a_marginal_held_verdict_says_that_dx_moves_the_settled_force_more():
    from engine.body_figures import describe

    line = describe("girder", _bearing_row(bearing_utilisation=0.95), 2, t_end=3.0)
    assert "a marginal verdict" in line and "a change of dx moves it by more" in line


def test_the_shape_weight_check_recomputes_the_bearings_shares_with_the_shapes_weight(tmp_path):
    import numpy as np

    from engine import run
    from engine.body_figures import (
        bearing_shares,
        body_figures,
        rows_stood,
        settled_bearing_force,
    )
    from engine.results import open_store, written_time

    # at dx 1 m the washout's girder weighs 1.90 times its shape's; the bore reaches it at 1.47 s
    scene = build_preset("bridge_washout", dx=1.0, girder="bearing", t_end=2.0)
    run(scene, out=tmp_path / "run", threads=1)
    root = open_store(tmp_path / "run")
    attrs = root.attrs["bodies"]["girder"]
    check = body_figures(root)["girder"]["shape_weight"]
    assert check["weight_ratio"] == pytest.approx(attrs["mass"] / attrs["shape_mass"])
    assert check["weight_ratio"] == pytest.approx(1.90, abs=0.01)
    t = written_time(root)
    force = np.asarray(root["bodies/girder/force"][: t.size])
    released = np.flatnonzero(np.asarray(root["bodies/girder/released"][: t.size]) == 1.0)
    stood = rows_stood(released, t.size)
    bearing = json.loads(root.attrs["scene"])["bodies"][0]["bearing"]
    settled = settled_bearing_force(t[:stood], force[:stood], bearing)
    shares = bearing_shares(settled[1:stood], attrs["shape_mass"] * 9.81, bearing, ("x", "z"))
    assert check["utilisation"] == pytest.approx(float(shares.max()))
    # a lighter girder's bearings carry a larger share of their capacity than the run's
    assert check["utilisation"] > body_figures(root)["girder"]["bearing_utilisation"]
    fixed = build_preset("bridge_washout", dx=1.0, girder="fixed", t_end=0.1)
    run(fixed, out=tmp_path / "fixed", threads=1)
    assert body_figures(open_store(tmp_path / "fixed"))["girder"]["shape_weight"] is None


def test_a_bearing_body_whose_centre_is_not_over_its_supports_is_warned():
    """The bearings' criterion has the force, its moment and the weight, not the walls under
    the body, so a girder seated on one pier, its centre beyond it, would be held as on two:
    warned."""
    # 2D: the cap beam (x 61.5-72.5 m) cut back to x 68-72.5 m leaves the centre (x = 67 m) off it
    (warning,) = _washout(_set("walls", 2, "shape", "lo", 0, 68.0))
    assert warning.startswith("bodies[0] (girder): its centre (plan 67 m) lies outside the walls it rests on")
    assert "(68-72 m in x)" in warning and "it would tip" in warning, warning
    assert _washout(_set("walls", 2, "shape", "lo", 0, 66.0)) == []

    # 3D: one end pier of the two (pier_a, y 0-1 m) under a 12.2 m span
    data = build_preset("bridge_washout", dim=3, dx=1.0).model_dump(mode="json")
    assert setting_warnings(load_scene(data)) == []
    data["walls"] = [w for w in data["walls"] if w["name"] != "pier_b"]
    (warning,) = setting_warnings(load_scene(data))
    assert warning.startswith("bodies[0] (girder): its centre (plan 67, 6.1 m) lies outside the walls"), (
        warning
    )
    assert "(62-72 m and 0-1 m in x, y)" in warning, warning


def test_plan_centre_is_the_sections_centroid():
    from engine.advice import plan_centre
    from engine.scene import Polygon

    # an L whose centroid is not its bounds' middle: 2x1 at the bottom, 1x1 above on the left
    shape = Polygon(vertices=[[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], span=(0.0, 4.0))
    assert plan_centre(shape, 3) == pytest.approx([5.0 / 6.0, 2.0])
    assert plan_centre(Polygon(vertices=shape.vertices), 2) == pytest.approx([5.0 / 6.0])


def test_a_fixed_dt_above_the_viscous_limit_is_warned_of_before_the_run():
    """nu = 0.03 m^2/s at the dam break's default dx puts viscous diffusion's limit
    0.125 h^2/nu at 3.75e-4 s: a fixed dt of 1e-3 s ran away and stopped at step 125 as a
    CFL violation (a user review), with no word of it before; the default viscosity's limit
    is far above any dt the CFL rule allows, so no warning there."""
    from engine import build_preset, load_scene
    from engine.estimate import estimate

    data = build_preset("dam_break", dt=0.001).model_dump()
    assert not any("viscosity effect" in w for w in estimate(load_scene(data)).warnings)
    next(e for e in data["effects"] if e["kind"] == "viscosity")["nu"] = 0.03
    warned = [w for w in estimate(load_scene(data)).warnings if "viscosity effect" in w]
    assert len(warned) == 1 and warned[0].startswith("numerics.dt: the fixed dt = 0.001 s")
    assert "stability limit 0.000375 s" in warned[0]


def test_numerics_the_suites_do_not_cover_are_warned_of():
    """A pressure gradient other than the corrected one (still water runs), a cfl above 0.5
    (most steps retried), a free-surface threshold far from 0.9 and a free body lighter than
    0.2 rho0 (a user review of hard cases); the defaults and the suite's light body are not."""
    from engine import build_preset, load_scene

    def warned(preset, numerics=None, **parameters):
        data = build_preset(preset, **parameters).model_dump()
        data["numerics"].update(numerics or {})
        return [w for w in estimate(load_scene(data)).warnings]

    assert warned("hydrostatic_tank") == [] and warned("floating_box", density_ratio=0.2) == []
    (gradient,) = warned("hydrostatic_tank", {"pressure_gradient": "symmetric"})
    assert gradient.startswith("numerics.pressure_gradient: 'symmetric' is kept for the energy studies")
    (cfl,) = warned("dam_break", cfl=1.0)
    assert cfl.startswith("numerics.cfl: 1 is above 0.5")
    (threshold,) = warned("dam_break", {"free_surface_threshold": 0.5})
    assert threshold.startswith("numerics.free_surface_threshold: 0.5 is far from 0.9")
    (light,) = [w for w in warned("floating_box", density_ratio=0.05) if "stability suite" in w]
    assert light.startswith("bodies[0] (box).density: 50 kg/m^3 is below 0.2 rho0")
