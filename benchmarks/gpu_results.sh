#!/usr/bin/env bash
# Learning results of issues 21 (item 5), 22 and 23 on one GPU, in device calls of
# <= 9 min: the grids of benchmarks/grids/ through benchmarks/learn_grid.py, JOBS runs
# side by side on the card (16 CPU cores: 12 by default).
# Usage: OUT=dir bash benchmarks/gpu_results.sh traffic_speed|multi_uav|quadrotor|all [SECONDS] [JOBS]
#   traffic_speed: TD3 on urban_traffic at 0, 2, 5, 10 m/s (4 arms x 5 seeds)
#   multi_uav:     M = 4, 8; swap (open) and urban; TD3 and TD3-H (8 arms x 5 seeds)
#   quadrotor:     point mass, quadrotor velocity increments / CTBR / randomised (4 x 5)
#   all:           the three, one after the other, in the time given
# Runs live in runs/grids/<name>, kept between calls on a warm machine: a rerun skips
# the finished runs and continues the ones the time limit stopped from their last
# checkpoint. On a fresh machine, unpack the last call's <name>.tgz into runs/grids here
# and carry runs/grids: its finished runs are skipped, the unfinished ones start again
# (no checkpoint comes back). OUT gets the summary grid_<name>_gpu.json, <name>.tgz
# (config.yaml, metrics.jsonl, episodes.csv, eval.json, eval_trials.jsonl, the selected
# policy, the extra evaluations and the logs; no checkpoints) and, for multi_uav, the
# swap task's picture swap_m8.png (+ .json) from swap_m8_td3 seed 0 once it is done.
# Then, here: copy grid_<name>_gpu.json into benchmarks/results/, register its block in
# benchmarks/render_docs.py (GRIDS there), put its markers in docs/RESULTS.md (its
# "pending" line) and run python benchmarks/render_docs.py.
# The same on a CPU (one run at a time; writes benchmarks/results/grid_<name>_cpu.json):
#   python benchmarks/learn_grid.py benchmarks/grids/<name>.yaml --jobs 1
set -u
mode=${1:?usage: gpu_results.sh traffic_speed|multi_uav|quadrotor|all [SECONDS] [JOBS]}
limit=${2:-540}
jobs=${3:-12}
out=${OUT:?set OUT}
case $mode in
  all) grids="traffic_speed multi_uav quadrotor" ;;
  traffic_speed|multi_uav|quadrotor) grids=$mode ;;
  *) echo "gpu_results.sh: unknown grid $mode (traffic_speed, multi_uav, quadrotor, all)" >&2
     exit 2 ;;
esac
. benchmarks/gpu_env.sh
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"
nproc; free -g | head -2
start=$(date +%s)
mkdir -p runs/grids
for g in $grids; do
  left=$(( limit - ($(date +%s) - start) - 45 ))  # 45 s kept for the summary and tars
  if [ "$left" -lt 60 ]; then echo "$g: no time left"; continue; fi
  python3 benchmarks/learn_grid.py "benchmarks/grids/$g.yaml" --jobs "$jobs" \
    --time-limit "$left" --runs "runs/grids/$g" --summary "$out/grid_${g}_gpu.json" \
    > "runs/grids/$g.log" 2>&1
  echo "$g: rc $?"
  tail -n 40 "runs/grids/$g.log"
  tar czf "$out/$g.tgz" --exclude=checkpoints --exclude=.jax_cache -C runs/grids "$g" "$g.log"
done
pic=runs/grids/multi_uav/swap_m8_td3/s0
if [[ " $grids " == *" multi_uav "* ]] && [ -f "$pic/eval.json" ]; then
  python3 benchmarks/fleet_picture.py "$pic" --out "$out/swap_m8.png"
fi
ls -la "$out"
