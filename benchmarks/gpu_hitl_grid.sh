#!/usr/bin/env bash
# Issue 24 on one GPU, in device calls of <= 9 min: does the avoidance state help?
# benchmarks/hitl_grid.py (the arms of benchmarks/grids/hitl_designs.yaml x 5 seeds,
# configs/fast_cpu.yaml's budget), JOBS runs side by side on the card (16 CPU cores: 12
# by default): the base arms, then the two classifiers from the plain arm's seed 0,
# then the -H arms. A call does what fits; the next call resumes.
# Usage: OUT=dir bash benchmarks/gpu_hitl_grid.sh SCENE td3|ddpg|both [SECONDS] [JOBS]
# Runs live in runs/hitl_grid/<scene>_<algo>, kept between calls on a warm machine: a
# rerun skips the finished runs, continues the stopped ones from their last checkpoint
# and keeps the trained classifiers. On a fresh machine, unpack the last call's
# hitl_<scene>_<algo>.tgz into runs/hitl_grid here and carry runs/hitl_grid: finished
# runs and the classifiers are kept, unfinished runs start again (no checkpoint comes
# back). OUT gets the summary grid_hitl_<scene>_<algo>_gpu.json and the tgz (configs,
# logs, metrics.jsonl, episodes.csv, eval.json, eval_trials.jsonl, the selected policies,
# the classifiers; no checkpoints, no groups).
# Then, here: copy grid_hitl_<scene>_<algo>_gpu.json into benchmarks/results/, register
# its block (HITL_GRIDS in benchmarks/render_docs.py), put its markers in
# docs/RESULTS.md ("Does the avoidance state help?") and run
# python benchmarks/render_docs.py.
# The same on the 2-core CPU (one run at a time, about 2 min a run; five arms):
#   python benchmarks/hitl_grid.py --scene urban --algo td3 --jobs 1 \
#     --arms plain,plain_bearing,expert,clf,clf_alt
set -u
scene=${1:?usage: gpu_hitl_grid.sh SCENE td3|ddpg|both [SECONDS] [JOBS]}
which=${2:?usage: gpu_hitl_grid.sh SCENE td3|ddpg|both [SECONDS] [JOBS]}
limit=${3:-540}
jobs=${4:-12}
out=${OUT:?set OUT}
case $which in
  both) algos="td3 ddpg" ;;
  td3|ddpg) algos=$which ;;
  *) echo "gpu_hitl_grid.sh: unknown algorithm $which (td3, ddpg, both)" >&2; exit 2 ;;
esac
. benchmarks/gpu_env.sh
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"
nproc; free -g | head -2
start=$(date +%s)
mkdir -p runs/hitl_grid
for a in $algos; do
  name=${scene}_$a
  left=$(( limit - ($(date +%s) - start) - 45 ))  # 45 s kept for the summary and tars
  if [ "$left" -lt 60 ]; then echo "$name: no time left"; continue; fi
  python3 benchmarks/hitl_grid.py --scene "$scene" --algo "$a" --jobs "$jobs" \
    --time-limit "$left" --runs "runs/hitl_grid/$name" \
    --summary "$out/grid_hitl_${name}_gpu.json" > "runs/hitl_grid/$name.log" 2>&1
  echo "$name: rc $?"
  tail -n 60 "runs/hitl_grid/$name.log"
  tar czf "$out/hitl_$name.tgz" --exclude=checkpoints --exclude=.jax_cache \
    --exclude=datasets --exclude="*.npz" -C runs/hitl_grid "$name" "$name.log"
done
ls -la "$out"
