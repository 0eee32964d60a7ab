"""Fixtures for the service tests: real worker processes and a real SQLite file in tmp_path."""

from __future__ import annotations

import pytest

from service.settings import Settings


@pytest.fixture
def make_settings(tmp_path):
    def make(**overrides) -> Settings:
        base = {
            "data_dir": tmp_path / "data",
            "workers": 1,
            "heartbeat_seconds": 0.2,
            "heartbeat_timeout": 15.0,
            "poll_seconds": 0.05,
            "cancel_grace_seconds": 3.0,
        }
        return Settings(**(base | overrides))

    return make
