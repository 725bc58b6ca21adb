#!/usr/bin/env bash
# Issue 21, item 5 (one device call of <= 10 min): TD3 on urban_traffic (48 moving boxes)
# at 0, 2, 5 and 10 m/s (speed 0: the same boxes, hovering), seeds 0 1,
# side by side on one GPU; each run ends with its 100-trial evaluation (SR in
# RUN_DIR/eval). Then the env-step benchmark with 0, 32, 128 movers.
# (The learning result with 5 seeds and intervals: bash benchmarks/gpu_results.sh
# traffic_speed, benchmarks/grids/traffic_speed.yaml.)
# Usage: OUT=dir bash benchmarks/gpu_worlds.sh [seconds per run, default 480]
set -u
. benchmarks/gpu_env.sh
out=${OUT:?set OUT}; limit=${1:-480}; runs=/tmp/worlds
mkdir -p $runs
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"
run() { local name=$1; shift
  timeout "$limit" python3 -m uavjax.train --no-progress --algo td3 --run-dir "$runs/$name" \
    "$@" > "$runs/$name.log" 2>&1 & }
for v in 0 2 5 10; do
  for s in 0 1; do
    run "td3_traffic_v${v}_s$s" --seed "$s" --scene urban_traffic \
      "env.scene.traffic.speed=[$v,$v]"
  done
done
wait
python3 benchmarks/bench_worlds.py --envs 1024,4096,16384 --out "$out/worlds_gpu.json"
(cd $runs && tar czf "$out/worlds_learn.tgz" --exclude=checkpoints --exclude='*.msgpack' .)
for f in $runs/*.log; do echo "== $f"; tail -n 3 "$f"; done
