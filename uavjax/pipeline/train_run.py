"""Trains (or resumes) a run into its directory: logs, checkpoints, policy selection and
the final evaluation around the jitted chunks of :mod:`uavjax.training` (SPEC §7, §11).

:func:`train_run` writes ``config.yaml``, ``metrics.jsonl`` (one line per chunk),
``episodes.csv`` (one line per finished episode, with the ma-reward), ``checkpoints/``
(orbax), ``best_policy.msgpack`` (the selected policy) and after training ``eval.json``
(the final evaluation) and ``eval_trials.jsonl`` (its trials, one line each). With
``resume`` it continues from the last checkpoint; the logs are cut back to that
checkpoint so no line is duplicated and none before it is lost.

With several processes (``jax.distributed``) every process runs the same loop on the
same gathered statistics; only process 0 writes the run directory and prints.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np
from tqdm import tqdm

from uavjax import distributed
from uavjax.checkpoint import BEST_POLICY, load_policy, save_policy
from uavjax.evaluation import (
    OUTCOMES,
    evaluate_policy,
    make_rollout,
    rollout,
    summarize,
)
from uavjax.files import write_atomic
from uavjax.pipeline.evaluate_run import jsonl, trial_records, uav_part
from uavjax.pipeline.exits import EXIT_DIVERGED, EXIT_OK
from uavjax.pipeline.runs import (
    CHECKPOINT_DIR,
    EPISODES_FILE,
    EVAL_FILE,
    EVAL_TRIALS_FILE,
    METRICS_FILE,
    load_run,
    model_label,
    prepare_encoder,
    scene_name,
    write_config,
)
from uavjax.training import RunConfig, Trainer, make_trainer

EPISODE_FIELDS = ("episode", "chunk", "env_steps", "return", "ma_reward", "length",
                  "outcome")
#: ``episodes.csv`` of a run of several UAVs per world (``env.num_uavs > 1``): one more
#: column, 1 where the episode's collision was with another UAV (else 0).
MULTI_EPISODE_FIELDS = (*EPISODE_FIELDS, "uav_collision")
#: The numbers of the last policy kept beside the selected one's in ``eval.json``.
LAST_POLICY_KEYS = ("sr", "weighted_ass", "mean_steps", "collision_rate",
                    "out_of_range_rate", "timeout_rate")
#: ... and with several UAVs per world.
MULTI_KEYS = ("uav_collision_rate",)


def episode_fields(cfg: RunConfig) -> tuple[str, ...]:
    """The columns of the run's ``episodes.csv``."""
    return MULTI_EPISODE_FIELDS if cfg.env.num_uavs > 1 else EPISODE_FIELDS


def truncate_logs(run_dir: Path, chunk: int) -> None:
    """Keeps only log lines of chunks ≤ ``chunk`` (those the checkpoint has seen)."""
    metrics = run_dir / METRICS_FILE
    if metrics.exists():
        keep = []
        for line in metrics.read_text().splitlines():
            try:
                if json.loads(line)["chunk"] <= chunk:
                    keep.append(line)
            except (json.JSONDecodeError, KeyError):
                break  # a torn last line from a kill mid-write
        write_atomic(metrics, "".join(x + "\n" for x in keep))
    episodes = run_dir / EPISODES_FILE
    if episodes.exists():
        rows = episodes.read_text().splitlines()
        keep = rows[:1]
        width = len(rows[0].split(",")) if rows else len(EPISODE_FIELDS)
        for line in rows[1:]:
            parts = line.split(",")
            if len(parts) != width:
                break
            if int(parts[1]) <= chunk:
                keep.append(line)
        write_atomic(episodes, "".join(x + "\n" for x in keep))


