"""From a job request to a validated scene, its estimate and the limits it must meet."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

from pydantic import BaseModel

from engine.estimate import Estimate, estimate
from engine.geometry import shape_lattice_points
from engine.presets import PRESETS, build_preset
from engine.scene import Scene, SceneError, load_scene

from .errors import ApiError, split_field
from .schemas import JobRequest
from .store import NewJob


@dataclass(frozen=True)
class Resolved:
    scene: Scene
    estimate: Estimate

    def new_job(self, request: JobRequest) -> NewJob:
        """The job to store for this request."""
        return NewJob(
            scene=self.scene.model_dump(mode="json"),
            t_end=self.scene.t_end,
            request_digest=request_digest(request),
            preset=request.preset,
            parameters=request.parameters if request.preset is not None else None,
            estimate=self.estimate.as_dict(),
        )


def request_digest(request: BaseModel) -> str:
    canonical = json.dumps(request.model_dump(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def build_scene(request: JobRequest) -> Scene:
    """The scene a request describes; an invalid one is a 422 naming the field."""
    try:
        if request.preset is not None:
            if request.preset not in PRESETS:
                raise ApiError(
                    422,
                    f"preset: unknown preset {request.preset!r}; choose from {', '.join(PRESETS)}",
                    field="preset",
                )
            return build_preset(request.preset, **request.parameters)
        return load_scene(request.scene)
    except SceneError as exc:
        field, _ = split_field(str(exc))
        if field is not None and request.scene is not None and field != "scene":
            field = f"scene.{field}"
        raise ApiError(422, str(exc), field=field) from None


def limit_fields(request: JobRequest | None) -> dict[str, str]:
    """Where a request gives the spacing and the end time, the fields a limit's refusal
    names: parameters.dx for a preset, scene.numerics.dx for a scene (bare for none)."""
    if request is not None and request.scene is not None:
        return {"dx": "scene.numerics.dx", "t_end": "scene.t_end", "dt": "scene.numerics.dt"}
    if request is not None:
        return {"dx": "parameters.dx", "t_end": "parameters.t_end", "dt": "parameters.dt"}
    return {"dx": "dx", "t_end": "t_end", "dt": "dt"}


def _particle_refusal(n: str, settings, fields: dict[str, str]) -> ApiError:
    return ApiError(
        422,
        f"particles: the scene has {n} particles, above this service's limit of "
        f"{settings.max_particles}; use a larger dx",
        field=fields["dx"],
        limit="max_particles",
        limit_value=settings.max_particles,
    )


def _steps_refusal(scene: Scene, cost: Estimate, settings, fields: dict[str, str]) -> ApiError:
    """Too many steps: from a fixed dt, name it; from the CFL rule, the spacing."""
    fixed = scene.numerics.dt is not None
    advice = (
        "its fixed dt sets them: use a larger dt (or leave it out for the CFL rule's)"
        if fixed
        else "check its speeds and forces, or use a larger dx"
    )
    return ApiError(
        422,
        f"steps: the scene needs about {cost.steps} time steps of {cost.dt:.3g} s to t_end = "
        f"{scene.t_end:g} s, above this service's limit of {settings.max_steps}; {advice}",
        field=fields["dt" if fixed else "dx"],
        limit="max_steps",
        limit_value=settings.max_steps,
    )


def assess(scene: Scene, settings, request: JobRequest | None = None) -> tuple[Estimate, ApiError | None]:
    """The scene's estimate and the per-job limit it breaks, if any, naming the field of
    `request` that sets what the limit counts (limit_fields).

    Raises (422) for a scene that cannot even be estimated: one too big to count (the
    lattice bound is checked before any particle is built) or one the engine refuses."""
    fields = limit_fields(request)
    # An upper bound on the particle count, counted before building anything, so that a tiny
    # dx is refused without first allocating billions of particles.
    bound = shape_lattice_points(scene)
    if bound > 50 * settings.max_particles:
        raise _particle_refusal(f"up to {bound:.3g}", settings, fields)
    try:
        cost = estimate(scene)
    except SceneError as exc:
        field, _ = split_field(str(exc))
        raise ApiError(422, str(exc), field=field) from None
    if cost.n_particles > settings.max_particles:
        return cost, _particle_refusal(str(cost.n_particles), settings, fields)
    if scene.t_end > settings.max_t_end:
        return cost, ApiError(
            422,
            f"t_end: {scene.t_end:g} s is above this service's limit of {settings.max_t_end:g} s simulated",
            field=fields["t_end"],
            limit="max_t_end",
            limit_value=settings.max_t_end,
        )
    if cost.steps > settings.max_steps:
        return cost, _steps_refusal(scene, cost, settings, fields)
    # Last: what the inflow adds grows with t_end, so a t_end above its own limit says so first.
    if cost.n_particles_end > settings.max_particles:
        return cost, ApiError(
            422,
            f"particles: the scene starts with {cost.n_particles} particles and its inflow adds "
            f"{cost.n_added} by t_end ({cost.n_particles_end} in all), above this service's limit of "
            f"{settings.max_particles}; use a shorter t_end or a larger dx",
            field=fields["t_end"],
            limit="max_particles",
            limit_value=settings.max_particles,
        )
    return cost, None


def check_limits(scene: Scene, settings, request: JobRequest | None = None) -> Estimate:
    """The scene's estimate, once it passes every per-job limit (422 otherwise)."""
    cost, refusal = assess(scene, settings, request)
    if refusal is not None:
        raise refusal
    return cost


def with_checkpoints(scene: Scene, cost: Estimate, settings) -> Scene:
    """The scene, with a checkpoint interval if it has none, so that a job whose worker
    dies resumes instead of starting again: t_end * settings.checkpoint_seconds / the
    estimated wall time, a checkpoint every checkpoint_seconds of work. Each costs a flush
    of the store and the state's write (75 ms for the demo's 2.6k particles, 20 of them
    were 1.5 of its 5.1 s), so a job estimated shorter than that gets an interval past its
    t_end: it writes a checkpoint only where it is stopped or re-queued, which needs the
    interval set."""
    if scene.output.checkpoint_interval is not None:
        return scene
    interval = scene.t_end * settings.checkpoint_seconds / max(cost.wall_seconds, 1e-9)
    output = scene.output.model_copy(update={"checkpoint_interval": interval})
    return scene.model_copy(update={"output": output})


def resolve(request: JobRequest, settings) -> Resolved:
    """What a job request runs: its scene, with checkpoints, and its estimate, once the
    scene passes every per-job limit (422 naming the field otherwise). POST /jobs and
    every case of POST /sweeps go through here."""
    scene = build_scene(request)
    cost = check_limits(scene, settings, request)
    return Resolved(with_checkpoints(scene, cost, settings), cost)
