"""Request and response bodies of the HTTP API."""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Status = Literal["accepted", "running", "successful", "failed", "dismissed"]
ParameterValue = float | int | bool | str | None


class JobRequest(BaseModel):
    """A preset with parameters, or a whole scene (as `isph scene` prints it)."""

    model_config = ConfigDict(extra="forbid")

    preset: str | None = Field(None, description="preset name, see GET /presets", examples=["bridge_washout"])
    parameters: dict[str, ParameterValue] = Field(
        default_factory=dict, description="preset parameters", examples=[{"dx": 0.5, "girder": "bearing"}]
    )
    scene: dict[str, Any] | None = Field(None, description="a complete scene (engine.scene.Scene as JSON)")

    @model_validator(mode="after")
    def _one_source(self) -> JobRequest:
        if (self.preset is None) == (self.scene is None):
            raise ValueError("give either `preset` (with `parameters`) or `scene`, not both or neither")
        if self.scene is not None and self.parameters:
            raise ValueError("`parameters` apply to presets; put the values in the scene instead")
        return self


class Link(BaseModel):
    href: str
    rel: str
    type: str = "application/json"
    title: str | None = None


class EstimateInfo(BaseModel):
    n_particles: int = Field(description="particles at the start")
    n_particles_end: int | None = Field(
        None,
        description="particles at t_end: the start's and those an inflow adds until an outflow takes "
        "about as many (engine/estimate.py)",
    )
    n_fluid: int
    n_wall: int
    n_body: int
    dt: float = Field(description="s")
    steps: int
    t_end: float = Field(description="s")
    wall_seconds: float = Field(description="expected wall time, s")
    memory_bytes: float = Field(description="expected peak memory, bytes")
    velocity_scale: float = Field(description="m/s")
    at_rest: bool | None = Field(
        None, description="nothing drives a flow, so the pressure solve has next to nothing to do"
    )
    ppe_iterations: float | None = Field(None, description="expected pressure-solve iterations per step")
    n_added: int | None = Field(None, description="particles an inflow adds by t_end")
    n_particles_mean: float | None = Field(None, description="mean particle count over the run")
    stage_shares: dict[str, float] | None = Field(
        None,
        description="each stage's expected fraction of a step's time, by the accuracy-cost study's "
        "mean seconds per particle-step of that stage (a rough guide to what each effect costs)",
    )
    warnings: list[str] = Field(
        default_factory=list,
        description="what the scene's settings weaken in the answer, each naming the field to change: a body "
        "its particles cover by more than 5% off its shape, a fixed dt the CFL check will stop, a history "
        "of too few rows (engine/advice.py)",
    )


class JobInfo(BaseModel):
    """A job's state (OGC API - Processes 1.0 statusInfo, plus simulation facts)."""

    id: str
    jobID: str
    type: Literal["process"] = "process"
    processID: str = Field(description="the preset name, or 'scene'")
    status: Status
    message: str
    progress: int = Field(ge=0, le=100)
    created: datetime
    started: datetime | None = None
    finished: datetime | None = None
    updated: datetime
    sim_time: float = Field(description="simulated time reached, s")
    t_end: float = Field(description="s")
    step: int
    resumes: int = Field(0, description="times the job resumed from its checkpoint after losing its worker")
    resumed_from: float | None = Field(None, description="simulated time of the last resume, s")
    parameters: dict[str, ParameterValue] | None = None
    estimate: EstimateInfo | None = None
    summary: dict[str, Any] | None = Field(None, description="the engine's run summary, once finished")
    sweep_id: str | None = Field(None, description="the sweep this job is a case of, if any")
    queue_position: int | None = Field(
        None, description="while queued: the jobs queued ahead of this one (0: it starts next)"
    )
    expected_start_seconds: float | None = Field(
        None,
        description="while queued: when it is expected to start, s from now, from the estimates of the "
        "jobs running and queued ahead of it (service/queue.py)",
    )
    purged: datetime | None = Field(
        None,
        description="when its results were removed (DELETE ?purge=true, retention); they answer 410 since",
    )
    links: list[Link]


