"""Request and response bodies of the HTTP API."""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Literal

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
    n_particles: int
    n_fluid: int
    n_wall: int
    n_body: int
    dt: float = Field(description="s")
    steps: int
    t_end: float = Field(description="s")
    wall_seconds: float = Field(description="expected wall time, s")
    memory_bytes: float = Field(description="expected peak memory, bytes")
    velocity_scale: float = Field(description="m/s")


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


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    version: str
    workers: int
    busy_workers: int
    dispatcher_alive: bool
    queued: int
    running: int
    tokens_required: bool


def iso(epoch: float | None) -> datetime | None:
    return None if epoch is None else datetime.fromtimestamp(epoch, tz=timezone.utc)
