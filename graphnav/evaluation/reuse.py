"""Reusing finished runs: ``--resume`` of ``graphnav compare``, ``budget`` and ``faults``.

A run depends only on its (resolved config, back-end, seed), on the code that ran it
and on the files its config names (the executor's contract, :mod:`.executor`). When a
task finishes ok, the executor writes a receipt, ``task.json``, into its run folder:
the task's fingerprint, a sha256 of

- :func:`graphnav.evaluation.sweep_spec.task_key` (the resolved config with the back-end
  set, ``base_dir`` left out, the seed) and whether a recording was asked for;
- :func:`code_fingerprint`: every ``*.py`` file of the packages a run executes
  (graphnav, ekf_reference, vision, control; a byte changed anywhere, a comment
  included, changes it) and the versions of Python, numpy, OpenCV, SciPy and GTSAM;
- the bytes of each file the config names (``world.texture_image`` when
  ``world.texture = "image"``, ``path.map_file``).

With ``--resume`` a task whose folder holds ``metrics.json`` and a receipt with the
same fingerprint is not run again: its outcome is read from the folder. Any other
task runs (its old receipt is deleted before it starts, so a run killed half-way is
never taken for a finished one). What it is for: an interrupted experiment finishes
where it stopped; ``--runs 16 --resume`` after ``--runs 8`` runs only the 8 new seeds;
a new variant runs alone. Any change of code reruns everything (there is no finer
dependency tracking: every module is imported by every run). The report itself is
rebuilt from the run folders by ``graphnav report DIR``, without any run.
"""

from __future__ import annotations

import functools
import hashlib
import json
import platform
from importlib import metadata, resources
from pathlib import Path

from graphnav.config import Config, resolve_path

__all__ = [
    "CODE_PACKAGES",
    "LIBRARIES",
    "RECEIPT_FILE",
    "RECEIPT_SCHEMA",
    "clear_receipt",
    "code_fingerprint",
    "input_files",
    "is_reusable",
    "package_dirs",
    "sources_fingerprint",
    "task_fingerprint",
    "write_receipt",
]

RECEIPT_FILE = "task.json"
RECEIPT_SCHEMA = "graphnav-task-receipt"
CODE_PACKAGES = ("graphnav", "ekf_reference", "vision", "control")
LIBRARIES = ("numpy", "opencv-python-headless", "scipy", "gtsam")


def _sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def package_dirs() -> list[Path]:
    """The folders of the imported :data:`CODE_PACKAGES` (installed or a checkout)."""
    return [Path(str(resources.files(pkg))).resolve() for pkg in CODE_PACKAGES]


def sources_fingerprint(dirs: list[Path]) -> str:
    """sha256 over the ``*.py`` files under each package folder of ``dirs`` (path
    relative to the folder's parent, and content) and the library versions."""
    h = hashlib.sha256()
    for pkg_dir in dirs:
        for path in sorted(pkg_dir.rglob("*.py")):
            h.update(path.relative_to(pkg_dir.parent).as_posix().encode())
            h.update(b"\0")
            h.update(_sha256_file(path).encode())
    versions = {"python": platform.python_version()}
    for lib in LIBRARIES:
        try:
            versions[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            versions[lib] = None
    h.update(json.dumps(versions, sort_keys=True).encode())
    return h.hexdigest()


@functools.cache
def code_fingerprint() -> str:
    """:func:`sources_fingerprint` of this process's packages; computed once per process."""
    return sources_fingerprint(package_dirs())


def input_files(cfg: Config) -> list[Path]:
    """The files the config names that a run reads (besides the config itself)."""
    files = []
    if cfg.world.texture == "image" and cfg.world.texture_image:
        files.append(resolve_path(cfg, cfg.world.texture_image))
    if cfg.path.map_file:
        files.append(resolve_path(cfg, cfg.path.map_file))
    return files


def task_fingerprint(cfg: Config, backend: str, seed: int, rerun: bool) -> str:
    """The fingerprint of one task (module docstring)."""
    from graphnav.evaluation.sweep_spec import task_key

    inputs = {}
    for path in input_files(cfg):
        inputs[path.name] = _sha256_file(path) if path.is_file() else "missing"
    blob = json.dumps(
        {
            "task": task_key(cfg, backend, seed),
            "rerun": bool(rerun),
            "code": code_fingerprint(),
            "inputs": inputs,
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()


def write_receipt(run_dir: Path, fingerprint: str, backend: str, seed: int) -> None:
    """``task.json`` of a task that finished ok (written last, after metrics.json)."""
    receipt = {
        "schema": RECEIPT_SCHEMA,
        "fingerprint": fingerprint,
        "backend": backend,
        "seed": int(seed),
    }
    tmp = Path(run_dir) / (RECEIPT_FILE + ".tmp")
    tmp.write_text(json.dumps(receipt, indent=1) + "\n")
    tmp.replace(Path(run_dir) / RECEIPT_FILE)


def clear_receipt(run_dir: Path) -> None:
    (Path(run_dir) / RECEIPT_FILE).unlink(missing_ok=True)


def is_reusable(run_dir: Path, fingerprint: str) -> bool:
    """The folder holds a finished run of exactly this task (metrics.json and a receipt
    with this fingerprint); an unreadable receipt is not a match."""
    run_dir = Path(run_dir)
    if not (run_dir / "metrics.json").is_file():
        return False
    try:
        receipt = json.loads((run_dir / RECEIPT_FILE).read_text())
    except (OSError, ValueError):
        return False
    return (
        isinstance(receipt, dict)
        and receipt.get("schema") == RECEIPT_SCHEMA
        and receipt.get("fingerprint") == fingerprint
    )
