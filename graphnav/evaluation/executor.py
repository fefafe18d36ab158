"""One executor for every experiment over many runs (compare, budget, sweep, faults).

A task is one closed-loop run: (resolved config, back-end, seed) -> a run folder
``run_dir`` holding what ``graphnav run`` writes, plus ``metrics.json``.

Local (``scheduler=None``, the default): ``jobs`` worker processes
(``multiprocessing`` "spawn" context) run the tasks one at a time each and are reused
from task to task (imports and the ceiling texture are paid once per worker);
a task that raises writes ``error.txt`` (its traceback), a task whose worker dies is
reported with its exit code and the worker is replaced, and neither stops the others:
outcomes are collected from whatever ``metrics.json`` files exist. A run depends only on
its (config, back-end, seed): nothing a run leaves in its worker changes the next one
(tests/evaluation/test_executor_reuse.py).

Dask distributed (``scheduler="tcp://host:8786"``): the same tasks as futures on a
cluster; see :func:`_run_on_dask`. This is the only module that imports dask.

What a worker runs for a task is ``task(cfg, backend, seed, run_dir, rerun)``, by
default :func:`closed_loop_task`; another callable (a test's, that fails or dies on
chosen seeds) is passed to :func:`run_tasks` and must be picklable by reference (a
module-level function or an instance of a module-level class) for the workers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

from graphnav import config as config_mod
from graphnav.config import Config
from graphnav.core.errors import UserError
from graphnav.evaluation.reuse import clear_receipt, is_reusable, task_fingerprint, write_receipt
from graphnav.runtime.progress import Progress

__all__ = [
    "REPORT_FILES",
    "RunOutcome",
    "RunTask",
    "TaskFn",
    "closed_loop_task",
    "collect_outcome",
    "connect",
    "pool_worker",
    "run_tasks",
    "worker_cv_threads",
]


@dataclasses.dataclass(frozen=True)
class RunTask:
    """One closed-loop run: ``cfg`` with ``estimator.backend = backend``, seeded ``seed``."""

    cfg: Config
    backend: str
    seed: int
    run_dir: Path
    rerun: bool = False
    tag: str = ""  # free label for the caller (a budget variant, a sweep point)


@dataclasses.dataclass
class RunOutcome:
    backend: str
    seed: int
    run_dir: Path
    ok: bool
    error: str = ""
    metrics: dict | None = None
    wall_s: float = 0.0
    tag: str = ""
    worker: str = ""  # where it ran: "local pid N" or "host pid N" of a Dask worker
    cpu_s: float | None = None  # CPU time of the run itself (thread time) [s]
    reused: bool = False  # read from a finished run folder (--resume), not run again


TaskFn = Callable[[Config, str, int, Path, bool], object]


def closed_loop_task(cfg: Config, backend: str, seed: int, run_dir: Path, rerun: bool) -> None:
    """The default task: one closed-loop run of ``cfg`` with ``estimator.backend =
    backend``, seeded ``seed``, into ``run_dir`` (a Rerun recording ``run.rrd`` when
    ``rerun``)."""
    from graphnav.runtime.closed_loop import run_closed_loop

    cfg_b = config_mod.override(cfg, "estimator.backend", backend)
    run_closed_loop(
        cfg_b,
        run_dir,
        seed=seed,
        rerun_path=run_dir / "run.rrd" if rerun else None,
        progress=False,
    )


def _run_one(task: TaskFn, cfg: Config, backend: str, seed: int, out: Path, rerun: bool) -> float:
    """``task`` for one run into ``out``; returns the CPU time of the run [s]
    (``time.thread_time``: this thread only, so that a loaded machine or a worker's
    background threads do not count), also written to ``out/task_cpu_s.txt``."""
    cpu0 = time.thread_time()
    task(cfg, backend, seed, out, rerun)
    cpu_s = time.thread_time() - cpu0
    (out / "task_cpu_s.txt").write_text(f"{cpu_s:.6f}\n")
    return cpu_s


def collect_outcome(
    backend: str, seed: int, run_dir: Path, exitcode: int | None, wall_s: float, tag: str = ""
) -> RunOutcome:
    """The outcome of a finished task from what its folder holds."""
    metrics_path = run_dir / "metrics.json"
    if exitcode == 0 and metrics_path.exists():
        cpu_path = run_dir / "task_cpu_s.txt"
        return RunOutcome(
            backend,
            seed,
            run_dir,
            True,
            metrics=json.loads(metrics_path.read_text()),
            wall_s=wall_s,
            tag=tag,
            cpu_s=float(cpu_path.read_text()) if cpu_path.exists() else None,
        )
    err_path = run_dir / "error.txt"
    if err_path.exists():
        lines = [ln for ln in err_path.read_text().strip().splitlines() if ln.strip()]
        error = lines[-1] if lines else "unknown error"
    else:
        error = f"process died with exit code {exitcode} (killed?) and wrote no metrics"
    return RunOutcome(backend, seed, run_dir, False, error=error, wall_s=wall_s, tag=tag)


def run_tasks(
    tasks: Sequence[RunTask],
    *,
    jobs: int,
    progress: bool,
    desc: str = "runs",
    line: Callable[[RunOutcome, int, int], str] | None = None,
    scheduler: str | None = None,
    shared_fs: bool = True,
    on_outcome: Callable[[RunOutcome], None] | None = None,
    reuse: bool = False,
    task: TaskFn = closed_loop_task,
) -> list[RunOutcome]:
    """Run every task; outcomes in finishing order.

    ``scheduler=None``: a local pool of ``jobs`` reused worker processes.
    ``scheduler="tcp://host:8786"``: a Dask distributed cluster (its workers'
    threads set the parallelism; ``jobs`` is not used), see :func:`_run_on_dask` for
    ``shared_fs``. ``line(outcome, i, n)`` formats the one line printed per finished
    task; ``on_outcome(outcome)`` is called as each task finishes (a sweep journals
    it there, so that a killed sweep can be resumed).

    Every task that finishes ok gets a receipt (:mod:`graphnav.evaluation.reuse`);
    ``reuse=True`` (``--resume``) reads the outcome of a task whose folder holds a
    finished run with a matching receipt instead of running it (``reused`` set; those
    outcomes come first, each with its line). ``task``: what a worker runs per task
    (module docstring).
    """
    if not tasks:
        return []
    fingerprints = {
        Path(t.run_dir).resolve(): task_fingerprint(t.cfg, t.backend, t.seed, t.rerun)
        for t in tasks
    }
    outcomes: list[RunOutcome] = []
    todo: list[RunTask] = []
    for t in tasks:
        run_dir = Path(t.run_dir)
        if reuse and is_reusable(run_dir, fingerprints[run_dir.resolve()]):
            outcomes.append(_reused_outcome(t))
        else:
            if run_dir.is_dir():
                clear_receipt(run_dir)
            todo.append(t)
    for i, out in enumerate(outcomes, 1):
        if on_outcome is not None:
            on_outcome(out)
        if progress and line is not None:
            print(f"{line(out, i, len(outcomes))} reused", flush=True)
    if outcomes and progress:
        print(
            f"{desc}: {len(outcomes)} of {len(tasks)} runs reused from finished run folders "
            f"(--resume: same config, back-end, seed and code); {len(todo)} to run",
            flush=True,
        )

    def done(out: RunOutcome) -> None:
        if out.ok:
            run_dir = Path(out.run_dir).resolve()
            write_receipt(run_dir, fingerprints[run_dir], out.backend, out.seed)
        if on_outcome is not None:
            on_outcome(out)

    if not todo:
        return outcomes
    if scheduler is None:
        return outcomes + _run_local(todo, task, jobs, progress, desc, line, done)
    return outcomes + _run_on_dask(todo, task, scheduler, shared_fs, progress, desc, line, done)


def _reused_outcome(task: RunTask) -> RunOutcome:
    """The outcome of a finished run read from its folder (wall time: the run's own)."""
    out = collect_outcome(task.backend, task.seed, Path(task.run_dir), 0, 0.0, task.tag)
    out.wall_s = float((out.metrics or {}).get("wall_time_s") or 0.0)
    out.reused = True
    out.worker = "reused"
    return out


def _finished(
    out: RunOutcome,
    outcomes: list[RunOutcome],
    bar: Progress,
    n_total: int,
    line: Callable[[RunOutcome, int, int], str] | None,
    on_outcome: Callable[[RunOutcome], None] | None,
) -> None:
    outcomes.append(out)
    if on_outcome is not None:
        on_outcome(out)
    bar.set_counts(failed=sum(not o.ok for o in outcomes))
    bar.update(1)
    if line is not None:
        bar.write(line(out, len(outcomes), n_total))


def worker_cv_threads(jobs: int, cpu_count: int | None = None) -> int:
    """OpenCV threads of each of ``jobs`` local workers: its share of the cores, at least 1.

    OpenCV's default pool has one thread per core in every process, so ``jobs`` workers
    would oversubscribe the cores (docs/results/evaluation.md). A run does not depend on
    the thread count (OpenCV splits by pixel stripes, not sums)."""
    n = os.cpu_count() if cpu_count is None else cpu_count
    return max(1, (n or 1) // max(1, jobs))


def pool_worker(conn, cv_threads: int = 0) -> None:
    """Child-process entry of a reused local worker: runs the tasks sent on ``conn`` one
    at a time, answers each with its exit code (0, or 1 after writing the traceback to
    run_dir/error.txt), and returns on ``None``. Imports, the texture
    (graphnav.sim.render.texture_cache) and other per-process set-up are paid once per worker,
    not once per run. Ctrl-C (SIGINT to the process group) ends the worker quietly: the
    parent reports the task and reaps the worker. ``cv_threads`` > 0: OpenCV's thread
    count in this worker (:func:`worker_cv_threads`)."""
    os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")
    os.environ.setdefault("MPLBACKEND", "Agg")
    if cv_threads > 0:
        import cv2

        cv2.setNumThreads(cv_threads)
    try:
        while True:
            try:
                msg = conn.recv()
            except EOFError:  # the parent went away
                return
            if msg is None:
                return
            task, cfg, backend, seed, run_dir, rerun = msg
            out = Path(run_dir)
            try:
                out.mkdir(parents=True, exist_ok=True)
                _run_one(task, cfg, backend, seed, out, rerun)
            except BaseException as exc:  # noqa: BLE001 - reported through error.txt
                (out / "error.txt").write_text(traceback.format_exc())
                if not isinstance(exc, Exception):  # KeyboardInterrupt, SystemExit
                    sys.exit(1)
                conn.send(1)
                continue
            conn.send(0)
    except KeyboardInterrupt:
        sys.exit(1)


@dataclasses.dataclass
class _LocalWorker:
    proc: object  # multiprocessing Process
    conn: object  # parent end of its Pipe
    task: RunTask | None = None
    t0: float = 0.0


def _run_local(
    tasks: Sequence[RunTask],
    task_fn: TaskFn,
    jobs: int,
    progress: bool,
    desc: str,
    line: Callable[[RunOutcome, int, int], str] | None,
    on_outcome: Callable[[RunOutcome], None] | None,
) -> list[RunOutcome]:
    """``jobs`` reused worker processes ("spawn"); a worker that dies mid-task (killed,
    crashed) reports that task with its exit code and is replaced by a fresh one."""
    ctx = mp.get_context("spawn")
    queue = list(tasks)
    cv_threads = worker_cv_threads(min(max(1, jobs), len(queue)))
    workers: list[_LocalWorker] = []
    # SIGTERM (kill, a scheduler's time limit) would end this process at once and leave
    # its busy workers running their task to the end: make it an exit that runs the
    # clean-up below (exit status 143 = 128 + SIGTERM).
    old_term = None
    if threading.current_thread() is threading.main_thread():
        old_term = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    outcomes: list[RunOutcome] = []
    bar = Progress(len(queue), desc, enabled=progress, unit="runs")
    bar.set_counts(running=0, failed=0)

    def start_worker() -> _LocalWorker:
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=pool_worker, args=(child, cv_threads))
        proc.start()
        child.close()
        return _LocalWorker(proc, parent)

    def finish(wk: _LocalWorker, exitcode: int | None) -> None:
        task = wk.task
        wk.task = None
        out = collect_outcome(
            task.backend, task.seed, Path(task.run_dir), exitcode,
            time.perf_counter() - wk.t0, task.tag,
        )  # fmt: skip
        out.worker = f"local pid {wk.proc.pid}"
        bar.set_counts(running=sum(w.task is not None for w in workers))
        _finished(out, outcomes, bar, len(tasks), line, on_outcome)

    try:
        while queue or any(w.task is not None for w in workers):
            for wk in workers:
                if wk.task is None and queue:
                    task = queue.pop(0)
                    run_dir = Path(task.run_dir)
                    for stale in ("metrics.json", "error.txt", "task_cpu_s.txt"):
                        (run_dir / stale).unlink(missing_ok=True)
                    wk.task, wk.t0 = task, time.perf_counter()
                    msg = (task_fn, task.cfg, task.backend, task.seed, str(run_dir), task.rerun)
                    wk.conn.send(msg)
            while queue and len(workers) < min(max(1, jobs), len(tasks)):
                workers.append(start_worker())
            bar.set_counts(running=sum(w.task is not None for w in workers))
            time.sleep(0.05)
            for wk in list(workers):
                if wk.task is None:
                    continue
                if wk.conn.poll():
                    try:
                        code = wk.conn.recv()
                    except EOFError:  # died while answering
                        code = None
                    if code is not None:
                        finish(wk, code)
                        continue
                if not wk.proc.is_alive():
                    wk.proc.join()
                    finish(wk, wk.proc.exitcode)
                    workers.remove(wk)
                    wk.conn.close()
    finally:
        # Done, interrupted (Ctrl-C) or failed: stop the workers and reap them, so that
        # no process outlives the experiment.
        for wk in workers:
            if wk.task is None and wk.proc.is_alive():
                with contextlib.suppress(BrokenPipeError, OSError):
                    wk.conn.send(None)
            else:
                wk.proc.terminate()
        for wk in workers:
            wk.proc.join(timeout=10)
            if wk.proc.is_alive():
                wk.proc.kill()
                wk.proc.join()
            wk.conn.close()
        bar.close()
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    return outcomes


def _exit_on_sigterm(signum: int, frame) -> None:
    raise SystemExit(128 + signum)


# ------------------------------------------------------------------------ Dask


# The files a report or a figure reads from a run folder; without a shared
# filesystem a worker sends these back to the client (the run log streams stay).
REPORT_FILES = (
    "metrics.json",
    "task_cpu_s.txt",
    "error.txt",
    "estimate.npz",
    "truth_at_control.npz",
    "path.npz",
    "path_error.npz",
    "latency.npz",
    "run.rrd",
)


def _dask_task(
    task: TaskFn, cfg: Config, backend: str, seed: int, run_dir: str, rerun: bool, shared_fs: bool
):
    """Worker side of one Dask task: ``task``'s run, in the worker process.

    Returns ``{"ok", "error", "metrics", "wall_s", "worker", "files"}``; a run that
    raises is an outcome with its error (a deterministic failure is not retried),
    ``files`` holds the bytes of :data:`REPORT_FILES` when ``shared_fs`` is false.
    ``attempts.jsonl`` in the run folder gets one line per attempt (host, pid),
    so a task retried after its worker died shows both workers.
    """
    import shutil
    import socket
    import tempfile

    os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")
    os.environ.setdefault("MPLBACKEND", "Agg")
    worker = f"{socket.gethostname()} pid {os.getpid()}"
    out = Path(run_dir) if shared_fs else Path(tempfile.mkdtemp(prefix="graphnav-task-"))
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("metrics.json", "error.txt", "task_cpu_s.txt"):
        (out / stale).unlink(missing_ok=True)
    with (out / "attempts.jsonl").open("a") as fh:
        fh.write(json.dumps({"worker": worker, "start_unix_s": time.time()}) + "\n")
    t0 = time.perf_counter()
    result: dict = {"ok": False, "error": "", "metrics": None, "worker": worker, "files": {}}
    try:
        result["cpu_s"] = _run_one(task, cfg, backend, seed, out, rerun)
        result["ok"] = True
        result["metrics"] = json.loads((out / "metrics.json").read_text())
    except Exception:  # noqa: BLE001 - reported as the task's outcome
        tb = traceback.format_exc()
        (out / "error.txt").write_text(tb)
        lines = [ln for ln in tb.strip().splitlines() if ln.strip()]
        result["error"] = lines[-1] if lines else "unknown error"
    result["wall_s"] = time.perf_counter() - t0
    if not shared_fs:
        result["files"] = {n: (out / n).read_bytes() for n in REPORT_FILES if (out / n).exists()}
        shutil.rmtree(out, ignore_errors=True)
    return result


def connect(scheduler: str):
    """A Dask client of the scheduler at ``scheduler``; UserError if unreachable."""
    from distributed import Client

    try:
        return Client(scheduler, timeout="15s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {scheduler}: cannot connect ({exc})") from None


def _running_on(client) -> int:
    """Tasks executing on the cluster now (at most one per worker thread)."""
    try:
        nthreads = client.nthreads()
        return sum(min(len(keys), nthreads.get(w, 1)) for w, keys in client.processing().items())
    except Exception:  # noqa: BLE001 - a counter, never worth failing the run for
        return 0


def _run_on_dask(
    tasks: Sequence[RunTask],
    task_fn: TaskFn,
    scheduler: str,
    shared_fs: bool,
    progress: bool,
    desc: str,
    line: Callable[[RunOutcome, int, int], str] | None,
    on_outcome: Callable[[RunOutcome], None] | None,
) -> list[RunOutcome]:
    """Every task as a Dask future on the cluster at ``scheduler``.

    ``shared_fs=True``: workers write the run folders to ``task.run_dir`` directly
    (the output path must be the same on every machine). ``shared_fs=False``: each
    worker runs in a temporary folder and sends back the metrics and the files of
    :data:`REPORT_FILES`, which the client writes into ``task.run_dir``.
    A task whose worker dies is rescheduled by the scheduler on another worker (up
    to ``distributed.scheduler.allowed-failures`` times, default 3, then it is
    recorded as failed with ``KilledWorker``); an exception outside the run itself
    (e.g. writing to the shared folder) is retried twice (``retries=2``).
    """
    client = connect(scheduler)
    bar = Progress(len(tasks), desc, enabled=progress, unit="runs")
    if progress:
        print(f"dask scheduler {scheduler}, dashboard {client.dashboard_link}", file=sys.stderr)
    futures: dict = {}
    outcomes: list[RunOutcome] = []
    try:
        with client.as_current():
            for i, task in enumerate(tasks):
                run_dir = Path(task.run_dir).resolve()
                futures[_submit(client, task_fn, task, i, run_dir, shared_fs, desc)] = (
                    task,
                    run_dir,
                    time.perf_counter(),
                )
            _collect(client, futures, shared_fs, outcomes, bar, line, on_outcome)
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()
        bar.close()
        client.close()
    return outcomes


def _submit(
    client, task_fn: TaskFn, task: RunTask, i: int, run_dir: Path, shared_fs: bool, desc: str
):
    if not shared_fs:
        for stale in ("metrics.json", "error.txt", "task_cpu_s.txt"):
            (run_dir / stale).unlink(missing_ok=True)
    return client.submit(
        _dask_task,
        task_fn,
        task.cfg,
        task.backend,
        task.seed,
        str(run_dir),
        task.rerun,
        shared_fs,
        key=f"graphnav-{desc}-{i}-{task.backend}-{task.seed}-{os.urandom(4).hex()}",
        retries=2,
        pure=False,
    )


def _collect(
    client,
    futures: dict,
    shared_fs: bool,
    outcomes: list[RunOutcome],
    bar: Progress,
    line: Callable[[RunOutcome, int, int], str] | None,
    on_outcome: Callable[[RunOutcome], None] | None,
) -> None:
    """Wait for the futures, one outcome per finished one, in finishing order."""
    from distributed import wait

    pending = set(futures)
    bar.set_counts(running=_running_on(client), failed=0)
    while pending:
        try:
            done, not_done = wait(list(pending), timeout=1.0, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done, not_done = set(), pending
        pending = set(not_done)
        bar.set_counts(running=_running_on(client))
        for fut in done:
            task, run_dir, t0 = futures[fut]
            out = _dask_outcome(fut, task, run_dir, shared_fs, time.perf_counter() - t0)
            _finished(out, outcomes, bar, len(futures), line, on_outcome)


def _dask_outcome(fut, task: RunTask, run_dir: Path, shared_fs: bool, wall_s: float) -> RunOutcome:
    if fut.status != "finished":
        try:
            exc = fut.exception()
            error = f"{type(exc).__name__}: {exc}"
        except Exception as e:  # noqa: BLE001 - a cancelled future has no exception
            error = f"task {fut.status}: {e!r}"
        return RunOutcome(task.backend, task.seed, run_dir, False, error=error, tag=task.tag)
    result = fut.result()
    if not shared_fs:
        run_dir.mkdir(parents=True, exist_ok=True)
        for name, data in result["files"].items():
            (run_dir / name).write_bytes(data)
    return RunOutcome(
        task.backend,
        task.seed,
        run_dir,
        bool(result["ok"]),
        error=result["error"],
        metrics=result["metrics"],
        wall_s=float(result.get("wall_s", wall_s)),
        tag=task.tag,
        worker=result["worker"],
        cpu_s=result.get("cpu_s"),
    )
