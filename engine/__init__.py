"""Stabilized incompressible SPH engine for tsunami bridge-washout studies."""

__version__ = "0.1.0"

from .presets import PRESETS, build_preset  # noqa: E402
from .run import RunSummary, run  # noqa: E402
from .scene import Scene, SceneError, load_scene  # noqa: E402

__all__ = ["PRESETS", "RunSummary", "Scene", "SceneError", "build_preset", "load_scene", "run"]
