"""Write a smoother graph window, as the recorder receives it, to a JSON file here.

A closed-loop run of a packaged config with the smoother (``--duration`` simulated
seconds); the snapshot is the last one the run hands to ``log_graph``.

    python tests/recording/data/capture_window.py [--config default.toml] [--duration 8]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

from graphnav import config as config_mod
from graphnav.config.packaged import CONFIG_DIR
from graphnav.recording.recorder import Recorder
from graphnav.runtime.closed_loop import run_closed_loop

__all__ = ["main"]

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    """Run, keep the last graph snapshot, write it to ``window_<config>.json``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=8.0, help="simulated seconds")
    ap.add_argument("--config", default="default.toml", help="a packaged config")
    args = ap.parse_args(argv)
    cfg = config_mod.apply_overrides(
        config_mod.load(CONFIG_DIR / args.config),
        [f"run.closed_loop_max_s={args.duration}", 'estimator.backend="smoother"'],
    )
    last: dict = {}
    original = Recorder.log_graph

    def keep(self, t_s, nodes, edges):  # noqa: ANN001, ANN202
        last.update(t_s=t_s, nodes=[list(n) for n in nodes], edges=[[f, list(k)] for f, k in edges])
        return original(self, t_s, nodes, edges)

    Recorder.log_graph = keep
    with tempfile.TemporaryDirectory() as tmp:
        run_closed_loop(cfg, Path(tmp) / "run", rerun_path=Path(tmp) / "run.rrd", progress=False)
    for node in last["nodes"]:
        node[2] = None if not math.isfinite(node[2]) else node[2]
    name = f"window_{Path(args.config).stem}.json"
    (HERE / name).write_text(json.dumps(last, indent=0) + "\n")
    print(f"t = {last['t_s']} s: {len(last['nodes'])} nodes, {len(last['edges'])} factors")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
