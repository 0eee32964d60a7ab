"""Bearings in two lines: the reactions the force's moment sets, and the overturning criterion."""

import numpy as np
import pytest

from engine import build_preset, run
from engine.body_figures import describe
from engine.effects.bodies import bearing_gives_way, lift_share, line_reactions
from engine.report import render_report
from engine.scene import Bearing, SceneError, load_scene


def test_line_reactions_balance_the_load_and_its_moment():
    """Statics checked apart from the formula: the reactions, the fluid force and moment and
    the horizontal force the seat holds sum to no force and no moment about the centre."""
    rng = np.random.default_rng(7)
    weight, lever, spacing = 2.0e5, 1.6, 9.2
    for _ in range(20):
        fx, fz, pitch = rng.normal(0.0, 1e5, 3)
        up, down = line_reactions(weight, fx, fz, pitch, lever, spacing)
        assert up + down + fz - weight == pytest.approx(0.0, abs=1e-6)
        # (x, y, z) arms from the centre: the lines at -B/2 and +B/2, the seat h below
        arms = np.array([[-spacing / 2, 0, -lever], [spacing / 2, 0, -lever], [0, 0, -lever]])
        forces = np.array([[0, 0, up], [0, 0, down], [-fx, 0, 0]])
        moment_y = np.cross(arms, forces).sum(axis=0)[1] + pitch
        assert moment_y == pytest.approx(0.0, abs=1e-6 * weight * spacing)


def test_a_push_above_the_seat_tips_the_girder_about_its_downstream_line():
    up, down = line_reactions(1000.0, 100.0, 0.0, 0.0, 1.0, 2.0)
    assert (up, down) == pytest.approx((450.0, 550.0))
    # a lift under the downstream edge (x = +B/2) unloads that line alone: tau_y = -(B/2) F_z
    up, down = line_reactions(1000.0, 0.0, 300.0, -300.0, 1.0, 2.0)
    assert (up, down) == pytest.approx((500.0, 200.0))


def test_each_line_gives_way_on_its_own_reaction():
    # W = 1000 N, B = 2 m, h = 1 m; a shear key holds any horizontal force
    keyed = Bearing(friction=0.6, shear_capacity=1e9, uplift_capacity=0.0, spacing=2.0)
    weight = 1000.0
    # F_x h / B = 450 N < W/2: both lines still pressed down
    assert bearing_gives_way(np.array([900.0, 0.0]), weight, keyed, 0.0, 1.0) is None
    # 550 N: the upstream line pulls 50 N, which no anchor holds
    assert bearing_gives_way(np.array([1100.0, 0.0]), weight, keyed, 0.0, 1.0) == "overturning"
    # the same load against the net criterion (no spacing) holds: it has no moment
    net_only = keyed.model_copy(update={"spacing": None})
    assert bearing_gives_way(np.array([1100.0, 0.0]), weight, net_only) is None
    # an uplift above the weight lifts both lines
    assert bearing_gives_way(np.array([0.0, 1000.1]), weight, keyed, 0.0, 1.0) == "lifting"
    # anchors: each line holds half the uplift capacity
    anchored = keyed.model_copy(update={"uplift_capacity": 200.0})
    assert bearing_gives_way(np.array([1190.0, 0.0]), weight, anchored, 0.0, 1.0) is None  # pulls 95 N
    assert bearing_gives_way(np.array([1210.0, 0.0]), weight, anchored, 0.0, 1.0) == "overturning"  # 105 N
    # sliding is checked first, as before
    plain = Bearing(friction=0.5, shear_capacity=0.0, spacing=2.0)
    assert bearing_gives_way(np.array([1100.0, 0.0]), weight, plain, 0.0, 1.0) == "sliding"


def test_lift_share_is_one_where_a_line_lifts():
    weight, capacity = 1000.0, 200.0
    # the upstream line lifts at R = -U/2 = -100 N: F_x h / B = W/2 + U/2 = 600 N
    share = lift_share(weight, 1200.0, 0.0, 0.0, 1.0, capacity, 2.0)
    assert share == pytest.approx(1.0)
    assert lift_share(weight, 0.0, 0.0, 0.0, 1.0, capacity, 2.0) == 0.0  # no load
    # without a spacing: the net uplift over weight and anchors
    assert lift_share(weight, 1200.0, 300.0, 5e4, 1.0, capacity, None) == pytest.approx(300.0 / 1200.0)
    assert lift_share(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, None) == np.inf  # a lift that nothing holds


@pytest.mark.parametrize("overturning", [True, False])
def test_a_keyed_light_girder_overturns_where_the_net_uplift_holds(overturning, tmp_path):
    """The washout's girder at 500 kg/m^3 with shear keys (no sliding): the bore's moment
    about the downstream bearings lifts the upstream line at t = 2.33 s (measured at dx 0.5 m,
    2026-12-25), while the net uplift stays at a fifth of the weight; the run's cause and
    the figures' agree."""
    scene = build_preset(
        "bridge_washout", dx=0.5, t_end=2.6, girder_density=500.0, shear_capacity=1e9, overturning=overturning
    )
    summary = run(scene, out=tmp_path)
    assert summary.status == "complete", summary.error
    body = summary.state.bodies[0]
    figures = summary.bodies["girder"]
    if overturning:
        assert body.release_cause == "overturning" and figures["release_cause"] == "overturning"
        assert 2.0 < figures["release_time"] < 2.6
        # the rows before the release came close to the hold-down; sliding never did
        assert 0.9 < figures["bearing_lift_utilisation"] < 1.0 and figures["bearing_utilisation"] < 1e-3
        # loose, the girder slides off downstream: its friction on the cap holds a fraction of the bore
        assert figures["final_displacement"]["x"] > 0.1
        assert "bearings gave way at t = 2." in describe("girder", figures, 2, t_end=2.6, complete=True)
        verdict = describe("girder", figures, 2, t_end=2.6, complete=True)
        assert "by overturning (the force's moment lifted one line of bearings)" in verdict
        # what was reached is a line's hold-down, not the sliding capacity of 1e9 N/m
        assert "the settled load has just lifted a line of bearings" in verdict
        assert "reached the bearings' sliding capacity" not in verdict
    else:
        assert body.release_cause is None and figures["release_time"] is None
        assert figures["bearing_lift_utilisation"] < 0.5
    # the report gives the verdict and the cause as text among the figures
    page = render_report(tmp_path)
    cause = "overturning" if overturning else "n/a"
    assert f"<td>release_cause</td><td class='num'>{cause}</td>" in page


def test_bearings_wider_apart_than_the_body_are_refused():
    scene = build_preset("bridge_washout", dx=1.0, t_end=0.5).model_dump()
    bearing = scene["bodies"][0]["bearing"]
    assert bearing["spacing"] == pytest.approx(9.2)  # under the webs: girder_width - web
    for spacing, why in ((10.5, "wider than the body, 10 m along x"), (0.0, "greater than 0")):
        bearing["spacing"] = spacing
        with pytest.raises(SceneError, match=why) as refused:
            load_scene(scene)
        assert "bodies[0]" in str(refused.value) or "bodies.0" in str(refused.value)
    bearing["spacing"] = 10.0  # at the girder's edges: allowed
    assert load_scene(scene).bodies[0].bearing.spacing == 10.0
