"""Checkpoints: the full state of a run in one HDF5 file, written atomically.

`DIR/checkpoint.h5` holds every per-particle array, the bodies (orientation, velocity,
bearing state), the effects' counters (inflow travel since the last injected column,
particles injected and removed), the clock (t, step), the stepper's own state (the
matrix its multigrid hierarchy was built from, so that the resumed run rebuilds the
very same hierarchy) and the loop's position in every output (history rows, snapshots,
the next output times). It is written to `checkpoint.h5.partial`, flushed to disk and
renamed over the old one, so a checkpoint that exists is always complete.

A checkpoint knows the scene it belongs to (a SHA-256 of the scene's JSON), the engine
version and the layout of its state; resuming with any of them different, or from a
file that cannot be read, is refused with a message saying which.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import h5py
import numpy as np

from . import __version__
from .errors import ResumeError
from .state import PER_PARTICLE, BodyState, ParticleState

CHECKPOINT_NAME = "checkpoint.h5"
# bump when the saved state changes shape (2: bodies keep no lagged acceleration;
# 3: particles keep the density part of their pressure, p_density)
LAYOUT = 4  # 4: the bearings' force window holds the moment about y too


def scene_differences(old, new, path: str = "") -> list[tuple[str, object, object]]:
    """(dotted path, old value, new value) of every leaf where two scenes (plain JSON data)
    differ, in document order."""
    if isinstance(old, dict) and isinstance(new, dict):
        found = []
        for key in list(old) + [k for k in new if k not in old]:
            found += scene_differences(old.get(key), new.get(key), f"{path}.{key}" if path else str(key))
        return found
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        found = []
        for k, (a, b) in enumerate(zip(old, new)):
            found += scene_differences(a, b, f"{path}[{k}]")
        return found
    return [] if old == new else [(path, old, new)]


def scene_digest(scene_json: str) -> str:
    return hashlib.sha256(scene_json.encode()).hexdigest()


@dataclass
class LoopPosition:
    """Where the time loop stands in its outputs."""

    next_record: float
    next_snapshot: float | None
    next_checkpoint: float | None
    history_rows: int
    snapshots: int
    wall_seconds: float
    stage_seconds: dict[str, float] = field(default_factory=dict)


@dataclass
class Checkpoint:
    state: ParticleState
    stepper: dict
    recorder: dict
    loop: LoopPosition
    scene_json: str


def _body_to_json(body: BodyState) -> dict:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(body).items()}


def _body_from_json(data: dict) -> BodyState:
    # every field declared as an array (its annotation names ndarray) comes back as one
    arrays = {f.name for f in fields(BodyState) if "ndarray" in str(f.type)}
    return BodyState(
        **{k: (np.asarray(v, dtype=float) if k in arrays and v is not None else v) for k, v in data.items()}
    )


def save(directory: Path, checkpoint: Checkpoint) -> Path:
    """Write `directory/checkpoint.h5` atomically and return its path."""
    final = Path(directory) / CHECKPOINT_NAME
    partial = final.with_name(CHECKPOINT_NAME + ".partial")
    state = checkpoint.state
    with h5py.File(partial, "w") as f:
        f.attrs.update(
            {
                "engine_version": __version__,
                "layout": LAYOUT,
                "scene_digest": scene_digest(checkpoint.scene_json),
                "scene": checkpoint.scene_json,
                "t": state.t,
                "step": state.step,
                "sigma_ref": state.sigma_ref,
                "counters": json.dumps(state.counters),
                "bodies": json.dumps([_body_to_json(b) for b in state.bodies]),
                "loop": json.dumps(asdict(checkpoint.loop)),
                "recorder": json.dumps(checkpoint.recorder),
                "first_dt": json.dumps(checkpoint.stepper["first_dt"]),
            }
        )
        particles = f.create_group("particles")
        for name in PER_PARTICLE:
            particles.create_dataset(name, data=getattr(state, name))
        solver = f.create_group("solver")
        for key, value in checkpoint.stepper["solver"].items():
            solver.create_dataset(key, data=value)
        f.flush()
        os.fsync(f.id.get_vfd_handle())
    os.replace(partial, final)
    return final


def saved_time(directory: Path) -> float | None:
    """The simulated time of the checkpoint in `directory`, or None if there is none
    that can be read."""
    path = Path(directory) / CHECKPOINT_NAME
    try:
        with h5py.File(path, "r") as f:
            return float(f.attrs["t"])
    except (OSError, KeyError):
        return None


def load(directory: Path, scene_json: str | None = None) -> Checkpoint:
    """Read `directory/checkpoint.h5`; with `scene_json`, refuse a checkpoint of another scene."""
    path = Path(directory) / CHECKPOINT_NAME
    if not path.exists():
        raise ResumeError(
            f"resume: no checkpoint in {directory} (there is no {CHECKPOINT_NAME}); nothing to resume. "
            "Start afresh without resuming (isph run without --resume; run() without resume=True), or set "
            "checkpoint_interval so that runs can resume"
        )
    try:
        with h5py.File(path, "r") as f:
            attrs = dict(f.attrs)
            for required in ("layout", "engine_version", "scene_digest"):
                if required not in attrs:
                    raise ResumeError(f"resume: {path} is not a checkpoint of this engine (no {required!r})")
            if int(attrs["layout"]) != LAYOUT:
                raise ResumeError(
                    f"resume: {path} has state layout {int(attrs['layout'])}, this engine ({__version__}) "
                    f"reads layout {LAYOUT}; resume it with the engine version that wrote it "
                    f"({attrs['engine_version']}) or start afresh"
                )
            if scene_json is not None and attrs["scene_digest"] != scene_digest(scene_json):
                changed = scene_differences(json.loads(str(attrs["scene"])), json.loads(scene_json))
                shown = "; ".join(
                    f"{field}: {was!r} in the checkpoint, {now!r} given" for field, was, now in changed[:4]
                )
                more = f" (and {len(changed) - 4} more)" if len(changed) > 4 else ""
                shown = shown or "its digest differs"
                raise ResumeError(
                    f"resume: the checkpoint in {directory} belongs to another scene ({shown}{more}); a run "
                    "goes on only with the scene that wrote it, t_end included, so resume with that scene "
                    "(isph run --resume --out DIR alone takes it from the checkpoint), or start afresh in "
                    "another output directory"
                )
            arrays = {name: f["particles"][name][()] for name in PER_PARTICLE}
            solver = {key: f["solver"][key][()] for key in f["solver"]}
    except ResumeError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise ResumeError(f"resume: cannot read the checkpoint {path}: it is damaged ({exc})") from None
    state = ParticleState(
        **arrays,
        sigma_ref=float(attrs["sigma_ref"]),
        t=float(attrs["t"]),
        step=int(attrs["step"]),
        bodies=[_body_from_json(b) for b in json.loads(attrs["bodies"])],
        counters=json.loads(attrs["counters"]),
    )
    stepper = {"first_dt": json.loads(attrs["first_dt"]), "solver": solver}
    return Checkpoint(
        state=state,
        stepper=stepper,
        recorder=json.loads(attrs["recorder"]),
        loop=LoopPosition(**json.loads(attrs["loop"])),
        scene_json=str(attrs["scene"]),
    )