class JobList(BaseModel):
    jobs: list[JobInfo]
    total: int
    limit: int
    offset: int
    links: list[Link]


class BodyHistory(BaseModel):
    body: str
    quantity: str
    units: str
    time_units: str
    status: str | None = Field(None, description="the store's status: running, complete or failed")
    time: list[float | None]
    components: list[str] | None = None
    values: list[list[float | None]] | list[float | None]


class StationHistory(BaseModel):
    """A scene's gauges (water level) or probes (pressure), one column per station."""

    quantity: str = Field(description="level (gauges) or pressure (probes)")
    units: str
    time_units: str
    names: list[str] = Field(description="the stations, in the order of the values' columns")
    positions: list[list[float]] = Field(
        description="gauges: the horizontal position of each (x in 2D, x, y in 3D), m; probes: its point, m"
    )
    status: str | None = Field(None, description="the store's status: running, complete or failed")
    time: list[float | None]
    values: list[list[float | None]] = Field(description="a row per time, a column per station")


class SeriesValues(BaseModel):
    units: str
    values: list[float | None]


class Diagnostics(BaseModel):
    status: str | None = None
    time: list[float | None]
    series: dict[str, SeriesValues]


class BodyList(BaseModel):
    bodies: list[str]


class PlotList(BaseModel):
    plots: list[str]
    links: list[Link]


class ParameterInfo(BaseModel):
    name: str
    type: Literal["number", "integer", "boolean", "string"]
    default: ParameterValue
    units: str
    description: str
    dims: list[int] = Field(
        description="the dimensions (2, 3) whose scenes the parameter shapes; given for another it is refused"
    )
    needs: dict | None = Field(
        None,
        description="the values of another parameter it needs, {parameter, values} (a bearing's friction: "
        "girder = bearing); given without them it is refused",
    )


class PresetSummary(BaseModel):
    name: str
    description: str
    links: list[Link]


class PresetInfo(BaseModel):
    name: str
    description: str
    parameters: list[ParameterInfo]
    parameters_schema: dict[str, Any] = Field(description="JSON schema of the `parameters` object")


class PresetList(BaseModel):
    presets: list[PresetSummary]


class EstimateResponse(EstimateInfo):
    within_limits: bool
    limits: dict[str, float]
    refusal: str | None = Field(None, description="why POST /jobs would refuse this scene, if it would")
    jobs_ahead: int | None = Field(
        None, description="jobs running or queued on this service that a job submitted now would wait behind"
    )
    expected_wait_seconds: float | None = Field(
        None,
        description="how long a job submitted now would wait for a worker, s, from the estimates of the "
        "jobs ahead of it (none where the service does not run its jobs itself)",
    )


SweepValues = Annotated[list[ParameterValue], Field(min_length=1)]


class SweepRequest(BaseModel):
    """A preset and its cases: a `grid` (one case per combination of its values) or an
    explicit list of `cases`; `parameters` go to every case (a case's own value wins)."""

    model_config = ConfigDict(extra="forbid")

    preset: str = Field(description="preset name, see GET /presets", examples=["bridge_washout"])
    parameters: dict[str, ParameterValue] = Field(
        default_factory=dict,
        description="preset parameters common to every case",
        examples=[{"dx": 0.5, "t_end": 0.3, "girder": "bearing"}],
    )
    grid: dict[str, SweepValues] | None = Field(
        None,
        min_length=1,
        description="parameter -> values; the cases are the Cartesian product (the last parameter "
        "varies fastest)",
        examples=[{"inflow_velocity": [8.0, 12.0], "friction": [0.3, 3.0]}],
    )
    cases: list[dict[str, ParameterValue]] | None = Field(
        None,
        min_length=1,
        description="one case per entry, each its own parameter values",
        examples=[[{"inflow_velocity": 8.0}, {"inflow_velocity": 12.0, "friction": 0.3}]],
    )

    @model_validator(mode="after")
    def _one_source(self) -> SweepRequest:
        if (self.grid is None) == (self.cases is None):
            raise ValueError("give either `grid` or `cases`, not both or neither")
        return self


