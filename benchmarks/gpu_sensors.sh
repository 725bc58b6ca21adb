#!/usr/bin/env bash
# One device call: the issue-4 command on a GPU, `python -m uavjax.train --num-envs 64
# --algo A --seed S` (urban, sensors mode, the defaults) for TD3 and DDPG × seeds 0 1 2,
# the six runs side by side on one GPU. Usage: OUT=dir bash benchmarks/gpu_sensors.sh [S]
set -u
. benchmarks/gpu_env.sh
out=${OUT:?set OUT}; limit=${1:-480}; runs=/tmp/sensors
mkdir -p $runs
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"
for s in 0 1 2; do
  for a in td3 ddpg; do
    timeout "$limit" python3 -m uavjax.train --num-envs 64 --no-progress --algo $a \
      --seed $s --run-dir "$runs/${a}_s$s" > "$runs/${a}_s$s.log" 2>&1 &
  done
done
wait
(cd $runs && tar czf "$out/sensors.tgz" --exclude=checkpoints --exclude='*.msgpack' \
  --exclude=episodes.csv .)
for f in $runs/*.log; do echo "== $f"; grep -E "^trained|^evaluation" "$f"; done
