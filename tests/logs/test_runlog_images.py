"""Camera frames in run logs (schema 2): PNG lossless, JPEG close, version-1 logs read."""

from __future__ import annotations

import numpy as np
import pytest

from graphnav.cli.commands import images_every
from graphnav.core.errors import UserError
from graphnav.logs import runlog
from graphnav.logs.images import ImageArchiveError, ImageWriter, open_images


def _frames(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    base = rng.integers(0, 256, (48, 64), dtype=np.uint8)
    return [np.roll(base, 3 * k, axis=1) for k in range(n)]


def test_png_is_lossless_and_jpeg_is_close(tmp_path) -> None:
    for enc in ("png", "jpeg"):
        d = tmp_path / enc
        w = ImageWriter(d, enc, every=2)
        frames = _frames(6)
        for i, img in enumerate(frames):
            if w.wants(i):
                w.add(i, img)
        meta = w.close()
        assert meta == {"file": "camera_images.zip", "encoding": enc, "count": 3, "every": 2}
        with open_images(d) as a:
            assert a.indices == [0, 2, 4]
            for i in a.indices:
                back = a.get(i)
                assert back.shape == frames[i].shape and back.dtype == np.uint8
                if enc == "png":
                    np.testing.assert_array_equal(back, frames[i])
                else:  # lossy: white-noise texture is JPEG's worst case
                    assert np.mean(np.abs(back.astype(int) - frames[i])) < 20
    a = (tmp_path / "png" / "camera_images.zip").read_bytes()
    w = ImageWriter(tmp_path / "again", "png", every=2)
    for i, img in enumerate(_frames(6)):
        if w.wants(i):
            w.add(i, img)
    w.close()
    assert (tmp_path / "again" / "camera_images.zip").read_bytes() == a  # deterministic


def test_version_1_log_reads_without_images(tmp_path) -> None:
    w = runlog.RunLogWriter({"x": 1}, seed=0)
    from graphnav.core.measurements import GyroSample

    w.add(GyroSample(0.01, 0.1))
    w.write(tmp_path)
    meta = runlog.read_meta(tmp_path)
    assert meta["schema_version"] == runlog.SCHEMA_VERSION == 3
    meta["schema_version"] = 1  # a log written before images existed
    import json

    (tmp_path / "meta.json").write_text(json.dumps(meta))
    assert open_images(tmp_path) is None
    assert len(runlog.samples_from_runlog(tmp_path)) == 1


def test_bad_image_and_option_errors(tmp_path) -> None:
    with pytest.raises(ImageArchiveError, match="encoding 'gif'"):
        ImageWriter(tmp_path, "gif")
    with pytest.raises(ImageArchiveError, match="uint8"):
        ImageWriter(tmp_path, "png").add(0, np.zeros((4, 4), np.float32))
    assert images_every("all") == 1 and images_every("5") == 5 and images_every(None) == 0
    with pytest.raises(UserError, match="--save-images"):
        images_every("some")


def test_simulate_save_images_all_replays_through_the_front_end(tmp_path) -> None:
    """`simulate --save-images all` -> replay runs the front-end on every frame and
    evaluates at every ground-truth time (the log's commands are segment changes)."""
    from graphnav.cli import main
    from graphnav.config.packaged import CONFIG_DIR
    from graphnav.runtime.replay import replay

    code = main(["simulate", str(CONFIG_DIR / "default.toml"), "--set", "run.duration_s=1.5",
                 "--save-images", "all", "--out", str(tmp_path / "sim"), "--quiet"])  # fmt: skip
    assert code == 0
    meta = runlog.read_meta(tmp_path / "sim")
    assert meta["extra"]["images"]["count"] == meta["streams"]["camera"] == 45
    m = replay(tmp_path / "sim", "ekf", tmp_path / "rp", progress=False)
    assert m["vision_source"] == "frames" and m["missing_streams"] == []
    assert m["n_associated"] == meta["streams"]["groundtruth"]
    assert m["vision_valid_fraction"] > 0.9 and m["rms_l2_m"] < 0.01
