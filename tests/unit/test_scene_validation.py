"""Invalid scenes are refused before any work, with messages that name the field."""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from engine.geometry import build_particles
from engine.presets import PRESETS, build_preset, case_parameters, inapplicable
from engine.run import run
from engine.scene import Scene, SceneError, load_scene

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def base() -> dict:
    """A valid 2D scene as plain data (the hydrostatic tank, coarse)."""
    return build_preset("hydrostatic_tank", dx=0.05).model_dump(mode="json")


def _edit(base: dict, fn) -> dict:
    data = copy.deepcopy(base)
    fn(data)
    return data


def _refused(data: dict) -> str:
    with pytest.raises(SceneError) as info:
        load_scene(data)
    return str(info.value)


def test_base_scene_is_valid(base):
    scene = load_scene(base)
    assert isinstance(scene, Scene)
    particles = build_particles(scene)
    assert (particles.kind == 0).sum() == 8 * 12  # 0.4 x 0.6 m of water at dx = 0.05


@pytest.mark.parametrize("dx", [0.0, -0.01])
def test_non_positive_dx(base, dx):
    msg = _refused(_edit(base, lambda d: d["numerics"].__setitem__("dx", dx)))
    assert "numerics.dx" in msg
    with pytest.raises(SceneError, match=r"parameters\.dx"):
        build_preset("dam_break", dx=dx)
    with pytest.raises(SceneError, match=r"parameters\.dx"):
        build_preset("dam_break", dx=str(dx))


@pytest.mark.parametrize("t_end", [0.0, -1.0])
def test_non_positive_t_end(base, t_end):
    msg = _refused(_edit(base, lambda d: d.__setitem__("t_end", t_end)))
    assert msg.startswith("t_end")
    with pytest.raises(SceneError, match="t_end"):
        build_preset("hydrostatic_tank", t_end=t_end)


@pytest.mark.parametrize("rtol", [0.0, 2.225073858507203e-309, 1e-16])
def test_ppe_rtol_below_round_off_refused(base, rtol):
    """A tolerance CG cannot reach in float64 is refused before any work (the service's
    fuzzer once sent 2.2e-309, whose 1/rtol overflowed the estimate to null)."""
    msg = _refused(_edit(base, lambda d: d["numerics"].__setitem__("ppe_rtol", rtol)))
    assert "numerics.ppe_rtol" in msg


def test_block_outside_domain(base):
    def move(d):
        d["blocks"][0]["shape"]["hi"] = [5.0, 0.6]

    msg = _refused(_edit(base, move))
    assert "blocks[0]" in msg and "outside the domain" in msg and "axis 0" in msg


def test_wall_outside_domain(base):
    def move(d):
        d["walls"][1]["shape"]["lo"] = [-3.0, 0.0]

    msg = _refused(_edit(base, move))
    assert "walls[1]" in msg and "left" in msg


def test_probe_outside_domain(base):
    msg = _refused(_edit(base, lambda d: d["probes"][0].__setitem__("x", [0.2, 7.0])))
    assert "probes[0]" in msg


def test_block_overlapping_wall(base):
    def widen(d):
        d["blocks"][0]["shape"]["hi"] = [0.45, 0.6]  # into the right wall (x >= 0.4)

    scene = load_scene(_edit(base, widen))  # a valid model: the clash is found when filling
    with pytest.raises(SceneError) as info:
        build_particles(scene)
    msg = str(info.value)
    assert "blocks[0]" in msg and "water" in msg
    assert "'right'" in msg and "overlaps" in msg
    # run() refuses it before creating any output
    with pytest.raises(SceneError, match=r"blocks\[0\]"):
        run(scene, max_steps=1)


def test_block_without_particles(base):
    def shrink(d):
        d["blocks"][0]["shape"]["lo"] = [0.2, 0.2]
        d["blocks"][0]["shape"]["hi"] = [0.21, 0.21]

    with pytest.raises(SceneError, match=r"blocks\[0\].*holds no particle"):
        build_particles(load_scene(_edit(base, shrink)))


@pytest.mark.parametrize(
    "where,edit",
    [
        ("numerics.dx", lambda d: d["numerics"].__setitem__("dx", math.nan)),
        ("t_end", lambda d: d.__setitem__("t_end", math.inf)),
        ("blocks.0.shape", lambda d: d["blocks"][0]["shape"].__setitem__("lo", [math.nan, 0.0])),
        ("effects.0", lambda d: d["effects"][0].__setitem__("g", math.nan)),
        ("fluid.rho0", lambda d: d["fluid"].__setitem__("rho0", math.nan)),
    ],
)
def test_nan_and_inf_refused(base, where, edit):
    msg = _refused(_edit(base, edit))
    assert msg.startswith(where), msg
    assert "finite" in msg


