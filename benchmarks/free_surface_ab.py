"""A pytest plugin for A/B runs of the free-surface condition (docs/stability.md): every
scene built while it is loaded defaults to numerics.free_surface_condition =
$ISPH_FREE_SURFACE_CONDITION (dirichlet or ghost; unset: the engine's default).

    ISPH_FREE_SURFACE_CONDITION=ghost PYTHONPATH=. .venv/bin/pytest -p benchmarks.free_surface_ab \
        -s -q -m '' "tests/stability/test_stability.py::test_hard_case_stays_stable[isolated_spray]"
"""

import os

from pydantic import BaseModel

from engine import scene

CONDITION = os.environ.get("ISPH_FREE_SURFACE_CONDITION")

if CONDITION:
    scene.Numerics.model_fields["free_surface_condition"].default = CONDITION
    scene.Numerics.model_rebuild(force=True)
    for model in vars(scene).values():  # the models that hold a Numerics take the new default
        if (
            isinstance(model, type)
            and issubclass(model, BaseModel)
            and model.__module__ == scene.__name__
            and model is not scene.Numerics
        ):
            model.model_rebuild(force=True)
    assert scene.Numerics(dx=0.1).free_surface_condition == CONDITION


def pytest_report_header(config):
    return f"free_surface_condition default: {CONDITION or 'engine default'}"
