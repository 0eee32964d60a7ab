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
            # Jobs here take seconds: a checkpoint every 0.1 s of estimated work lets the
            # tests kill a worker that has one (the service's default, 60 s, would not).
            "checkpoint_seconds": 0.1,
        }
        return Settings(**(base | overrides))

    return make
