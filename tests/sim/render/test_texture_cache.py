"""graphnav.sim.render.texture_cache: a cached ceiling texture is the freshly built one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graphnav.config.sim import Patch, WorldParams
from graphnav.sim.render import texture_cache
from graphnav.sim.render.ceiling import make_ceiling, procedural_texture

WORLD = WorldParams(texture_size_m=1.2, texture_seed=11)  # 300 x 300 texels


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GRAPHNAV_CACHE_DIR", str(tmp_path / "c"))
    texture_cache.clear_memory()
    yield tmp_path / "c"
    texture_cache.clear_memory()


def test_disk_and_memory_copies_equal_a_fresh_build(cache) -> None:
    fresh = procedural_texture(300, WORLD.metres_per_texel, WORLD.texture_seed)
    first = make_ceiling(WORLD).texture
    np.testing.assert_array_equal(first, fresh)
    assert len(list(cache.glob("*.npy"))) == 1
    assert make_ceiling(WORLD).texture is first  # same process: one shared copy
    texture_cache.clear_memory()
    from_disk = make_ceiling(WORLD).texture
    assert from_disk is not first
    np.testing.assert_array_equal(from_disk, fresh)
    assert not from_disk.flags.writeable


def test_key_separates_seeds_and_patches(cache) -> None:
    a = make_ceiling(WORLD).texture
    b = make_ceiling(dataclasses.replace(WORLD, texture_seed=12)).texture
    patched = dataclasses.replace(WORLD, textureless_patches=(Patch(0.0, 0.0, 0.2, 0.2),))
    c = make_ceiling(patched).texture
    assert not np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert len(list(cache.glob("*.npy"))) == 3


def test_corrupt_file_is_rebuilt(cache) -> None:
    fresh = make_ceiling(WORLD).texture.copy()
    (path,) = cache.glob("*.npy")
    path.write_bytes(b"not an array")
    texture_cache.clear_memory()
    np.testing.assert_array_equal(make_ceiling(WORLD).texture, fresh)


def test_disabled_writes_nothing(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("GRAPHNAV_CACHE_DIR", "off")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    texture_cache.clear_memory()
    make_ceiling(WORLD)
    texture_cache.clear_memory()
    assert texture_cache.cache_dir() is None
    assert not any(tmp_path.rglob("*.npy"))
