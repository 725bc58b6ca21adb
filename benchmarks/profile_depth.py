"""Where a depth-mode env step goes (issue 26, item 1), at each number of envs.

From a steady-state batch (``bench_env.steady_state``: random-action steps after reset),
each piece below is jitted alone (``vmap``-ed over the N envs where it is per env) and
timed taking turns with the others (``bench_env._time_all``), median of ``--repeats``:

* ``env step (depth)``: ``batch_env(env, N).step``, auto-reset on, the raw raster as
  the observation (as ``bench_env.py --modes depth`` times it);
* ``env step, camera -> constant``: the same step with the camera stage replaced by a
  constant raster (``DEFAULT_STAGES._replace(camera=...)``): the difference from the
  full step is the camera's cost *in context*, as XLA fuses it there;
* ``env step (sensors)``: the sensors-mode step, for reference;
* ``camera``: ``sensors.depth_raster_with_overflow`` alone (everything below);
* ``ray generation``: the camera's ``[H, W, 3]`` world directions, materialised;
* ``candidate selection``: the camera's broad phase (``scenes.nearby`` at
  ``depth_ray_range``: distance to every obstacle, ``top_k``);
* ``ray-primitive loop``: the cast given the candidates (what the camera runs after
  its broad phase): N · H · W rays × (``max_boxes`` + ``max_cylinders``) tests;
* ``encoder CNN``: the depth encoder (randomly initialised, same cost as a trained
  one) on N rasters: the 49-value observation's extra work.

Each row carries XLA's ``cost_analysis`` (flops, bytes accessed: a loop body counted
once) and, for the loop, the achieved ray–primitive tests/s and flop rate against the
CPU's peak fp32 rate: cores × clock × flops per cycle per core (32 with AVX2 + FMA:
two 8-wide FMA pipes, 64 with AVX-512), the clock read from ``/proc/cpuinfo`` (or
``--peak-gflops``). On a GPU the peak is not derived (pass ``--peak-gflops``).

    python benchmarks/profile_depth.py --envs 64,4096
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402
import bench_env  # noqa: E402

from uavjax import scenes as scenes_lib  # noqa: E402
from uavjax import sensors as sensors_lib  # noqa: E402
from uavjax.encoder import Encoder, encoder_config  # noqa: E402
from uavjax.env import build_env, make_env  # noqa: E402
from uavjax.env_stages import DEFAULT_STAGES  # noqa: E402
from uavjax.wrappers import batch_env  # noqa: E402


def cpu_peak() -> dict[str, Any]:
    """The CPU's fp32 peak: ``{"gflops", "how"}`` from ``/proc/cpuinfo`` (Linux)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"gflops": None, "how": "no /proc/cpuinfo: pass --peak-gflops"}
    mhz = [float(line.split(":")[1]) for line in text.splitlines()
           if line.startswith("cpu MHz")]
    flags = next((line.split(":")[1].split() for line in text.splitlines()
                  if line.startswith("flags")), [])
    per_cycle = 64 if "avx512f" in flags else 32 if {"avx2", "fma"} <= set(flags) else 8
    cores = os.cpu_count() or 1
    ghz = max(mhz) / 1e3 if mhz else float("nan")
    return {"gflops": cores * ghz * per_cycle,
            "how": f"{cores} cores x {ghz:.3f} GHz (/proc/cpuinfo cpu MHz) x "
                   f"{per_cycle} fp32 flops/cycle/core "
                   f"({'AVX-512' if per_cycle == 64 else 'AVX2 + FMA: 2 x 8-wide FMA'}"
                   f"{'' if per_cycle > 8 else ' (no AVX2/FMA: SSE, 2 x 4-wide)'})"}


def _cost(compiled) -> dict[str, float]:
    ca = compiled.cost_analysis()
    ca = ca[0] if isinstance(ca, list) else (ca or {})
    return {"flops": float(ca.get("flops", float("nan"))),
            "bytes_accessed": float(ca.get("bytes accessed", float("nan")))}


def _constant_camera(scene, position, heading, cfg, key=None, **_):
    """A stand-in camera: every pixel reads 1 (nothing within depth_max)."""
    raster = jnp.ones((cfg.depth_height, cfg.depth_width)) + 0.0 * position[0]
    return raster, jnp.zeros((), bool)