@pytest.mark.parametrize("value", [math.nan, math.inf, "nan", "inf"])
def test_nan_preset_parameter_refused(value):
    with pytest.raises(SceneError, match=r"parameters\.t_end"):
        build_preset("hydrostatic_tank", t_end=value)
    with pytest.raises(SceneError, match=r"parameters\.dx"):
        build_preset("hydrostatic_tank", dx=value)


def test_unknown_effect_kind(base):
    msg = _refused(_edit(base, lambda d: d["effects"].append({"kind": "magic"})))
    assert msg.startswith("effects")
    assert "magic" in msg


def test_duplicate_effect(base):
    msg = _refused(_edit(base, lambda d: d["effects"].append({"kind": "gravity", "g": 1.0})))
    assert msg.startswith("effects") and "gravity" in msg


def test_unknown_field_refused(base):
    msg = _refused(_edit(base, lambda d: d["numerics"].__setitem__("dxx", 0.1)))
    assert "numerics.dxx" in msg


def test_wrong_dimension_vectors(base):
    msg = _refused(_edit(base, lambda d: d["blocks"][0].__setitem__("velocity", [1.0, 0.0, 0.0])))
    assert "blocks[0].velocity" in msg
    msg = _refused(_edit(base, lambda d: d["gauges"][0].__setitem__("x", [0.1, 0.1])))
    assert "gauges[0].x" in msg


def test_unknown_kernel(base):
    msg = _refused(_edit(base, lambda d: d["numerics"].__setitem__("kernel", "gaussian")))
    assert msg.startswith("numerics.kernel") and "gaussian" in msg


def test_no_blocks(base):
    msg = _refused(_edit(base, lambda d: d.__setitem__("blocks", [])))
    assert msg.startswith("blocks")


def test_unknown_preset():
    with pytest.raises(SceneError) as info:
        build_preset("tsunami_everywhere")
    msg = str(info.value)
    assert msg.startswith("preset") and "tsunami_everywhere" in msg
    for name in PRESETS:
        assert name in msg


@pytest.mark.parametrize("name", ["bogus", "DX", "h_factor"])
def test_unknown_preset_parameter(name):
    with pytest.raises(SceneError) as info:
        build_preset("dam_break", **{name: "1"})
    assert str(info.value).startswith(f"parameters.{name}:")


@pytest.mark.parametrize(
    "preset,given,name,shapes",
    [
        ("dam_break", {"span": "0.3"}, "span", "3D"),  # the default dim is 2
        ("bridge_washout", {"dim": 2, "pier_thickness": 2.0}, "pier_thickness", "3D"),
        ("bridge_washout", {"dim": "3", "pier_cap": 1.0, "dx": 1.0}, "pier_cap", "2D"),
        ("bridge_washout", {"span": 4.0, "pier_cap": 1.0}, "span", "3D"),
    ],
)
def test_a_parameter_for_the_other_dimension_is_refused(preset, given, name, shapes):
    """A 3D span given to a 2D section used to be accepted and ignored: the user believed
    the run had the span asked for."""
    with pytest.raises(SceneError) as info:
        build_preset(preset, **given)
    msg = str(info.value)
    assert msg.startswith(f"parameters.{name}: shapes only the {shapes} scenes"), msg
    assert f"leave {name} out" in msg


def test_parameters_of_the_chosen_dimension_are_accepted_and_used():
    scene = build_preset("bridge_washout", dim=3, dx=1.0, span=4.0, pier_thickness=1.0, t_end=0.1)
    assert scene.domain.hi[1] - scene.domain.lo[1] > 4.0  # the side walls stand outside the span
    assert build_preset("dam_break", dim="3", span="0.073", dx=0.146 / 4).dim == 3
    assert inapplicable("bridge_washout", {"dim": 3, "span": 4.0, "pier_cap": 1.0}) == ["pier_cap"]
    assert inapplicable("taylor_green", {"dx": 0.1}) == []  # no dim parameter at all


def test_a_sweep_over_dim_leaves_out_the_common_parameters_of_the_other_dimension():
    common = {"dx": 1.0, "span": 4.0}
    assert case_parameters("bridge_washout", common, {"dim": 2}) == ({"dx": 1.0, "dim": 2}, ["span"])
    assert case_parameters("bridge_washout", common, {"dim": 3}) == (common | {"dim": 3}, [])
    # A case that does not set dim keeps everything, to be refused as one run would be.
    assert case_parameters("bridge_washout", common, {"friction": 0.3}) == (common | {"friction": 0.3}, [])
    # A case's own misplaced value is not dropped either.
    assert case_parameters("bridge_washout", {}, {"dim": 2, "span": 4.0})[1] == []


