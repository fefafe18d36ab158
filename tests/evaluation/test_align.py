"""Aligned evaluation ([evaluation] align): the figures agree with evo's (evo_ape
--align --project_to_plane xy; --align_origin) on a trajectory with a known rotation and
translation offset and on a noisy one; a position-only truth (GPS) associated by
interpolation; the option through the config, the CLI and metrics.json."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from graphnav import config
from graphnav.cli.commands import main
from graphnav.logs.runlog import write_npz, write_tum
from graphnav.runtime.align import fit_alignment, interpolate_positions, umeyama_se2
from graphnav.runtime.output import evaluate_positions_dir, evaluate_run_dir

YAW, TX, TY = 0.6, 3.0, -2.0  # T_truth_est of the synthetic offset


def _truth(n: int = 600) -> np.ndarray:
    """(n, 4) [t, x, y, theta] at 10 Hz: a figure-of-eight-like drive."""
    t = np.arange(n) * 0.1
    x = 2.0 * np.sin(0.1 * t) + 0.05 * t
    y = 1.5 * np.sin(0.2 * t)
    th = np.arctan2(np.gradient(y, t), np.gradient(x, t))
    return np.column_stack([t, x, y, th])


def _in_est_frame(truth: np.ndarray) -> np.ndarray:
    """The truth expressed in a frame rotated by YAW and shifted by (TX, TY):
    est = T_truth_est^-1 truth."""
    c, s = math.cos(YAW), math.sin(YAW)
    dx, dy = truth[:, 1] - TX, truth[:, 2] - TY
    return np.column_stack([truth[:, 0], c * dx + s * dy, -s * dx + c * dy, truth[:, 3] - YAW])


def _noisy(est: np.ndarray, seed: int = 2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = est.copy()
    drift = np.cumsum(rng.normal(0.0, 0.01, (est.shape[0], 2)), axis=0)
    out[:, 1:3] += drift + rng.normal(0.0, 0.05, (est.shape[0], 2))
    out[:, 3] += np.cumsum(rng.normal(0.0, 0.002, est.shape[0]))
    return out


def _run_folder(d: Path, truth: np.ndarray, est: np.ndarray, P: np.ndarray | None = None) -> Path:
    """The files evaluate_run_dir reads: the estimate and the truth at the same ticks,
    the smoothed trajectory (every 5th estimate) and the 100 Hz-style ground truth."""
    d.mkdir(parents=True, exist_ok=True)
    n = est.shape[0]
    P = np.tile(np.diag([0.01, 0.02, 0.003]) if P is None else P, (n, 1, 1))
    write_npz(d / "estimate.npz", {
        "t_s": est[:, 0], "x_m": est[:, 1], "y_m": est[:, 2], "theta_rad": est[:, 3],
        "d_star_m": np.full(n, 2.22), "reduced": np.zeros(n, dtype=bool), "P_pose": P})  # fmt: skip
    cols = ("t_s", "x_m", "y_m", "theta_rad")
    write_npz(d / "truth_at_control.npz", {c: truth[:, k] for k, c in enumerate(cols)})
    for name, arr in (("estimate", est), ("truth_at_control", truth), ("groundtruth", truth),
                      ("smoothed", est[::5])):  # fmt: skip
        write_tum(d / f"{name}.tum", arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])
    return d


def _cfg(align: str) -> config.Config:
    return config.override(config.load("default"), "evaluation.align", align)


def _evo_ape(ref_tum: Path, est_tum: Path, align: str, max_diff: float, relation: str):
    """evo's APE RMSE: sync.associate_trajectories, then align (SE(3) Umeyama) or
    align_origin, projected to the xy plane, as evo_ape does."""
    from evo.core import metrics, sync
    from evo.core.trajectory import Plane
    from evo.tools import file_interface

    ref = file_interface.read_tum_trajectory_file(str(ref_tum))
    est = file_interface.read_tum_trajectory_file(str(est_tum))
    ref, est = sync.associate_trajectories(ref, est, max_diff=max_diff)
    if align == "se2":
        est.align(ref, correct_scale=False)
    elif align == "first_pose":
        est.align_origin(ref)
    ref.project(Plane.XY)
    est.project(Plane.XY)
    kind = {"translation": metrics.PoseRelation.translation_part,
            "angle": metrics.PoseRelation.rotation_angle_deg}[relation]  # fmt: skip
    ape = metrics.APE(kind)
    ape.process_data((ref, est))
    return ape.get_statistic(metrics.StatisticsType.rmse)


def test_umeyama_recovers_a_known_offset() -> None:
    truth = _truth()
    yaw, t = umeyama_se2(_in_est_frame(truth)[:, 1:3], truth[:, 1:3])
    assert yaw == pytest.approx(YAW, abs=1e-12)
    np.testing.assert_allclose(t, [TX, TY], atol=1e-12)


@pytest.mark.parametrize("noisy", [False, True], ids=["offset", "noisy"])
@pytest.mark.parametrize("align", ["se2", "first_pose"])
def test_aligned_figures_agree_with_evo(tmp_path, align, noisy) -> None:
    truth = _truth()
    est = _in_est_frame(truth)
    est = _noisy(est) if noisy else est
    d = _run_folder(tmp_path / "run", truth, est)
    m = evaluate_run_dir(d, _cfg(align))
    want = _evo_ape(d / "truth_at_control.tum", d / "estimate.tum", align, 1e-6, "translation")
    assert m["rms_l2_m"] == pytest.approx(want, abs=1e-9)
    want_deg = _evo_ape(d / "truth_at_control.tum", d / "estimate.tum", align, 1e-6, "angle")
    assert m["rms_theta_deg"] == pytest.approx(want_deg, abs=1e-7)
    max_diff = 0.5 / 100.0 + 1e-9
    want_sm = _evo_ape(d / "groundtruth.tum", d / "smoothed.tum", align, max_diff, "translation")
    assert m["smoothed_rms_l2_m"] == pytest.approx(want_sm, abs=1e-9)
    assert m["alignment"]["kind"] == align and m["alignment"]["truth"] == "groundtruth"
    if not noisy:  # the offset itself is found and removed (to the TUM files' digits)
        assert m["rms_l2_m"] < 1e-7
        assert m["alignment"]["yaw_rad"] == pytest.approx(YAW, abs=1e-7)
        assert (m["alignment"]["x_m"], m["alignment"]["y_m"]) == pytest.approx((TX, TY), abs=1e-7)
    else:  # what the noise leaves is the figure: far below the unaligned error
        assert 0.01 < m["rms_l2_m"] < 0.5 * evaluate_run_dir(d, _cfg("none"))["rms_l2_m"]


def test_no_alignment_is_evos_unaligned_ape_and_says_so(tmp_path) -> None:
    truth = _truth()
    d = _run_folder(tmp_path / "run", truth, _noisy(_in_est_frame(truth)))
    m = evaluate_run_dir(d, _cfg("none"))
    want = _evo_ape(d / "truth_at_control.tum", d / "estimate.tum", "none", 1e-6, "translation")
    assert m["rms_l2_m"] == pytest.approx(want, abs=1e-9) and m["rms_l2_m"] > 1.0
    assert m["alignment"] == {"kind": "none", "truth": "groundtruth", "yaw_rad": 0.0,
                              "x_m": 0.0, "y_m": 0.0}  # fmt: skip


def test_nees_after_alignment_rotates_the_covariance_with_the_error(tmp_path) -> None:
    """An estimate in a rotated frame, its error and covariance given in that frame:
    after the SE(2) alignment its NEES is the NEES of the same error in the truth's
    frame (e' = R e, P' = R P R^T), and not what an unrotated P would give."""
    truth = _truth()
    rng = np.random.default_rng(9)
    std = np.array([0.1, 0.3, 0.05])
    noise = rng.normal(0.0, std, (truth.shape[0], 3))  # in the truth's frame
    P = np.diag(std**2)
    noisy = truth + np.c_[0 * truth[:, 0], noise]
    a = evaluate_run_dir(_run_folder(tmp_path / "a", truth, noisy, P), _cfg("none"))
    est = _in_est_frame(noisy)
    A = np.eye(3)
    A[:2, :2] = [[math.cos(YAW), math.sin(YAW)], [-math.sin(YAW), math.cos(YAW)]]
    b = evaluate_run_dir(_run_folder(tmp_path / "b", truth, est, A @ P @ A.T), _cfg("se2"))
    assert a["nees_pose_mean"] == pytest.approx(3.0, rel=0.15)
    assert b["nees_pose_mean"] == pytest.approx(a["nees_pose_mean"], rel=0.05)
    # the same P given unrotated (in the truth's frame) is inconsistent after alignment
    c = evaluate_run_dir(_run_folder(tmp_path / "c", truth, est, P), _cfg("se2"))
    assert c["nees_pose_mean"] > 1.3 * a["nees_pose_mean"]


def test_interpolated_truth_stops_at_gaps() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 10.0, 11.0])
    xy = np.column_stack([t, 2 * t])
    idx, got = interpolate_positions(t, xy, np.array([-0.5, 0.5, 2.25, 3.0, 5.0, 10.5, 12.0]), 3.0)
    np.testing.assert_array_equal(idx, [1, 2, 3, 5])
    np.testing.assert_allclose(got, [[0.5, 1.0], [2.25, 4.5], [3.0, 6.0], [10.5, 21.0]])


def _gps_folder(d: Path, truth: np.ndarray, est: np.ndarray, seed: int = 3) -> Path:
    """estimate.tum / smoothed.tum (``est``) and gps.npz: the truth at 1 Hz with 0.2 m
    noise, the 8th without a fix (status -1, a wild position)."""
    d.mkdir(parents=True, exist_ok=True)
    write_tum(d / "estimate.tum", est[:, 0], est[:, 1], est[:, 2], est[:, 3])
    write_tum(d / "smoothed.tum", est[:, 0], est[:, 1], est[:, 2], est[:, 3])
    fixes = truth[::10].copy()
    fixes[:, 1:3] += np.random.default_rng(seed).normal(0.0, 0.2, (fixes.shape[0], 2))
    status = np.zeros(fixes.shape[0], dtype=np.int64)
    status[7], fixes[7, 1] = -1, 1e3
    write_npz(d / "gps.npz", {"t_s": fixes[:, 0], "x_m": fixes[:, 1], "y_m": fixes[:, 2],
                              "status": status})  # fmt: skip
    return d


def test_gps_truth_se2_figures_agree_with_evo(tmp_path) -> None:
    """At the valid fixes' own stamps (where interpolation is exact) the aligned RMS
    equals evo's; the invalid fix is left out."""
    from evo.core import metrics, sync
    from evo.core.trajectory import Plane, PoseTrajectory3D
    from evo.tools import file_interface

    truth = _truth()
    est = np.delete(_noisy(_in_est_frame(truth))[::10], 7, axis=0)  # at the valid fixes
    d = _gps_folder(tmp_path / "gps", truth, est)
    m = evaluate_positions_dir(d, _cfg("se2"))
    fix = np.load(d / "gps.npz")
    ok = fix["status"] >= 0
    xyz = np.column_stack([fix["x_m"][ok], fix["y_m"][ok], np.zeros(ok.sum())])
    ref = PoseTrajectory3D(xyz, np.tile([1.0, 0, 0, 0], (ok.sum(), 1)), fix["t_s"][ok])
    e = file_interface.read_tum_trajectory_file(str(d / "estimate.tum"))
    ref, e = sync.associate_trajectories(ref, e, max_diff=1e-6)
    e.align(ref)
    ref.project(Plane.XY)
    e.project(Plane.XY)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, e))
    assert m["rms_l2_m"] == pytest.approx(ape.get_statistic(metrics.StatisticsType.rmse), abs=1e-9)
    assert m["n_associated"] == ok.sum() == est.shape[0]
    assert m["truth_stream"] == "gps" and m["alignment"]["kind"] == "se2"


