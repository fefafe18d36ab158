"""Two `graphnav compare` folders of one protocol, run for run: the paired change per back-end.

For each back-end in both folders and each metric, the per-seed difference AFTER - BEFORE
(the same config and seeds, e.g. the code before and after a change), its mean and
standard error (graphnav.evaluation.report.paired_stats), and whether the mean lies
within 2 standard errors of zero (the equivalence rule of docs/design/equivalence.md).
Closed-loop runs of two code versions diverge once an image differs, so this is a
statistical comparison of two samples of the same experiment, not a replay.

    .venv/bin/python experiments/before_after.py BEFORE_DIR AFTER_DIR [--metric rms_l2_m ...]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages

from graphnav.evaluation.report import paired_stats  # noqa: E402

__all__ = ["METRICS", "by_seed", "main", "table"]

# metric key of metrics.json -> (label, scale to the printed unit, unit)
METRICS = {
    "rms_l2_m": ("RMS L2", 1e3, "mm"),
    "rms_theta_deg": ("RMS theta", 1.0, "deg"),
    "path_rms_lateral_m": ("path RMS lateral", 1e3, "mm"),
}


def by_seed(folder: Path, backend: str, key: str) -> dict[int, float]:
    """{seed: metric} of the completed runs of ``backend`` in a compare folder."""
    out: dict[int, float] = {}
    runs = folder / "runs" / backend
    for run in sorted(runs.iterdir()) if runs.is_dir() else []:
        path = run / "metrics.json"
        if run.name.isdigit() and path.exists():
            value = json.loads(path.read_text()).get(key)
            if value is not None and math.isfinite(float(value)):
                out[int(run.name)] = float(value)
    return out


def table(before: Path, after: Path, keys: list[str]) -> tuple[list[str], bool]:
    """Printed rows and whether every paired mean lies within 2 standard errors."""
    backends = sorted(
        p.name for p in (after / "runs").iterdir() if (before / "runs" / p.name).is_dir()
    )
    rows = [
        f"{'back-end':<9} {'metric':<17} {'before':>9} {'after':>9} {'after - before':>19} "
        f"{'n':>2}  within 2 SE"
    ]
    ok = True
    for backend in backends:
        for key in keys:
            label, scale, unit = METRICS.get(key, (key, 1.0, ""))
            a, b = by_seed(after, backend, key), by_seed(before, backend, key)
            p = paired_stats(a, b)
            if p is None:
                continue
            seeds = sorted(set(a) & set(b))
            mean_b = scale * float(np.mean([b[s] for s in seeds]))
            mean_a = scale * float(np.mean([a[s] for s in seeds]))
            within = p["sem"] == 0.0 and p["mean"] == 0.0 or abs(p["mean"]) <= 2.0 * p["sem"]
            ok &= bool(within)
            diff = f"{scale * p['mean']:+.2f} +- {scale * p['sem']:.2f}"
            rows.append(
                f"{backend:<9} {label:<17} {mean_b:>9.3f} {mean_a:>9.3f} {diff:>15} {unit:<3} "
                f"{p['n']:>2}  {'yes' if within else 'NO'}"
            )
    return rows, ok


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path, help="output folder of `graphnav compare` (before)")
    ap.add_argument("after", type=Path, help="output folder of `graphnav compare` (after)")
    ap.add_argument("--metric", action="append", help="metrics.json key (repeatable)")
    args = ap.parse_args()
    for folder in (args.before, args.after):
        if not (folder / "runs").is_dir():
            raise SystemExit(f"{folder}: no runs/ folder (not a `graphnav compare` output)")
    rows, ok = table(args.before, args.after, args.metric or list(METRICS))
    print("\n".join(rows))
    print("all paired means within 2 standard errors" if ok else "NOT all within 2 SE")


if __name__ == "__main__":
    main()
