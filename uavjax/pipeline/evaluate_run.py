"""Evaluates a run directory's policy into result files (SPEC §10).

:func:`evaluate_run` loads the run (:func:`uavjax.pipeline.runs.load_run`: the policy
training selected on validation trials, ``best_policy.msgpack``, or with ``last`` the
newest checkpoint's), flies ``trials`` evaluation episodes with the deterministic
policy on fixed seeds and writes, into the run dir (or ``out``):

* ``evaluation.json``: the metrics of :func:`uavjax.evaluation.summarize` (SR, weighted
  ASS, mean steps, collision / out-of-range / time-out rates, mean return) plus the model
  (algorithm, scene, observation, avoidance), the checkpoint's chunk, episodes and env
  steps, the number of trials and the seed;
* ``trials.jsonl``: one line per trial — start, target, straight distance, steps,
  outcome, return, with the model, run seed and evaluation seed — so that any metric
  can be recomputed later without flying again (:func:`trial_records`);
* ``evaluation.md``: the paper's table row ``| Model | SR ↑ | Weighted-ASS ↓ |`` (e.g.
  ``TD3 (distance sensor)``, ``TD3-H (depth)`` when an avoidance source is on) and a second
  table of mean steps and failure rates;
* ``reward_curve.png``: ma-reward against episodes from ``episodes.csv`` (paper fig. 7);
* ``trajectories.png``: the evaluation flights top-down and in 3-D, coloured by outcome
  (paper fig. 8); with several UAVs per world (``env.num_uavs > 1``) the first few
  worlds top-down instead, one panel each, every UAV in its own colour with its start,
  target and end, collisions with another UAV ringed (:func:`uavjax.plots.plot_worlds`).

Every file is rendered to a temporary name first and renamed at the end, so a failed
evaluation leaves none behind.
"""

from __future__ import annotations

import csv
import json
import numbers
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uavjax import evaluation, plots
from uavjax.config import ConfigError
from uavjax.multi import MultiEnv
from uavjax.pipeline.runs import EPISODES_FILE, load_run, model_label, scene_name

#: The files :func:`evaluate_run` writes, by role.
OUTPUT_FILES = {
    "json": "evaluation.json",
    "trials": "trials.jsonl",
    "markdown": "evaluation.md",
    "reward_curve": "reward_curve.png",
    "trajectories": "trajectories.png",
}


def _fmt(x: float | None, digits: int) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def uav_part(metrics: dict[str, Any]) -> str:
    """`` (UAV-UAV 0.04)`` after the collision rate of a run of several UAVs per world
    (``uav_collision_rate``), else nothing."""
    rate = metrics.get("uav_collision_rate")
    return "" if rate is None else f" (UAV-UAV {rate:.2f})"