@pytest.mark.parametrize(
    "preset,name,value",
    [
        ("dam_break", "dx", "abc"),
        ("dam_break", "shifting", "maybe"),
        ("hydrostatic_tank", "dim", "two"),
        ("hydrostatic_tank", "dim", "2.5"),
        ("hydrostatic_tank", "t_end", "soon"),
        ("taylor_green", "reynolds", "1e2x"),
    ],
)
def test_bad_string_value_for_preset_parameter(preset, name, value):
    with pytest.raises(SceneError) as info:
        build_preset(preset, **{name: value})
    msg = str(info.value)
    assert msg.startswith(f"parameters.{name}:"), msg
    assert repr(value) in msg


@pytest.mark.parametrize(
    "preset,name,value",
    [
        ("dam_break", "dx", [0.01]),
        ("hydrostatic_tank", "width", {"a": 1}),
        ("hydrostatic_tank", "depth", None),
        ("dam_break", "dx", "none"),
    ],
)
def test_bad_non_string_value_for_preset_parameter(preset, name, value):
    """Values that are not strings (Python callers, JSON) get the same treatment:
    a SceneError naming the parameter, not a TypeError or an anonymous message."""
    with pytest.raises(SceneError) as info:
        build_preset(preset, **{name: value})
    assert str(info.value).startswith(f"parameters.{name}:"), str(info.value)


def test_string_parameters_are_converted():
    scene = build_preset("dam_break", dx="0.02", shifting="false", dim="2", t_end="0.5", cfl="0.2")
    assert scene.numerics.dx == 0.02
    assert scene.t_end == 0.5
    assert scene.numerics.cfl == 0.2
    assert [e.kind for e in scene.effects] == ["gravity", "viscosity"]


def test_refused_dict_scene_in_run(base):
    with pytest.raises(SceneError, match="t_end"):
        run(_edit(base, lambda d: d.__setitem__("t_end", -2.0)), max_steps=1)


# --- the command line ------------------------------------------------------------


def _isph(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "engine.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=60,
    )


def _assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ")
    for needle in needles:
        assert needle in lines[0]


def test_cli_invalid_scene_file(tmp_path, base):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_edit(base, lambda d: d.__setitem__("t_end", -1.0))))
    out = str(tmp_path / "out")
    proc = _isph("run", "--scene", str(bad), "--out", out, "--quiet", cwd=tmp_path)
    _assert_one_line_error(proc, "t_end")
    assert not (tmp_path / "out" / "results.zarr").exists()


def test_cli_invalid_preset_parameter(tmp_path):
    proc = _isph("scene", "dam_break", "--set", "dx=-1", cwd=tmp_path)
    _assert_one_line_error(proc, "parameters.dx")
    assert proc.stdout == ""


def test_cli_threads_below_one_refused(tmp_path):
    proc = _isph(
        "run", "dam_break", "--threads", "0", "--out", str(tmp_path / "out"), "--quiet", cwd=tmp_path
    )
    _assert_one_line_error(proc, "--threads", "at least 1")
    assert not (tmp_path / "out").exists()


def test_cli_overlap_found_at_run_time(tmp_path, base):
    """A scene that only fails when filled (block in a wall): still one line on
    stderr, even with the progress bar on (no --quiet)."""
    bad = tmp_path / "overlap.json"
    data = _edit(base, lambda d: d["blocks"][0]["shape"].__setitem__("hi", [0.45, 0.6]))
    bad.write_text(json.dumps(data))
    proc = _isph("run", "--scene", str(bad), "--out", str(tmp_path / "out"), cwd=tmp_path)
    _assert_one_line_error(proc, "blocks[0]", "right")


# --- scenes too large for the machine ----------------------------------------------


def test_cli_dx_too_small_for_the_machine_is_refused_before_allocating(tmp_path):
    """A dx typed far too small (3.4e11 lattice points for the dam break) is refused with one
    line naming numerics.dx, by the estimate and by the run, in well under the 60 s timeout and
    without laying out a point (it would have raised MemoryError with a traceback)."""
    for command in (("estimate", "dam_break"), ("run", "dam_break", "--out", str(tmp_path / "out"))):
        proc = _isph(*command, "--set", "dx=1e-6", cwd=tmp_path)
        _assert_one_line_error(proc, "numerics.dx", "lattice points", "use a larger dx")
    assert not (tmp_path / "out" / "results.zarr").exists()


