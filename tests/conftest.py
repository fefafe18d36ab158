"""Suite-wide settings: no Rerun telemetry, no GUI backends, repo paths."""

import os
from pathlib import Path

import pytest

from graphnav.config.packaged import CONFIG_DIR

os.environ["RERUN_TELEMETRY_ENABLED"] = "false"
os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
CONFIGS = CONFIG_DIR


@pytest.fixture
def default_config_path() -> Path:
    return CONFIGS / "default.toml"
