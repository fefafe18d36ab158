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
from graphnav.cli.console import compare_headline, run_summary
from graphnav.cli.options import (
    SET_EXAMPLE,
    align_option,
    backend_list,
    backend_option,
    config_options,
    executor_options,
    jobs_count,
    jobs_option,
    one_backend,
    overlay_option,
    rerun_option,
    resume_option,
    version_option,
)
from graphnav.cli.outputs import claim_out_dir, claim_out_file, force_option
from graphnav.core.errors import EstimatorError, UserError
from graphnav.logs.runlog import RunLogError

__all__ = ["build_parser", "images_every", "main", "recording_path"]

os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")


def _load_config(path: str, args: argparse.Namespace) -> config_mod.Config:
    return config_mod.apply_overrides(config_mod.load(path), list(getattr(args, "set", None) or []))


def recording_path(args: argparse.Namespace, out: Path) -> Path | None:
    """The recording of run/replay: --rerun PATH, or OUT/run.rrd for a bare --rerun or
    for --spawn alone (a viewer shows a recording); an existing PATH outside OUT is
    refused unless --force."""
    if args.rerun is None and not args.spawn:
        return None
    if not args.rerun:
        return out / "run.rrd"
    path = Path(args.rerun)
    if path.suffix != ".rrd":
        raise UserError(f"--rerun {path}: a Rerun recording is a .rrd file")
    if out.resolve() not in path.resolve().parents:
        claim_out_file(path, force=args.force)
    return path


