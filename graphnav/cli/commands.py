"""The ``graphnav`` command: simulate | calibrate | info | run | replay | compare | budget |
sweep | faults | report | import | export | identify | bench.

Thin I/O layer: parses arguments, loads the config, calls the library, prints.
User errors (bad config, missing run log, bad option) print one line to stderr and
exit with status 2; there is no traceback for them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from graphnav import config as config_mod
from graphnav.core.errors import EstimatorError, UserError
from graphnav.logs.runlog import RunLogError

__all__ = [
    "align_option",
    "build_parser",
    "executor_options",
    "images_every",
    "main",
    "overlay_option",
    "resume_option",
]

os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")


def _load_config(path: str, args: argparse.Namespace) -> config_mod.Config:
    return config_mod.apply_overrides(config_mod.load(path), list(getattr(args, "set", None) or []))


def overlay_option(sp: argparse.ArgumentParser) -> None:
    """--overlay FILE (repeatable) of run."""
    sp.add_argument(
        "--overlay",
        action="append",
        metavar="FILE.toml",
        help="set a config overlay's keys over the config (repeatable, before --set), e.g. "
        "the noise.toml of `graphnav identify`",
    )


def align_option(sp: argparse.ArgumentParser) -> None:
    """--align of run and replay ([evaluation] align)."""
    sp.add_argument(
        "--align",
        choices=("none", "first_pose", "se2"),
        default=None,
        help="align the estimate to the truth before the metrics ([evaluation] align)",
    )


def _cmd_simulate(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.sim.runner import simulate

    out = simulate(
        cfg,
        Path(args.out),
        seed=args.seed,
        save_images_every=images_every(args.save_images),
        image_encoding=args.image_format,
        progress=not args.quiet,
    )
    print(f"run log written to {out}")
    return 0


def images_every(value: str | None) -> int:
    """--save-images: "all" -> 1, N -> N, absent -> 0 (none)."""
    if value is None:
        return 0
    if value == "all":
        return 1
    try:
        n = int(value)
    except ValueError:
        raise UserError(f"--save-images: expected 'all' or a number N, got {value!r}") from None
    if n < 0:
        raise UserError(f"--save-images: must be >= 0, got {n}")
    return n


def _stamp_issues(run_dir: Path) -> dict[str, dict[str, float]]:
    """Per stream of a run log: duplicate stamps, backward steps, gaps and the longest
    interval [s] of its ``t_s`` column (graphnav/logs/stamps.py)."""
    import numpy as np

    from graphnav.logs.runlog import STREAMS, read_runlog
    from graphnav.logs.stamps import stamp_issues

    out = {}
    for name, table in read_runlog(run_dir).items():
        t = table.get("t_s")
        if name not in STREAMS or t is None or len(t) < 2:
            continue
        issues = stamp_issues(np.asarray(t, dtype=float))
        out[name] = {
            "duplicates": int(issues.duplicates.size),
            "backwards": int(issues.backwards.size),
            "gaps": int(issues.gaps.size),
            "longest_interval_s": issues.longest_interval,
        }
    return out


def _cmd_info(args: argparse.Namespace) -> int:
    from graphnav.logs.runlog import info, read_meta

    summary = info(Path(args.dir))
    issues = _stamp_issues(Path(args.dir))
    if args.json:
        for name, extra in issues.items():
            summary[name].update(extra)
        print(json.dumps(summary, indent=2))
        return 0
    meta = read_meta(Path(args.dir))
    from graphnav.logs.runlog import is_complete

    state = "" if is_complete(Path(args.dir)) else ": INCOMPLETE, the writer did not finish"
    if state:
        ends = [s["end_s"] for s in summary.values() if s["count"]]
        state += f" (streams up to t = {min(ends):.3f} s)" if ends else ""
    print(f"run log: {args.dir} (schema version {meta.get('schema_version')}){state}")
    streams = summary.get("streams", summary)
    print(
        f"{'stream':<20}{'samples':>9}{'start [s]':>12}{'end [s]':>12}{'rate [Hz]':>12}"
        f"{'dup stamps':>12}{'gaps':>6}{'max dt [s]':>12}"
    )
    for name, s in streams.items():
        iss = issues.get(name)
        tail = (
            f"{iss['duplicates']:>12d}{iss['gaps']:>6d}{iss['longest_interval_s']:>12.3f}"
            if iss
            else ""
        )
        print(
            f"{name:<20}{s['count']:>9d}{s['start_s']:>12.3f}{s['end_s']:>12.3f}"
            f"{s['rate_hz']:>12.2f}{tail}"
        )
    images = meta.get("extra", {}).get("images")
    if images:
        print(f"camera frames stored: {images['count']} ({images['encoding']}, {images['file']})")
    for note in meta.get("extra", {}).get("import", {}).get("notes", []):
        print(f"import note: {note}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from graphnav.runtime.overlays import ConfigLayers, apply_layers

    # --overlay files, then --set, as a replay takes them (graphnav/runtime/overlays.py).
    layers = ConfigLayers(user_config=True)
    overlays = [Path(p) for p in args.overlay or []]
    cfg = apply_layers(config_mod.load(args.config), overlays, args.set or [], layers, "run")
    for note in layers.notes:
        print(note, file=sys.stderr)
    if args.backend:
        cfg = config_mod.override(cfg, "estimator.backend", args.backend)
    if args.align:
        cfg = config_mod.override(cfg, "evaluation.align", args.align)
    from graphnav.runtime.closed_loop import run_closed_loop

    result = run_closed_loop(
        cfg,
        Path(args.out),
        seed=args.seed,
        rerun_path=Path(args.rerun) if args.rerun else None,
        spawn=args.spawn,
        progress=not args.quiet,
        save_images_every=images_every(args.save_images),
        image_encoding=args.image_format,
        config_layers=layers.as_dict(),
    )
    _print_metrics(result)
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from graphnav.io.calibration_overlay import write_overlay

    out = write_overlay(
        Path(args.dir), Path(args.out), Path(args.extends) if args.extends else None
    )
    print(f"wrote {out}")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from graphnav.runtime.replay import replay

    # Without --config the log's own config and its import overlay are used; --overlay
    # files and --set apply to either (graphnav/runtime/overlays.py).
    cfg = config_mod.load(args.config) if args.config else None
    align = [f"evaluation.align={args.align}"] if args.align else []
    result = replay(
        Path(args.dir),
        args.backend,
        Path(args.out),
        cfg=cfg,
        overrides=list(args.set or []) + align,
        overlays=[Path(p) for p in args.overlay or []],
        rerun_path=Path(args.rerun) if args.rerun else None,
        spawn=args.spawn,
        progress=not args.quiet,
    )
    for note in result.get("replay_notes", []):
        print(note, file=sys.stderr)
    _print_metrics(result)
    return 0


def _cmd_identify(args: argparse.Namespace) -> int:
    from graphnav.evaluation.identify import identify, write_overlay
    from graphnav.evaluation.identify_report import write_report

    ident = identify(Path(args.dir))
    out = write_overlay(ident, Path(args.out))
    report, figure = write_report(
        ident, Path(args.report) if args.report else out.with_suffix(".md")
    )
    print(f"wrote {out} ({ident.truth} truth), report {report}, figure {figure}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.evaluation.compare import run_compare

    variants, reference = None, None
    if args.variants:
        if args.backends is not None:
            raise UserError("--backends and --variants: give one (a variant names its back-end)")
        from graphnav.evaluation.variants import load_variants

        variants, reference = load_variants(Path(args.variants), cfg)
    backends = [b.strip() for b in (args.backends or "ekf,smoother").split(",") if b.strip()]
    report = run_compare(
        cfg,
        config_path=Path(args.config),
        out_dir=Path(args.out),
        backends=backends,
        runs=args.runs,
        jobs=args.jobs,
        first_seed=args.first_seed,
        rerun=args.rerun,
        progress=not args.quiet,
        overrides=list(args.set or []),
        scheduler=args.scheduler,
        shared_fs=not args.no_shared_fs,
        variants=variants,
        reference=reference,
        resume=args.resume,
    )
    print(report)
    return 0


def _cmd_budget(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.evaluation.budget import run_budget

    report = run_budget(
        cfg,
        config_path=Path(args.config),
        out_dir=Path(args.out),
        registry=Path(args.sources) if args.sources else None,
        backends=[b.strip() for b in args.backends.split(",") if b.strip()],
        runs=args.runs,
        jobs=args.jobs,
        first_seed=args.first_seed,
        progress=not args.quiet,
        overrides=list(args.set or []),
        kinds=tuple(k.strip() for k in args.kinds.split(",") if k.strip()),
        scheduler=args.scheduler,
        shared_fs=not args.no_shared_fs,
        resume=args.resume,
    )
    print(report)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from graphnav.evaluation.sweep import run_sweep

    report = run_sweep(
        args.sweep,
        out_dir=Path(args.out),
        scheduler=args.scheduler,
        jobs=args.jobs,
        resume=args.resume,
        shared_fs=not args.no_shared_fs,
        overrides=list(args.set or []),
        progress=not args.quiet,
    )
    if not args.quiet:
        print(report)
    out = Path(args.out)
    print(f"sweep results: {out / 'results.parquet'}, report {out / 'sweep.md'}")
    return 0


def resume_option(sp: argparse.ArgumentParser) -> None:
    """--resume of compare, budget and faults (graphnav.evaluation.reuse)."""
    sp.add_argument(
        "--resume",
        action="store_true",
        help="reuse the runs in --out that finished with the same config, back-end, seed "
        "and code (their task.json receipt); run only the others",
    )


def executor_options(sp: argparse.ArgumentParser) -> None:
    """--scheduler and --no-shared-fs: where the runs of an experiment execute."""
    sp.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Dask scheduler address (tcp://host:8786); default: a local process pool",
    )
    sp.add_argument(
        "--no-shared-fs",
        action="store_true",
        help="with --scheduler: workers send metrics and report files back to this "
        "machine instead of writing run folders to a shared --out path",
    )


def _cmd_faults(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.evaluation.faults import run_faults

    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    print(
        run_faults(
            cfg,
            config_path=Path(args.config),
            out_dir=Path(args.out),
            backends=backends,
            jobs=args.jobs,
            progress=not args.quiet,
            overrides=list(args.set or []),
            report_only=args.report_only,
            only=[x.strip() for x in args.only.split(",") if x.strip()] if args.only else None,
            scheduler=args.scheduler,
            shared_fs=not args.no_shared_fs,
            resume=args.resume,
        )
    )
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from graphnav.evaluation.compare import rebuild_report

    print(rebuild_report(Path(args.dir)))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.evaluation.bench import run_bench

    print(run_bench(cfg, duration_s=args.duration, backends=args.backends.split(",")))
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from graphnav.io.importer import import_log, is_bag, list_source

    source = Path(args.source)
    if args.list:
        if not is_bag(source):
            raise UserError(f"{source}: --list reads bags (.bag, .mcap, .db3, rosbag2 folder)")
        rows = list_source(source, args.map)
        print(f"{'topic':<40}{'type':<34}{'count':>8}{'rate [Hz]':>11}  role")
        for r in rows:
            print(
                f"{r['topic']:<40}{r['type']:<34}{r['count']:>8d}{r['rate_hz']:>11.2f}  {r['role']}"
            )
        from graphnav.io.topic_map import load_map, resolve_roles

        resolve_roles({r["topic"]: r["type"] for r in rows}, load_map(args.map), str(source))
        return 0
    if not args.out:
        raise UserError("import: --out RUNDIR is required (or --list)")
    record = import_log(source, Path(args.out), args.map)
    for note in record["notes"]:
        print(f"graphnav: note: {note}", file=sys.stderr)
    roles = ", ".join(
        f"{role}={m.get('topic', m.get('file'))}" for role, m in sorted(record["mapping"].items())
    )
    print(f"run log written to {args.out} ({roles})")
    counts = ", ".join(f"{name} {n}" for name, n in record.get("counts", {}).items())
    print(f"streams: {counts}; config overlay {Path(args.out) / record['overlay']}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from graphnav.io.export import export_run

    summary = export_run(Path(args.dir), Path(args.out), fmt=args.format)
    print(
        f"{args.format} bag written to {args.out}: "
        + ", ".join(f"{t} ({n})" for t, n in summary["counts"].items())
    )
    return 0


def _print_metrics(result: dict) -> None:
    keys = (
        "backend",
        "seed",
        "duration_s",
        "distance_m",
        "rms_l2_m",
        "rms_theta_deg",
        "path_rms_lateral_m",
        "depth_final_m",
    )
    parts = []
    for k in keys:
        v = result.get(k)
        parts.append(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}")
    print(" ".join(parts))
    lat = result.get("latency_us")
    if lat:
        print(
            "latency per update [us]: "
            + " ".join(f"{k}={v:.1f}" for k, v in lat.items() if isinstance(v, float | int))
        )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="graphnav",
        description="EKF vs factor-graph localisation from chained ceiling homographies.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp: argparse.ArgumentParser, with_config: bool = True) -> None:
        if with_config:
            sp.add_argument("config", help="TOML config file, e.g. graphnav/configs/default.toml")
        sp.add_argument(
            "--set",
            action="append",
            metavar="KEY=VALUE",
            help="override one config key (repeatable), e.g. --set run.duration_s=30",
        )
        sp.add_argument("--quiet", action="store_true", help="no progress bar")

    s = sub.add_parser("simulate", help="scripted drive; write a run log")
    common(s)
    s.add_argument("--out", required=True, help="output folder for the run log")
    s.add_argument("--seed", type=int, default=None, help="override run.seed")
    s.add_argument(
        "--save-images",
        default=None,
        metavar="all|N",
        help="store every frame (all) or every N-th in the run log (camera_images.zip)",
    )
    s.add_argument("--image-format", choices=("png", "jpeg"), default="png")
    s.set_defaults(func=_cmd_simulate)

    cal = sub.add_parser(
        "calibrate", help="a smoother run's online calibration -> a config overlay (TOML)"
    )
    cal.add_argument("dir", help="run folder (metrics.json with online_calibration)")
    cal.add_argument("--out", required=True, help="overlay to write, e.g. calibrated.toml")
    cal.add_argument("--extends", default=None, help="config file the overlay extends")
    cal.add_argument(
        "--with-depth", action="store_true", help="also write d_star_m (the vision scale)"
    )
    cal.set_defaults(func=_cmd_calibrate)

    i = sub.add_parser("info", help="what a run log holds, like rosbag info")
    i.add_argument("dir")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=_cmd_info)

    r = sub.add_parser("run", help="one closed-loop run")
    common(r)
    r.add_argument("--out", required=True)
    r.add_argument("--backend", default=None, help="ekf | smoother | oracle | deadreckoning")
    r.add_argument("--seed", type=int, default=None)
    r.add_argument("--rerun", default=None, metavar="PATH.rrd", help="write a Rerun recording")
    r.add_argument("--spawn", action="store_true", help="open a Rerun viewer if possible")
    r.add_argument(
        "--save-images",
        nargs="?",
        const="all",
        default=None,
        metavar="all|N",
        help="store the camera frames in the run log (default all), for replay on frames",
    )
    r.add_argument("--image-format", choices=("png", "jpeg"), default="png")
    overlay_option(r)
    align_option(r)
    r.set_defaults(func=_cmd_run)

    rp = sub.add_parser("replay", help="feed a recorded run log to a back-end, open loop")
    rp.add_argument("dir", help="run folder written by `graphnav run` or `simulate`")
    rp.add_argument("--backend", required=True)
    rp.add_argument("--out", required=True)
    rp.add_argument("--config", default=None, help="config (default: the one stored in the log)")
    rp.add_argument(
        "--overlay",
        action="append",
        metavar="FILE.toml",
        help="config overlay applied above the log's config and its import overlay, below "
        "--set (repeatable), e.g. a graphnav identify file",
    )
    rp.add_argument("--set", action="append", metavar="KEY=VALUE")
    rp.add_argument("--rerun", default=None, metavar="PATH.rrd")
    rp.add_argument("--spawn", action="store_true")
    rp.add_argument("--quiet", action="store_true")
    align_option(rp)
    rp.set_defaults(func=_cmd_replay)

    idn = sub.add_parser(
        "identify", help="encoder and gyro noise figures from a log with truth -> an overlay"
    )
    idn.add_argument("dir", help="run log with a groundtruth (or gps) stream")
    idn.add_argument("--out", required=True, help="overlay to write, e.g. noise.toml")
    idn.add_argument(
        "--report", default=None, help="Markdown report (default: --out with .md; figure .png)"
    )
    idn.set_defaults(func=_cmd_identify)

    c = sub.add_parser("compare", help="N seeded closed-loop runs per back-end; tables, figures")
    common(c)
    c.add_argument("--out", required=True)
    c.add_argument("--runs", type=int, default=8, help="runs per back-end (default 8, the paper's)")
    c.add_argument("--backends", default=None, help="default ekf,smoother")
    c.add_argument(
        "--variants",
        default=None,
        metavar="FILE.toml",
        help="named back-end + overrides variants instead of --backends; adds an ablation",
    )
    c.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    c.add_argument("--first-seed", type=int, default=None, help="default: run.seed")
    c.add_argument("--rerun", action="store_true", help="write one recording per run")
    executor_options(c)
    resume_option(c)
    c.set_defaults(func=_cmd_compare)

    bu = sub.add_parser(
        "budget", help="error budget: every source on, each alone, all but each (budget.md)"
    )
    common(bu)
    bu.add_argument("--out", required=True)
    bu.add_argument("--runs", type=int, default=4, help="seeds per variant and back-end")
    bu.add_argument("--backends", default="ekf,smoother")
    bu.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    bu.add_argument("--first-seed", type=int, default=None, help="default: run.seed")
    bu.add_argument(
        "--sources",
        default=None,
        metavar="REGISTRY.toml",
        help="error-source registry (default: graphnav/evaluation/budget_sources.toml)",
    )
    bu.add_argument(
        "--kinds",
        default="alone,allbut",
        help="per-source variants: alone and/or allbut (all and none always run)",
    )
    executor_options(bu)
    resume_option(bu)
    bu.set_defaults(func=_cmd_budget)

    sw = sub.add_parser(
        "sweep", help="a grid of config overrides x back-ends x seeds; results.parquet"
    )
    sw.add_argument("sweep", help="sweep file, e.g. experiments/sweeps/latency.toml")
    sw.add_argument("--out", required=True)
    sw.add_argument("--jobs", type=int, default=None, help="local processes (default: CPU count)")
    sw.add_argument(
        "--resume", action="store_true", help="skip the tasks that finished ok in --out"
    )
    sw.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config key at every point (repeatable), applied last",
    )
    sw.add_argument("--quiet", action="store_true", help="no progress bar, no per-run lines")
    executor_options(sw)
    sw.set_defaults(func=_cmd_sweep)

    f = sub.add_parser("faults", help="closed loop under each [[faults]] entry, per back-end")
    common(f)
    f.add_argument("--out", required=True)
    f.add_argument("--backends", default="ekf,smoother")
    f.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    f.add_argument(
        "--report-only", action="store_true", help="rebuild faults.md/json from OUT's run folders"
    )
    f.add_argument("--only", default=None, metavar="LABELS", help="run only these faults")
    executor_options(f)
    resume_option(f)
    f.set_defaults(func=_cmd_faults)

    rep = sub.add_parser("report", help="rebuild a comparison's summary, figures and report")
    rep.add_argument("dir", help="output folder of `graphnav compare`")
    rep.set_defaults(func=_cmd_report)

    im = sub.add_parser("import", help="a ROS 1/2 bag or CSV/TUM folder -> a run log")
    im.add_argument("source", help=".bag, .mcap, .db3, a rosbag2 folder, or a CSV/TUM folder")
    im.add_argument("--out", default=None, help="new run-log folder (never overwritten)")
    im.add_argument("--map", default=None, metavar="topics.toml", help="topic/role map file")
    im.add_argument("--list", action="store_true", help="list topics, counts, rates, roles")
    im.set_defaults(func=_cmd_import)

    ex = sub.add_parser("export", help="a run folder -> a ROS 2 MCAP or ROS 1 bag")
    ex.add_argument("dir", help="run folder (written by run, simulate, replay or import)")
    ex.add_argument("--out", required=True, help="run.mcap (ros2) or run.bag (ros1)")
    ex.add_argument("--format", choices=("ros2", "ros1"), default="ros2")
    ex.set_defaults(func=_cmd_export)

    b = sub.add_parser(
        "bench",
        help="render/front-end frames/s, back-end latency, closed-loop real-time factor vs floors",
    )
    common(b)
    b.add_argument("--duration", type=float, default=30.0, help="simulated seconds per back-end")
    b.add_argument("--backends", default="ekf,smoother")
    b.set_defaults(func=_cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (config_mod.ConfigError, UserError, RunLogError, ValueError) as exc:
        # ValueError covers the libraries' input errors (map files, paths, run logs);
        # GRAPHNAV_DEBUG=1 shows the traceback instead.
        if os.environ.get("GRAPHNAV_DEBUG"):
            raise
        print(f"graphnav: error: {exc}", file=sys.stderr)
        return 2
    except EstimatorError as exc:
        if os.environ.get("GRAPHNAV_DEBUG"):
            raise
        print(f"graphnav: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        # An unwritable or full output disk, a file that vanished: one line naming it.
        if os.environ.get("GRAPHNAV_DEBUG"):
            raise
        name = exc.filename or "output"
        print(f"graphnav: error: {name}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("graphnav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
