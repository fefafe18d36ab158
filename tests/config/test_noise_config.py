"""[estimator.noise] and [estimator.fuse]: defaults, errors naming the key, and the
migration of the keys that moved out of [estimator.ekf]."""

from __future__ import annotations

import math

import pytest

from graphnav import config
from graphnav.config import ConfigError, load_noise_file

CFG = config.load("default")


def test_defaults_fuse_everything_from_the_sensors() -> None:
    noise, fuse = CFG.estimator.noise, CFG.estimator.fuse
    assert noise.noise_from == "sensors" and noise.file == ""
    assert (fuse.encoder, fuse.gyro, fuse.vision) == (("v", "omega"), ("omega",),
                                                       ("pose", "velocity"))  # fmt: skip
    assert noise.encoder.delta_v is None and noise.gyro.bias_prior_std_radps is None


@pytest.mark.parametrize(
    ("items", "match"),
    [
        (['estimator.fuse.encoder=["x"]'], r"estimator\.fuse\.encoder\[0\]: expected one of"),
        (['estimator.fuse.encoder=["v", "v"]'], r"estimator\.fuse\.encoder: a field is listed"),
        (["estimator.fuse.gyro=[]", 'estimator.fuse.encoder=["v"]', "estimator.fuse.vision=[]"],
         r"estimator\.fuse\.encoder: nothing measures omega"),
        (['estimator.fuse.encoder=["omega"]', "estimator.fuse.vision=[]"],
         r"estimator\.fuse\.encoder: nothing measures v"),
        (['estimator.noise.noise_from="file"'], r"estimator\.noise\.file: noise_from = \"file\""),
        (['estimator.noise.file="n.toml"'], r"estimator\.noise\.file: 'n\.toml' is read only"),
        (['estimator.noise.noise_from="guess"'], r"estimator\.noise\.noise_from: expected one of"),
        (["estimator.noise.gyro.rate_hz=0"], r"estimator\.noise\.gyro\.rate_hz: must be > 0"),
        (["estimator.noise.encoder.bogus=1"], r"estimator\.noise\.encoder\.bogus: unknown key"),
    ],
)  # fmt: skip
def test_bad_keys_are_errors_naming_the_key(items, match) -> None:
    with pytest.raises(ConfigError, match=match):
        config.apply_overrides(CFG, items)


def test_the_fuse_mask_of_the_issue_and_vision_alone_are_valid() -> None:
    cfg = config.apply_overrides(CFG, ['estimator.fuse.encoder=["v"]'])
    assert cfg.estimator.fuse.encoder == ("v",)
    cfg = config.apply_overrides(CFG, ["estimator.fuse.encoder=[]", "estimator.fuse.gyro=[]"])
    assert cfg.estimator.fuse.vision == ("pose", "velocity")


def _stored(ekf: dict) -> dict:
    table = config.to_dict(CFG)
    table.pop("base_dir")
    table["estimator"]["ekf"].update(ekf)
    return table


def test_a_stored_config_with_the_old_bias_keys_is_migrated() -> None:
    cfg = config.from_dict(_stored({"q_bias": 1e-6, "bias_q_from_gyro": True}))
    assert cfg.estimator.noise.gyro.bias_rw_density_radps_sqrts is None  # the gyro's figure
    cfg = config.from_dict(_stored({"q_bias": 4e-6, "bias_q_from_gyro": False}))
    assert math.isclose(cfg.estimator.noise.gyro.bias_rw_density_radps_sqrts, 2e-3)
    with pytest.raises(ConfigError, match=r"<dict>: estimator\.ekf\.q_bias: moved"):
        config.from_dict(_stored({"q_bias": 3e-6, "bias_q_from_gyro": True}))


def test_a_noise_file_reads_back_as_its_figures(tmp_path) -> None:
    f = tmp_path / "noise.toml"
    f.write_text("[estimator.noise.gyro]\nrate_hz = 50.0\n[estimator.noise.vision]\n"
                 "sigma_theta_d_rad = 2e-4\n")  # fmt: skip
    n = load_noise_file(f)
    assert (n.gyro.rate_hz, n.vision.sigma_theta_d_rad, n.encoder.delta_v) == (50.0, 2e-4, None)
    f.write_text('[estimator.noise]\nnoise_from = "message"\n')
    with pytest.raises(
        ConfigError, match=r"noise\.toml: unexpected key estimator\.noise\.noise_from"
    ):
        load_noise_file(f)
    f.write_text("[run]\nseed = 1\n")
    with pytest.raises(ConfigError, match=r"unexpected key run"):
        load_noise_file(f)
