"""The Docker files say what the service understands (no Docker engine runs in CI, so
the image itself is not built here): every ISPH_ variable compose sets is a setting,
the API runs on the dask executor against the compose scheduler, and the image runs
as a non-root user with a health check."""

from __future__ import annotations

from pathlib import Path

import yaml

from service.settings import Settings

DOCKER = Path(__file__).resolve().parents[2] / "docker"


def test_compose_sets_only_known_settings_and_wires_dask():
    compose = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    services = compose["services"]
    assert {"api", "scheduler", "worker"} <= set(services)
    assert services["worker"]["deploy"]["replicas"] == 2
    env = services["api"]["environment"]
    fields = {name.upper() for name in Settings.model_fields}
    for key in env:
        assert key.startswith("ISPH_") and key.removeprefix("ISPH_") in fields, key
    assert env["ISPH_EXECUTOR"] == "dask" and env["ISPH_SCHEDULER_ADDRESS"] == "tcp://scheduler:8786"
    shared = {v.split(":")[0] for v in services["api"]["volumes"]} & {
        v.split(":")[0] for v in services["worker"]["volumes"]
    }
    assert shared == {"isph-data"}  # stores on storage the API and every worker reach
    assert "ISPH_TOKENS" in env  # it listens on all interfaces, so tokens are required


def test_dockerfile_runs_unprivileged_with_a_health_check():
    text = (DOCKER / "Dockerfile").read_text()
    assert "FROM python:3.11-slim" in text and "USER isph" in text
    assert "HEALTHCHECK" in text and "/health" in text
    assert 'CMD ["isph", "serve"]' in text and ".[service,dask]" in text
