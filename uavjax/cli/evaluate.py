"""``python -m uavjax.evaluate RUN_DIR``: evaluate a trained run's policy (SPEC §10).

Loads the run (:func:`uavjax.pipeline.runs.load_run`): the policy training selected on
validation trials (``best_policy.msgpack``, see ``train.select_every``; ``--last``: the
newest checkpoint's own), flies ``--trials`` evaluation episodes with the deterministic
policy on fixed seeds and writes ``evaluation.json``, ``trials.jsonl`` (one line per
trial), ``evaluation.md``, ``reward_curve.png`` and ``trajectories.png`` into RUN_DIR
(or ``--out``): see :mod:`uavjax.pipeline.evaluate_run`. A run of several UAVs per world
(``--uavs M`` on train) draws its first ``--plot-worlds`` worlds in ``trajectories.png``,
one colour per UAV, and reports the UAV-UAV collision rate beside the collision rate.

Bad input (no such directory, no or a corrupt ``config.yaml``, no checkpoint,
``--trials`` < 1) is a one-line ``error: …`` on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uavjax import config as config_lib
from uavjax.cli.common import (
    EXIT_BAD_INPUT,
    Parser,
    add_compile_cache_flag,
    dynamics_change,
    fail,
    start_compile_cache,
)
from uavjax.config import ConfigError
from uavjax.pipeline.evaluate_run import evaluate_run, uav_part


def _fmt(x: float | None, digits: int) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    p = Parser(
        prog="python -m uavjax.evaluate",
        description="Evaluate a training run's policy (SPEC §10): writes "
        "evaluation.json, trials.jsonl, evaluation.md, reward_curve.png and "
        "trajectories.png.",
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a training run dir")
    p.add_argument("--trials", type=int, default=100, help="evaluation episodes (100)")
    p.add_argument("--seed", type=int, help="evaluation seed (default train.eval_seed)")
    p.add_argument("--out", type=Path, help="output directory (default RUN_DIR)")
    p.add_argument("--dynamics", choices=("point_mass", "quadrotor"),
                   help="fly the policy on these dynamics (default the run's own; "
                   "with --out, the run's own evaluation is kept)")
    p.add_argument("--randomize", choices=("on", "off"),
                   help="on: draw each trial's physics, sensor noise and latency from "
                   "the run's env.randomize ranges; off: the nominal model (default "
                   "the run's own setting)")
    p.add_argument("--plot-worlds", type=int, default=4, metavar="N",
                   help="several UAVs per world: trajectories.png draws the first N "
                   "worlds, every UAV in its own colour (4)")
    p.add_argument("--last", action="store_true",
                   help="fly the newest checkpoint's policy, not the one training "
                   "selected on validation trials (best_policy.msgpack)")
    add_compile_cache_flag(p)
    return p


def evaluation_changes(args: argparse.Namespace) -> dict | None:
    """``--dynamics`` and ``--randomize`` as changes over the run's config."""
    changes = dynamics_change(args.dynamics) or {}
    if args.randomize is not None:
        changes = config_lib.merge(
            changes, {"env": {"randomize": {"enabled": args.randomize == "on"}}})
    return changes or None


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit code (0, or 2 for bad input)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # --help (0) or a bad flag (2, one line already printed)
        return int(e.code or 0)
    start_compile_cache(args)
    try:
        r = evaluate_run(args.run_dir, args.trials, args.seed, args.out, last=args.last,
                         changes=evaluation_changes(args),
                         max_plot_worlds=args.plot_worlds)
    except ConfigError as e:
        return fail(str(e), EXIT_BAD_INPUT)
    ass = r["weighted_ass"]
    print(
        f"{r['model']} on {r['scene']} ({r['policy']} policy, chunk {r['policy_chunk']}, "
        f"{r['policy_actor']} actor; "
        f"checkpoint chunk {r['checkpoint_chunk']}, "
        f"{r['episodes']} episodes, {r['env_steps']} env steps): {r['trials']} trials, "
        f"SR {r['sr']:.2f}, weighted ASS {_fmt(ass, 1)}, mean steps "
        f"{r['mean_steps']:.1f}, collision {r['collision_rate']:.2f}{uav_part(r)}, out "
        f"of range {r['out_of_range_rate']:.2f}, time-out {r['timeout_rate']:.2f}; wrote "
        f"{Path(r['files']['json']).parent}"
    )
    print(r["markdown_row"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