class RunLogs:
    """``episodes.csv`` (columns ``fields``) and ``metrics.jsonl``, appended to (process
    0; the others write nowhere)."""

    def __init__(self, run_dir: Path, primary: bool,
                 fields: tuple[str, ...] = EPISODE_FIELDS):
        path = run_dir / EPISODES_FILE
        new_file = not path.exists() or path.stat().st_size == 0
        self.episodes = (path.open("a", newline="") if primary
                         else open(os.devnull, "w"))
        self.writer = csv.writer(self.episodes)
        if new_file and primary:
            self.writer.writerow(fields)
        self.metrics = ((run_dir / METRICS_FILE).open("a") if primary
                        else open(os.devnull, "w"))

    def chunk(self, stats: dict[str, Any]) -> None:
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                 for k, v in stats.items()}
        self.metrics.write(json.dumps(clean) + "\n")
        self.metrics.flush()
        self.episodes.flush()

    def close(self) -> None:
        self.episodes.close()
        self.metrics.close()


def _outcome(out: dict[str, Any], it: int, i: int) -> str:
    if out["arrived"][it, i]:
        return "success"
    if out["collided"][it, i]:
        return "collision"
    if out["out_of_range"][it, i]:
        return "out_of_range"
    return "timeout"


def chunk_stats(out: dict[str, Any], counters: dict[str, Any], cfg: RunConfig,
                logs: RunLogs, steps_before: int, env_steps: int, dt: float,
                wall: float) -> tuple[dict[str, Any], dict[str, float | None]]:
    """Logs the episodes a chunk finished (``counters``: ``chunk``, ``episodes``,
    ``ma``, updated) and returns its ``metrics.jsonl`` line (less the losses,
    :func:`loss_stats`) and outcome rates.

    With several UAVs per world (``out["uav_collided"]``, ``[chunk_iters, N]``) every
    episode is one UAV's; its ``episodes.csv`` row ends with ``uav_collision`` (0/1),
    and the rates add ``uav_collision`` and ``scene_collision`` (the share of episodes
    ended by hitting another UAV, by hitting the scene: together ``collision``).
    """
    tc = cfg.train
    multi = "uav_collided" in out
    counts = dict.fromkeys(OUTCOMES, 0)
    uav_hits = 0
    chunk_eps = 0
    ma = counters["ma"]
    for it in range(tc.chunk_iters):
        for i in np.flatnonzero(out["finished"][it]):
            ret = float(out["episode_return"][it, i])
            ma = ret if ma is None else (1 - tc.ma_alpha) * ma + tc.ma_alpha * ret
            kind = _outcome(out, it, i)
            counts[kind] += 1
            counters["episodes"] += 1
            chunk_eps += 1
            row = [counters["episodes"], counters["chunk"],
                   steps_before + (it + 1) * out["finished"].shape[1], f"{ret:.4f}",
                   f"{ma:.4f}", int(out["episode_steps"][it, i]), kind]
            if multi:
                uav = kind == "collision" and bool(out["uav_collided"][it, i])
                uav_hits += uav
                row.append(int(uav))
            logs.writer.writerow(row)
    counters["ma"] = ma
    updates = int(np.sum(out["learning"])) * tc.updates_per_iter
    if multi:
        counts["uav_collision"] = uav_hits
        counts["scene_collision"] = counts["collision"] - uav_hits
    rates = {k: (v / chunk_eps if chunk_eps else None) for k, v in counts.items()}
    stats = {
        "chunk": counters["chunk"], "episodes": counters["episodes"],
        "env_steps": env_steps, "wall_s": wall,
        "env_steps_per_s": (env_steps - steps_before) / dt,
        "updates_per_s": updates / dt,
        "ma_reward": ma if ma is not None else float("nan"),
        "chunk_episodes": chunk_eps,
        **{f"rate/{k}": v for k, v in rates.items()},
        "avoiding": float(np.mean(out["avoiding"])),
        "nonfinite_actions": int(np.sum(out["nonfinite_action"])),
        "broadphase_overflows": int(np.sum(out["broadphase_overflow"])),
        **{k: float(np.mean(v)) for k, v in out["reward_terms"].items()},
    }
    return stats, rates


def loss_stats(out: dict[str, Any]) -> dict[str, float]:
    """The chunk's mean losses over its learning iterations, as ``loss/<name>``."""
    learn = np.asarray(out["learning"])
    if not out["losses"] or not learn.any():
        return {}
    return {f"loss/{k}": float(np.mean(np.asarray(v)[learn]))
            for k, v in out["losses"].items() if k != "nonfinite"}


