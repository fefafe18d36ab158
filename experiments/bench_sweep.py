"""Benchmark: a 64-run sweep (ideal vision) on a Dask LocalCluster of 1 and of 2 workers.

    python -m experiments.bench_sweep --out out/bench_sweep [--workers 1 2] [--max-s 10]

The sweep is experiments/sweeps/camera_jitter.toml with 8 seeds (4 points x 2
back-ends x 8 seeds = 64 runs) and ``run.closed_loop_max_s = MAX_S``. Each worker is
one process with one thread (as ``dask worker --nworkers N --nthreads 1``). Printed
per worker count: wall time of the sweep, and the CPU time (``time.process_time``)
each worker process spent during it (all its threads: the run, and Dask's event loop,
heartbeats and sampling profiler, whose cost grows with wall time), and the runs'
own CPU time (``cpu_s`` of results.parquet, the executing thread only) summed per
worker. On a machine shared with other jobs the wall
time is pessimistic; the CPU figures are not: with one core per worker, a sweep takes
about as long as its busiest worker's CPU time, so ``cpu(1 worker) / max cpu per
worker(2 workers)`` is the speed-up the second worker gives when it has a core.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _cpu_s() -> float:
    return time.process_time()


def bench(n_workers: int, out: Path, max_s: float) -> dict:
    from distributed import Client, LocalCluster

    from graphnav.evaluation.sweep import run_sweep

    text = (REPO / "experiments" / "sweeps" / "camera_jitter.toml").read_text()
    text = text.replace("seeds = { first = 0, count = 4 }", "seeds = { first = 0, count = 8 }")
    sweep = out / "bench64.toml"
    out.mkdir(parents=True, exist_ok=True)
    sweep.write_text(text)
    with (
        LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        cpu0 = client.run(_cpu_s)
        t0 = time.perf_counter()
        run_sweep(
            sweep,
            out_dir=out / f"workers{n_workers}",
            scheduler=cluster.scheduler_address,
            overrides=[f"run.closed_loop_max_s={max_s}"],
            progress=False,
        )
        wall_s = time.perf_counter() - t0
        cpu1 = client.run(_cpu_s)
    per_worker = sorted(cpu1[w] - cpu0[w] for w in cpu1)
    from graphnav.evaluation.sweep_results import read_results

    rows = read_results(out / f"workers{n_workers}" / "results.parquet")
    task_cpu: dict[str, float] = {}
    for r in rows:
        task_cpu[r["worker"]] = task_cpu.get(r["worker"], 0.0) + (r["cpu_s"] or 0.0)
    return {
        "workers": n_workers,
        "runs": len(rows),
        "ok": sum(r["status"] == "ok" for r in rows),
        "wall_s": round(wall_s, 1),
        "cpu_s_per_worker": [round(c, 1) for c in per_worker],
        "cpu_s_total": round(sum(per_worker), 1),
        "cpu_s_max_worker": round(max(per_worker), 1),
        "task_cpu_s_per_worker": sorted(round(c, 1) for c in task_cpu.values()),
        "task_cpu_s_total": round(sum(task_cpu.values()), 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--max-s", type=float, default=10.0, help="run.closed_loop_max_s per run")
    args = ap.parse_args()
    results = [bench(n, args.out, args.max_s) for n in args.workers]
    for r in results:
        print(json.dumps(r))
    if len(results) >= 2 and results[0]["workers"] == 1:
        one, many = results[0], results[-1]
        print(
            f"speed-up {many['workers']} workers: wall {one['wall_s'] / many['wall_s']:.2f}x, "
            f"CPU-time based {one['cpu_s_total'] / many['cpu_s_max_worker']:.2f}x "
            f"(1-worker CPU / busiest worker's CPU); runs' own CPU time "
            f"{one['task_cpu_s_total'] / max(many['task_cpu_s_per_worker']):.2f}x"
        )


if __name__ == "__main__":
    main()