def markdown_tables(results: Sequence[dict[str, Any]]) -> str:
    """The paper's results table and a table of failure modes, one row per result.

    Args:
      results: dicts as returned by :func:`evaluate_run` (keys ``model``, ``sr``,
        ``weighted_ass``, ``mean_steps``, ``collision_rate``, ``out_of_range_rate``,
        ``timeout_rate``).

    Returns:
      Markdown text: ``| Model | SR ↑ | Weighted-ASS ↓ |`` then ``| Model | Mean steps |
      Collision | Out of range | Time-out |`` (with ``UAV-UAV collision`` after
      ``Collision`` when a result has a ``uav_collision_rate``).
    """
    lines = ["| Model | SR ↑ | Weighted-ASS ↓ |", "|---|---|---|"]
    lines += [markdown_row(r) for r in results]
    # Several UAVs per world: the collisions with another UAV, apart.
    uav = any("uav_collision_rate" in r for r in results)
    lines += [
        "",
        "| Model | Mean steps | Collision |" + (" UAV-UAV collision |" if uav else "")
        + " Out of range | Time-out |",
        "|---|---|---|" + ("---|" if uav else "") + "---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['model']} | {_fmt(r['mean_steps'], 1)} | "
            f"{_fmt(r['collision_rate'], 2)} | "
            + (f"{_fmt(r.get('uav_collision_rate'), 2)} | " if uav else "")
            + f"{_fmt(r['out_of_range_rate'], 2)} | {_fmt(r['timeout_rate'], 2)} |"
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


def trial_records(roll: Mapping[str, np.ndarray], ids: Mapping[str, Any]
                  ) -> list[dict[str, Any]]:
    """One record per trial of a :func:`uavjax.evaluation.rollout`: ``ids`` (the model,
    run seed, evaluation seed, …), then ``trial``, ``start [3]``, ``target [3]``,
    ``distance`` (straight start–target, m), ``steps``, ``outcome`` (a name of
    :data:`uavjax.evaluation.OUTCOMES`), ``return`` and ``final [3]`` (the position
    where the trial ended); with several UAVs per world also ``uav_collision`` (the
    collision was with another UAV)."""
    pos, steps = roll["positions"], roll["steps"]
    out = []
    for i in range(len(roll["outcome"])):
        out.append({
            **ids, "trial": i,
            "start": [float(v) for v in pos[0, i]],
            "target": [float(v) for v in roll["target"][i]],
            "distance": float(roll["distance"][i]),
            "steps": int(steps[i]),
            "outcome": evaluation.OUTCOMES[int(roll["outcome"][i])],
            "return": float(roll["episode_return"][i]),
            "final": [float(v) for v in pos[int(steps[i]), i]],
        })
        if "uav_collision" in roll:
            out[-1]["uav_collision"] = bool(roll["uav_collision"][i])
    return out


def read_trial_records(path: str | Path) -> dict[str, np.ndarray]:
    """A ``trials.jsonl`` / ``eval_trials.jsonl`` as columns ``{name: [trials]}`` (what
    :func:`uavjax.evaluation.summarize_records` takes); a torn last line is dropped."""
    rows = []
    for line in Path(path).read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break
    keys = rows[0].keys() if rows else ()
    return {k: np.asarray([r[k] for r in rows]) for k in keys}


def jsonl(records: Sequence[Mapping[str, Any]]) -> str:
    """Records as JSON lines."""
    return "".join(json.dumps(r) + "\n" for r in records)


def write_outputs(out_dir: Path, contents: Mapping[str, Any]) -> None:
    """Writes every file of :data:`OUTPUT_FILES` into ``out_dir`` (created if missing)
    from ``contents[role]``: text, or a function that writes the file at a path. All are
    rendered to temporary names first and renamed at the end; on a failure none is left
    (and an ``out_dir`` made here is removed again)."""
    made_out = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    finals = {role: out_dir / name for role, name in OUTPUT_FILES.items()}
    tmps = {role: p.with_name(f".{p.stem}.eval-tmp{p.suffix}")
            for role, p in finals.items()}
    try:
        for role, tmp in tmps.items():
            content = contents[role]
            if callable(content):
                content(tmp)
            else:
                tmp.write_text(content)
        for role in OUTPUT_FILES:
            tmps[role].replace(finals[role])
    except BaseException:
        for p in tmps.values():
            p.unlink(missing_ok=True)
        if made_out and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise


def evaluate_run(
    run_dir: str | Path,
    trials: int = 100,
    seed: int | None = None,
    out: str | Path | None = None,
    *,
    max_plot_trials: int = 30,
    max_plot_worlds: int = plots.MAX_WORLDS,
    last: bool = False,
    changes: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluates the policy of ``run_dir`` and writes the result files.

    Args:
      run_dir: a directory written by ``python -m uavjax.train``.
      trials: evaluation episodes (≥ 1), flown in parallel.
      seed: evaluation seed (default: the run's ``train.eval_seed``).
      out: where to write (default ``run_dir``; created if missing).
      max_plot_trials: at most this many trajectories are drawn.
      max_plot_worlds: with several UAVs per world, ``trajectories.png`` draws the first
        this many worlds instead, one panel each, every UAV in its own colour.
      last: fly the newest checkpoint's policy even where training selected another.
      changes: merged over the run's config before its env is built (e.g.
        ``{"env": {"dynamics": {"model": "quadrotor"}}}``: another vehicle).

    Returns:
      The content of ``evaluation.json``, plus ``"files"``: ``{role: path}`` of the files
      written and ``"markdown_row"``.

    Raises:
      ConfigError: bad input (no directory, no or a corrupt config, no checkpoint, a bad
        argument); nothing is written then.
    """
    run_dir = Path(run_dir)
    if isinstance(trials, bool) or not isinstance(trials, numbers.Integral) or trials < 1:
        raise ConfigError(f"--trials: must be an integer >= 1, got {trials!r}")
    trials = int(trials)
    if seed is not None and (not isinstance(seed, numbers.Integral) or seed < 0):
        raise ConfigError(f"--seed: must be an integer >= 0, got {seed!r}")
    if (isinstance(max_plot_worlds, bool)
            or not isinstance(max_plot_worlds, numbers.Integral) or max_plot_worlds < 1):
        raise ConfigError(f"--plot-worlds: must be an integer >= 1, got "
                          f"{max_plot_worlds!r}")
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: no such run directory")
    out_dir = run_dir if out is None else Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"--out: {out_dir} exists and is not a directory")
    run = load_run(run_dir, policy="last" if last else "selected", changes=changes)
    cfg, pol = run.config, run.policy
    seed = cfg.train.eval_seed if seed is None else int(seed)
    metrics, roll = evaluation.evaluate_policy(run.env, run.agent.act, run.params,
                                               trials, seed)
    model = model_label(cfg.agent.algo, cfg.env.obs, cfg.avoidance)
    scene = scene_name(cfg)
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
        "checkpoint_step": pol["checkpoint_step"],
        "checkpoint_chunk": pol["checkpoint_chunk"],
        "policy": pol["policy"],
        "policy_chunk": pol["chunk"],
        "policy_actor": pol["actor"],
        "episodes": pol["episodes"],
        "env_steps": pol["env_steps"],
        "run_dir": str(run_dir),
    }
    ids = {"model": model, "algo": cfg.agent.algo, "scene": scene, "obs": cfg.env.obs,
           "avoidance": cfg.avoidance, "run_seed": cfg.train.seed, "eval_seed": seed,
           "policy": pol["policy"], "policy_chunk": pol["chunk"],
           "policy_actor": pol["actor"]}
    title = f"{model}, {scene}: {trials} trials, SR {metrics['sr']:.2f}"

    def plot(path):
        if isinstance(run.env, MultiEnv):  # several UAVs per world: every UAV drawn
            return plots.plot_worlds(
                run.env.scene, roll["positions"], roll["target"], roll["outcome"],
                run.env.num_uavs, path,
                title=f"{title}, {run.env.num_uavs} UAVs a world",
                uav_collision=roll["uav_collision"], steps=roll["steps"],
                max_worlds=max_plot_worlds)
        return plots.plot_trajectories(
            run.env.scene, roll["positions"], roll["outcome"], roll["target"], path,
            title=title + (" (random scenes: one draw shown)"
                           if cfg.env.random_scene else ""),
            steps=roll["steps"], max_trials=max_plot_trials)

    write_outputs(out_dir, {
        "json": json.dumps(result, indent=2) + "\n",
        "trials": jsonl(trial_records(roll, ids)),
        "markdown": markdown_tables([result]),
        "reward_curve": lambda path: plots.plot_reward_curves(
            {model: read_reward_curve(run_dir / EPISODES_FILE)}, path,
            title=f"{model}, {scene}: ma-reward"),
        "trajectories": lambda path: plot(path),
    })
    finals = {role: out_dir / name for role, name in OUTPUT_FILES.items()}
    return {
        **result,
        "markdown_row": markdown_row(result),
        "files": {role: str(p) for role, p in finals.items()},
    }