def summary_line(stats: dict[str, Any], rates: dict[str, Any]) -> str:
    """The periodic progress line of a chunk."""
    def pct(x):
        return "  -  " if x is None else f"{x:5.2f}"

    uav = f" (UAV {pct(rates['uav_collision'])})" if "uav_collision" in rates else ""
    return (f"ep {stats['episodes']:6d} | steps {stats['env_steps']:9d} | "
            f"{stats['env_steps_per_s']:8.0f} sps | {stats['updates_per_s']:6.0f} upd/s | "
            f"ma-reward {stats['ma_reward']:8.2f} | success {pct(rates['success'])} "
            f"collision {pct(rates['collision'])}{uav} out {pct(rates['out_of_range'])}")


class PolicySelection:
    """Policy selection (``train.select_every``): the deterministic policy flies the
    validation trials (``select_trials`` of them, default ``eval_trials``; seed
    ``select_seed``) every few chunks and at the end; the best one by
    (SR, −weighted ASS) is kept in ``best_policy.msgpack`` and is what the evaluation
    flies. With ``train.select_target`` the target actor (the actor's Polyak average, a
    steadier policy) flies the same trials as a candidate of its own. A candidate's key
    is (score, chunk, rank): on a tie the later chunk wins, and in one chunk the online
    actor (rank 1) beats the target actor (rank 0)."""

    RANK = {"online": 1, "target": 0}

    def __init__(self, trainer: Trainer, run_dir: Path, run_eval: Any):
        self.trainer, self.run_dir, self.run_eval = trainer, run_dir, run_eval
        tc = trainer.config.train
        self.trials, self.seed = tc.select_trials or tc.eval_trials, tc.select_seed
        # select_trials / eval_trials sets of eval_trials trials (seeds select_seed,
        # select_seed + 1, …), flown by the evaluation's compiled rollout
        self.sets = self.trials // tc.eval_trials
        self.candidates = ("online", "target") if tc.select_target else ("online",)
        self.best = None  # the key of the saved policy
        self.validated = None  # the chunk validated last

    def resume(self, like: Any, chunk: int) -> None:
        """Takes up the policy saved before the checkpoint of ``chunk`` (one saved
        after it is removed: that chunk runs again)."""
        try:
            found = load_policy(self.run_dir, like)
        except ValueError as e:
            print(f"note: {e}; selecting afresh", file=sys.stderr)
            found = None
        if found is not None and found[1]["chunk"] <= chunk:
            self.best = (tuple(found[1]["score"]), found[1]["chunk"],
                         self.RANK[found[1].get("actor", "online")])
        elif found is not None:
            (self.run_dir / BEST_POLICY).unlink()

    def fly(self, params: Any) -> dict[str, Any]:
        """The validation metrics of one actor (over all ``self.sets`` sets)."""
        env, act = self.trainer.env, self.trainer.act
        if self.sets == 1:
            return evaluate_policy(env, act, params, self.trials, self.seed,
                                   run=self.run_eval)[0]
        per = self.trials // self.sets
        rolls = [rollout(env, act, params, per, self.seed + i, run=self.run_eval)
                 for i in range(self.sets)]
        return summarize(*(np.concatenate([r[k] for r in rolls])
                           for k in ("outcome", "steps", "distance")))

    def validate(self, chunk: int, episodes: int, env_steps: int,
                 actors: dict[str, Any]) -> dict[str, dict[str, Any]]:
        """Validation metrics of each actor (``{which: params}``); saves one whose key
        beats the best yet."""
        out = {}
        self.validated = chunk
        for which, params in actors.items():
            m = self.fly(params)
            ass = m["weighted_ass"]
            score = (m["sr"], -ass if ass is not None else -math.inf)
            key = (score, chunk, self.RANK[which])
            if self.best is None or key > self.best:
                self.best = key
                save_policy(self.run_dir, params, {
                    "chunk": chunk, "actor": which, "episodes": episodes,
                    "env_steps": env_steps, "score": list(score),
                    "validation_trials": self.trials, "validation_seed": self.seed,
                    "sr": m["sr"], "weighted_ass": ass})
            out[which] = m
        return out

    def validation_stats(self, chunk: int, episodes: int, env_steps: int,
                         actors: dict[str, Any]) -> dict[str, Any]:
        """:meth:`validate`, as the ``val/…`` entries of the chunk's metrics line."""
        val = self.validate(chunk, episodes, env_steps, actors)
        stats = {"val/sr": val["online"]["sr"],
                 "val/weighted_ass": val["online"]["weighted_ass"]}
        if "target" in val:
            stats["val/target_sr"] = val["target"]["sr"]
            stats["val/target_weighted_ass"] = val["target"]["weighted_ass"]
        stats["val/best_chunk"] = self.best[1]
        return stats

    def validation_line(self, stats: dict[str, Any]) -> str:
        """The progress line of a validation."""
        target = ("" if "val/target_sr" not in stats else
                  f", target actor {stats['val/target_sr']:.2f}")
        return (f"validation ({self.trials} trials): SR {stats['val/sr']:.2f}{target}; "
                f"best so far: chunk {self.best[1]}, SR {self.best[0][0]:.2f}")


