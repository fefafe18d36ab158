"""Measure the vision front-end's noise figures, as the paper did for R (Section IV-A:
"the other sigma terms are constants determined by the sample variance of each
measurement"), on the simulator's scripted drive with rendered images.

For every valid vision sample it compares against ground truth omega_c [rad/s],
v_c / d* [1/s] (continuous homography) and the anchor-relative pose (rel_x/d*,
rel_y/d*, rel_theta; discrete homography), and prints the sample standard deviations
next to the config's shared ``[vision] sigma_*`` (read by both back-ends), so that
they are measured, not tuned. The front-end is built as the closed loop builds it
(``graphnav.runtime.setup.make_frontend``), from the calibrated copy of the camera,
never the truth. The truth is interpolated at the sample's stamp ("at stamp": the
front-end's own error) and at the stamp plus ``[vision] processing_latency_s`` ("as
applied": where a back-end that applies a late sample as current uses it; the error
its R must cover). Each encoder sample's v and omega are compared with the true mean
velocity over its interval and the model (16) (docs/design/paper_errata.md) is fitted,
std = delta * dt * (|omega| + |v|) + floor (least squares on |error| * sqrt(pi / 2)),
beside ``[sensors.encoder]``; that maths and the correlation time are
graphnav.evaluation.noise_fit's, shared with ``graphnav identify``. Usage::

    .venv/bin/python experiments/calibrate_noise.py [CONFIG] [--seed 0] [--duration 60]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages

from graphnav import config as config_mod  # noqa: E402
from graphnav.core.measurements import (  # noqa: E402
    CameraFrame,
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    VisionSample,
)
from graphnav.evaluation.noise_fit import (  # noqa: E402
    fit_encoder_model,
    integrated_autocorrelation,
    interval_velocities,
)
from graphnav.sim.runner import command_at  # noqa: E402
from graphnav.sim.world import World  # noqa: E402
from vision.frontend import Frontend  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

__all__ = [
    "REPO",
    "collect",
    "encoder_errors",
    "fit_encoder_model",
    "integrated_autocorrelation",
    "main",
]


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * a))


def collect(
    cfg: config_mod.Config, seed: int, duration_s: float
) -> dict[str, dict[str, np.ndarray]]:
    """Drive the script, run the front-end, return per-sample errors vs truth.

    Returns {"stamp": errors, "applied": errors} (see the module docstring), each a dict
    omega, v_over_d, rx, ry, rth; the encoder errors are added to both."""
    world = World(cfg, seed)
    cam = cfg.sensors.camera
    calib = world.calibration
    frontend = Frontend(
        cfg.vision,
        calib.K,
        (cam.width_px, cam.height_px),
        dist_coeffs=calib.dist_coeffs,
        mount_yaw_rad=calib.mount_yaw_rad,
        lever_arm_m=calib.lever_arm_m,
        d_star_callback=lambda _t: calib.d_star_m,
    )
    d = cfg.world.d_star_m  # the TRUE d*: the homography's scale is the true distance
    latency_s = cfg.vision.processing_latency_s
    # (stamp, anchor stamp, velocity valid, pose valid, omega, v/d, rel x/d, y/d, theta)
    samples: list[tuple[float, float, bool, bool, float, float, float, float, float]] = []
    truth_log: list[tuple[float, float, float, float, float, float]] = []  # t x y th v w
    encoder_log: list[tuple[float, float, float, float]] = []  # t, dt, v, omega
    dt = 1.0 / cam.rate_hz
    t = 0.0
    while t < duration_s - 1e-9:
        v, w, _ = command_at(cfg.run.script, t, cfg.run.after_script)
        t += dt
        for s in world.advance(t, ControlCommand(t, v, w)):
            if isinstance(s, GroundTruthSample):
                truth_log.append((s.t_s, s.x_m, s.y_m, s.theta_rad, s.v_mps, s.omega_radps))
                continue
            if isinstance(s, EncoderSample):
                encoder_log.append((s.t_s, s.dt_s, s.v_mps, s.omega_radps))
                continue
            if not isinstance(s, CameraFrame):
                continue
            vs: VisionSample = frontend.process(s)
            samples.append(
                (
                    vs.t_s,
                    vs.anchor_t_s,
                    bool(vs.velocity_valid),
                    bool(vs.pose_valid) and not vs.chain_event,
                    vs.omega_radps,
                    vs.v_over_d_per_s,
                    vs.rel_x_over_d,
                    vs.rel_y_over_d,
                    vs.rel_theta_rad,
                )
            )
    truth = np.asarray(truth_log)
    enc = encoder_errors(truth[:, :4], np.asarray(encoder_log))
    out: dict[str, dict[str, np.ndarray]] = {}
    for label, shift_s in (("stamp", 0.0), ("applied", latency_s)):
        errs: dict[str, list[float]] = {k: [] for k in ("omega", "v_over_d", "rx", "ry", "rth")}
        for t_s, t_a, vel_ok, pose_ok, om, vd, rx, ry, rth in samples:
            now = _truth_at(truth, t_s + shift_s)
            if now is None:
                continue
            if vel_ok:
                errs["omega"].append(om - now[4])
                errs["v_over_d"].append(vd - now[3] / d)
            anchor = _truth_at(truth, t_a + shift_s)
            if pose_ok and anchor is not None:
                c, sn = math.cos(anchor[2]), math.sin(anchor[2])
                dx, dy = now[0] - anchor[0], now[1] - anchor[1]
                errs["rx"].append(rx - (c * dx + sn * dy) / d)
                errs["ry"].append(ry - (-sn * dx + c * dy) / d)
                errs["rth"].append(float(_wrap(np.asarray(rth - (now[2] - anchor[2])))))
        out[label] = {k: np.asarray(v) for k, v in errs.items()} | enc
    return out


def _truth_at(truth: np.ndarray, t_s: float) -> tuple[float, float, float, float, float] | None:
    """(x, y, theta, v, omega) interpolated linearly in the 100 Hz truth (theta
    unwrapped first); None outside the logged interval."""
    if t_s < truth[0, 0] or t_s > truth[-1, 0]:
        return None
    th = np.unwrap(truth[:, 3])
    x, y, theta, v, w = (
        float(np.interp(t_s, truth[:, 0], c))
        for c in (truth[:, 1], truth[:, 2], th, truth[:, 4], truth[:, 5])
    )
    return x, y, theta, v, w


def encoder_errors(truth: np.ndarray, enc: np.ndarray) -> dict[str, np.ndarray]:
    """Encoder v, omega minus the true mean velocity over each sample's interval
    (graphnav.evaluation.noise_fit.interval_velocities on the interpolated ground
    truth), and dt (|omega| + |v|)."""
    t, dt, v, w = enc.T
    keep = (dt > 0) & (t - dt >= truth[0, 0])
    t, dt, v, w = t[keep], dt[keep], v[keep], w[keep]
    v_true, _, w_true = interval_velocities(
        truth[:, 0], truth[:, 1], truth[:, 2], truth[:, 3], t, dt
    )
    return {
        "enc_v": v - v_true,
        "enc_omega": w - w_true,
        "enc_motion": dt * (np.abs(w) + np.abs(v)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=str(REPO / "graphnav/configs/default.toml"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=60.0)
    args = ap.parse_args()
    cfg = config_mod.load(args.config)
    both = collect(cfg, args.seed, args.duration)
    v = cfg.vision
    print(f"vision noise on {args.config}, seed {args.seed}, {args.duration:.0f} s scripted drive")
    for label, title in (
        ("stamp", "truth at the sample's stamp"),
        ("applied", f"truth at stamp + processing_latency_s ({v.processing_latency_s:.3f} s)"),
    ):
        e = both[label]
        rows = [
            ("sigma_omega_c_radps", e["omega"], v.sigma_omega_c_radps),
            ("sigma_v_c_over_d_per_s", e["v_over_d"], v.sigma_v_c_over_d_per_s),
            ("sigma_xy_d_over_d (x)", e["rx"], v.sigma_xy_d_over_d),
            ("sigma_xy_d_over_d (y)", e["ry"], v.sigma_xy_d_over_d),
            ("sigma_theta_d_rad", e["rth"], v.sigma_theta_d_rad),
        ]
        print(f"\n{title}")
        print(
            f"{'figure':<26}{'samples':>8}{'mean':>11}{'std':>11}{'rms':>11}{'tau_int':>9}"
            f"{'eff. std':>11}{'config':>11}"
        )
        for name, err, current in rows:
            tau = integrated_autocorrelation(err)
            rms = float(np.sqrt(np.mean(err**2)))
            print(
                f"{name:<26}{err.size:>8d}{np.mean(err):>11.2e}{np.std(err):>11.2e}{rms:>11.2e}"
                f"{tau:>9.1f}{np.std(err) * math.sqrt(tau):>11.2e}{current:>11.2e}"
            )
    e = both["stamp"]
    enc = cfg.sensors.encoder
    print(
        f"\nencoder model (16), {e['enc_v'].size} samples: std = delta dt (|omega| + |v|) + floor"
    )
    head = f"{'channel':<10}{'mean':>11}{'std':>11}{'delta':>9}{'floor':>10}"
    print(head + f"{'config delta':>14}{'floor':>10}")
    for name, err, cd, cf in (
        ("v [m/s]", e["enc_v"], enc.delta_v, enc.v_std_floor_mps),
        ("omega", e["enc_omega"], enc.delta_omega, enc.omega_std_floor_radps),
    ):
        delta, floor = fit_encoder_model(err, e["enc_motion"])
        print(
            f"{name:<10}{np.mean(err):>11.2e}{np.std(err):>11.2e}{delta:>9.3f}{floor:>10.2e}"
            f"{cd:>14.3f}{cf:>10.2e}"
        )
    print(
        "tau_int: integrated autocorrelation time in samples; an estimator that treats the\n"
        "samples as white must use the effective std = std * sqrt(tau_int) (variance of a\n"
        "mean of correlated samples), or it becomes over-confident."
    )


if __name__ == "__main__":
    main()