def test_particles_beyond_the_machines_memory_are_refused_before_the_run(tmp_path, monkeypatch):
    """The run and the estimate refuse particles whose peak memory, even at half the cost
    model's figure, is above the machine's (here made 50 MB), before writing anything."""
    import engine.estimate
    import engine.geometry

    scene = build_preset("dam_break", dx=0.146 / 20)
    monkeypatch.setattr(engine.estimate, "physical_memory_bytes", lambda: 50e6)
    with pytest.raises(
        SceneError, match=r"numerics\.dx: \d+ particles need about .* more than this machine's 0\.05 GB"
    ):
        engine.estimate.estimate(scene)
    with pytest.raises(SceneError, match=r"numerics\.dx: \d+ particles need about"):
        run(scene, out=tmp_path / "out")
    assert not (tmp_path / "out" / "results.zarr").exists()
    # the lattice laid out is the shapes' (1.04e5 points of the domain's 6.47e5), at 75 B a point
    monkeypatch.setattr(engine.geometry, "physical_memory_bytes", lambda: 5e6)
    with pytest.raises(
        SceneError, match=r"numerics\.dx: 0\.00073 m puts 1\.04e\+05 lattice points in the shapes"
    ):
        engine.geometry.build_particles(build_preset("dam_break", dx=0.146 / 200))


def test_a_run_counts_the_particles_its_inflow_adds_against_the_machines_memory(tmp_path, monkeypatch):
    """Memory between what the washout's start needs and what its count at t_end needs (at
    half the cost model's figure, as the check takes it): refused, naming t_end too."""
    import engine.estimate

    scene = build_preset("bridge_washout", dx=0.5, t_end=3.0)
    cost = engine.estimate.estimate(scene)
    figures = engine.estimate.cost_figures()[2]
    start, end = (
        figures.base_bytes + figures.particle_bytes * n for n in (cost.n_particles, cost.n_particles_end)
    )
    monkeypatch.setattr(engine.estimate, "physical_memory_bytes", lambda: 0.25 * (start + end))
    with pytest.raises(SceneError, match=r"\(720 of them from the inflow by t_end\).*or a shorter t_end"):
        run(scene, out=tmp_path / "out")
    assert not (tmp_path / "out" / "results.zarr").exists()


_SQUARE_ON_THE_FLOOR = [[0.1, 0.1], [0.2, 0.1], [0.2, 0.2], [0.1, 0.2]]


@pytest.mark.parametrize(
    ("vertices", "reason"),
    [
        (
            [[0.1, 0.1], [0.2, 0.2], [0.2, 0.1], [0.1, 0.2]],
            r"vertices\[0\]-vertices\[1\] and vertices\[2\]-vertices\[3\] cross",
        ),
        ([[0.1, 0.1], [0.3, 0.1], [0.3, 0.3], [0.2, 0.1], [0.1, 0.3]], r"cross or touch"),
        ([[0.1, 0.1], [0.2, 0.1], [0.2, 0.1], [0.1, 0.2]], r"vertices\[1\] and vertices\[2\] coincide"),
        ([[0.1, 0.1], [0.2, 0.1], [0.3, 0.1]], r"collinear"),
    ],
    ids=["bow-tie", "touching", "repeated vertex", "collinear"],
)
def test_a_polygon_that_is_not_simple_is_refused(base, vertices, reason):
    def add_wall(d):
        d["walls"].append({"name": "block", "shape": {"kind": "polygon", "vertices": vertices}})

    msg = _refused(_edit(base, add_wall))
    assert re.search(r"walls\.\d+\.shape\.polygon\.vertices", msg), msg
    assert re.search(reason, msg), msg


def test_a_polygon_closed_by_repeating_its_first_vertex_is_the_same_polygon():
    from engine.scene import Polygon

    closed = Polygon(vertices=_SQUARE_ON_THE_FLOOR + [_SQUARE_ON_THE_FLOOR[0]])
    assert closed.vertices == Polygon(vertices=_SQUARE_ON_THE_FLOOR).vertices
    assert Polygon(vertices=_SQUARE_ON_THE_FLOOR[::-1]).vertices == _SQUARE_ON_THE_FLOOR[::-1]


# --- placements and settings a review found accepted silently ------------------------


@pytest.fixture(scope="module")
def washout() -> dict:
    """The coarse 2D washout as plain data: a girder on bearings, an inflow and an outflow."""
    return build_preset("bridge_washout", dx=1.0).model_dump(mode="json")


