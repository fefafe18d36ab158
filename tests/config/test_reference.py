"""The generated references (docs/reference/) against the code they are generated from:
every config field has a unit and a one-line doc, and each generated file is what the
generator writes now (else: regenerate with the command in the failure message)."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from graphnav.config.fieldmeta import meta
from graphnav.config.reference import config_keys, config_reference_markdown, missing_metadata
from graphnav.config.schema import Config

REPO = Path(__file__).resolve().parents[2]
GENERATOR = REPO / "docs" / "reference" / "generate.py"


def _generator():
    spec = importlib.util.spec_from_file_location("reference_generate", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_config_field_has_a_unit_and_a_doc() -> None:
    missing = missing_metadata(Config)
    assert not missing, f"{len(missing)} config fields lack metadata, e.g. " + "; ".join(
        missing[:5]
    )


def test_the_reference_lists_every_key_once_with_its_unit() -> None:
    keys = config_keys(Config)
    names = [k.key for k in keys]
    assert len(names) == len(set(names)) > 300
    text = config_reference_markdown(Config)
    for k in keys:
        assert f"| `{k.key}` | {k.type} | {k.unit} |" in text.replace("\\|", "|")
    assert "`estimator.smoother.lag_s` | float | s | `2.0` | > 0 |" in text


@dataclasses.dataclass(frozen=True)
class _Inner:
    rate_hz: float = dataclasses.field(default=1.0, metadata=meta("Hz", "a rate", gt=0.0))
    gain: float = dataclasses.field(default=1.0, metadata={"unit": "dimensionless"})


@dataclasses.dataclass(frozen=True)
class _Root:
    inner: _Inner = dataclasses.field(default_factory=_Inner)
    width_px: int = 3


def test_a_field_without_metadata_is_named() -> None:
    assert missing_metadata(_Root) == [
        f"width_px ({__name__}._Root.width_px): no unit",
        f"width_px ({__name__}._Root.width_px): no doc",
        f"inner.gain ({__name__}._Inner.gain): no doc",
    ]


def test_meta_refuses_an_empty_doc_and_unknown_bounds() -> None:
    with pytest.raises(ValueError, match="one-line doc"):
        meta("s", "")
    with pytest.raises(ValueError, match="unknown bound 'gte'"):
        meta("s", "a time", gte=0.0)


@pytest.mark.parametrize("name", ["config.md", "cli.md", "run_log.md"])
def test_generated_reference_is_up_to_date(name: str) -> None:
    gen = _generator()
    expected = gen.references()[name]().rstrip("\n") + "\n"
    path = gen.REFERENCE_DIR / name
    actual = path.read_text(encoding="utf-8") if path.exists() else ""
    assert actual == expected, f"docs/reference/{name} is out of date; regenerate: {gen.COMMAND}"