def pieces(scene_name: str, n: int, repeats: int) -> list[dict[str, Any]]:
    """The rows of one batch size ``n``."""
    env = make_env(scene_name, obs="depth", dynamics="point_mass")
    cfg, sc, scene = env.config, env.config.sensors, env.scene
    env_const = build_env(cfg, stages=DEFAULT_STAGES._replace(camera=_constant_camera))
    env_s = make_env(scene_name, obs="sensors", dynamics="point_mass")
    state = bench_env.steady_state(env, n)
    state_s = bench_env.steady_state(env_s, n)
    action = jax.random.uniform(jax.random.key(2), (n, 3), minval=-1.0, maxval=1.0)
    pos, heading = state.info["position"], state.info["heading"]
    rays = sc.depth_width * sc.depth_height
    local, _ = sensors_lib._camera_local(sc)
    sub, _ = jax.jit(jax.vmap(lambda p: scenes_lib.nearby(
        scene, p, sc.depth_ray_range, sc.max_boxes, sc.max_cylinders)))(pos)
    rows_tested = sub.num_boxes + sub.num_cylinders  # candidate rows per ray
    enc_cfg = encoder_config()
    enc = Encoder(enc_cfg)
    enc_params = jax.jit(enc.init)(jax.random.key(4),
                                   jnp.zeros((1, sc.depth_height, sc.depth_width)))
    v = jax.vmap
    table = [
        ("env step (depth)", "batch_env step, auto-reset, raw raster observation",
         batch_env(env, n).step, (state, action)),
        ("env step, camera -> constant", "the same step, camera stage a constant",
         batch_env(env_const, n).step, (state, action)),
        ("env step (sensors)", "the sensors-mode step, for reference",
         batch_env(env_s, n).step, (state_s, action)),
        ("camera", "depth_raster_with_overflow: all below but the encoder",
         v(lambda p, h: sensors_lib.depth_raster_with_overflow(scene, p, h, sc)),
         (pos, heading)),
        ("ray generation", f"{rays} world directions per camera, materialised",
         v(lambda h: sensors_lib.camera_directions(h, sc)), (heading,)),
        ("candidate selection", f"nearby(): distance to all {scene.num_boxes} + "
         f"{scene.num_cylinders} obstacles, top_k {sc.max_boxes} + {sc.max_cylinders}",
         v(lambda p: scenes_lib.nearby(scene, p, sc.depth_ray_range, sc.max_boxes,
                                       sc.max_cylinders)), (pos,)),
        ("ray-primitive loop", f"{rays} rays x {rows_tested} candidates (+ ground)",
         v(lambda s, p, h: sensors_lib._cast_chunks(s, p, h, local, sc)),
         (sub, pos, heading)),
        ("encoder CNN", "the depth encoder on the raster (random weights)",
         lambda r: enc.apply(enc_params, r),
         (jnp.ones((n, sc.depth_height, sc.depth_width)),)),
    ]
    compiled = []
    for _, _, fn, fn_args in table:
        c, _ = common.compile_timed(fn, *fn_args)
        compiled.append(c)
    results = bench_env._time_all(
        [(c, fn_args) for c, (_, _, _, fn_args) in zip(compiled, table, strict=True)],
        repeats)
    out = []
    for (name, what, _, _), c, (timing, _, _) in zip(table, compiled, results,
                                                    strict=True):
        row = {"piece": name, "what": what, "num_envs": n, "wall_s": timing.wall,
               "best_s": timing.best, "cpu_s": timing.cpu, "times": timing,
               "per_env_us": 1e6 * timing.wall / n, **_cost(c)}
        row["flops_per_env"] = row["flops"] / n
        out.append(row)
    by = {r["piece"]: r for r in out}
    full, const = by["env step (depth)"], by["env step, camera -> constant"]
    full["camera_in_context_s"] = full["wall_s"] - const["wall_s"]
    full["env_steps_per_s"] = n / full["wall_s"]
    full["env_rays_per_s"] = n * rays / full["wall_s"]
    loop = by["ray-primitive loop"]
    tests = n * rays * rows_tested
    loop["tests"] = tests
    loop["tests_per_s"] = tests / loop["wall_s"]
    # cost_analysis counts a loop body once: the camera's loop has CAMERA_CHUNKS steps.
    chunks = sensors_lib.CAMERA_CHUNKS if rays >= sensors_lib.CAMERA_CHUNKS else 1
    loop["flops_per_test"] = loop["flops"] * chunks / tests
    loop["achieved_gflops"] = loop["flops"] * chunks / loop["wall_s"] / 1e9
    return out


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", type=common.int_list, default=[64, 4096])
    p.add_argument("--scene", default="urban")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--peak-gflops", type=float, default=None,
                   help="the device's fp32 peak (default: derived on a CPU)")
    p.add_argument("--json", default=None,
                   help="output (default benchmarks/results/depth_profile_<device>.json)")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error("--repeats: at least 1")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    info = common.print_environment("profile_depth: where a depth env step goes")
    if args.peak_gflops is not None:
        peak = {"gflops": args.peak_gflops, "how": "--peak-gflops"}
    elif jax.devices()[0].platform == "cpu":
        peak = cpu_peak()
    else:
        peak = {"gflops": None, "how": "not derived on this device: pass --peak-gflops"}
    print(f"# peak fp32: {peak['gflops']} GFLOP/s ({peak['how']})")
    path = Path(args.json) if args.json else common.default_json_path("depth_profile")
    rows: list[dict[str, Any]] = []
    for n in args.envs:
        new = pieces(args.scene, n, args.repeats)
        for r in new:
            if "achieved_gflops" in r and peak["gflops"]:
                r["share_of_peak"] = r["achieved_gflops"] / peak["gflops"]
                r["peak_tests_per_s"] = peak["gflops"] * 1e9 / r["flops_per_test"]
        rows += new
        common.write_json(path, {"benchmark": "depth_profile", "environment": info,
                                 "scene": args.scene, "peak": peak, "rows": rows})
        print(f"{'piece':30} {'N':>5} {'ms':>9} {'us/env':>8} {'Mflop/env':>9}  what")
        for r in new:
            print(f"{r['piece']:30} {n:>5} {1e3 * r['wall_s']:>9.2f} "
                  f"{r['per_env_us']:>8.2f} {r['flops_per_env'] / 1e6:>9.3f}  "
                  f"{r['what']}")
        loop = next(r for r in new if "tests_per_s" in r)
        share = loop.get("share_of_peak")
        print(f"# N={n}: {loop['tests_per_s']:.3g} ray-primitive tests/s, "
              f"{loop['flops_per_test']:.1f} flops each, {loop['achieved_gflops']:.1f} "
              f"GFLOP/s" + (f" = {share:.1%} of peak" if share else ""), flush=True)
    print(f"# wrote {path}")
    return 0


if __name__ == "__main__":
    start = time.perf_counter()
    code = main()
    print(f"# total {time.perf_counter() - start:.0f} s")
    raise SystemExit(code)
