"""The closed loop (sim -> vision -> estimator -> controller -> sim) and log replay.

The names that callers import from here (tests, experiments scripts and, before the
split of this module, the CLI and the evaluation tools), each defined in the module of
its concept:

* graphnav/runtime/closed_loop.py: :func:`run_closed_loop`, the closed loop, with its timing
  model and the vision processing time (graphnav.runtime.delivery);
* graphnav/runtime/replay.py: :func:`replay`, the open-loop replay of a recorded run log;
* graphnav/runtime/feed.py: feeding and gating samples (:func:`feed_sample`,
  :class:`FeedStats`, :func:`make_rechain`; the vision gate, :func:`estimate_at`,
  camera blackouts);
* graphnav/runtime/setup.py: the output folder (:func:`prepare_out_dir`), the recorder
  (:func:`_null_recorder`), the real front-end, the progress bar;
* graphnav/runtime/output.py: the trace, the run folder's outputs and metrics.json
  (:func:`json_safe`, :func:`evaluate_run_dir`);
* graphnav/runtime/path_metrics.py: path and map geometry (:func:`_scene_geometry`, lateral
  errors, clearance).

New code imports from those modules. A name is looked up in the module that uses it:
to patch what the loop calls, patch it there (e.g.
``graphnav.runtime.closed_loop.make_frontend``), not here.
"""

from __future__ import annotations

from graphnav.runtime.closed_loop import run_closed_loop
from graphnav.runtime.feed import FeedStats, feed_sample, make_rechain
from graphnav.runtime.output import json_safe
from graphnav.runtime.path_metrics import _scene_geometry
from graphnav.runtime.replay import replay
from graphnav.runtime.setup import _null_recorder, prepare_out_dir

__all__ = [
    "FeedStats",
    "_null_recorder",
    "_scene_geometry",
    "feed_sample",
    "json_safe",
    "make_rechain",
    "prepare_out_dir",
    "replay",
    "run_closed_loop",
]
