"""Effects: the step calls exactly the effects a scene lists, and nothing else."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import engine.effects.viscosity
from engine.effects import REGISTRY, build_effects
from engine.presets import build_preset
from engine.run import run
from engine.scene import load_scene
from engine.step import Stepper

SKELETON = [
    "neighbours",
    "density",
    "predict",
    "pressure",
    "correct",
    "move",
    "wall_guard",
    "checks",
]


def _without(scene, kind):
    data = scene.model_dump()
    data["effects"] = [e for e in data["effects"] if e["kind"] != kind]
    return load_scene(data)


@pytest.fixture(scope="module")
def tank():
    return build_preset("hydrostatic_tank", dx=0.05, width=0.3, depth=0.3)


@pytest.fixture(scope="module")
def dry_tank(tank):
    scene = _without(tank, "viscosity")
    assert [e.kind for e in scene.effects] == ["gravity"]
    return scene


def test_scene_with_viscosity_times_it(tank):
    assert "viscosity" in [e.kind for e in tank.effects]
    summary = run(tank, max_steps=3)
    assert summary.status == "complete", summary.error
    assert summary.steps == 3
    assert "viscosity" in summary.stage_seconds
    assert "gravity" in summary.stage_seconds


def test_scene_without_viscosity_never_times_it(dry_tank):
    summary = run(dry_tank, max_steps=3)
    assert summary.status == "complete", summary.error
    assert summary.steps == 3
    assert "viscosity" not in summary.stage_seconds
    assert set(summary.stage_seconds) == set(SKELETON) | {"gravity"}


def test_scene_without_viscosity_never_calls_it(dry_tank, monkeypatch):
    calls = []

    def boom(self, ctx):
        calls.append(1)
        raise AssertionError("viscosity called in a scene without viscosity")

    monkeypatch.setattr(engine.effects.viscosity.ViscosityEffect, "__call__", boom)
    summary = run(dry_tank, max_steps=3)
    assert summary.status == "complete", summary.error
    assert summary.steps == 3
    assert calls == []


def test_patched_viscosity_is_called_when_listed(tank, monkeypatch):
    """The monkeypatch above is a real probe: with viscosity listed it does fire."""
    calls = []

    def count(self, ctx):
        calls.append(ctx.dt)

    monkeypatch.setattr(engine.effects.viscosity.ViscosityEffect, "__call__", count)
    summary = run(tank, max_steps=2)
    assert summary.status == "complete", summary.error
    assert len(calls) == 2


def _expected_stages(effects):
    predict = [e.name for e in effects if e.stage == "predict"]
    after = [e.name for e in effects if e.stage == "after_move"]
    return SKELETON[:3] + predict + SKELETON[3:6] + after + SKELETON[6:]


@pytest.mark.parametrize(
    "preset,kwargs,kinds",
    [
        ("hydrostatic_tank", {"dx": 0.05}, ["gravity", "viscosity"]),
        ("dam_break", {"dx": 0.146 / 5}, ["gravity", "viscosity", "shifting"]),
        ("dam_break", {"dx": 0.146 / 5, "shifting": False}, ["gravity", "viscosity"]),
        ("taylor_green", {"dx": 0.1}, ["viscosity", "shifting"]),
        ("poiseuille", {}, ["viscosity", "body_force"]),
    ],
)
def test_stepper_stages_are_skeleton_plus_scene_effects(preset, kwargs, kinds):
    scene = build_preset(preset, **kwargs)
    assert [e.kind for e in scene.effects] == kinds
    effects = build_effects(scene)
    assert [e.name for e in effects] == kinds
    for effect, kind in zip(effects, kinds, strict=True):
        assert isinstance(effect, REGISTRY[kind])
    names = [name for name, _ in Stepper(scene, effects).stages]
    assert names == _expected_stages(effects)
    assert sorted(set(names) - set(SKELETON)) == sorted(kinds)
    assert len(names) == len(SKELETON) + len(kinds)


def test_stepper_with_no_effects_is_the_bare_skeleton(tank):
    scene = load_scene(tank.model_dump() | {"effects": []})
    names = [name for name, _ in Stepper(scene, build_effects(scene)).stages]
    assert names == SKELETON


def test_effect_order_follows_scene_order(tank):
    data = tank.model_dump()
    data["effects"] = list(reversed(data["effects"]))
    scene = load_scene(data)
    names = [name for name, _ in Stepper(scene, build_effects(scene)).stages]
    assert names[3:5] == ["viscosity", "gravity"]


def test_every_registered_effect_declares_a_known_stage():
    for kind, cls in REGISTRY.items():
        assert cls.name == kind
        assert cls.stage in ("predict", "after_move")


def test_gravity_adds_dt_g_to_predicted_velocity(dry_tank):
    """A single gravity-only predict: u* = u - dt g e_z for the moving particles."""
    (gravity,) = build_effects(dry_tank)
    moving = np.array([True, False, True, True])
    u_star = np.arange(8.0).reshape(4, 2)
    ctx = SimpleNamespace(dt=1e-3, moving=moving, u_star=u_star.copy())
    gravity(ctx)
    expected = u_star.copy()
    expected[moving, -1] -= 1e-3 * 9.81
    np.testing.assert_allclose(ctx.u_star, expected, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(gravity.wall_acceleration, [0.0, -9.81])