def test_a_gauge_outside_the_domain_is_refused(base):
    msg = _refused(_edit(base, lambda d: d["gauges"][0].__setitem__("x", [5.0])))
    assert msg.startswith("gauges[0] (centre).x: x[0] = 5 m lies outside the domain"), msg
    # on the domain's edge is inside
    load_scene(_edit(base, lambda d: d["gauges"][0].__setitem__("x", [d["domain"]["hi"][0]])))


def test_a_3d_gauge_outside_the_domain_across_the_flow_is_refused():
    data = build_preset("hydrostatic_tank", dx=0.1, dim=3).model_dump(mode="json")
    data["gauges"][0]["x"] = [0.2, 2.0]
    assert "gauges[0] (centre).x: x[1] = 2 m lies outside" in _refused(data)


def _second_block(d):
    d["blocks"].append(copy.deepcopy(d["blocks"][0]))


def _second_gauge(d):
    d["gauges"].append({"name": "centre", "x": [0.1]})


@pytest.mark.parametrize(
    "edit, expected",
    [
        (_second_gauge, "gauges[1].name: 'centre' is also the name of gauges[0]"),
        (lambda d: d["probes"][2].__setitem__("name", d["probes"][0]["name"]), "probes[2].name: 'z=0.060'"),
        (
            lambda d: d["walls"][2].__setitem__("name", "left"),
            "walls[2].name: 'left' is also the name of walls[1]",
        ),
        (_second_block, "blocks[1].name: 'water' is also the name of blocks[0]"),
    ],
    ids=["gauges", "probes", "walls", "blocks"],
)
def test_duplicate_names_within_a_list_are_refused(base, edit, expected):
    msg = _refused(_edit(base, edit))
    assert msg.startswith(expected), msg


def test_duplicate_body_names_are_refused_and_names_in_different_lists_may_repeat(washout):
    def second_girder(d):
        d["bodies"].append(copy.deepcopy(d["bodies"][0]))

    msg = _refused(_edit(washout, second_girder))
    assert msg.startswith("bodies[1].name: 'girder' is also the name of bodies[0]"), msg
    # a gauge and a probe may share a name: each list has its own
    load_scene(_edit(washout, lambda d: d["gauges"][0].__setitem__("name", d["probes"][0]["name"])))


def test_a_probe_inside_a_wall_is_refused_and_one_on_its_face_is_not(base):
    msg = _refused(_edit(base, lambda d: d["probes"][0].__setitem__("x", [0.2, -0.05])))
    assert msg.startswith("probes[0] (z=0.060).x: [0.2, -0.05] lies inside wall 'floor' (walls[0])"), msg
    assert "0 Pa" in msg
    load_scene(_edit(base, lambda d: d["probes"][0].__setitem__("x", [0.2, 0.0])))  # on the floor


def test_a_probe_inside_a_body_at_the_start_is_refused(washout):
    # in the girder's deck slab (z 7.1-7.5 m), and then between its webs under the slab
    msg = _refused(_edit(washout, lambda d: d["probes"][0].__setitem__("x", [67.0, 7.3])))
    assert msg.startswith("probes[0] (front_face).x: [67.0, 7.3] lies inside body 'girder' (bodies[0])")
    assert "at the start" in msg
    load_scene(_edit(washout, lambda d: d["probes"][0].__setitem__("x", [67.0, 6.0])))


def test_a_probe_inside_a_circular_body_is_refused():
    data = build_preset("water_entry").model_dump(mode="json")
    centre = data["bodies"][0]["shape"]["centre"]
    data["probes"] = [{"name": "in_cylinder", "x": centre}]
    assert "lies inside body 'cylinder' (bodies[0]) at the start" in _refused(data)
    data["probes"] = [{"name": "beside", "x": [centre[0] + 0.06, centre[1]]}]  # radius 0.055 m
    load_scene(data)


@pytest.mark.parametrize(
    "level, reason",
    [(100.0, "100 m is above the domain's top (z = "), (-1.0, "-1 m is below its zone's bottom (z = 0 m)")],
)
def test_an_inflow_level_outside_its_zone_and_domain_is_refused(washout, level, reason):
    msg = _refused(_edit(washout, lambda d: d["effects"][3].__setitem__("water_level", level)))
    assert msg.startswith(f"effects[3] (inflow).water_level: {reason}"), msg


