"""The options that several ``graphnav`` commands share, each defined once here.

One rule per option: ``--backend`` takes one back-end or a comma list (``--backends`` is
its deprecated alias); ``--rerun [PATH.rrd]`` writes a recording, by default into the
``--out`` folder; ``--spawn`` opens a viewer and implies ``--rerun``; ``--jobs N`` is
N >= 1 parallel runs, or 0 for all cores; ``--set KEY=VALUE`` overrides one config key.
"""

from __future__ import annotations

import argparse
import os
import sys

from graphnav.core.errors import UserError

__all__ = [
    "SET_EXAMPLE",
    "align_option",
    "backend_list",
    "backend_option",
    "config_options",
    "executor_options",
    "jobs_count",
    "jobs_option",
    "one_backend",
    "overlay_option",
    "rerun_option",
    "resume_option",
    "version_option",
]

# A --set example that changes a run: the closed loop stops at run.closed_loop_max_s
# (it ignores run.duration_s, which only the scripted drive of `simulate` reads).
SET_EXAMPLE = "run.closed_loop_max_s=20"


class _VersionAction(argparse.Action):
    """--version: the package version and the git commit, computed only when asked."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from graphnav.core.provenance import code_version, describe

        print(describe(code_version()))
        parser.exit()


def version_option(p: argparse.ArgumentParser) -> None:
    """--version of the top-level parser."""
    p.add_argument(
        "--version",
        nargs=0,
        action=_VersionAction,
        help="print graphnav's version (and the git commit it runs from) and exit",
    )


def config_options(sp: argparse.ArgumentParser, with_config: bool = True) -> None:
    """CONFIG (positional), --set and --quiet."""
    if with_config:
        sp.add_argument("config", help="TOML config file, e.g. graphnav/configs/default.toml")
    sp.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help=f"override one config key (repeatable), e.g. --set {SET_EXAMPLE}",
    )
    sp.add_argument("--quiet", action="store_true", help="no progress bar")


class _BackendsAlias(argparse.Action):
    """--backends, the old spelling of --backend: stores into --backend, says so."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"graphnav: warning: {option_string} is deprecated; use --backend", file=sys.stderr)
        setattr(namespace, self.dest, values)


def backend_option(
    sp: argparse.ArgumentParser, default: str | None, help_text: str, alias: bool = True
) -> None:
    """--backend NAME[,NAME...] and, with ``alias`` (the commands that had it), its
    deprecated alias --backends."""
    sp.add_argument("--backend", default=default, metavar="NAME[,NAME...]", help=help_text)
    if not alias:
        return
    sp.add_argument(
        "--backends",
        dest="backend",
        default=argparse.SUPPRESS,
        action=_BackendsAlias,
        metavar="NAME[,NAME...]",
        help="deprecated alias of --backend",
    )


def backend_list(value: str | None) -> list[str]:
    """The back-ends of a --backend value ("ekf, smoother" -> ["ekf", "smoother"])."""
    return [b.strip() for b in (value or "").split(",") if b.strip()]


def one_backend(value: str | None, command: str) -> str | None:
    """The one back-end of run's --backend (a closed loop drives one robot; replay and
    compare take a list); a list is refused in one line."""
    names = backend_list(value)
    if len(names) > 1:
        raise UserError(
            f"--backend {value}: {command} takes one back-end; `graphnav compare "
            "--backend a,b` runs several"
        )
    return names[0] if names else None


def jobs_count(n: int) -> int:
    """The parallel runs of --jobs N: N >= 1, or all cores (os.cpu_count()) for 0; a
    negative N is a :class:`UserError`."""
    if n < 0:
        raise UserError(f"--jobs {n}: give N >= 1 parallel runs, or 0 for all cores")
    return n or os.cpu_count() or 1


def jobs_option(sp: argparse.ArgumentParser) -> None:
    """--jobs N (local worker processes); main() resolves it with :func:`jobs_count`."""
    sp.add_argument(
        "--jobs",
        type=int,
        default=0,
        metavar="N",
        help="local worker processes: N >= 1, or 0 for all cores (default 0)",
    )


def rerun_option(sp: argparse.ArgumentParser, per_run: bool = False) -> None:
    """--rerun [PATH.rrd] and --spawn; ``per_run``: one recording per run (compare)."""
    if per_run:
        where = "one recording per run, run.rrd in each run folder (no PATH)"
    else:
        where = "a Rerun recording to PATH (default: run.rrd in the --out folder)"
    sp.add_argument(
        "--rerun", nargs="?", const="", default=None, metavar="PATH.rrd", help=f"write {where}"
    )
    if not per_run:
        sp.add_argument(
            "--spawn",
            action="store_true",
            help="also open a Rerun viewer on the recording (implies --rerun)",
        )


def overlay_option(sp: argparse.ArgumentParser, above: str = "the config") -> None:
    """--overlay FILE (repeatable) of run and replay."""
    sp.add_argument(
        "--overlay",
        action="append",
        metavar="FILE.toml",
        help=f"set a config overlay's keys over {above} (repeatable, before --set), e.g. "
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
