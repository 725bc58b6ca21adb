#!/usr/bin/env bash
# One device call of ≤ 9 min (issue 26): depth-mode env steps/s and camera rays/s at
# 4096 and 65 536 envs, the default caster and the per-tile obstacle lists
# (sensors.depth_tile=8), where a step goes (profile_depth.py), then the caster alone.
# Usage (device, mujoco wheels carried in .whl/): OUT=dir bash benchmarks/gpu_depth.sh;
# JSON and logs into $OUT, to be copied to benchmarks/results/depth_env_gpu.json,
# depth_env_tiled_gpu.json, depth_profile_gpu.json, raycast_gpu.json.
set -u
. benchmarks/gpu_env.sh
out=${OUT:?set OUT}
nvidia-smi -L
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"
B=benchmarks
timeout 170 python3 $B/bench_env.py --modes depth --dynamics point_mass \
  --envs 64,4096,65536 --max-seconds 30 --repeats 3 --breakdown 4096 --no-ablations \
  --json "$out/depth_env_gpu.json" > "$out/depth_env.log" 2>&1
echo "bench_env (default) rc $?"
timeout 150 python3 $B/bench_env.py --modes depth --dynamics point_mass \
  --envs 64,4096,65536 --max-seconds 30 --repeats 3 --breakdown 0 \
  --set sensors.depth_tile=8 --json "$out/depth_env_tiled_gpu.json" \
  > "$out/depth_env_tiled.log" 2>&1
echo "bench_env (tiles) rc $?"
timeout 90 python3 $B/profile_depth.py --envs 4096,65536 \
  --json "$out/depth_profile_gpu.json" > "$out/depth_profile.log" 2>&1
echo "profile_depth rc $?"
timeout 120 python3 $B/bench_raycast.py --quick --json "$out/raycast_gpu.json" \
  > "$out/raycast.log" 2>&1
echo "bench_raycast rc $?"
for f in "$out"/*.log; do echo "== $f"; tail -n 25 "$f"; done