def test_an_outflow_over_a_body_is_refused(washout):
    def reach_back(d):
        d["effects"][4]["zone"]["lo"][0] = 70.0  # the girder spans x 62-72 m

    msg = _refused(_edit(washout, reach_back))
    assert msg.startswith("effects[4] (outflow).zone: overlaps the bounds of body 'girder' (bodies[0])"), msg
    assert "delete the water" in msg
    load_scene(_edit(washout, lambda d: d["effects"][4]["zone"]["lo"].__setitem__(0, 72.0)))  # touching


@pytest.mark.parametrize("motion", ["fixed", "free"])
def test_a_bearing_on_a_body_that_does_not_use_it_is_refused(washout, motion):
    msg = _refused(_edit(washout, lambda d: d["bodies"][0].__setitem__("motion", motion)))
    assert msg.startswith(f"bodies[0] (girder).bearing: given with motion '{motion}'"), msg
    assert "set motion 'bearing' or drop the bearing" in msg
    # the preset leaves the bearing out for such a girder
    assert build_preset("bridge_washout", dx=1.0, girder=motion).bodies[0].bearing is None


def test_a_probe_inside_a_3d_body_is_refused_within_its_span_only():
    data = build_preset("bridge_washout", dim=3, dx=1.0).model_dump(mode="json")
    data["probes"][0]["x"] = [67.0, 6.1, 7.3]  # in the deck slab, mid-span
    assert "lies inside body 'girder' (bodies[0]) at the start" in _refused(data)
    data["probes"][0]["x"] = [67.0, -0.5, 7.3]  # beyond the span (0-12.2 m): in the side wall
    assert "lies inside wall 'side_front' (walls[" in _refused(data)


@pytest.mark.parametrize("motion", ["fixed", "bearing"])
def test_an_initial_velocity_on_a_body_that_starts_at_rest_is_refused(base, motion):
    def add_body(d):
        body = {
            "name": "box",
            "shape": {"kind": "box", "lo": [0.1, 0.7], "hi": [0.2, 0.8]},
            "density": 500.0,
            "motion": motion,
            "velocity": [1.0, 0.0],
        }
        if motion == "bearing":
            body["bearing"] = {}
        d["domain"]["hi"][1] = 1.0
        d["bodies"].append(body)

    msg = _refused(_edit(base, add_body))
    assert "bodies.0" in msg and "velocity" in msg and "only a 'free' body starts moving" in msg, msg


def test_a_span_on_a_2d_shape_is_refused(base):
    def add_wall(d):
        shape = {"kind": "polygon", "vertices": _SQUARE_ON_THE_FLOOR, "span": [0.0, 1.0]}
        d["walls"].append({"name": "block", "shape": shape})

    msg = _refused(_edit(base, add_wall))
    assert "takes no span" in msg, msg


@pytest.mark.parametrize(
    ("parameter", "value", "reason"),
    [
        ("girder_density", -2500.0, "must be above 0"),
        ("water_depth", -6.0, "must be above 0"),
        ("soffit", 0.0, "must be above 0"),
        ("pier_cap", 6.0, "more than soffit"),
        ("length", 70.0, "no room for the 8 m sink"),
        ("girder_front", 40.0, "not downstream of the reservoir"),
    ],
)
def test_a_washout_parameter_that_breaks_its_layout_is_refused_by_name(parameter, value, reason):
    with pytest.raises(SceneError) as info:
        build_preset("bridge_washout", **{parameter: value})
    message = str(info.value)
    assert message.startswith(f"parameters.{parameter}: ") and reason in message, message


@pytest.mark.parametrize(
    ("preset", "given", "blamed", "reason"),
    [
        # refused at a scene field, a model's field or a parameter left at its default
        ("bridge_washout", {"water_depth": 50.0}, "water_depth", "blocks[0] (reservoir): extends outside"),
        ("bridge_washout", {"dx": 30.0, "t_end": 1.0}, "dx", "(inflow): extends outside"),
        (
            "bridge_washout",
            {"soffit": 0.5, "dx": 0.5},
            "soffit",
            "parameters.pier_cap: 1.5 m is more than soffit",
        ),
        ("dam_break", {"column_width": -1.0, "dx": 0.01}, "column_width", "must exceed"),
        ("floating_box", {"density_ratio": -1.0}, "density_ratio", "greater than 0"),
    ],
)
def test_a_scene_the_values_cannot_make_is_refused_at_the_parameter_that_breaks_it(
    preset, given, blamed, reason
):
    """The service's problem details take the field from the message's head: a refusal at
    a scene field the user never wrote (blocks[0]) or the field `parameters` alone named
    nothing to change. The parameter without which the scene builds is named, with the
    scene's own reason."""
    with pytest.raises(SceneError) as info:
        build_preset(preset, **given)
    message = str(info.value)
    assert message.startswith(f"parameters.{blamed}: "), message
    assert f"{blamed} = {given[blamed]}" in message and reason in message, message


