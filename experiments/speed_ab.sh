#!/usr/bin/env bash
# Before and after in one run: the closed-loop profile (paper_known_depth, EKF, 20 s, with
# the OpenCV calls timed) and the renderer bench, for a reference checkout and this one in
# turn, ROUNDS times, each round followed by `graphnav bench` of this checkout. The machine's
# speed drifts by phases, so only figures of the same round compare. Usage:
#   experiments/speed_ab.sh REFERENCE_TREE [OUT] [ROUNDS]
#   e.g. git worktree add /tmp/ref render-reference && experiments/speed_ab.sh /tmp/ref
# Prints the Python per frame (loop CPU - OpenCV - estimator) and the renderer's frames/s.
set -eu
HERE=$(cd "$(dirname "$0")/.." && pwd)
REF=$(cd "${1:?usage: speed_ab.sh REFERENCE_TREE [OUT] [ROUNDS]}" && pwd)
O=${2:-$HERE/out/speed_ab} ROUNDS=${3:-3}
export RERUN_TELEMETRY_ENABLED=false MPLBACKEND=Agg
PY=$HERE/.venv/bin/python
mkdir -p "$O"
echo "# this $(git -C "$HERE" rev-parse --short HEAD), reference $(git -C "$REF" rev-parse --short HEAD), load $(cut -d' ' -f1 /proc/loadavg)"
for r in $(seq "$ROUNDS"); do
  for T in ref this; do
    D=$HERE; [ "$T" = ref ] && D=$REF
    (cd "$D" && PYTHONPATH=$D $PY experiments/profile_loop.py graphnav/configs/paper_known_depth.toml \
      --backend ekf --duration 20 --kernels --json "$O/prof_${T}_$r.json" > "$O/prof_${T}_$r.txt")
    (cd "$D" && PYTHONPATH=$D $PY experiments/bench_render.py --frames 300 > "$O/render_${T}_$r.txt")
  done
  (cd "$HERE" && $PY -m graphnav.cli bench graphnav/configs/default.toml --quiet > "$O/bench_$r.txt")
  echo "round $r done, load $(cut -d' ' -f1 /proc/loadavg)"
done
$PY - "$O" "$ROUNDS" <<'PYEOF'
import json, re, sys
from pathlib import Path
out, rounds = Path(sys.argv[1]), int(sys.argv[2])
print(f"{'round':<6}{'tree':<6}{'loop ms':>9}{'OpenCV ms':>11}{'estim. ms':>11}{'Python ms':>11}{'render fps':>12}")
for r in range(1, rounds + 1):
    for t in ("ref", "this"):
        d = json.loads((out / f"prof_{t}_{r}.json").read_text())
        loop, cv, est = (d[k] for k in ("loop_cpu_ms_per_frame", "loop_opencv_ms_per_frame", "estimator_ms_per_frame"))
        line = next(x for x in (out / f"render_{t}_{r}.txt").read_text().splitlines() if x.startswith("ALL sources (lab"))
        fps = re.split(r"\s{2,}", line.strip())[2]
        print(f"{r:<6}{t:<6}{loop:>9.2f}{cv:>11.2f}{est:>11.2f}{loop - cv - est:>11.2f}{fps:>12}")
PYEOF
