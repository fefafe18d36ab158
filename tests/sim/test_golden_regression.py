"""Regression: with every realistic-lab source off, images and simulated samples are
bit-identical to the lab before those sources existed.

The digests in ``tests/data/golden_sim.json`` were written by this file's
``--write`` mode at commit 835685b (before the realistic lab). Regenerate them only
for a change that is meant to alter the ideal lab, and say so in the commit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from graphnav import config
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.measurements import CameraFrame, ControlCommand
from graphnav.sim.render.camera import CeilingCamera
from graphnav.sim.world import World

REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / "tests" / "data" / "golden_sim.json"
IDEAL = CONFIG_DIR / "lab_ideal.toml"
POSES = (
    (0.0, 0.0, 0.0, 0.0, 0.0),
    (0.37, -0.21, 0.8, 0.003, -0.002),
    (-1.2, 2.5, -2.9, 0.0, 0.004),
)


def _ideal_config() -> config.Config:
    path = IDEAL if IDEAL.exists() else CONFIG_DIR / "default.toml"
    # The digests were taken with 2x supersampling, before the "prefilter" default.
    return config.override(config.load(path), "sensors.camera.antialias", "supersample")


def image_digests() -> list[str]:
    cfg = _ideal_config()
    cam = CeilingCamera(cfg.world, cfg.sensors.camera, cfg.base_dir)
    rng = np.random.default_rng(123)
    out = []
    for x, y, th, roll, pitch in POSES:
        img = cam.render(x, y, th, rng, roll_rad=roll, pitch_rad=pitch)
        out.append(hashlib.sha256(np.ascontiguousarray(img).tobytes()).hexdigest())
    return out


def world_digest(duration_s: float = 1.5) -> str:
    """Every sample of a short drive (images included), in order, hashed."""
    cfg = _ideal_config()
    world = World(cfg, seed=3)
    h = hashlib.sha256()
    t, dt = 0.0, 1.0 / 30.0
    k = 0
    while t < duration_s:
        k += 1
        t = k * dt
        for s in world.advance(t, ControlCommand(t, 0.2, 0.3, 0.0)):
            if isinstance(s, CameraFrame):
                h.update(f"cam {s.t_s!r} {s.index}".encode())
                h.update(np.ascontiguousarray(s.image).tobytes())
            else:
                h.update(_sample_repr(s).encode())
    return h.hexdigest()


def _sample_repr(s: object) -> str:
    """The dataclass repr of ``s`` without the message-variance fields (NaN in a
    simulated sample; added after the digest was recorded)."""
    names = [f.name for f in dataclasses.fields(s) if "_var_" not in f.name]
    return f"{type(s).__name__}({', '.join(f'{n}={getattr(s, n)!r}' for n in names)})"


def test_images_bit_identical_with_new_sources_off() -> None:
    golden = json.loads(GOLDEN.read_text())
    assert image_digests() == golden["images"]


def test_world_samples_bit_identical_with_new_sources_off() -> None:
    golden = json.loads(GOLDEN.read_text())
    assert world_digest() == golden["world"]


if __name__ == "__main__" and "--write" in sys.argv:
    GOLDEN.write_text(
        json.dumps({"images": image_digests(), "world": world_digest()}, indent=2) + "\n"
    )
    print(f"wrote {GOLDEN}")
