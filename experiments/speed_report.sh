#!/usr/bin/env bash
# The speed figures of docs/results/speed.md in one run, each beside its floor: the renderer
# (experiments/bench_render.py, one core), the closed loop (graphnav bench on default.toml, one
# OpenCV thread: real-time factors beside their floors), the main job (the README's command,
# wall time) beside its floor (experiments/job_floor.py --job main), and with BUDGET=1 the
# error budget --runs 4 beside its floor. Run it on an idle machine from a fresh clone:
#   OUT=/tmp/speed BUDGET=1 experiments/speed_report.sh
set -eu
cd "$(dirname "$0")/.."
export RERUN_TELEMETRY_ENABLED=false MPLBACKEND=Agg
PY=.venv/bin/python G=.venv/bin/graphnav O=${OUT:-out/speed}
rm -rf "$O" && mkdir -p "$O"
echo "# speed report, commit $(git rev-parse --short HEAD), $(nproc) cores, load $(cut -d' ' -f1 /proc/loadavg)"
echo "## renderer (fps cpu, one core)"
$PY experiments/bench_render.py --frames 300 | tee "$O/render.txt"
echo "## closed loop (graphnav bench graphnav/configs/default.toml)"
$G bench graphnav/configs/default.toml --quiet | tee "$O/bench.txt"
echo "## main job: graphnav compare paper_known_depth"
t0=$(date +%s.%N)
$G compare paper_known_depth --out "$O/table1" --quiet > "$O/table1.log"
t1=$(date +%s.%N)
python3 -c "print(f'main job wall time {($t1 - $t0) / 60:.2f} min')" | tee "$O/main_job.txt"
$PY experiments/job_floor.py graphnav/configs/paper_known_depth.toml --job main | tee "$O/floor_main.txt"
if [ "${BUDGET:-0}" = 1 ]; then
  echo "## error budget: graphnav budget paper_known_depth --runs 4"
  t0=$(date +%s.%N)
  $G budget paper_known_depth --runs 4 --out "$O/budget" --quiet > "$O/budget.log"
  t1=$(date +%s.%N)
  python3 -c "print(f'error budget wall time {($t1 - $t0) / 60:.2f} min')" | tee "$O/budget_job.txt"
  $PY experiments/job_floor.py graphnav/configs/paper_known_depth.toml --job budget | tee "$O/floor_budget.txt"
fi