def test_values_that_each_build_but_not_together_stay_refused_as_the_scene_says():
    """Two values each too far off (neither alone at its default builds the scene): no
    parameter is named for both, and the scene's refusal is kept."""
    with pytest.raises(SceneError) as info:
        build_preset("dam_break", tank_length=0.01, column_width=-1.0)
    message = str(info.value)
    assert message.startswith("parameters: preset dam_break cannot be built from these values: "), message


@pytest.mark.parametrize("kind", ["polygon", "circle"])
@pytest.mark.parametrize("span", [[12.2, 0.0], [4.0, 4.0]])
def test_a_3d_span_that_is_not_low_to_high_is_refused(kind, span):
    """A reversed or empty span laid no particle: a wall so given vanished from the run
    without a word, and a body was refused as too small for dx."""
    data = build_preset("bridge_washout", dim=3, dx=1.0).model_dump(mode="json")
    shape = (
        {"kind": "polygon", "vertices": [[20.0, 0.0], [24.0, 0.0], [24.0, 1.0]], "span": span}
        if kind == "polygon"
        else {"kind": "circle", "centre": [22.0, 0.0], "radius": 1.0, "span": span}
    )
    data["walls"].append({"name": "ramp", "shape": shape})
    msg = _refused(data)
    assert msg.startswith(f"walls.{len(data['walls']) - 1}.shape.{kind}.span:"), msg
    assert "y1 must exceed y0" in msg, msg


@pytest.mark.parametrize(
    ("dim", "extra", "faces"),
    [
        (2, {}, ["soffit = 5 m"]),
        (3, {}, ["soffit = 5 m", "span = 12.2 m"]),
        (3, {"soffit": 5.2}, ["span = 12.2 m"]),
    ],
)
def test_a_washout_spacing_that_puts_a_touching_face_on_a_row_is_refused_naming_dx(dim, extra, faces):
    """At dx = 0.4 m the soffit (the girder on its pier) and, in 3D, the span (water and girder
    against the side walls) lie on rows of particle centres: the lattice refused the run as
    'girder overlaps wall pier', naming no parameter; the preset names dx, the faces, and
    spacings that work."""
    with pytest.raises(SceneError) as info:
        build_preset("bridge_washout", dx=0.4, dim=dim, **extra)
    message = str(info.value)
    assert message.startswith("parameters.dx: at dx = 0.4 m the face"), message
    assert all(face in message for face in faces) and ", e.g. " in message, message
    suggested = [float(v) for v in message.split(", e.g. ")[1].split(" m")[0].split(", ")]
    for dx in suggested:  # each spacing it suggests lays the particles
        build_particles(build_preset("bridge_washout", dx=dx, dim=2, **extra))
    if dim == 3:
        build_particles(build_preset("bridge_washout", dx=max(suggested), dim=3, **extra))


def test_a_polygon_of_many_vertices_is_checked_in_bounded_memory(monkeypatch):
    """The self-crossing check goes through the edge pairs a block at a time: a 20000-vertex
    polygon (0.8 MB of JSON, within the service's request limit) had made it allocate all
    2e8 pairs at once, 23 GB, until the out-of-memory killer took the service. The block
    size changes nothing in the answer: the same first crossing pair, in the same order."""
    import tracemalloc

    import numpy as np

    import engine.scene as scene_module

    n = 3000
    circle = [
        [0.5 + 0.2 * math.cos(2 * math.pi * k / n), 0.5 + 0.2 * math.sin(2 * math.pi * k / n)]
        for k in range(n)
    ]
    tracemalloc.start()
    try:
        assert scene_module._crossing_edges(circle) is None
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 250e6, f"{peak / 1e6:.0f} MB for {n} vertices"  # all pairs at once: over 500 MB

    rng = np.random.default_rng(7)
    polygons = [
        rng.integers(0, 6, size=(int(rng.integers(4, 30)), 2)).astype(float).tolist() for _ in range(200)
    ]
    whole = [scene_module._crossing_edges(p) for p in polygons]
    assert any(w is not None for w in whole) and any(w is None for w in whole)
    monkeypatch.setattr(scene_module, "_PAIRS_PER_BLOCK", 7)  # blocks of a few rows of pairs
    assert [scene_module._crossing_edges(p) for p in polygons] == whole


