#!/usr/bin/env bash
# The real-log figures of docs/results/your_robot.md (the worked example of docs/guide/your_robot.md): test2 (final position vs robot_localization's
# reference) and test1 (SE(2)-aligned RMS against the GPS track), every back-end and mask.
# The import overlay applies what the messages give (rates, covariances, test1's encoder
# stamp lag behind the gyro); "v_scale" adds graphnav identify's encoder speed scale,
# fitted on test1's own GPS track (in-sample); "zupt" the zero-velocity updates.
set -u
cd "$(dirname "$0")/.."; export RERUN_TELEMETRY_ENABLED=false MPLBACKEND=Agg; G=${G:-.venv/bin/graphnav}; O=${OUT:-out/real_logs}
rm -rf $O; mkdir -p $O
$G import tests/data/bags/robot_localization_test2.bag --map tests/data/bags/robot_localization_test2.map.toml --out $O/t2 >/dev/null 2>&1
$G import tests/data/bags/robot_localization_test1.bag --map tests/data/bags/robot_localization_test1.map.toml --out $O/t1 >/dev/null 2>&1
V='estimator.fuse.encoder=["v"]'
$G identify $O/t1 --out $O/t1_noise.toml >/dev/null 2>&1
# identify's scale is a comment of its overlay ("encoder v scale from GPS chords: S +- E")
SCALE=$(sed -n 's/^# encoder v scale from GPS chords: \([0-9.]*\).*/\1/p' $O/t1_noise.toml)
ORI='--set estimator.orientation.enabled=true --set estimator.orientation.start_at_first_yaw=true'
for b in deadreckoning ekf smoother; do
  $G replay $O/t2 --backend $b --out $O/t2_default_$b --quiet >/dev/null 2>&1
  $G replay $O/t2 --backend $b --out $O/t2_v_$b --quiet --set "$V" >/dev/null 2>&1
  $G replay $O/t1 --backend $b --out $O/t1_default_$b --quiet --align se2 >/dev/null 2>&1
  $G replay $O/t1 --backend $b --out $O/t1_v_$b --quiet --align se2 --set "$V" >/dev/null 2>&1
done
for b in ekf smoother; do
  $G replay $O/t2 --backend $b --out $O/t2_ori_$b --quiet $ORI >/dev/null 2>&1
  $G replay $O/t2 --backend $b --out $O/t2_vori_$b --quiet $ORI --set "$V" >/dev/null 2>&1
  $G replay $O/t1 --backend $b --out $O/t1_ori_$b --quiet --align se2 --set estimator.orientation.enabled=true >/dev/null 2>&1
  $G replay $O/t1 --backend $b --out $O/t1_zupt_$b --quiet --align se2 --set "$V" --set estimator.zupt.enabled=true >/dev/null 2>&1
  $G replay $O/t1 --backend $b --out $O/t1_scale_$b --quiet --align se2 --set "$V" --set "estimator.noise.encoder.v_scale=$SCALE" >/dev/null 2>&1
done
python3 - "$O" <<'PY'
import json, math, sys
from pathlib import Path
O = Path(sys.argv[1]); yaw0 = 0.36195; ref = (1.0206, 3.4292)
c, s = math.cos(-yaw0), math.sin(-yaw0)
ref_start = (c * ref[0] - s * ref[1], s * ref[0] + c * ref[1])
def final(d):
    last = (d / "estimate.tum").read_text().split("\n")[-2].split()
    return float(last[1]), float(last[2])
print("| log | case | back-end | figure | smoother resets |")
CASES = {"default": "defaults (v, omega fused)", "v": 'fuse.encoder = ["v"]', "ori": "orientation fused", "vori": 'orientation, fuse.encoder = ["v"]',
         "zupt": '["v"], ZUPT', "scale": '["v"], identify\'s v_scale'}
print("|---|---|---|---:|---:|")
for case in ["default", "v", "ori", "vori"]:
    for b in ["deadreckoning", "ekf", "smoother"]:
        d = O / f"t2_{case}_{b}"
        if not (d / "estimate.tum").is_file(): continue
        x, y = final(d); r = ref if "ori" in case else ref_start
        m = json.loads((d / "metrics.json").read_text())
        print(f"| test2 | {CASES[case]} | {b} | {math.dist((x, y), r):.3f} m final | {m.get('smoother_resets', '')} |")
for case in ["default", "v", "ori", "zupt", "scale"]:
    for b in ["deadreckoning", "ekf", "smoother"]:
        d = O / f"t1_{case}_{b}"
        if not (d / "metrics.json").is_file(): continue
        m = json.loads((d / "metrics.json").read_text())
        print(f"| test1 | {CASES[case]} | {b} | {m.get('rms_l2_m'):.3f} m RMS (se2) | {m.get('smoother_resets', '')} |")
PY