def test_gps_truth_interpolated_at_the_estimate_stamps(tmp_path) -> None:
    """A 10 Hz estimate against 1 Hz fixes: the offset is found from the interpolated
    truth (within what the 0.2 m fix noise and the interpolation leave)."""
    truth = _truth()
    d = _gps_folder(tmp_path / "gps", truth, _in_est_frame(truth))
    m = evaluate_positions_dir(d, _cfg("se2"))
    assert m["alignment"]["yaw_rad"] == pytest.approx(YAW, abs=0.04)  # 3 sigma of 0.2 m fixes
    assert m["rms_l2_m"] < 0.3 and m["n_associated"] > 500
    none = evaluate_positions_dir(d, _cfg("none"))
    assert none["rms_l2_m"] > 2.0  # the ENU offset is in the unaligned figure
    first = evaluate_positions_dir(d, _cfg("first_pose"))
    assert "rms_l2_m" not in first and "needs the truth's heading" in first["position_accuracy"]
    assert evaluate_positions_dir(tmp_path, _cfg("se2")) == {}  # no gps.npz: nothing


def test_align_is_an_evaluation_option_with_default_none() -> None:
    assert config.load("default").evaluation.align == "none"
    with pytest.raises(config.ConfigError, match="evaluation.align: expected one of"):
        config.override(config.load("default"), "evaluation.align", "umeyama")
    with pytest.raises(ValueError, match="first_pose"):
        fit_alignment("first_pose", _truth()[:, :3], _truth()[:, :3])


