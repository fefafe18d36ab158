"""How fast could the main job and the error budget be with the kernels they call?

For each job's runs (the README's main job: ``graphnav compare CONFIG --variants
main_job``, 8 seeds x its variants, or with ``--variants none`` 8 seeds x the back-ends
ekf and smoother; the error budget: ``graphnav budget CONFIG --runs 4``, every variant of
the source registry x the back-ends), one short closed loop per (variant, back-end) is
profiled in its own process with experiments/profile_loop.py ``--kernels``: the loop's
CPU per frame, the part of it spent inside OpenCV calls, and the estimator's. Scaled
to the job (runs x frames per run / cores) these give

* the job's projected wall time at the loop's measured speed (no set-up, no tail: a
  little below what the job takes);
* its floor with these kernels: every frame costing only its OpenCV calls and its
  estimator, as if the Python and numpy around them were free.

A job whose floor is above its target cannot meet the target by any Python-side
change: it needs faster image kernels or fewer of them (a lab of lower fidelity).

    .venv/bin/python experiments/job_floor.py graphnav/configs/paper_known_depth.toml \\
        [--job main|budget|both] [--variants main_job|none|FILE] [--duration 30]
        [--jobs CORES] [--cores CORES]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from graphnav.evaluation.budget_registry import DEFAULT_REGISTRY  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

__all__ = [
    "BACKENDS",
    "REPO",
    "TABLE1_RUN_S",
    "Profiled",
    "main",
    "profile",
    "variants",
]

# Mean simulated length of a Table I run [s] (the 16 runs of `graphnav compare
# graphnav/configs/paper_known_depth.toml`: 129.4-131.5 s, their duration_s)
TABLE1_RUN_S = 130.7
BACKENDS = ("ekf", "smoother")


@dataclass(frozen=True)
class Profiled:
    loop_ms: float  # loop CPU per frame (set-up and finish aside)
    opencv_ms: float  # of which inside OpenCV calls
    estimator_ms: float  # of which the estimator

    @property
    def floor_ms(self) -> float:
        return self.opencv_ms + self.estimator_ms


def variants(
    config: Path, job: str, registry: Path, variants_file: str = "none"
) -> list[tuple[str, Path, list[str], str, int]]:
    """(name, config, overrides, back-end, runs) of each run kind of ``job``: "main" (the
    variants of ``variants_file``, or the config with each of BACKENDS, 8 seeds) or
    "budget" (graphnav.evaluation.budget_registry's variants x BACKENDS, 4 seeds)."""
    if job == "main" and variants_file != "none":
        from graphnav import config as config_mod
        from graphnav.config.packaged import CONFIG_DIR
        from graphnav.evaluation.variants import load_variants, variants_path

        found, _ = load_variants(variants_path(variants_file), config_mod.load(config))
        return [
            (v.label, CONFIG_DIR / f"{v.config_name}.toml" if v.config_name else config,
             [f"{k}={_toml(x)}" for k, x in v.overrides], v.backend, 8)
            for v in found
        ]  # fmt: skip
    if job == "main":
        return [("main job", config, [], b, 8) for b in BACKENDS]
    from graphnav.evaluation.budget_registry import load_registry, variant_sources

    return [
        (name, config, [o for src in off for o in src.off], b, 4)
        for name, _, _, off in variant_sources(load_registry(registry))
        for b in BACKENDS
    ]


def _toml(value: object) -> str:
    """A --set value as TOML (booleans lower case, strings quoted)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, str) else str(value)


def profile(config: Path, overrides: list[str], backend: str, duration_s: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "p.json"
        cmd = [sys.executable, str(REPO / "experiments" / "profile_loop.py"), str(config),
               "--backend", backend, "--duration", str(duration_s), "--kernels",
               "--json", str(out)]  # fmt: skip
        for o in overrides:
            cmd += ["--set", o]
        res = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
        if res.returncode != 0:
            raise SystemExit(f"profile_loop failed for {backend} {overrides}:\n{res.stderr}")
        return json.loads(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("--job", choices=("main", "budget", "both"), default="both")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated s per profile")
    ap.add_argument("--run-s", type=float, default=TABLE1_RUN_S, help="simulated s per run")
    ap.add_argument("--cores", type=int, default=os.cpu_count() or 1)
    ap.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="profiles run at once (default: the cores, as the jobs run)",
    )
    ap.add_argument("--sources", type=Path,
                    default=DEFAULT_REGISTRY)  # fmt: skip
    ap.add_argument("--variants", default="main_job",
                    help="the main job's variants file, or none: ekf and smoother")  # fmt: skip
    args = ap.parse_args()

    from concurrent.futures import ThreadPoolExecutor

    jobs = ["main", "budget"] if args.job == "both" else [args.job]
    todo = {j: variants(args.config, j, args.sources, args.variants) for j in jobs}
    # one profile per distinct (config, overrides, back-end)
    keys = sorted({(str(c), tuple(o), b) for j in jobs for _, c, o, b, _ in todo[j]})
    print(f"{len(keys)} profiles of {args.duration:g} s ({args.jobs} at once) ...", flush=True)

    def one(key):
        c, o, b = key
        d = profile(Path(c), list(o), b, args.duration)
        return key, Profiled(d["loop_cpu_ms_per_frame"], d["loop_opencv_ms_per_frame"],
                             d["estimator_ms_per_frame"])  # fmt: skip

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = dict(pool.map(one, keys))

    from graphnav import config as config_mod

    rate = config_mod.load(args.config).sensors.camera.rate_hz
    frames = args.run_s * rate
    for j in jobs:
        print(f"\n{j}: {args.config.name}, {args.run_s:g} s per run ({frames:.0f} frames), "
              f"{args.cores} cores")  # fmt: skip
        print(f"{'variant':<26}{'backend':<10}{'runs':>5}{'loop ms':>9}{'OpenCV ms':>11}"
              f"{'estim. ms':>11}{'floor ms':>10}")  # fmt: skip
        loop_s = floor_s = 0.0
        for n, c, o, b, runs in todo[j]:
            p = results[(str(c), tuple(o), b)]
            print(f"{n:<26}{b:<10}{runs:>5}{p.loop_ms:>9.2f}{p.opencv_ms:>11.2f}"
                  f"{p.estimator_ms:>11.2f}{p.floor_ms:>10.2f}")  # fmt: skip
            loop_s += runs * frames * p.loop_ms / 1e3
            floor_s += runs * frames * p.floor_ms / 1e3
        print(f"{j}: projected wall at the loop's speed {loop_s / args.cores / 60:.1f} min; "
              f"floor (OpenCV + estimator only) {floor_s / args.cores / 60:.1f} min")  # fmt: skip


if __name__ == "__main__":
    main()
