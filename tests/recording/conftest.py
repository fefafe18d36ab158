"""Recording tests: telemetry off before anything imports rerun; never a viewer."""

import os

os.environ["RERUN_TELEMETRY_ENABLED"] = "false"
os.environ["TELEMETRY_ENABLED"] = "false"
