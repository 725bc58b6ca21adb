"""``python -m uavjax.evaluate RUN_DIR``: evaluate a trained run's policy.

Rebuilds the run from its ``config.yaml``, restores the newest checkpoint and the
policy training selected on validation trials (``best_policy.msgpack``, see
``train.select_every``; ``--last``: the checkpoint's own, last policy), flies
``--trials`` evaluation episodes with the deterministic policy on fixed seeds (SPEC §10)
and writes, into RUN_DIR (or ``--out``):

* ``evaluation.json``: the metrics of :func:`uavjax.evaluation.summarize` (SR, weighted
  ASS, mean steps, collision / out-of-range / time-out rates, mean return) plus the model
  (algorithm, scene, observation, avoidance), the checkpoint's chunk, episodes and env
  steps, the number of trials and the seed;
* ``evaluation.md``: the paper's table row ``| Model | SR ↑ | Weighted-ASS ↓ |`` (e.g.
  ``TD3 (distance sensor)``, ``TD3-H (depth)`` when an avoidance source is on) and a second
  table of mean steps and failure rates;
* ``reward_curve.png``: ma-reward against episodes from ``episodes.csv`` (paper fig. 7);
* ``trajectories.png``: the evaluation flights top-down and in 3-D, coloured by outcome
  (paper fig. 8).

All four files are rendered to temporary names first and renamed at the end, so a failed
evaluation leaves none behind. Bad input (no such directory, no or a corrupt
``config.yaml``, no checkpoint, ``--trials`` < 1) is a one-line ``error: …`` on stderr and
exit code 2. :func:`evaluate_run` is the same as a library call (for the reproduce
pipeline); :func:`markdown_tables` formats several results as one pair of tables.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import numbers
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from uavjax.config import ConfigError

EXIT_BAD_INPUT = 2
#: The files :func:`evaluate_run` writes, by role.
OUTPUT_FILES = {
    "json": "evaluation.json",
    "markdown": "evaluation.md",
    "reward_curve": "reward_curve.png",
    "trajectories": "trajectories.png",
}


class RunError(ValueError):
    """The run directory or an argument cannot be evaluated; the message is one line."""


def model_label(algo: str, obs: str, avoidance: str) -> str:
    """The paper's model name, e.g. ``TD3 (distance sensor)`` or ``DDPG-H (depth)``.

    Args:
      algo: ``td3`` or ``ddpg``.
      obs: ``sensors`` or ``depth``.
      avoidance: the avoidance source; anything but ``none`` adds ``-H`` (human-in-the-loop
        avoidance flag).
    """
    name = algo.upper() + ("-H" if avoidance != "none" else "")
    return f"{name} ({'distance sensor' if obs == 'sensors' else obs})"


def _fmt(x: float | None, digits: int) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def markdown_tables(results: Sequence[dict[str, Any]]) -> str:
    """The paper's results table and a table of failure modes, one row per result.

    Args:
      results: dicts as returned by :func:`evaluate_run` (keys ``model``, ``sr``,
        ``weighted_ass``, ``mean_steps``, ``collision_rate``, ``out_of_range_rate``,
        ``timeout_rate``).

    Returns:
      Markdown text: ``| Model | SR ↑ | Weighted-ASS ↓ |`` then ``| Model | Mean steps |
      Collision | Out of range | Time-out |``.
    """
    lines = ["| Model | SR ↑ | Weighted-ASS ↓ |", "|---|---|---|"]
    lines += [markdown_row(r) for r in results]
    lines += [
        "",
        "| Model | Mean steps | Collision | Out of range | Time-out |",
        "|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['model']} | {_fmt(r['mean_steps'], 1)} | "
            f"{_fmt(r['collision_rate'], 2)} | {_fmt(r['out_of_range_rate'], 2)} | "
            f"{_fmt(r['timeout_rate'], 2)} |"
        )
    return "\n".join(lines) + "\n"


def markdown_row(result: dict[str, Any]) -> str:
    """One row of the paper's table: ``| Model | SR | Weighted-ASS |``."""
    return (
        f"| {result['model']} | {_fmt(result['sr'], 2)} | "
        f"{_fmt(result['weighted_ass'], 1)} |"
    )


