"""The config loader: defaults, typing, bounds and one-line errors naming file and key."""

import subprocess
import sys
from pathlib import Path

import pytest

from graphnav import config
from tests.conftest import CONFIGS


def test_default_toml_matches_dataclass_defaults_where_given():
    cfg = config.load(CONFIGS / "default.toml")
    assert cfg.world.d_star_m == pytest.approx(2.22)
    assert cfg.sensors.camera.width_px == 640 and cfg.sensors.camera.height_px == 480
    assert cfg.sensors.gyro.rate_hz == 100.0
    assert cfg.estimator.backend in ("ekf", "smoother")


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_config_loads(path: Path):
    config.load(path)


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ({"world": {"foo": 1}}, "world.foo: unknown key"),
        ({"sensors": {"camera": {"rate_hz": -30.0}}}, "sensors.camera.rate_hz: must be > 0"),
        ({"sensors": {"gyro": {"rate_hz": "fast"}}}, "sensors.gyro.rate_hz: expected a number"),
        (
            {"sensors": {"camera": {"width_px": 640.5}}},
            "sensors.camera.width_px: expected an integer",
        ),
        ({"estimator": {"backend": "ukf"}}, "estimator.backend: expected one of"),
        ({"controller": {"lambda2": 1.0, "lambda3": 1.0}}, "controller.lambda3"),
        ({"run": {"script": [{"duration_s": -1.0}]}}, "run.script[0].duration_s: must be > 0"),
    ],
)
def test_bad_values_are_rejected_with_the_key_named(table, needle):
    with pytest.raises(config.ConfigError) as info:
        config.from_dict(table, source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("bad.toml: ")
    assert needle in msg
    assert "\n" not in msg


def test_override_validates():
    cfg = config.from_dict({})
    assert config.override(cfg, "world.d_star_m", 4.34).world.d_star_m == 4.34
    with pytest.raises(config.ConfigError, match="world.d_star_m"):
        config.override(cfg, "world.d_star_m", -1.0)
    with pytest.raises(config.ConfigError, match="unknown key"):
        config.override(cfg, "world.nope", 1.0)


@pytest.mark.parametrize(
    ("text", "key"),
    [("[world]\nfoo = 1\n", "world.foo"), ("[sensors.camera]\nrate_hz = -30\n", "rate_hz")],
)
def test_cli_exits_2_naming_the_key_without_traceback(tmp_path, text, key):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "graphnav.cli", "simulate", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert key in proc.stderr
    assert "Traceback" not in proc.stderr


WAYPOINTS = ('path.kind="waypoints"', "path.waypoints=[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]")


@pytest.mark.parametrize("order", [WAYPOINTS, WAYPOINTS[::-1]], ids=["kind-first", "points-first"])
def test_overrides_are_validated_together_in_either_order(order):
    cfg = config.apply_overrides(config.load(CONFIGS / "default.toml"), list(order))
    assert cfg.path.kind == "waypoints"
    assert cfg.path.waypoints == ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0))


def test_override_many_matches_one_by_one_and_keeps_the_rest():
    base = config.load(CONFIGS / "paper_estimated_depth.toml")
    items = [("estimator.smoother.lag_s", 2.0), ("sensors.gyro.rate_hz", 200), ("run.seed", 7)]
    together = config.override_many(base, items)
    one_by_one = base
    for key, value in items:
        one_by_one = config.override(one_by_one, key, value)
    assert together == one_by_one
    assert together.sensors.gyro.rate_hz == 200.0 and isinstance(
        together.sensors.gyro.rate_hz, float
    )
    assert together.base_dir == base.base_dir
    assert config.override_many(base, []) is base
    # Untouched sections are equal to the original's.
    assert together.vision == base.vision and together.estimator.depth == base.estimator.depth


@pytest.mark.parametrize(
    ("items", "needle"),
    [
        (['path.kind="waypoints"'], "path.waypoints: kind = 'waypoints' needs at least"),
        (["world.nope=1"], "world.nope: unknown key"),
        (["run.seed.x=1"], "run.seed.x: unknown key"),
        (['estimator.smoother.lag_s="long"'], "estimator.smoother.lag_s: expected a number"),
        (["world.d_star_m=-1"], "world.d_star_m: must be > 0"),
        (["world.d_star_m"], "expected KEY=VALUE"),
    ],
)
def test_override_errors_name_the_key(items, needle):
    with pytest.raises(config.ConfigError) as info:
        config.apply_overrides(config.load(CONFIGS / "default.toml"), items)
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_every_config_problem_is_reported_at_once(tmp_path):
    """Three bad keys in one file: one error lists all three, each naming its key; a
    file with more than MAX_PROBLEMS lists that many and counts the rest."""
    import pytest

    from graphnav.config import ConfigError, load
    from graphnav.config.loader import MAX_PROBLEMS, apply_overrides

    bad = tmp_path / "bad.toml"
    bad.write_text('[run]\nseed = "x"\nnonsense = 1\n[estimator.smoother]\nlag_s = -1.0\n')
    with pytest.raises(ConfigError) as err:
        load(bad)
    text = str(err.value)
    assert text.startswith(f"{bad}: 3 problems:")
    for key in ("run.seed: expected an integer", "run.nonsense: unknown key", "lag_s: must be"):
        assert key in text, key
    many = "[run]\n" + "".join(f"k{i} = 1\n" for i in range(MAX_PROBLEMS + 5))
    bad.write_text(many)
    with pytest.raises(ConfigError, match=r"25 problems:(\n  .*){20}\n  \.\.\. and 5 more$"):
        load(bad)
    with pytest.raises(ConfigError, match=r"2 problems:\n  foo.bar: unknown key\n  run.seed"):
        apply_overrides(load(CONFIGS / "default.toml"), ["foo.bar=1", "run.seed=1.5"])
