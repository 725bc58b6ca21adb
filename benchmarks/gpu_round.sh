#!/usr/bin/env bash
# The GPU rows the issues' "Show" lists ask for, in one device call of <= 9 min:
#   issue 21: env step with 0, 32, 128 moving obstacles at 1024, 4096, 16384 envs
#   issue 22: UAV-steps/s against M (1, 4, 16) at 1024 worlds and at 1024 UAVs in total
#   issue 23: quadrotor against point-mass env step at 1, 64, 4096, 65536 envs
#   issue 26: depth env steps/s and camera rays/s at 64, 4096, 65536 envs
# Usage: OUT=dir bash benchmarks/gpu_round.sh
# OUT gets worlds_gpu.json, multi_gpu.json, dynamics_gpu.json, depth_env_gpu.json and the
# logs. Then, here: copy the JSONs into benchmarks/results/, register their blocks in
# benchmarks/render_docs.py beside the CPU ones and run python benchmarks/render_docs.py.
set -u
. benchmarks/gpu_env.sh
out=${OUT:?set OUT}
B=benchmarks
timeout 80 python3 $B/bench_dynamics.py --envs 1,64,4096,65536 \
  --out "$out/dynamics_gpu.json" > "$out/dynamics.log" 2>&1
echo "bench_dynamics rc $?"
timeout 90 python3 $B/bench_worlds.py --envs 1024,4096,16384 \
  --out "$out/worlds_gpu.json" > "$out/worlds.log" 2>&1
echo "bench_worlds rc $?"
timeout 80 python3 $B/bench_multi.py --out "$out/multi_gpu.json" > "$out/multi.log" 2>&1
echo "bench_multi rc $?"
timeout 120 python3 $B/bench_env.py --modes depth --dynamics point_mass \
  --envs 64,4096,65536 --max-seconds 30 --repeats 3 --breakdown 0 --no-ablations \
  --json "$out/depth_env_gpu.json" --no-merge > "$out/depth_env.log" 2>&1
echo "bench_env depth rc $?"
for f in "$out"/*.log; do echo "== $f"; tail -n 14 "$f"; done
ls -la "$out"
