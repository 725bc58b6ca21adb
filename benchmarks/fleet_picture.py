"""A picture of one world of a several-UAV run: every UAV's path, start, target and end.

Loads the run (:func:`uavjax.pipeline.runs.load_run`: the policy training selected),
flies its evaluation worlds (:func:`uavjax.evaluation.rollout`, the run's evaluation
seed, no auto-reset) and draws world ``--world`` with :func:`uavjax.plots.plot_world`
(one colour per UAV; a red ring where a UAV ended in another).

    python benchmarks/fleet_picture.py runs/grids/multi_uav/swap_m8_td3/s0 \
        --out docs/images/swap_m8.png [--world 0] [--title "..."]

A JSON beside the PNG (same name, ``.json``) names the run, the world, each UAV's
outcome and the provenance (commit, device, versions, date, command).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_json  # noqa: E402

from uavjax import evaluation, plots  # noqa: E402
from uavjax.config import ConfigError  # noqa: E402
from uavjax.pipeline.runs import load_run, model_label, scene_name  # noqa: E402


def world_arrays(roll: dict[str, np.ndarray], num_uavs: int, world: int
                 ) -> dict[str, np.ndarray]:
    """World ``world``'s columns of a several-UAV rollout (trials are world major)."""
    n = roll["outcome"].shape[0]
    if not 0 <= world < n // num_uavs:
        raise ConfigError(f"--world: {world} is not among the {n // num_uavs} worlds "
                          "flown")
    cols = slice(world * num_uavs, (world + 1) * num_uavs)
    out = {"positions": roll["positions"][:, cols], "target": roll["target"][cols],
           "outcome": roll["outcome"][cols]}
    if "uav_collision" in roll:
        out["uav_collision"] = roll["uav_collision"][cols]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("--out", type=Path, required=True, help="the PNG to write")
    p.add_argument("--world", type=int, default=0, help="which world (0)")
    p.add_argument("--title", help="the picture's title (default: model, scene, task)")
    args = p.parse_args(argv)
    try:
        run = load_run(args.run_dir)
        cfg = run.config
        m = cfg.env.num_uavs
        if m < 2:
            raise ConfigError(f"{args.run_dir}: one UAV per world (env.num_uavs 1); "
                              "this picture is for several")
        roll = evaluation.rollout(run.env, run.agent.act, run.params,
                                  (args.world + 1) * m, cfg.train.eval_seed)
        w = world_arrays(roll, m, args.world)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    model = model_label(cfg.agent.algo, cfg.env.obs, cfg.avoidance)
    title = args.title or (f"{model}, {scene_name(cfg)}, {cfg.env.multi.task} task, "
                           f"world {args.world}")
    plots.plot_world(run.env.scene, w["positions"], w["target"], w["outcome"], args.out,
                     title, uav_collision=w.get("uav_collision"))
    outcomes = [evaluation.OUTCOMES[int(o)] for o in w["outcome"]]
    write_json(args.out.with_suffix(".json"), {
        "run_dir": str(args.run_dir), "world": args.world, "num_uavs": m,
        "model": model, "scene": scene_name(cfg), "task": cfg.env.multi.task,
        "policy": run.policy, "eval_seed": cfg.train.eval_seed, "outcome": outcomes,
        "uav_collision": [bool(x) for x in w.get("uav_collision", [])],
        "png": str(args.out)})
    print(f"wrote {args.out}: {outcomes.count('success')} of {m} UAVs arrived")
    return 0


if __name__ == "__main__":
    sys.exit(main())
