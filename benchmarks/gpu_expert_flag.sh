#!/usr/bin/env bash
# One device call: TD3-H and DDPG-H with the *expert rule* as the flag source (SPEC §6's
# upper bound: a perfect classifier), urban, depth, the paper's budget, seeds 0 1 2, side
# by side on one GPU. Usage: OUT=dir bash benchmarks/gpu_expert_flag.sh [SECONDS]
set -u
limit=${1:-420}; out=${OUT:?set OUT}; runs=/tmp/expert
. benchmarks/gpu_env.sh
mkdir -p ~/.cache/uavjax/encoders $runs
cp -r .whl/encoders/* ~/.cache/uavjax/encoders/  # the CPU-made urban encoder
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"
for a in td3 ddpg; do for s in 0 1 2; do
  timeout "$limit" python3 -m uavjax.train --no-progress --obs depth --algo $a --seed $s \
    --avoidance expert --run-dir $runs/${a}_x_s$s > $runs/${a}_x_s$s.log 2>&1 &
done; done
wait
(cd $runs && tar czf "$out/expert.tgz" --exclude=checkpoints --exclude='*.msgpack' \
  --exclude=encoder .)
for f in $runs/*.log; do echo "== $f"; tail -n 4 "$f"; done
