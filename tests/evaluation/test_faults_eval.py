"""`graphnav faults` (graphnav/evaluation/faults.py): rows, recovery time, the table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graphnav.cli import commands as cli
from graphnav.evaluation.faults import recovery_time_s, render_table
from tests.conftest import CONFIGS


def test_recovery_time_is_measured_from_the_end_of_the_fault():
    t = np.arange(0.0, 10.0, 0.5)
    ref = np.full_like(t, 0.01)
    err = ref.copy()
    err[(t >= 3.0) & (t < 6.0)] = 0.5  # the fault 3-5 s, recovered at 6 s
    assert recovery_time_s(t, err, ref, end_s=5.0) == pytest.approx(1.0)
    assert recovery_time_s(t, ref, ref, end_s=5.0) == 0.0
    err[-1] = 0.03  # 3x the reference at the end: not recovered
    assert recovery_time_s(t, err, ref, end_s=5.0) is None
    err[-1] = np.nan
    assert recovery_time_s(t, err, ref, end_s=5.0) is None
    err[-1] = 0.01
    err[12] = 0.021  # a relapse above 2x after the first recovery: counts from after it
    assert recovery_time_s(t, err, ref, end_s=5.0) == pytest.approx(1.5)


def test_table_says_crashes_and_never():
    rows = [
        dict(fault="a", backend="ekf", onset_s=1.0, duration_s=2.0, crashed=True, error="boom",
             nan_estimates=None, max_error_m=None, recover_s=None, final_error_m=None,
             final_ratio=None, safe_stop=None, rejected_samples=None),
        dict(fault="b", backend="ekf", onset_s=1.0, duration_s=2.0, crashed=False, error="",
             nan_estimates=0, max_error_m=0.0123, recover_s=None, final_error_m=0.002,
             final_ratio=1.5, safe_stop={"t_s": 2.5, "reason": "x"}, rejected_samples=3),
    ]  # fmt: skip
    text = render_table(rows)
    assert "| a | ekf | 1-3 | **yes**: boom |" in text
    assert "| b | ekf | 1-3 | no | 0 | 12.3 | never | n/a | 2.0 | 1.50 | 3 | 2.50 s: x |" in text


def test_faults_command_end_to_end(tmp_path, capsys):
    cfg = tmp_path / "cat.toml"
    cfg.write_text(
        f'extends = "{CONFIGS / "faults.toml"}"\n'
        '[vision]\nmode = "ideal"\n[run]\nclosed_loop_max_s = 5.0\n'
    )
    # faults given as an override list: a blackout and a NaN/inf stretch.
    code = cli.main(
        ["faults", str(cfg), "--out", str(tmp_path / "out"), "--backend", "ekf", "--jobs", "2",
         "--quiet",
         "--set", 'faults=[{kind="vision_blackout", onset_s=2.0, duration_s=1.0},'
                  ' {kind="samples_nan_inf", onset_s=2.0, duration_s=1.0, every_n=3}]']
    )  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads((tmp_path / "out" / "faults.json").read_text())
    rows = {r["fault"]: r for r in data["rows"]}
    assert set(rows) == {"fault-free", "vision_blackout", "samples_nan_inf"}
    for r in rows.values():
        assert not r["crashed"] and r["nan_estimates"] == 0
    assert rows["samples_nan_inf"]["rejected_samples"] > 0
    assert rows["vision_blackout"]["max_error_m"] is not None
    assert "| vision_blackout | ekf | 2-3 | no | 0 |" in out
    assert (tmp_path / "out" / "faults.md").read_text().count("\n| ") == 4  # header + 3 rows


def test_faults_command_without_a_catalogue_is_one_line(tmp_path, capsys):
    code = cli.main(["faults", str(CONFIGS / "default.toml"), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "no [[faults]]" in err and len(err.strip().splitlines()) == 1