def final_evaluation(trainer: Trainer, run_dir: Path, run_eval: Any,
                     selection: PolicySelection | None, final_actors: dict[str, Any],
                     chunk: int, episodes: int, env_steps: int, wall: float
                     ) -> dict[str, Any]:
    """Flies the selected policy (or the last) on the evaluation trials; writes
    ``eval.json`` and ``eval_trials.jsonl`` and returns the former's content."""
    cfg = trainer.config
    tc = cfg.train
    last, last_roll = evaluate_policy(trainer.env, trainer.act, final_actors["online"],
                                      tc.eval_trials, tc.eval_seed, run=run_eval)
    selected = None
    if selection is not None:
        if selection.best is None or selection.validated != chunk:
            selection.validate(chunk, episodes, env_steps, final_actors)  # last competes
        params, selected = load_policy(
            run_dir, jax.eval_shape(lambda: final_actors["online"]))
    if selected is None or (selected["chunk"] == chunk
                            and selected.get("actor", "online") == "online"):
        metrics, roll = dict(last), last_roll
    else:
        metrics, roll = evaluate_policy(trainer.env, trainer.act, params,
                                        tc.eval_trials, tc.eval_seed, run=run_eval)
    metrics["policy"] = ("last" if selected is None else
                         {"chunk": selected["chunk"],
                          "actor": selected.get("actor", "online"),
                          "episodes": selected["episodes"],
                          "env_steps": selected["env_steps"],
                          "validation_sr": selected["sr"],
                          "validation_weighted_ass": selected["weighted_ass"]})
    metrics["last_policy"] = {k: last[k] for k in LAST_POLICY_KEYS + MULTI_KEYS
                              if k in last}
    metrics.update({"episodes": episodes, "env_steps": env_steps, "train_wall_s": wall,
                    "algo": cfg.agent.algo, "scene": cfg.scene, "obs": cfg.env.obs,
                    "avoidance": cfg.avoidance})
    write_atomic(run_dir / EVAL_FILE, json.dumps(metrics, indent=2))
    ids = {"model": model_label(cfg.agent.algo, cfg.env.obs, cfg.avoidance),
           "algo": cfg.agent.algo, "scene": scene_name(cfg), "obs": cfg.env.obs,
           "avoidance": cfg.avoidance, "run_seed": tc.seed, "eval_seed": tc.eval_seed,
           "policy": "last" if selected is None else "selected",
           "policy_chunk": chunk if selected is None else selected["chunk"],
           "policy_actor": ("online" if selected is None
                            else selected.get("actor", "online"))}
    write_atomic(run_dir / EVAL_TRIALS_FILE, jsonl(trial_records(roll, ids)))
    ass = metrics["weighted_ass"]
    which = ("the last policy" if selected is None else
             f"the {selected.get('actor', 'online')} actor of chunk "
             f"{selected['chunk']} (best validation SR "
             f"{selected['sr']:.2f}; the last policy's SR here: {last['sr']:.2f})")
    print(f"evaluation of {which}:")
    print(f"evaluation ({metrics['trials']} trials): SR {metrics['sr']:.2f}, "
          f"weighted ASS {'-' if ass is None else f'{ass:.1f}'}, mean steps "
          f"{metrics['mean_steps']:.1f}, collision {metrics['collision_rate']:.2f}"
          f"{uav_part(metrics)}, out of range {metrics['out_of_range_rate']:.2f}, "
          f"time-out {metrics['timeout_rate']:.2f}")
    return metrics



