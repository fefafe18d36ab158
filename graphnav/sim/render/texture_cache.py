"""Cache of built ceiling textures (and arrays derived from them), per process and on disk.

A built texture (graphnav.sim.render.ceiling; its cost: docs/results/simulator.md
"Texture build") is a pure function of its [world] keys and of the code that draws it,
so it is cached (docs/design/simulator.md "Texture cache"):

* in this process, by key (every camera of a process, e.g. a reused worker of
  graphnav.evaluation.executor, shares one copy); arrays are returned READ-ONLY
  (``flags.writeable = False``) so that no caller can alter a shared copy;
* on disk (textures only, not the derived arrays), as ``<sha256>.npy`` under
  ``$GRAPHNAV_CACHE_DIR`` (default ``$XDG_CACHE_HOME/graphnav/textures``, i.e.
  ``~/.cache/graphnav/textures``; ``GRAPHNAV_CACHE_DIR=off`` disables it). The file
  name hashes the key AND the source of the modules that draw textures
  (graphnav/sim/render/ceiling.py, tiles.py), so a change to the drawing code never reads a
  stale file. Files are written atomically (temporary file + rename) and a file that
  does not load as the expected 2-D uint8 array is rebuilt.

The cached texture is bit-identical to a fresh build (the regression test
tests/sim/test_golden_regression.py renders through it; tests/sim/render/test_texture_cache.py
checks the disk round trip).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections import OrderedDict
from collections.abc import Callable, Hashable
from pathlib import Path

import numpy as np

__all__ = [
    "cache_dir",
    "cached_array",
    "cached_texture",
    "clear_memory",
]

_MAX_ENTRIES = 6  # a 24 m texture is 36 MB; a process rarely uses more than one or two
_memory: OrderedDict[Hashable, np.ndarray] = OrderedDict()
_SOURCES = ("ceiling.py", "tiles.py")


def cache_dir() -> Path | None:
    """Disk cache folder, or None when disabled (``GRAPHNAV_CACHE_DIR=off``)."""
    env = os.environ.get("GRAPHNAV_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "graphnav" / "textures"


def _code_digest() -> str:
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    return h.hexdigest()


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _remember(key: Hashable, arr: np.ndarray) -> np.ndarray:
    _memory[key] = arr
    _memory.move_to_end(key)
    while len(_memory) > _MAX_ENTRIES:
        _memory.popitem(last=False)
    return arr


def cached_array(key: Hashable, build: Callable[[], np.ndarray]) -> np.ndarray:
    """``build()`` once per process for ``key`` (read-only result; not stored on disk)."""
    hit = _memory.get(key)
    if hit is not None:
        _memory.move_to_end(key)
        return hit
    return _remember(key, _readonly(np.ascontiguousarray(build())))


def cached_texture(key: tuple, build: Callable[[], np.ndarray]) -> np.ndarray:
    """The 2-D uint8 texture of ``key`` (a tuple of its [world] figures), built once.

    Looked up in this process, then on disk (module docstring), else built, stored in
    both and returned read-only.
    """
    mem_key = ("texture", key)
    hit = _memory.get(mem_key)
    if hit is not None:
        _memory.move_to_end(mem_key)
        return hit
    folder = cache_dir()
    path = None
    if folder is not None:
        digest = hashlib.sha256(repr(key).encode() + _code_digest().encode()).hexdigest()
        path = folder / f"{digest[:32]}.npy"
        try:
            arr = np.load(path, allow_pickle=False)
            if arr.ndim == 2 and arr.dtype == np.uint8:
                return _remember(mem_key, _readonly(arr))
        except (OSError, ValueError, EOFError):  # absent, truncated or not an array
            pass
    arr = np.ascontiguousarray(build(), dtype=np.uint8)
    if path is not None:
        tmp = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npy.tmp")
            with os.fdopen(fd, "wb") as f:
                np.save(f, arr, allow_pickle=False)
            os.replace(tmp, path)
        except OSError:  # a read-only or full disk: the cache is an optimisation only
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)
    return _remember(mem_key, _readonly(arr))


def clear_memory() -> None:
    """Forget this process's cached arrays (tests)."""
    _memory.clear()