def _cmd_simulate(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.sim.runner import simulate

    claim_out_dir(Path(args.out), force=args.force)
    out = simulate(
        cfg,
        Path(args.out),
        seed=args.seed,
        save_images_every=images_every(args.save_images),
        image_encoding=args.image_format,
        progress=not args.quiet,
    )
    print(f"wrote {out} (run log)")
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
    backend = one_backend(args.backend, "run")
    if backend:
        cfg = config_mod.override(cfg, "estimator.backend", backend)
    if args.align:
        cfg = config_mod.override(cfg, "evaluation.align", args.align)
    from graphnav.runtime.closed_loop import run_closed_loop

    out = claim_out_dir(Path(args.out), force=args.force)
    result = run_closed_loop(
        cfg,
        out,
        seed=args.seed,
        rerun_path=recording_path(args, out),
        spawn=args.spawn,
        progress=not args.quiet,
        save_images_every=images_every(args.save_images),
        image_encoding=args.image_format,
        config_layers=layers.as_dict(),
    )
    print("\n".join(run_summary(result, out)))
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from graphnav.io.calibration_overlay import write_overlay

    out = write_overlay(
        Path(args.dir),
        claim_out_file(Path(args.out), force=args.force),
        Path(args.extends) if args.extends else None,
        with_depth=args.with_depth,
    )
    print(f"wrote {out}")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from graphnav.runtime.replay import replay, replay_many

    # Without --config the log's own config and its import overlay are used; --overlay
    # files and --set apply to either (graphnav/runtime/overlays.py).
    cfg = config_mod.load(args.config) if args.config else None
    align = [f"evaluation.align={args.align}"] if args.align else []
    backends = backend_list(args.backend)
    if not backends:
        raise UserError("replay: --backend NAME[,NAME...] is required, e.g. --backend smoother")
    if len(set(backends)) != len(backends):
        raise UserError(f"--backend {args.backend}: give each back-end once")
    run_dir = Path(args.dir)
    overrides = list(args.set or []) + align
    overlays = [Path(p) for p in args.overlay or []]
    if run_dir.is_dir():
        # the replay's config checked before --force empties --out (a bad --set keeps it)
        from graphnav.logs.runlog import read_meta
        from graphnav.runtime.overlays import build_replay_config

        build_replay_config(run_dir, read_meta(run_dir), cfg, overlays, overrides)
    out = claim_out_dir(Path(args.out), force=args.force)
    options = dict(
        cfg=cfg,
        overrides=overrides,
        overlays=overlays,
        rerun_path=recording_path(args, out),
        spawn=args.spawn,
        progress=not args.quiet,
    )
    if len(backends) == 1:  # one back-end: OUT is its run folder
        results = {backends[0]: (replay(run_dir, backends[0], out, **options), out)}
    else:  # several, on the same samples: OUT/<backend>/ each, one recording
        many = replay_many(run_dir, backends, out, **options)
        results = {b: (r, out / b) for b, r in many.items()}
    notes = next(iter(results.values()))[0].get("replay_notes", [])
    for note in notes:
        print(note, file=sys.stderr)
    for result, folder in results.values():
        print("\n".join(run_summary(result, folder)))
    if len(backends) > 1 and options["rerun_path"] is not None:
        print(f"wrote {options['rerun_path']} (one recording of {', '.join(backends)})")
    return 0


def _cmd_identify(args: argparse.Namespace) -> int:
    from graphnav.evaluation.identify import identify, write_overlay
    from graphnav.evaluation.identify_report import write_report

    out = claim_out_file(Path(args.out), force=args.force)
    report_path = claim_out_file(
        Path(args.report) if args.report else out.with_suffix(".md"), force=args.force
    )
    claim_out_file(report_path.with_suffix(".png"), force=args.force)
    ident = identify(Path(args.dir))
    out = write_overlay(ident, out)
    report, figure = write_report(ident, report_path)
    print(f"wrote {out} ({ident.truth} truth), report {report}, figure {figure}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.evaluation.compare import run_compare

    variants, reference = None, None
    if args.variants:
        if args.backend is not None:
            raise UserError("--backend and --variants: give one (a variant names its back-end)")
        from graphnav.evaluation.variants import load_variants, variants_path

        path = variants_path(args.variants)
        variants, reference = load_variants(path, cfg, list(args.set or []))
    if args.rerun:
        raise UserError(
            f"--rerun {args.rerun}: compare writes one recording per run (run.rrd in each "
            "run folder); give --rerun without a path"
        )
    backends = backend_list(args.backend or "ekf,smoother")
    out = claim_out_dir(Path(args.out), force=args.force, resume=args.resume)
    report = run_compare(
        cfg,
        config_path=Path(args.config),
        out_dir=out,
        backends=backends,
        runs=args.runs,
        jobs=args.jobs,
        first_seed=args.first_seed,
        rerun=args.rerun is not None,
        progress=not args.quiet,
        overrides=list(args.set or []),
        scheduler=args.scheduler,
        shared_fs=not args.no_shared_fs,
        variants=variants,
        reference=reference,
        resume=args.resume,
    )
    print(f"wrote {out}")
    print("\n".join(compare_headline(report, out / "report.md")))
    return 0


def _cmd_budget(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.evaluation.budget import run_budget

    out = claim_out_dir(Path(args.out), force=args.force, resume=args.resume)
    report = run_budget(
        cfg,
        config_path=Path(args.config),
        out_dir=out,
        registry=Path(args.sources) if args.sources else None,
        backends=backend_list(args.backend),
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
    print(f"wrote {out}, report {out / 'budget.md'}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from graphnav.evaluation.sweep import run_sweep

    out = claim_out_dir(Path(args.out), force=args.force, resume=args.resume)
    report = run_sweep(
        args.sweep,
        out_dir=out,
        scheduler=args.scheduler,
        jobs=args.jobs,
        resume=args.resume,
        shared_fs=not args.no_shared_fs,
        overrides=list(args.set or []),
        progress=not args.quiet,
    )
    if not args.quiet:
        print(report)
    print(f"wrote {out}: results {out / 'results.parquet'}, report {out / 'sweep.md'}")
    return 0


def _cmd_faults(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.evaluation.faults import run_faults

    backends = backend_list(args.backend)
    out = claim_out_dir(Path(args.out), force=args.force, resume=args.resume or args.report_only)
    print(
        run_faults(
            cfg,
            config_path=Path(args.config),
            out_dir=out,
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
    print(f"wrote {out}, report {out / 'faults.md'}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from graphnav.evaluation.compare import rebuild_report

    text = rebuild_report(Path(args.dir))
    print("\n".join(compare_headline(text, Path(args.dir) / "report.md")))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    cfg = _load_config(args.config, args)
    from graphnav.evaluation.bench import run_bench

    out = claim_out_file(Path(args.out), force=args.force) if args.out else None
    text = run_bench(cfg, duration_s=args.duration, backends=backend_list(args.backend))
    print(text)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n", encoding="utf-8")
        print(f"wrote {out}")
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
    out = claim_out_dir(Path(args.out), force=args.force)
    if out.is_dir():
        out.rmdir()  # empty (claimed): the import writes a fresh folder and renames it here
    record = import_log(source, out, args.map)
    for note in record["notes"]:
        print(f"graphnav: note: {note}", file=sys.stderr)
    roles = ", ".join(
        f"{role}={m.get('topic', m.get('file'))}" for role, m in sorted(record["mapping"].items())
    )
    print(f"wrote {out} (run log: {roles})")
    counts = ", ".join(f"{name} {n}" for name, n in record.get("counts", {}).items())
    print(f"streams: {counts}; config overlay {Path(args.out) / record['overlay']}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from graphnav.io.export import export_format, export_run

    out = Path(args.out)
    fmt = export_format(out, args.format)
    summary = export_run(Path(args.dir), claim_out_file(out, force=args.force), fmt=fmt)
    print(
        f"wrote {out} ({fmt} bag): " + ", ".join(f"{t} ({n})" for t, n in summary["counts"].items())
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="graphnav",
        description="EKF vs factor-graph localisation from chained ceiling homographies.",
        epilog=f"e.g. graphnav run graphnav/configs/default.toml --out runs/first "
        f"--set {SET_EXAMPLE} --rerun",
    )
    version_option(p)
    sub = p.add_subparsers(dest="command", required=True)
    out_help = "output folder (a non-empty one is refused unless --force)"

    s = sub.add_parser("simulate", help="scripted drive; write a run log")
    config_options(s)
    s.add_argument("--out", required=True, help="output folder for the run log")
    force_option(s)
    s.add_argument("--seed", type=int, default=None, help="override run.seed")
    s.add_argument(
        "--save-images",
        default=None,
        metavar="all|N",
        help="store every frame (all) or every N-th in the run log (camera_images.zip)",
    )
    s.add_argument(
        "--image-format", choices=("png", "jpeg"), default="png", help="stored frames' encoding"
    )
    s.set_defaults(func=_cmd_simulate)

    cal = sub.add_parser(
        "calibrate", help="a smoother run's online calibration -> a config overlay (TOML)"
    )
    cal.add_argument("dir", help="run folder (metrics.json with online_calibration)")
    cal.add_argument("--out", required=True, help="overlay to write, e.g. calibrated.toml")
    force_option(cal, "file")
    cal.add_argument("--extends", default=None, help="config file the overlay extends")
    cal.add_argument(
        "--with-depth", action="store_true", help="also write d_star_m (the vision scale)"
    )
    cal.set_defaults(func=_cmd_calibrate)

    i = sub.add_parser("info", help="what a run log holds, like rosbag info")
    i.add_argument("dir", help="run folder (written by run, simulate, replay or import)")
    i.add_argument(
        "--json", action="store_true", help="print the per-stream summary as JSON instead"
    )
    i.set_defaults(func=_cmd_info)

    r = sub.add_parser("run", help="one closed-loop run")
    config_options(r)
    r.add_argument("--out", required=True, help=out_help)
    force_option(r)
    backend_option(r, None, "back-end: ekf | smoother | oracle | deadreckoning "
                   "(default: [estimator] backend)", alias=False)  # fmt: skip
    r.add_argument("--seed", type=int, default=None, help="override run.seed")
    rerun_option(r)
    r.add_argument(
        "--save-images",
        nargs="?",
        const="all",
        default=None,
        metavar="all|N",
        help="store the camera frames in the run log (default all), for replay on frames",
    )
    r.add_argument(
        "--image-format", choices=("png", "jpeg"), default="png", help="stored frames' encoding"
    )
    overlay_option(r)
    align_option(r)
    r.set_defaults(func=_cmd_run)

    rp = sub.add_parser("replay", help="feed a recorded run log to a back-end, open loop")
    rp.add_argument("dir", help="run folder written by `graphnav run`, `simulate` or `import`")
    backend_option(
        rp,
        None,
        "back-end(s) to feed the log to: ekf | smoother | ..., or a comma list such as "
        "ekf,smoother, fed the same samples in one pass: OUT/<backend>/ each and one "
        "recording (required)",
        alias=False,
    )
    rp.add_argument(
        "--out",
        required=True,
        help=out_help + "; with several back-ends, one run folder per back-end inside it",
    )
    force_option(rp)
    rp.add_argument("--config", default=None, help="config (default: the one stored in the log)")
    overlay_option(rp, "the log's config and its import overlay")
    config_options(rp, with_config=False)
    rerun_option(rp)
    align_option(rp)
    rp.set_defaults(func=_cmd_replay)

    idn = sub.add_parser(
        "identify", help="encoder and gyro noise figures from a log with truth -> an overlay"
    )
    idn.add_argument("dir", help="run log with a groundtruth (or gps) stream")
    idn.add_argument("--out", required=True, help="overlay to write, e.g. noise.toml")
    force_option(idn, "file")
    idn.add_argument(
        "--report", default=None, help="Markdown report (default: --out with .md; figure .png)"
    )
    idn.set_defaults(func=_cmd_identify)

    c = sub.add_parser("compare", help="N seeded closed-loop runs per back-end; tables, figures")
    config_options(c)
    c.add_argument("--out", required=True, help=out_help + " or --resume")
    force_option(c)
    c.add_argument("--runs", type=int, default=8, help="runs per back-end (default 8, the paper's)")
    backend_option(c, None, "back-ends to compare, comma-separated (default ekf,smoother)")
    c.add_argument(
        "--variants",
        default=None,
        metavar="NAME|FILE.toml",
        help="named back-end + overrides variants instead of --backend, from a file or a "
        "packaged variants file by name (main_job: the main job's four estimators); adds "
        "a side-by-side table and an ablation against the file's reference",
    )
    jobs_option(c)
    c.add_argument("--first-seed", type=int, default=None, help="default: run.seed")
    rerun_option(c, per_run=True)
    executor_options(c)
    resume_option(c)
    c.set_defaults(func=_cmd_compare)

    bu = sub.add_parser(
        "budget", help="error budget: every source on, each alone, all but each (budget.md)"
    )
    config_options(bu)
    bu.add_argument("--out", required=True, help=out_help + " or --resume")
    force_option(bu)
    bu.add_argument("--runs", type=int, default=4, help="seeds per variant and back-end")
    backend_option(bu, "ekf,smoother", "back-ends, comma-separated (default ekf,smoother)")
    jobs_option(bu)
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
    sw.add_argument("--out", required=True, help=out_help + " or --resume")
    force_option(sw)
    jobs_option(sw)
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
    config_options(f)
    f.add_argument("--out", required=True, help=out_help + ", --resume or --report-only")
    force_option(f)
    backend_option(f, "ekf,smoother", "back-ends, comma-separated (default ekf,smoother)")
    jobs_option(f)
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
    im.add_argument("--out", default=None, help="new run-log folder (refused if not empty)")
    force_option(im)
    im.add_argument("--map", default=None, metavar="topics.toml", help="topic/role map file")
    im.add_argument("--list", action="store_true", help="list topics, counts, rates, roles")
    im.set_defaults(func=_cmd_import)

    ex = sub.add_parser("export", help="a run folder -> a ROS 2 MCAP or ROS 1 bag")
    ex.add_argument("dir", help="run folder (written by run, simulate, replay or import)")
    ex.add_argument("--out", required=True, help="run.mcap (ROS 2) or run.bag (ROS 1)")
    force_option(ex, "file")
    ex.add_argument(
        "--format",
        choices=("ros2", "ros1"),
        default=None,
        help="bag flavour (default: from the --out suffix, .mcap -> ros2, .bag -> ros1)",
    )
    ex.set_defaults(func=_cmd_export)

    b = sub.add_parser(
        "bench",
        help="render/front-end frames/s, back-end latency, closed-loop real-time factor vs floors",
    )
    config_options(b)
    b.add_argument("--duration", type=float, default=30.0, help="simulated seconds per back-end")
    backend_option(b, "ekf,smoother", "back-ends, comma-separated (default ekf,smoother)")
    b.add_argument(
        "--out", default=None, metavar="FILE.md", help="also write the table to this file"
    )
    force_option(b, "file")
    b.set_defaults(func=_cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if getattr(args, "jobs", None) is not None:
            args.jobs = jobs_count(args.jobs)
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
