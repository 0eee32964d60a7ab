"""The faster step gives the plain step's histories, to the pressure solve's tolerance.

Reference: every history row of two short runs made with the plain step of commit
0fca541, before the faster-step work (BLAS on one thread, the V-cycle preconditioner,
np.take gathers, the symmetric moment matrix, the PPE's components from its own
matrix), with the later method changes applied to it in its own plain style:
`tests/data/make_step_reference.py` says how they were made.

Tolerances: the PPE is solved to a relative residual of 1e-8 (at 1e-6 a released
girder's position drifted 1.6e-6 of its scale from the reference in 0.1 s, at 1e-8
1.4e-7: the difference is the solver's), and round-off
differences between the two steps change the last digits of every pressure. Compared
row by row: times and positions to 1e-6 of their scale, pressures and forces to 1e-4
of their largest value, the bearings' release in the same row; in the washout a
particle of the inflow or the sink may cross its threshold one step apart, so the
fluid count may differ by 0.5% and the kinetic energy by 1%.
"""

from pathlib import Path

import numpy as np
import pytest

from engine import build_preset, run

DATA = Path(__file__).parent.parent / "data"


def _history(preset, **params):
    summary = run(build_preset(preset, **params))
    assert summary.status == "complete", summary.error
    return summary.history


def _reference(name):
    with np.load(DATA / f"{name}.npz") as saved:
        return {key.replace("__", "/"): saved[key] for key in saved.files}


def _close(new, old, key, relative):
    scale = max(float(np.nanmax(np.abs(old))), 1e-30)
    difference = float(np.nanmax(np.abs(np.asarray(new) - old)))
    assert difference <= relative * scale, (
        f"{key}: differs by {difference:.3g}, {difference / scale:.2g} of its scale"
    )


def test_dam_break_matches_the_plain_step():
    reference = _reference("step_reference_dam_break")
    history = _history("dam_break", dx=0.146 / 10, t_end=0.3, ppe_rtol=1e-8)
    assert len(history["time"]) == len(reference["time"])
    for key in ("time", "diagnostics/dt", "diagnostics/front_x", "gauges/level"):
        _close(history[key], reference[key], key, 1e-6)
    for key in ("probes/pressure", "diagnostics/kinetic_energy", "diagnostics/max_speed"):
        _close(history[key], reference[key], key, 1e-4)
    np.testing.assert_array_equal(history["diagnostics/n_fluid"], reference["diagnostics/n_fluid"])


def test_washout_on_bearings_matches_the_plain_step():
    reference = _reference("step_reference_washout")
    history = _history("bridge_washout", girder="bearing", t_end=1.7, ppe_rtol=1e-8)
    assert len(history["time"]) == len(reference["time"])
    for key in ("time", "bodies/girder/displacement", "bodies/girder/rotation"):
        _close(history[key], reference[key], key, 1e-6)
    for key in ("bodies/girder/force", "bodies/girder/moment", "bodies/girder/velocity", "probes/pressure"):
        _close(history[key], reference[key], key, 1e-4)
    np.testing.assert_array_equal(history["bodies/girder/released"], reference["bodies/girder/released"])
    _close(history["diagnostics/n_fluid"], reference["diagnostics/n_fluid"], "n_fluid", 5e-3)
    _close(
        history["diagnostics/kinetic_energy"], reference["diagnostics/kinetic_energy"], "kinetic energy", 1e-2
    )


@pytest.mark.parametrize("name", ["step_reference_dam_break", "step_reference_washout"])
def test_reference_files_hold_a_run(name):
    reference = _reference(name)
    assert reference["time"][-1] > 0.25 and np.all(np.diff(reference["time"]) > 0)
