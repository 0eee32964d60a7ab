"""Inflow keeps its reservoir full and at its level; outflow removes the water that reaches it."""

import numpy as np
import pytest

from engine import build_preset, load_scene, run
from engine.geometry import contains


@pytest.fixture(scope="module")
def early_washout():
    # The first 0.3 s of the coarse 2D washout: the reservoir drains onto the dry bed
    # downstream while injection refills it upstream.
    scene = build_preset("bridge_washout", dx=0.5, girder="fixed", t_end=0.3)
    start = run(scene, max_steps=0)
    summary = run(scene)
    return scene, start, summary


def test_inflow_keeps_its_zone_full(early_washout):
    scene, start, summary = early_washout
    assert summary.status == "complete", summary.error
    zone = next(e for e in scene.effects if e.kind == "inflow").zone

    def in_zone(state):
        return int(contains(zone, state.x[state.fluid], 2).sum())

    assert abs(in_zone(summary.state) - in_zone(start.state)) <= 0.02 * in_zone(start.state)
    assert summary.state.counters["injected"] > 0


def test_inflow_holds_velocity_and_level(early_washout):
    scene, _, summary = early_washout
    state = summary.state
    zone = next(e for e in scene.effects if e.kind == "inflow").zone
    inside = state.fluid & contains(zone, state.x, 2)
    np.testing.assert_allclose(state.u[inside, 0], 10.0, rtol=0.02)
    level = summary.history["gauges/level"][:, 0]  # gauge "upstream", inside the reservoir
    assert np.all(np.abs(level - 6.0) <= 2 * 0.5)


def test_outflow_removes_water():
    scene = build_preset("dam_break", tank_length=3.0, t_end=0.25, shifting=False)
    data = scene.model_dump()
    L = 0.146
    data["effects"].append(
        {"kind": "outflow", "zone": {"kind": "box", "lo": [2.5 * L, 0.0], "hi": [3.0 * L, 4.0 * L]}}
    )
    summary = run(load_scene(data))
    assert summary.status == "complete", summary.error
    removed = summary.state.counters.get("removed", 0)
    n_fluid = summary.history["diagnostics/n_fluid"]
    assert removed > 0
    assert n_fluid[-1] == n_fluid[0] - removed
    assert not contains(
        data_zone := load_scene(data).effects[-1].zone, summary.state.x[summary.state.fluid], 2
    ).any(), data_zone


def _dam_break_gauge(sink: bool):
    L = 0.146
    data = build_preset("dam_break", tank_length=4.0, t_end=1.0).model_dump()
    data["gauges"] = [{"name": "at_2L", "x": [2.0 * L]}]
    if sink:
        zone = {"kind": "box", "lo": [3.5 * L, 0.0], "hi": [4.0 * L, 4.0 * L]}
        data["effects"].append({"kind": "outflow", "zone": zone})
    summary = run(load_scene(data))
    assert summary.status == "complete", summary.error
    return summary.history["time"], summary.history["gauges/level"][:, 0]


def test_outflow_sends_no_wave_back_upstream():
    # In a closed tank the surge reflects off the far wall and returns past x = 2L as a
    # bore near t = 0.8 s; with a sink in the last L/2 the level there only falls.
    t, closed = _dam_break_gauge(sink=False)
    t_sink, open_end = _dam_break_gauge(sink=True)
    # The level before the reflection: the median of 0.6-0.7 s (one row had read a drop of
    # the far wall's splash as 0.54 m over 0.035 m of water before the gauges left spray out).
    late, late_sink = t > 0.7, t_sink > 0.7
    before = np.median(closed[(t > 0.6) & (t <= 0.7)])
    before_sink = np.median(open_end[(t_sink > 0.6) & (t_sink <= 0.7)])
    assert closed[late].max() > 2.0 * before  # the reflection is there without the sink
    assert open_end[late_sink].max() <= before_sink + 0.005  # and not with it
