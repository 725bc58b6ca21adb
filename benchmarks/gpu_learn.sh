#!/usr/bin/env bash
# One device call of ≤ 10 min: depth mode against sensors mode (issues 4, 5), the paper's
# defaults, urban, 1500 episodes, side by side on one GPU: TD3 and DDPG (depth) × seeds
# 0 1 2, TD3 and DDPG (sensors) seed 0. Usage: OUT=dir bash benchmarks/gpu_learn.sh [S]
set -u
. benchmarks/gpu_env.sh
out=${OUT:?set OUT}; limit=${1:-480}; runs=/tmp/learn
mkdir -p $runs
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"
# The encoder once (cached), so the depth runs share it.
timeout 200 python3 -m uavjax.train --no-progress --obs depth --total-episodes 1 \
  --run-dir $runs/encoder_probe > $runs/encoder.log 2>&1
echo "encoder rc $?"; tail -n 3 $runs/encoder.log
run() { local name=$1; shift
  timeout "$limit" python3 -m uavjax.train --no-progress --run-dir "$runs/$name" "$@" \
    > "$runs/$name.log" 2>&1 & }
for s in 0 1 2; do
  run "td3_depth_s$s" --algo td3 --obs depth --seed "$s"
  run "ddpg_depth_s$s" --algo ddpg --obs depth --seed "$s"
done
run td3_sensors_s0 --algo td3; run ddpg_sensors_s0 --algo ddpg
wait
(cd $runs && tar czf "$out/learn.tgz" --exclude=checkpoints --exclude='*.msgpack' .)
for f in $runs/*.log; do echo "== $f"; tail -n 3 "$f"; done
