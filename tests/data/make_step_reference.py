"""Write the reference histories of tests/unit/test_step_reference.py.

They were made with the plain step of commit 0fca541 (before the faster-step work of
issue 7) with the method changes made since applied to it in the plain style of that
commit, `still_water_on_0fca541.patch` (the hydrostatic reference in the PPE; the density
term's pressure from one V-cycle, moving particles but kept out of their velocity; the
wall guard's exits that do not lead into a touching wall; the wall ghosts' offset along
the wall scaled in the pressure gradient by the water's own share of it near the free
surface, and spray on a wall face held at p = 0; the multigrid's forward and backward
Gauss-Seidel sweeps, the kept hierarchy's finest level following each step's matrix and
its coarse operators recomputed for each step's matrix once it falls behind, which the
density term's one V-cycle depends on, and the
engine's V-cycle itself, so that both steps' CG stops alike; the kernel-corrected divergence
in the PPE source in open water of scenes that shift their particles; CG started from the
last step's pressure less its density part, which each particle keeps as p_density; bodies
meeting walls half a spacing out from them, geometry.grown; the bearings answering to the
force's trailing mean over their release_window, and a released body sliding on walls
against Coulomb friction; probes reading the water's pressure, p less its density part), from a
checkout of that commit:

    git worktree add /tmp/plain 0fca541
    git -C /tmp/plain apply $PWD/tests/data/still_water_on_0fca541.patch
    PYTHONPATH=/tmp/plain .venv/bin/python tests/data/make_step_reference.py

The dam break solves the PPE to 1e-8 and the washout to 2e-9, so that what the
comparison sees of the solver's error (which the second, density, solve doubles) stays
well inside its tolerances; after the girder's release the washout is sensitive to
round-off and is compared only over a window (tests/unit/test_step_reference.py).

Each case is a short run (CASES) whose every history row is stored, so that a later
engine can be compared with it row by row.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engine import build_preset, run

HERE = Path(__file__).parent

CASES = {
    "step_reference_dam_break": ("dam_break", {"dx": 0.146 / 10, "t_end": 0.3, "ppe_rtol": 1e-8}),
    "step_reference_washout": ("bridge_washout", {"girder": "bearing", "t_end": 1.8, "ppe_rtol": 2e-9}),
}


def main() -> None:
    import engine

    print("engine from", engine.__file__)
    for name, (preset, params) in CASES.items():
        summary = run(build_preset(preset, **params))
        assert summary.status == "complete", summary.error
        arrays = {key.replace("/", "__"): np.asarray(value) for key, value in summary.history.items()}
        np.savez_compressed(HERE / f"{name}.npz", **arrays)
        print(name, summary.steps, "steps")


if __name__ == "__main__":
    main()