def read_reward_curve(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(episodes [E], ma_reward [E])`` from a run's ``episodes.csv``.

    A missing file gives empty arrays; a torn last line (a run killed mid-write) ends the
    curve there.
    """
    path = Path(path)
    episodes: list[float] = []
    ma: list[float] = []
    if path.is_file():
        with path.open(newline="") as f:
            for row in csv.DictReader(f):
                try:
                    e, m = float(row["episode"]), float(row["ma_reward"])
                except (KeyError, TypeError, ValueError):
                    break
                episodes.append(e)
                ma.append(m)
    return np.asarray(episodes), np.asarray(ma)


def _load_config(run_dir: Path):
    from uavjax import config as config_lib
    from uavjax.training import run_config_from_dict

    path = run_dir / "config.yaml"
    if not path.is_file():
        raise RunError(f"no config.yaml in {run_dir} (is it a training run directory?)")
    try:
        data = config_lib.load_yaml(path)
        return run_config_from_dict(data)
    except ConfigError as e:
        msg = str(e)
        raise RunError(msg if str(path) in msg else f"{path}: {msg}") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise RunError(f"{path}: cannot read it ({type(e).__name__})") from None


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def evaluate_run(
    run_dir: str | Path,
    trials: int = 100,
    seed: int | None = None,
    out: str | Path | None = None,
    *,
    max_plot_trials: int = 30,
    last: bool = False,
) -> dict[str, Any]:
    """Evaluates the latest checkpoint of ``run_dir`` and writes the four result files.

    Args:
      run_dir: a directory written by ``python -m uavjax.train``.
      trials: evaluation episodes (≥ 1), flown in parallel.
      seed: evaluation seed (default: the run's ``train.eval_seed``).
      out: where to write (default ``run_dir``; created if missing).
      max_plot_trials: at most this many trajectories are drawn.
      last: fly the newest checkpoint's policy even where training selected another.

    Returns:
      The content of ``evaluation.json``, plus ``"files"``: ``{role: path}`` of the files
      written and ``"markdown_row"``.

    Raises:
      RunError: bad input (no directory, no or a corrupt config, no checkpoint, a bad
        argument); nothing is written then.
    """
    run_dir = Path(run_dir)
    if (
        isinstance(trials, bool)
        or not isinstance(trials, numbers.Integral)
        or trials < 1
    ):
        raise RunError(f"--trials: must be an integer >= 1, got {trials!r}")
    trials = int(trials)
    if seed is not None and (not isinstance(seed, numbers.Integral) or seed < 0):
        raise RunError(f"--seed: must be an integer >= 0, got {seed!r}")
    if not run_dir.is_dir():
        raise RunError(f"{run_dir}: no such run directory")
    out_dir = run_dir if out is None else Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        raise RunError(f"--out: {out_dir} exists and is not a directory")
    cfg = _load_config(run_dir)
    ckpt_dir = run_dir / "checkpoints"
    # Checkpointer creates its directory, so look before building one.
    if not ckpt_dir.is_dir() or not any(ckpt_dir.iterdir()):
        raise RunError(f"no checkpoint in {ckpt_dir}")

    import jax

    from uavjax.checkpoint import Checkpointer
    from uavjax.evaluation import evaluate_policy
    from uavjax.plots import plot_reward_curves, plot_trajectories
    from uavjax.training import make_trainer

    try:
        trainer = make_trainer(cfg)
    except ConfigError as e:
        raise RunError(f"{run_dir / 'config.yaml'}: {e}") from None
    # orbax logs warnings (e.g. a missing metadata file) through absl; the CLI's stderr
    # carries only its own one-line error.
    absl_log = logging.getLogger("absl")
    level = absl_log.level
    absl_log.setLevel(logging.ERROR)
    ckpt = Checkpointer(ckpt_dir)
    try:
        step = ckpt.latest_step()
        if step is None:
            raise RunError(f"no complete checkpoint in {ckpt_dir}")
        try:
            # One compiled call, not hundreds of op-by-op ones (~20 s on CPU).
            like = jax.jit(trainer.init)(jax.random.key(cfg.train.seed))
            state, meta = ckpt.restore(like)
        except Exception as e:  # orbax raises many types for a damaged checkpoint
            raise RunError(
                f"cannot restore checkpoint {step} in {ckpt_dir}: {_first_line(e)}"
            ) from None
    finally:
        ckpt.close()
        absl_log.setLevel(level)

    from uavjax.checkpoint import load_policy

    params, policy_chunk, policy_actor = state.agent.actor_params, None, "online"
    if not last:
        try:
            selected = load_policy(run_dir, params)
        except ValueError as e:
            raise RunError(str(e)) from None
        if selected is not None:
            params, policy_chunk = selected[0], int(selected[1]["chunk"])
            policy_actor = selected[1].get("actor", "online")
    seed = cfg.train.eval_seed if seed is None else int(seed)
    metrics, roll = evaluate_policy(trainer.env, trainer.act, params, trials, seed)
    model = model_label(cfg.agent.algo, cfg.env.obs, cfg.avoidance)
    scene = Path(cfg.scene).stem if cfg.scene.endswith((".yaml", ".yml")) else cfg.scene
    result: dict[str, Any] = {
        "model": model,
        **metrics,
        "algo": cfg.agent.algo,
        "scene": scene,
        "obs": cfg.env.obs,
        "avoidance": cfg.avoidance,
        "dynamics": cfg.env.dynamics.model,
        "random_scene": cfg.env.random_scene,
        "seed": seed,
        "checkpoint_step": int(step),
        "checkpoint_chunk": int(meta.get("chunk", step)),
        "policy": "last" if policy_chunk is None else "selected",
        "policy_chunk": int(meta.get("chunk", step)) if policy_chunk is None
        else policy_chunk,
        "policy_actor": policy_actor,
        "episodes": int(meta.get("episodes", 0)),
        "env_steps": int(state.env_steps),
        "run_dir": str(run_dir),
    }
    row = markdown_row(result)

    made_out = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    finals = {role: out_dir / name for role, name in OUTPUT_FILES.items()}
    tmps = {
        role: p.with_name(f".{p.stem}.eval-tmp{p.suffix}") for role, p in finals.items()
    }
    try:
        tmps["json"].write_text(json.dumps(result, indent=2) + "\n")
        tmps["markdown"].write_text(markdown_tables([result]))
        sr = metrics["sr"]
        plot_reward_curves(
            {model: read_reward_curve(run_dir / "episodes.csv")},
            tmps["reward_curve"],
            title=f"{model}, {scene}: ma-reward",
        )
        note = " (random scenes: one draw shown)" if cfg.env.random_scene else ""
        plot_trajectories(
            trainer.env.scene,
            roll["positions"],
            roll["outcome"],
            roll["target"],
            tmps["trajectories"],
            title=f"{model}, {scene}: {trials} trials, SR {sr:.2f}{note}",
            steps=roll["steps"],
            max_trials=max_plot_trials,
        )
        for role in OUTPUT_FILES:
            tmps[role].replace(finals[role])
    except BaseException:
        for p in tmps.values():
            p.unlink(missing_ok=True)
        if made_out and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise
    return {
        **result,
        "markdown_row": row,
        "files": {role: str(p) for role, p in finals.items()},
    }


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block) and exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The CLI's argument parser."""
    p = _Parser(
        prog="python -m uavjax.evaluate",
        description="Evaluate a training run's policy (SPEC §10): writes "
        "evaluation.json, evaluation.md, reward_curve.png and trajectories.png.",
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a training run dir")
    p.add_argument("--trials", type=int, default=100, help="evaluation episodes (100)")
    p.add_argument("--seed", type=int, help="evaluation seed (default train.eval_seed)")
    p.add_argument("--out", type=Path, help="output directory (default RUN_DIR)")
    p.add_argument("--last", action="store_true",
                   help="fly the newest checkpoint's policy, not the one training "
                   "selected on validation trials (best_policy.msgpack)")
    return p


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit code (0, or 2 for bad input)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # --help (0) or a bad flag (2, one line already printed)
        return int(e.code or 0)
    try:
        r = evaluate_run(args.run_dir, args.trials, args.seed, args.out, last=args.last)
    except RunError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    ass = r["weighted_ass"]
    print(
        f"{r['model']} on {r['scene']} ({r['policy']} policy, chunk {r['policy_chunk']}, "
        f"{r['policy_actor']} actor; "
        f"checkpoint chunk {r['checkpoint_chunk']}, "
        f"{r['episodes']} episodes, {r['env_steps']} env steps): {r['trials']} trials, "
        f"SR {r['sr']:.2f}, weighted ASS {_fmt(ass, 1)}, mean steps "
        f"{r['mean_steps']:.1f}, collision {r['collision_rate']:.2f}, out of range "
        f"{r['out_of_range_rate']:.2f}, time-out {r['timeout_rate']:.2f}; wrote "
        f"{Path(r['files']['json']).parent}"
    )
    print(r["markdown_row"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
