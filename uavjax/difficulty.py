"""How hard is a scene? Blocked straight paths and the success of a straight-line flight.

``python -m uavjax.difficulty --scene all --targets 1000`` reports, per preset:

* ``blocked``: the fraction of straight start → target segments along which the UAV's
  sphere (radius 0.5 m) would touch an obstacle;
* ``straight_sr``: the success rate of a *straight-line flight* — each 0.5 s step the UAV
  commands the velocity pointing at the target, within the speed limits (10 m/s
  horizontal, 3 m/s vertical), with ideal velocity tracking; success is arriving within
  10 m before colliding, leaving the arena or 600 steps. It is the success rate of a
  policy that never avoids anything; a useful floor for learned policies.

Avoidance matters where most straight paths are blocked (urban, forest).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from uavjax.collision import swept_sphere
from uavjax.config import ConfigError
from uavjax.scenes import PRESETS, Scene, make_scene_fn, sample_target, scene_config

UAV_RADIUS = 0.5
ARRIVAL_RADIUS = 10.0
CONTROL_DT = 0.5
MAX_STEPS = 600
V_MAX_H, V_MAX_Z = 10.0, 3.0


def straight_blocked(scene: Scene, target: jax.Array) -> jax.Array:
    """Whether the straight segment start → ``target [3]`` is blocked; ``[]`` bool."""
    hit, _ = swept_sphere(scene, scene.start, target, UAV_RADIUS, broad_phase=False)
    return hit


def straight_flight(scene: Scene, target: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Flies straight at the target with ideal velocity tracking.

    Returns ``(success [], steps [])``.
    """

    def step(carry, _):
        pos, done, success, steps = carry
        delta = target - pos
        dist_h = jnp.linalg.norm(delta[:2])
        # Reach the target in as few steps as the limits allow, never overshooting.
        v_h = (
            delta[:2]
            / jnp.maximum(dist_h, 1e-6)
            * jnp.minimum(V_MAX_H, dist_h / CONTROL_DT)
        )
        v_z = jnp.clip(delta[2] / CONTROL_DT, -V_MAX_Z, V_MAX_Z)
        new = pos + CONTROL_DT * jnp.concatenate([v_h, v_z[None]])
        hit, _ = swept_sphere(scene, pos, new, UAV_RADIUS)
        out = (jnp.any(jnp.abs(new[:2]) > scene.arena_half)) | (new[2] > scene.ceiling)
        arrived = jnp.linalg.norm(target - new) < ARRIVAL_RADIUS
        active = ~done
        success = success | (active & arrived & ~hit)
        steps = steps + active
        done = done | hit | out | arrived
        return (jnp.where(active, new, pos), done, success, steps), None

    init = (scene.start, jnp.bool_(False), jnp.bool_(False), jnp.int32(0))
    (_, _, success, steps), _ = jax.lax.scan(step, init, None, length=MAX_STEPS)
    return success, steps


def scene_difficulty(name: str, num_targets: int = 1000, seed: int = 0) -> dict:
    """Difficulty numbers of one preset over ``num_targets`` random targets.

    One scene per seed (the scene every env of a shared-scene run sees).
    """
    cfg = scene_config(name)
    k_scene, k_targets = jax.random.split(jax.random.key(seed))
    scene = jax.jit(make_scene_fn(cfg))(k_scene)

    @jax.jit
    def run(keys):
        targets = jax.vmap(sample_target, (None, 0))(scene, keys)
        blocked = jax.vmap(straight_blocked, (None, 0))(scene, targets)
        success, steps = jax.vmap(straight_flight, (None, 0))(scene, targets)
        return blocked, success, steps

    blocked, success, steps = jax.device_get(
        run(jax.random.split(k_targets, num_targets))
    )
    return {
        "scene": name,
        "targets": num_targets,
        "seed": seed,
        "boxes": int(np.sum(scene.box_valid)),
        "cylinders": int(np.sum(scene.cyl_valid)),
        "blocked": float(np.mean(blocked)),
        "straight_sr": float(np.mean(success)),
        "straight_mean_steps": float(np.mean(steps[success]))
        if success.any()
        else None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m uavjax.difficulty", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument(
        "--scene", default="all", help="preset name, YAML path, or 'all' (default)"
    )
    parser.add_argument("--targets", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args(argv)
    if args.targets < 1:
        parser.error("--targets must be at least 1")
    names = list(PRESETS) if args.scene == "all" else [args.scene]
    try:
        rows = [scene_difficulty(n, args.targets, args.seed) for n in names]
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(
        f"device: {jax.devices()[0].platform}, {args.targets} targets, seed {args.seed}"
    )
    print(f"{'scene':<28} {'boxes':>6} {'cyls':>6} {'blocked':>8} {'straight SR':>12}")
    for r in rows:
        print(
            f"{r['scene']:<28} {r['boxes']:>6} {r['cylinders']:>6} {r['blocked']:>8.3f} "
            f"{r['straight_sr']:>12.3f}"
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(rows, indent=2))
        tmp.replace(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