def test_replay_align_option_reaches_metrics_json(tmp_path) -> None:
    log = tmp_path / "log"
    assert main(["simulate", "default", "--out", str(log), "--set", "run.duration_s=8",
                 "--quiet"]) == 0  # fmt: skip
    base = ["replay", str(log), "--backend", "deadreckoning", "--quiet"]
    assert main([*base, "--out", str(tmp_path / "se2"), "--align", "se2"]) == 0
    m = json.loads((tmp_path / "se2" / "metrics.json").read_text())
    assert m["alignment"]["kind"] == "se2"
    assert main([*base, "--out", str(tmp_path / "none")]) == 0
    m = json.loads((tmp_path / "none" / "metrics.json").read_text())
    assert m["alignment"]["kind"] == "none"


def test_run_overlay_option(tmp_path, capsys) -> None:
    """run --overlay FILE sets the file's keys over the config (here [evaluation] align);
    a key the config lacks is not applied and is named in one line with the file."""
    overlay = tmp_path / "eval.toml"
    overlay.write_text('[evaluation]\nalign = "first_pose"\n')
    base = ["run", "default", "--backend", "deadreckoning", "--quiet", "--set",
            "run.closed_loop_max_s=2", "--set", 'vision.mode="ideal"']  # fmt: skip
    assert main([*base, "--out", str(tmp_path / "ov"), "--overlay", str(overlay)]) == 0
    m = json.loads((tmp_path / "ov" / "metrics.json").read_text())
    assert m["alignment"]["kind"] == "first_pose"
    assert m["config_layers"]["applied"][str(overlay)] == ["evaluation.align"]
    capsys.readouterr()
    overlay.write_text("[evaluation]\nalign_with = 1\n")
    assert main([*base, "--out", str(tmp_path / "bad"), "--overlay", str(overlay)]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("run: ")]
    assert len(err) == 1 and str(overlay) in err[0] and "evaluation.align_with" in err[0]
    m = json.loads((tmp_path / "bad" / "metrics.json").read_text())
    assert m["config_layers"]["not_in_config"][str(overlay)] == ["evaluation.align_with"]