class SweepCase(BaseModel):
    """One case of a sweep and the state of its job."""

    case: int = Field(description="the case's number, from 0, in the order of the grid or list")
    name: str
    parameters: dict[str, ParameterValue] = Field(description="the case's own values")
    left_out: list[str] = Field(
        default_factory=list,
        description="common parameters this case left out: in a sweep over dim, those that shape only "
        "the other dimension's scenes (a 3D span in a 2D case)",
    )
    job_id: str
    status: Status
    progress: int = Field(ge=0, le=100)
    message: str
    sim_time: float = Field(description="simulated time reached, s")
    links: list[Link]


class ShapeWeightCheck(BaseModel):
    """The bearings' verdict had the body its shape's weight (its particles weigh more than
    5% off it; engine.body_figures.shape_weight_check)."""

    weight_ratio: float = Field(description="the run's mass of the body over its shape's")
    utilisation: float | None = Field(
        None,
        description="the bearings' largest share of the capacity the shape's weight gives, up to the release",
    )
    crossing_time: float | None = Field(
        None, description="when the settled force first reached that capacity, s; null if it never did"
    )


class BodyPeaks(BaseModel):
    """What a case did to one body, from its job's results store (null: no rows yet)."""

    body: str
    motion: Literal["fixed", "free", "bearing"] | None = Field(
        None, description="the body's motion in the scene"
    )
    peak_force_x: float | None = Field(
        None,
        description="largest streamwise force (force x) over time, N/m in 2D, N in 3D; for a body whose "
        "bearings gave way, over the rows up to the release (the load where it stood)",
    )
    smoothed_peak_force_x: float | None = Field(
        None,
        description="largest mean of force x over any 0.1 s (engine.forces.DESIGN_WINDOW): the peak without "
        "the one-step impact spike, N/m in 2D, N in 3D",
    )
    impact_time: float | None = Field(
        None, description="the impact: the first time |force x| is above 5% of its largest value, s"
    )
    impact_end: float | None = Field(
        None,
        description="where the impact mean ends: the release time if the bearings gave way, else the "
        "last row, s",
    )
    impact_mean_force_x: float | None = Field(
        None,
        description="mean of force x from impact_time to impact_end (the load the bearings carried until "
        "they gave way, or to the last row), N/m in 2D, N in 3D",
    )
    peak_uplift: float | None = Field(
        None, description="largest force z over time (up to the release, as peak_force_x), N/m in 2D, N in 3D"
    )
    release_time: float | None = Field(
        None, description="first time the body was `released` (its bearings gave way), s; null if never"
    )
    release_force_x: float | None = Field(
        None,
        description="the settled force x the bearings gave way under: its mean over the bearing's "
        "release_window up to the release, N/m in 2D, N in 3D; null if they held",
    )
    release_cause: Literal["sliding", "lifting", "overturning"] | None = Field(
        None,
        description="the criterion the settled load broke at the release: sliding (the horizontal force "
        "beat friction and shear capacity), lifting (the net uplift, or both lines of bearings), "
        "overturning (the force's moment lifted one line of bearings); null if they held",
    )
    bearing_utilisation: float | None = Field(
        None,
        description="the bearings' largest |F_h| / (mu max(W - F_z, 0) + shear capacity) over the rows "
        "recorded while they held, F the force's mean over the release window (1: at capacity); null "
        "for a body without bearings",
    )
    bearing_utilisation_time: float | None = Field(
        None,
        description="when the bearings came closest to their capacity while they held, s: at the end of "
        "a run whose bearings held, their load was still rising",
    )
    bearing_lift_utilisation: float | None = Field(
        None,
        description="the bearings' largest share of a line's hold-down the load took off it over the rows "
        "recorded while they held: (W/2 - R)/((W + U)/2), R the line's reaction under the settled force "
        "and, where the bearing has a spacing, its moment about y; U the uplift capacity (1: a line "
        "lifts; without a spacing F_z/(W + U)); null for a body without bearings",
    )
    peak_force_x_after_release: float | None = Field(
        None,
        description="largest force x after the bearings gave way (the loose body carried, tumbling, "
        "landing), N/m in 2D, N in 3D; null if they held",
    )
    unseated_time: float | None = Field(
        None,
        description="when a body whose bearings gave way fell off its seat: the first time its centre was "
        "more than one particle spacing below where it had stood, s; null if it stayed on it",
    )
    final_speed: float | None = Field(
        None,
        description="the body's speed at the last row, m/s: above about 0.1 m/s it has not come to rest "
        "and final_displacement is not where it ends up",
    )
    final_displacement: dict[str, float | None] = Field(
        description="displacement at the last row, m: x and z in 2D, x, y and z in 3D"
    )
    shape_weight: ShapeWeightCheck | None = Field(
        None,
        description="for a body on bearings whose particles weigh more than 5% off its shape: the verdict "
        "with the shape's weight (the run's is against a friction capacity off by as much); null otherwise",
    )
    final_rotation: dict[str, float | None] = Field(
        default_factory=dict,
        description="rotation vector at the last row, rad: y (about the section's normal) in 2D, x, y "
        "and z in 3D",
    )


