#!/usr/bin/env bash
# One device call of ≤ 10 min: the GPU numbers of benchmarks/README.md, one script after
# another with the GPU to themselves. Usage (device, mujoco wheels carried in .whl/, and
# benchmarks/results/peers_cpu.json for the ratios): bash benchmarks/gpu_numbers.sh
#   bench_env (issues 3, 5), bench_peers --only uavjax (8), bench_scale (9); JSON and
#   logs into $OUT.
set -u
. benchmarks/gpu_env.sh
out=${OUT:?set OUT}
nvidia-smi -L
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"
B=benchmarks
timeout 140 python3 $B/bench_env.py --envs 1,64,4096,65536 --dynamics point_mass \
  --max-seconds 15 --repeats 3 --breakdown 4096 --json "$out/env_gpu.json" \
  > "$out/bench_env.log" 2>&1; echo "bench_env rc $?"
timeout 80 python3 $B/bench_peers.py --only uavjax --parts env --envs 1,64,4096,65536 \
  --peers-json $B/results/peers_cpu.json --json "$out/peers_gpu.json" \
  > "$out/bench_peers.log" 2>&1; echo "bench_peers rc $?"
timeout 80 python3 $B/bench_scale.py --devices 1 --envs 4096,16384,65536 --updates 8 \
  --json "$out/scale_gpu.json" > "$out/bench_scale.log" 2>&1; echo "bench_scale rc $?"
for f in "$out"/*.log; do echo "== $f"; tail -n 25 "$f"; done
