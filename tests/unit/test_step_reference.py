"""The faster step gives the plain step's histories, to the pressure solve's tolerance.

Reference: every history row of two short runs made with the plain step of commit
0fca541, before the faster-step work (BLAS on one thread, the V-cycle preconditioner,
np.take gathers, the symmetric moment matrix, the PPE's components from its own
matrix), with the later method changes applied to it in its own plain style:
`tests/data/make_step_reference.py` says how they were made.

Tolerances: the PPE is solved to a relative residual of 1e-8 in the dam break and 2e-9
in the washout, and round-off differences between the two steps change the last digits
of every pressure. The comparison holds only while both steps' CG stops after the same
number of iterations: a solve that stops one iteration apart leaves the two runs a
residual of the tolerance apart, which the washout's bore impact amplifies (measured at
1e-10: one such solve at t = 0.8 s put 2.7e-11 of difference into the time grid, 1.6e-8
by the release and forces 0.2 of their scale apart, the release 5 rows apart). At 1e-10
that happens: the true residual there is twice CG's own recurrence's, so where CG stops
is set by round-off. So the washout is solved to 2e-9, where every solve of the two runs
stops after the same number of iterations and the bearings give way in the same row (at
1e-9, with the corrected divergence in the PPE source, one solve at row 196 stopped at a
residual of 0.93e-9 in the plain step and one iteration later in the engine; the kept
hierarchy's recomputing then started a step apart, and the release came 21 rows apart);
and the plain step uses the engine's V-cycle (written out in the patch; the cycle itself
is tested against pyamg's).

After the bearings give way the sliding girder's path is sensitive to round-off: nudging
the engine's own positions by 1e-14 m (2 ulp) moved its post-release
force by 8e-4 to 0.28 of its scale at ppe_rtol 1e-8 (2e-5 and a displacement of 1.2e-6
on e0b7ccb, already at the 1e-6 tolerance), and at 1e-10 by up to 1e-5 and 1.8e-6 late in
the run; at 1e-10 the fast and plain steps agreed to 3.4e-7 in force over the whole run
(docs/validation.md, Taylor-Green second look). So the washout is solved tightly and
compared up to AFTER_RELEASE rows after the release, where the comparison still tests
the step rather than round-off: the rows where a 1e-14 m nudge of the engine's own fluid
positions moves the girder's rotation by less than half the 1e-6 tolerance (measured on
the step of 2026-12-13 that searches no wall-wall pairs, whose pair order changed every
sum's rounding: 0.45e-6 of its scale 11 rows after the release, 1.0e-6 at 16, 1.55e-6 at
20, where that step and the reference differed by 1.04e-6; 20 rows had been chosen at
c97a159 from displacement 2.4e-7 and force 2.0e-6 there). Scales are the largest
values over the whole reference run. Compared row by row: times and positions to 1e-6
of their scale (the released girder's as below), pressures and forces to 1e-4 of their
largest value, the bearings' release in the same row; in the washout a
particle of the inflow or the sink may cross its threshold one step apart, so the
fluid count may differ by 0.5% and the kinetic energy by 1%.

Since a released girder slides against its bearings' friction (engine/effects/bodies.py),
it creeps a few millimetres on its cap by the run's end (3.7 mm), so that the largest
displacement over the run, the displacement's scale, is no longer set by a girder carried
off downstream beyond the rows compared: with it (before the contact's friction band),
the displacement agreed to 1.3e-6 of its scale (1.5e-8 m) against forces that agree to
4e-6-1.1e-5 of theirs and velocities to 8.6e-6, all of it from the solve's tolerance, not
round-off (a 1e-14 m nudge of the engine's fluid positions at t = 1 s moved it by 8e-10 of
its scale). So the girder's displacement and rotation, the twice-integrated force and
moment, are compared after the release to the force's and velocity's 1e-4 of their scale,
and before it exactly (zero in both runs).

Since bodies meet walls half a spacing out from them, the released girder stays level on
its pier cap instead of sinking half a spacing into it and tipping: its rotation over the
whole reference run is at most 6.0e-5 rad (0.3 mm at its edge), so that 1e-6 of it is
below what round-off moves (6.5e-11 rad, measured before the friction). Its rotation is
therefore compared by what it moves the girder's edge, GIRDER_ARM from its centre, against
the displacement's scale.
"""

from pathlib import Path

import numpy as np
import pytest

from engine import build_preset, run

DATA = Path(__file__).parent.parent / "data"
AFTER_RELEASE = 11  # washout rows compared after the bearings give way (about 0.04 s)
GIRDER_ARM = 5.0  # m, from the washout girder's centre to its edge (half its 10 m width)


def _history(preset, **params):
    summary = run(build_preset(preset, **params))
    assert summary.status == "complete", summary.error
    return summary.history


def _reference(name):
    with np.load(DATA / f"{name}.npz") as saved:
        return {key.replace("__", "/"): saved[key] for key in saved.files}


def _close(new, old, key, relative, rows=slice(None), scale=None):
    """new and old agree on `rows` within `relative` of old's largest value over the run
    (or of `scale`)."""
    scale = max(float(np.nanmax(np.abs(old))) if scale is None else scale, 1e-30)
    difference = float(np.nanmax(np.abs(np.asarray(new)[rows] - old[rows])))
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
    history = _history("bridge_washout", girder="bearing", t_end=1.8, ppe_rtol=2e-9)
    released = np.flatnonzero(reference["bodies/girder/released"] == 1.0)
    assert released.size, "the reference girder must be released"
    # Compared up to AFTER_RELEASE rows past the release: beyond that the sliding girder's
    # path is set by round-off (module doc), not by the step.
    rows = slice(0, int(released[0]) + AFTER_RELEASE + 1)
    assert len(history["time"]) >= rows.stop and len(reference["time"]) >= rows.stop
    _close(history["time"], reference["time"], "time", 1e-6, rows)
    # held, the girder does not move at all in either; released, its displacement is the
    # twice-integrated force, compared as the force and the velocity are (module doc)
    held = slice(0, int(released[0]))
    moved = "bodies/girder/displacement"
    np.testing.assert_array_equal(history[moved][held], reference[moved][held])
    _close(history[moved], reference[moved], moved, 1e-4, rows)
    edge = "bodies/girder/rotation"  # as the displacement of the girder's edge (module doc)
    np.testing.assert_array_equal(history[edge][held], reference[edge][held])
    reach = float(np.nanmax(np.abs(reference["bodies/girder/displacement"])))
    _close(GIRDER_ARM * history[edge], GIRDER_ARM * reference[edge], edge, 1e-4, rows, scale=reach)
    for key in ("bodies/girder/force", "bodies/girder/moment", "bodies/girder/velocity", "probes/pressure"):
        _close(history[key], reference[key], key, 1e-4, rows)
    np.testing.assert_array_equal(
        history["bodies/girder/released"][rows], reference["bodies/girder/released"][rows]
    )
    _close(history["diagnostics/n_fluid"], reference["diagnostics/n_fluid"], "n_fluid", 5e-3, rows)
    _close(
        history["diagnostics/kinetic_energy"],
        reference["diagnostics/kinetic_energy"],
        "kinetic energy",
        1e-2,
        rows,
    )


@pytest.mark.parametrize("name", ["step_reference_dam_break", "step_reference_washout"])
def test_reference_files_hold_a_run(name):
    reference = _reference(name)
    assert reference["time"][-1] > 0.25 and np.all(np.diff(reference["time"]) > 0)