def _write_digest(ts: Any, path: Path) -> None:
    digest = distributed.local_digest((ts.agent.actor_params, ts.agent.critic_params))
    if jax.process_count() > 1:
        path = path.with_name(f"{path.name}.{jax.process_index()}")
    write_atomic(path, digest + "\n")
    print(f"parameters (process {jax.process_index()}): sha256 {digest}")


def train_run(trainer: Trainer, run_dir: Path, *, resume: bool = False,
              progress: bool = True, params_digest: Path | None = None) -> int:
    """Runs (or resumes) ``trainer``'s training into ``run_dir``; returns the exit code
    (:data:`EXIT_OK`, or :data:`EXIT_DIVERGED` on a non-finite loss, the last good
    checkpoint kept). ``config.yaml`` is the caller's to write (before)."""
    tc = trainer.config.train
    primary = distributed.is_primary()
    sharded = trainer.shardings is not None
    ckpt = distributed.make_checkpointer(run_dir / CHECKPOINT_DIR)
    ts = jax.jit(trainer.init)(jax.random.key(tc.seed))
    meta = {"chunk": 0, "episodes": 0, "ma_reward": None, "wall_s": 0.0}
    if resume:
        restored = distributed.restore_checkpoint(ckpt, ts, trainer.shardings)
        if restored is None:
            print(f"note: no checkpoint in {run_dir}; starting from scratch",
                  file=sys.stderr)
        else:
            ts, meta = restored
            if primary:
                print(f"resumed from chunk {meta['chunk']} ({meta['episodes']} "
                      f"episodes, {int(ts.env_steps)} env steps)")
        if primary:
            truncate_logs(run_dir, meta["chunk"])
    if primary:
        dev = jax.devices()[0]
        where = (f" × {trainer.num_devices}, sharded over {trainer.num_devices} devices"
                 f" in {jax.process_count()} process(es)" if sharded else "")
        print(f"device: {dev.platform} ({dev.device_kind}){where}; run dir: {run_dir}")

    run_eval = make_rollout(trainer.env, trainer.act, tc.eval_trials) if primary else None
    selection = PolicySelection(trainer, run_dir, run_eval) if tc.select_every else None
    if selection is not None and primary and resume:
        selection.resume(jax.eval_shape(lambda: ts.agent.actor_params), meta["chunk"])

    def host_actor(which):
        params = ts.agent.actor_params if which == "online" else ts.agent.actor_target
        return distributed.to_host(params) if sharded else params

    def save(chunk, wall):
        distributed.save_checkpoint(ckpt, chunk, ts, {
            "chunk": chunk, "episodes": counters["episodes"], "ma_reward": counters["ma"],
            "wall_s": wall}, sharded)

    logs = RunLogs(run_dir, primary, episode_fields(trainer.config))
    counters = {"chunk": meta["chunk"], "episodes": meta["episodes"],
                "ma": meta["ma_reward"]}
    wall0 = time.perf_counter() - meta["wall_s"]
    bar = tqdm(total=tc.total_episodes, initial=min(counters["episodes"],
                                                    tc.total_episodes),
               unit="ep", disable=not (progress and primary), dynamic_ncols=True,
               file=sys.stdout)
    last_saved = counters["chunk"]
    try:
        while counters["episodes"] < tc.total_episodes and not (
                tc.max_env_steps and int(ts.env_steps) >= tc.max_env_steps):
            t0 = time.perf_counter()
            steps_before = int(ts.env_steps)
            new_ts, out = trainer.chunk(ts)
            out = distributed.to_host(out)  # all envs' statistics, in every process
            dt = time.perf_counter() - t0
            counters["chunk"] += 1
            chunk = counters["chunk"]
            if out["losses"] and bool(np.any(out["losses"]["nonfinite"])):
                bar.close()
                print(f"error: training diverged: non-finite loss in chunk {chunk} "
                      f"(env step {int(new_ts.env_steps)}); the last good checkpoint "
                      f"(chunk {last_saved}) is kept in {ckpt.directory}",
                      file=sys.stderr)
                return EXIT_DIVERGED
            ts = new_ts
            stats, rates = chunk_stats(out, counters, trainer.config, logs, steps_before,
                                       int(ts.env_steps), dt,
                                       time.perf_counter() - wall0)
            if (selection is not None and chunk % tc.select_every == 0
                    and int(ts.env_steps) >= tc.select_from
                    and bool(np.any(out["learning"]))):
                # with several processes, host_actor is a collective
                actors = {w: host_actor(w) for w in selection.candidates}
                if primary:
                    stats.update(selection.validation_stats(
                        chunk, counters["episodes"], int(ts.env_steps), actors))
            stats.update(loss_stats(out))
            logs.chunk(stats)
            bar.update(min(counters["episodes"], tc.total_episodes) - bar.n)
            if primary:
                bar.write(summary_line(stats, rates))
                if "val/sr" in stats:
                    bar.write(selection.validation_line(stats))
            if chunk % tc.checkpoint_every == 0:
                save(chunk, stats["wall_s"])
                last_saved = chunk
        if last_saved != counters["chunk"]:
            save(counters["chunk"], time.perf_counter() - wall0)
        bar.close()
        wall = time.perf_counter() - wall0
        # The evaluation runs in process 0 on one device, from a host copy (gathered by
        # every process: with several it is a collective).
        candidates = selection.candidates if selection is not None else ("online",)
        final_actors = {w: host_actor(w) for w in candidates}
        if params_digest is not None:
            _write_digest(ts, params_digest)
        if not primary:
            return EXIT_OK
        print(f"trained {counters['episodes']} episodes, {int(ts.env_steps)} env steps "
              f"in {wall:.0f} s")
        final_evaluation(trainer, run_dir, run_eval, selection, final_actors,
                         counters["chunk"], counters["episodes"], int(ts.env_steps),
                         wall)
    finally:
        bar.close()
        logs.close()
        if ckpt is not None:
            ckpt.close()
    return EXIT_OK


def start(cfg: RunConfig, run_dir: Path, *, progress: bool = True,
          params_digest: Path | None = None) -> int:
    """A new run of ``cfg`` in ``run_dir``: finds (or pre-trains) a depth run's encoder
    and copies it into the run dir, writes ``config.yaml``, then trains
    (:func:`train_run`). Returns the exit code."""
    primary = distributed.is_primary()
    cfg = prepare_encoder(cfg, run_dir if primary else None)
    if primary:
        write_config(run_dir, cfg)
    return train_run(make_trainer(cfg), run_dir, progress=progress,
                     params_digest=params_digest)


def resume(run_dir: Path, *, total_episodes: int | None = None, progress: bool = True,
           params_digest: Path | None = None) -> int:
    """Continues the run in ``run_dir`` from its last checkpoint (its own
    ``config.yaml``, loaded by :func:`~uavjax.pipeline.runs.load_run`;
    ``total_episodes`` raises the goal). Returns the exit code."""
    changes = ({"train": {"total_episodes": total_episodes}}
               if total_episodes is not None else None)
    run = load_run(run_dir, policy=None, changes=changes)
    return train_run(make_trainer(run.config, env=run.env), run_dir, resume=True,
                     progress=progress, params_digest=params_digest)
