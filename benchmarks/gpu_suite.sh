#!/usr/bin/env bash
# A device session. Usage: bash benchmarks/gpu_suite.sh learn|depth|bench|env OUT_DIR [SECONDS]
#   learn: TD3 and DDPG (tuned, 3 seeds each; paper defaults, 1 seed) side by side on one GPU
#   depth: TD3 and DDPG in depth mode (tuned, 3 seeds each), after building the encoder once
#   bench: the three benchmark scripts, one after another, with the GPU to themselves
#   env:   bench_env.py over the full grid of envs, modes and dynamics, then bench_train --quick
# Needs uavjax importable (PYTHONPATH) and mujoco / mujoco-mjx installed.
set -u
mode=${1:?usage: gpu_suite.sh learn|depth|bench|env OUT_DIR [SECONDS]}
out=${2:?usage: gpu_suite.sh learn|depth|bench|env OUT_DIR [SECONDS]}
limit=${3:-480}
mkdir -p "$out" /tmp/gpu_runs
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
python3 -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())"

run() {  # name, then train flags
  local name=$1; shift
  timeout "$limit" python3 -m uavjax.train --no-progress --run-dir "/tmp/gpu_runs/$name" "$@" \
    > "/tmp/gpu_runs/$name.log" 2>&1 &
}
if [ "$mode" = learn ]; then
for s in 0 1 2; do
  run "td3_tuned_s$s" --algo td3 --seed "$s" --config configs/tuned.yaml
  run "ddpg_tuned_s$s" --algo ddpg --seed "$s" --config configs/tuned.yaml
done
run td3_paper_s0 --algo td3 --seed 0
run ddpg_paper_s0 --algo ddpg --seed 0
fi
if [ "$mode" = depth ]; then
# One short run finds or builds the encoder, so the six runs below share it.
python3 -m uavjax.train --no-progress --obs depth --total-episodes 1 \
  --run-dir /tmp/gpu_runs/encoder_probe > /tmp/gpu_runs/encoder_probe.log 2>&1
for s in 0 1 2; do
  run "td3_depth_tuned_s$s" --algo td3 --obs depth --seed "$s" --config configs/tuned.yaml
  run "ddpg_depth_tuned_s$s" --algo ddpg --obs depth --seed "$s" --config configs/tuned.yaml
done
fi
if [ "$mode" = env ]; then
python3 benchmarks/bench_env.py --envs 1,64,1024,4096,16384,65536 --max-seconds 20 \
  --breakdown 0 --json /tmp/gpu_runs/env_gpu.json > /tmp/gpu_runs/bench_env.log 2>&1
python3 benchmarks/bench_train.py --quick --json /tmp/gpu_runs/train_gpu.json \
  > /tmp/gpu_runs/bench_train.log 2>&1
fi
if [ "$mode" = bench ]; then
python3 benchmarks/bench_raycast.py --quick --json /tmp/gpu_runs/raycast_gpu.json \
  > /tmp/gpu_runs/bench_raycast.log 2>&1
python3 benchmarks/bench_env.py --quick --json /tmp/gpu_runs/env_gpu.json \
  > /tmp/gpu_runs/bench_env.log 2>&1
python3 benchmarks/bench_train.py --quick --json /tmp/gpu_runs/train_gpu.json \
  > /tmp/gpu_runs/bench_train.log 2>&1
fi
wait
# Keep what matters of each run (not checkpoints) in one archive.
(cd /tmp/gpu_runs && tar czf "$out/gpu_runs.tgz" --exclude=checkpoints .)
for f in /tmp/gpu_runs/*.log; do echo "== $f"; tail -n 4 "$f"; done
