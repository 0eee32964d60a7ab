"""Gauge levels: the top of the water column on the gauge's line, spray left out."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from engine import build_preset
from engine.diagnostics import Recorder
from engine.geometry import lattice


def _recorder_and_water():
    scene = build_preset("hydrostatic_tank", dx=0.02, width=0.4, depth=0.3)  # gauge at x = 0.2 m
    dx = scene.numerics.dx
    water = lattice(np.array([0.0, 0.0]), np.array([0.4, 0.3]), dx)  # centres up to 0.29 m
    state = SimpleNamespace(x=water, fluid=np.ones(len(water), dtype=bool))
    return Recorder(scene, state), water, dx


def _level(recorder, x):
    return float(recorder.levels(SimpleNamespace(x=x, fluid=np.ones(len(x), dtype=bool)))[0])


def test_level_is_the_top_of_the_water_column():
    recorder, water, dx = _recorder_and_water()
    assert abs(_level(recorder, water) - 0.3) < 1e-12
    crest = np.array([[0.2, 0.29 + dx]])  # a particle on top of the column raises it
    assert abs(_level(recorder, np.vstack([water, crest])) - (0.3 + dx)) < 1e-12


def test_a_drop_above_the_water_is_not_a_level():
    recorder, water, dx = _recorder_and_water()
    support = recorder.kernel.support
    drop = np.array([[0.2, 0.29 + 1.05 * support]])  # sharing no kernel with the water below
    assert abs(_level(recorder, np.vstack([water, drop])) - 0.3) < 1e-12
    touching = np.array([[0.2, 0.29 + 0.95 * support]])  # within the support: part of the column
    assert abs(_level(recorder, np.vstack([water, touching])) - (0.29 + 0.95 * support + dx / 2)) < 1e-12


def test_a_dry_gauge_reads_nan_and_a_lone_drop_its_own_height():
    recorder, water, dx = _recorder_and_water()
    far = water[water[:, 0] < 0.05]  # no water within h of the gauge's line
    assert np.isnan(_level(recorder, far))
    drop = np.array([[0.2, 0.5]])
    assert abs(_level(recorder, np.vstack([far, drop])) - (0.5 + dx / 2)) < 1e-12