def test_a_polygon_of_more_vertices_than_the_check_affords_is_refused_saying_so(base):
    from engine.scene import MAX_POLYGON_VERTICES

    n = MAX_POLYGON_VERTICES + 1
    data = copy.deepcopy(base)
    data["walls"].append(
        {
            "name": "bed",
            "shape": {
                "kind": "polygon",
                "vertices": [
                    [0.1 + 0.05 * math.cos(2 * math.pi * k / n), 0.1 + 0.05 * math.sin(2 * math.pi * k / n)]
                    for k in range(n)
                ],
            },
        }
    )
    msg = _refused(data)
    assert msg.startswith(
        f"walls.{len(data['walls']) - 1}.shape.polygon.vertices: {n} vertices, more than the"
    ), msg
    assert "simplify it" in msg


def test_cli_refuses_an_out_or_a_scene_it_cannot_use_before_any_work(tmp_path):
    (tmp_path / "afile").write_text("mine")
    (tmp_path / "folder").mkdir()
    sweep_dir = tmp_path / "sweep"
    sweep_dir.mkdir()
    (sweep_dir / "sweep.json").write_text("{}")
    run_dir = tmp_path / "run"
    (run_dir / "results.zarr").mkdir(parents=True)
    cases = [
        (("run", "dam_break", "--out", "afile"), ("--out: afile is a file, not a directory",)),
        (
            ("run", "dam_break", "--out", "afile/sub"),
            ("--out: afile is a file, so afile/sub cannot be made",),
        ),
        (("run", "dam_break", "--out", ""), ("--out: an empty path",)),
        (("run", "dam_break", "--out", str(sweep_dir)), ("holds a sweep (sweep.json)",)),
        (("sweep", "dam_break", "--grid", "dx=0.05", "--out", str(run_dir)), ("holds a run (results.zarr)",)),
        (("sweep", "dam_break", "--grid", "dx=0.05", "--out", "afile"), ("--out: afile is a file",)),
        (("estimate", "--scene", "folder"), ("--scene: folder is a directory, not a scene file",)),
        (
            ("estimate", "dam_break", "--set", "dx=0.1", "--set", "dx=0.2"),
            ("--set dx: given twice (0.1, 0.2)",),
        ),
        (("estimate", "dam_break", "--set", "=3"), ("no name before '='",)),
        (("estimate", "dam_break", "--set", "dt=1e-4", "--set", "cfl=0.1"), ("parameters.cfl", "not both")),
        (
            ("sweep", "dam_break", "--grid", "dx=0.05,0.1", "--set", "dx=0.1", "--out", "s"),
            ("--set dx: also swept by --grid",),
        ),
        (
            ("estimate", "bridge_washout", "--set", "girder=fixed", "--set", "uplift_capacity=1e5"),
            ("parameters.uplift_capacity", "with girder = bearing", "girder = fixed"),
        ),
    ]
    # refused by the estimate (too large for the machine): nothing is made
    cases.append((("run", "bridge_washout", "--set", "dx=1e-9", "--out", "huge/run"), ("numerics.dx", "GB")))
    for args, needles in cases:
        _assert_one_line_error(_isph(*args, cwd=tmp_path), *needles)
    assert not (tmp_path / "huge").exists()
    assert (tmp_path / "afile").read_text() == "mine"
    assert sorted(p.name for p in sweep_dir.iterdir()) == ["sweep.json"]
    assert sorted(p.name for p in run_dir.iterdir()) == ["results.zarr"]


def test_isph_presets_shows_one_preset_by_name(tmp_path):
    one = _isph("presets", "floating_box", cwd=tmp_path)
    assert (
        one.returncode == 0 and one.stdout.startswith("floating_box: ") and "bridge_washout" not in one.stdout
    )
    _assert_one_line_error(_isph("presets", "nope", cwd=tmp_path), "preset: unknown preset 'nope'")


def test_a_floating_box_has_no_bearings_to_offer():
    with pytest.raises(SceneError, match=r"parameters.motion: 'bearing' is not one of free, fixed"):
        build_preset("floating_box", motion="bearing")


def test_bound_refusals_write_the_bound_as_a_user_would_and_a_scene_that_is_no_object_is_named(tmp_path):
    """pydantic wrote ppe_rtol's bound 1e-14 as 0.00000000000001, and a scene file holding
    [1, 2] was refused without a field (a user review)."""
    data = build_preset("dam_break").model_dump()
    data["numerics"]["ppe_rtol"] = 0.0
    bound = r"^numerics\.ppe_rtol: Input should be greater than or equal to 1e-14$"
    with pytest.raises(SceneError, match=bound):
        load_scene(data)
    with pytest.raises(SceneError, match=r"^scene: Input should be a valid dictionary"):
        load_scene([1, 2])