class SummaryRow(BaseModel):
    case: int
    name: str
    job_id: str
    status: Status
    sim_time: float = Field(description="simulated time the job reached, s")
    parameters: dict[str, ParameterValue] = Field(description="the case's own values")
    bodies: list[BodyPeaks]


class SweepSummary(BaseModel):
    """One row per case; `columns` is the header of the CSV form (`?format=csv`)."""

    columns: list[str]
    units: dict[str, str]
    rows: list[SummaryRow]
    convergence: list[str] = Field(
        default_factory=list,
        description="for cases that differ in dx alone at three or more spacings (once they have "
        "succeeded): each figure's observed order, Richardson extrapolation and GCI over the three "
        "finest (Celik et al. 2008), and whether the bearings' verdict is the same at every spacing",
    )


class SweepInfo(BaseModel):
    """A sweep, its cases with their jobs' states, and (but in GET /sweeps) its summary."""

    id: str
    preset: str
    status: Status = Field(
        description="the jobs' status if they all share one; else running while any is queued or running, "
        "then failed if any failed, dismissed if any was dismissed"
    )
    progress: int = Field(ge=0, le=100, description="mean progress of the jobs")
    counts: dict[str, int] = Field(description="jobs per status")
    created: datetime
    updated: datetime
    parameters: dict[str, ParameterValue] = Field(description="the parameters common to every case")
    grid: dict[str, list[ParameterValue]] | None = Field(None, description="the grid, for a grid sweep")
    n_cases: int
    estimated_wall_seconds: float = Field(description="the jobs' estimated wall times added up, s")
    cases: list[SweepCase]
    summary: SweepSummary | None = Field(None, description="per case, from its results (not in GET /sweeps)")
    links: list[Link]


class SweepList(BaseModel):
    sweeps: list[SweepInfo]
    total: int
    limit: int
    offset: int
    links: list[Link]


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    version: str
    executor: Literal["local", "dask"]
    executor_error: str | None = Field(None, description="why the executor cannot run jobs, if it cannot")
    workers: int
    threads_per_job: int | None = Field(
        None,
        description="engine threads of a job that started now: job_threads, or its share of the cores "
        "among the jobs then running (without job_threads a local job then follows its share as jobs "
        "start and end; None on dask without job_threads: each worker's share)",
    )
    busy_workers: int
    dispatcher_alive: bool
    queued: int
    running: int
    tokens_required: bool
    disk_free_bytes: int | None = Field(None, description="free space on the data directory's disk")
    keep_days: float | None = Field(
        None, description="days finished jobs' results are kept before they are purged (none: until purged)"
    )


def iso(epoch: float | None) -> datetime | None:
    return None if epoch is None else datetime.fromtimestamp(epoch, tz=timezone.utc)
