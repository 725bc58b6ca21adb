"""``python -m uavjax.train``: train DDPG or TD3 over parallel envs (SPEC §7, §11).

With no flags: urban scene, TD3, sensors observation, 64 envs, 1500 episodes. The run dir
receives ``config.yaml`` (everything the run was made of), ``metrics.jsonl`` (one line
per chunk), ``episodes.csv`` (one line per finished episode, with the ma-reward),
``checkpoints/`` (orbax), and after training ``eval.json`` (the final evaluation).

``--resume`` continues a killed run from its last checkpoint; the logs are cut back to
that checkpoint so no line is duplicated and none before it is lost.

Overrides: any config field as ``section.key=value`` after the flags, e.g.
``python -m uavjax.train train.updates_per_iter=4 agent.batch_size=128
env.rewards.kind=progress``.

Devices and hosts: the envs, the replay buffer and every batch are sharded over all
devices (``train.devices``, see :mod:`uavjax.sharding`); ``--distributed`` starts one of
several processes through ``jax.distributed`` (:mod:`uavjax.distributed`), e.g.
``--distributed --coordinator 10.0.0.1:1234 --num-processes 2 --process-id 0`` (or the
environment variables ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES``,
``JAX_PROCESS_ID``); process 0 writes the run directory.
"""

from __future__ import annotations

import argparse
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
import yaml

from uavjax.config import ConfigError

EPISODE_FIELDS = ("episode", "chunk", "env_steps", "return", "ma_reward", "length",
                  "outcome")
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block) and exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m uavjax.train", description=__doc__.split("\n\n")[0],
        epilog="Overrides: section.key=value (sections: train, agent, env).")
    p.add_argument("--num-envs", type=int, help="envs stepped together (default 64)")
    p.add_argument("--scene", default="urban", help="urban | rural | forest | YAML path")
    p.add_argument("--algo", default="td3", choices=("td3", "ddpg"))
    p.add_argument("--obs", default=None, choices=("sensors", "depth"),
                   help="observation mode (default sensors)")
    p.add_argument("--avoidance", default="none",
                   help="avoidance flag source: none | expert | classifier:PATH (a "
                   "classifier from python -m uavjax.classifier train: DDPG-H / TD3-H)")
    p.add_argument("--config", type=Path, help="YAML with train/agent/env sections")
    p.add_argument("--seed", type=int, help="PRNG seed (default 0)")
    p.add_argument("--total-episodes", type=int,
                   help="finished episodes across envs (default 1500)")
    p.add_argument("--run-dir", type=Path, help="default runs/<scene>-<algo>-<obs>-s<seed>")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --run-dir from its last checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--encoder", type=Path, metavar="DIR",
                   help="depth mode: a saved encoder to use (default: the cached one "
                        "for the scene, pre-trained on first use); the run dir keeps "
                        "a copy")
    p.add_argument("--distributed", action="store_true",
                   help="one of several processes (jax.distributed.initialize)")
    p.add_argument("--coordinator", metavar="HOST:PORT",
                   help="process 0's address (default $JAX_COORDINATOR_ADDRESS)")
    p.add_argument("--num-processes", type=int,
                   help="number of processes (default $JAX_NUM_PROCESSES)")
    p.add_argument("--process-id", type=int,
                   help="this process's index (default $JAX_PROCESS_ID)")
    p.add_argument("--params-digest", type=Path, metavar="FILE",
                   help="write a SHA-256 of this process's final parameters to FILE "
                        "(FILE.<process> with several processes)")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    return p


def _fail(msg: str, code: int = EXIT_BAD_INPUT) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return code


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _truncate_logs(run_dir: Path, chunk: int) -> None:
    """Keeps only log lines of chunks ≤ ``chunk`` (those the checkpoint has seen)."""
    metrics = run_dir / "metrics.jsonl"
    if metrics.exists():
        keep = []
        for line in metrics.read_text().splitlines():
            try:
                if json.loads(line)["chunk"] <= chunk:
                    keep.append(line)
            except (json.JSONDecodeError, KeyError):
                break  # a torn last line from a kill mid-write
        _write_atomic(metrics, "".join(x + "\n" for x in keep))
    episodes = run_dir / "episodes.csv"
    if episodes.exists():
        rows = episodes.read_text().splitlines()
        keep = rows[:1]
        for line in rows[1:]:
            parts = line.split(",")
            if len(parts) != len(EPISODE_FIELDS):
                break
            if int(parts[1]) <= chunk:
                keep.append(line)
        _write_atomic(episodes, "".join(x + "\n" for x in keep))


def _summary(stats: dict[str, Any], out: dict[str, Any]) -> str:
    def pct(x):
        return "  -  " if x is None else f"{x:5.2f}"

    return (f"ep {stats['episodes']:6d} | steps {stats['env_steps']:9d} | "
            f"{stats['env_steps_per_s']:8.0f} sps | {stats['updates_per_s']:6.0f} upd/s | "
            f"ma-reward {stats['ma_reward']:8.2f} | success {pct(out['success'])} "
            f"collision {pct(out['collision'])} out {pct(out['out_of_range'])}")


def train(cfg, run_dir: Path, *, resume: bool = False, progress: bool = True,
          params_digest: Path | None = None) -> int:
    """Runs (or resumes) training into ``run_dir``; returns a process exit code.

    With several processes every process runs this same loop on the same gathered
    statistics; only process 0 writes ``run_dir`` and prints the progress.
    """
    from tqdm import tqdm

    from uavjax import distributed
    from uavjax.checkpoint import BEST_POLICY, load_policy, save_policy
    from uavjax.evaluation import OUTCOMES, evaluate_policy, make_rollout
    from uavjax.training import config_to_yaml_dict, make_trainer

    tc = cfg.train
    primary = distributed.is_primary()
    trainer = make_trainer(cfg)
    sharded = trainer.shardings is not None
    ckpt = distributed.make_checkpointer(run_dir / "checkpoints")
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
            _truncate_logs(run_dir, meta["chunk"])
    elif primary:
        if cfg.env.obs == "depth":
            cfg = bundle_encoder(cfg, run_dir)
        _write_atomic(run_dir / "config.yaml",
                      yaml.safe_dump(config_to_yaml_dict(cfg), sort_keys=False))
    if primary:
        dev = jax.devices()[0]
        where = (f" × {trainer.num_devices}, sharded over {trainer.num_devices} devices"
                 f" in {jax.process_count()} process(es)" if sharded else "")
        print(f"device: {dev.platform} ({dev.device_kind}){where}; run dir: {run_dir}")

    def save(step, meta):
        distributed.save_checkpoint(ckpt, step, ts, meta, sharded)

    # Policy selection (train.select_every): the deterministic policy flies the
    # validation trials (select_seed) every few chunks and at the end; the best one by
    # (SR, −weighted ASS) is kept in best_policy.msgpack and is what the evaluation flies.
    # With train.select_target the target actor (the actor's Polyak average, a steadier
    # policy) flies the same trials as a candidate of its own. A candidate's key is
    # (score, chunk, rank): on a tie the later chunk wins, and in one chunk the online
    # actor (rank 1) beats the target actor (rank 0).
    run_eval = make_rollout(trainer.env, trainer.act, tc.eval_trials) if primary else None
    rank = {"online": 1, "target": 0}
    candidates = ("online", "target") if tc.select_target else ("online",)
    best = None  # the key of the saved policy
    if tc.select_every and primary and resume:
        like = jax.eval_shape(lambda: ts.agent.actor_params)
        try:
            found = load_policy(run_dir, like)
        except ValueError as e:
            print(f"note: {e}; selecting afresh", file=sys.stderr)
            found = None
        if found is not None and found[1]["chunk"] <= meta["chunk"]:
            best = (tuple(found[1]["score"]), found[1]["chunk"],
                    rank[found[1].get("actor", "online")])
        elif found is not None:  # saved after the checkpoint: that chunk is run again
            (run_dir / BEST_POLICY).unlink()

    def host_actor(which="online"):
        params = (ts.agent.actor_params if which == "online" else ts.agent.actor_target)
        return distributed.to_host(params) if sharded else params

    def validate(chunk, episodes, actors):
        """Validation metrics of each actor of ``actors`` (``{which: params}``); saves
        one whose key beats the best yet. Returns ``{which: metrics}``."""
        nonlocal best
        out = {}
        for which, params in actors.items():
            m, _ = evaluate_policy(trainer.env, trainer.act, params, tc.eval_trials,
                                   tc.select_seed, run=run_eval)
            ass = m["weighted_ass"]
            score = (m["sr"], -ass if ass is not None else -math.inf)
            key = (score, chunk, rank[which])
            if best is None or key > best:
                best = key
                save_policy(run_dir, params, {
                    "chunk": chunk, "actor": which, "episodes": episodes,
                    "env_steps": int(ts.env_steps), "score": list(score),
                    "validation_trials": tc.eval_trials,
                    "validation_seed": tc.select_seed, "sr": m["sr"],
                    "weighted_ass": ass})
            out[which] = m
        return out

    episodes_path = run_dir / "episodes.csv"
    new_file = not episodes_path.exists() or episodes_path.stat().st_size == 0
    # Process 0 writes the logs; the other processes write theirs nowhere.
    ep_file = episodes_path.open("a", newline="") if primary else open(os.devnull, "w")
    ep_writer = csv.writer(ep_file)
    if new_file and primary:
        ep_writer.writerow(EPISODE_FIELDS)
    metrics_file = (run_dir / "metrics.jsonl").open("a") if primary else open(
        os.devnull, "w")

    chunk, episodes, ma = meta["chunk"], meta["episodes"], meta["ma_reward"]
    wall0 = time.perf_counter() - meta["wall_s"]
    bar = tqdm(total=tc.total_episodes, initial=min(episodes, tc.total_episodes),
               unit="ep", disable=not (progress and primary), dynamic_ncols=True,
               file=sys.stdout)
    last_saved = chunk
    code = 0
    try:
        while episodes < tc.total_episodes and not (
                tc.max_env_steps and int(ts.env_steps) >= tc.max_env_steps):
            t0 = time.perf_counter()
            steps_before = int(ts.env_steps)
            new_ts, out = trainer.chunk(ts)
            out = distributed.to_host(out)  # all envs' statistics, in every process
            dt = time.perf_counter() - t0
            chunk += 1
            losses = out["losses"]
            if losses and bool(np.any(losses["nonfinite"])):
                bar.close()
                print(f"error: training diverged: non-finite loss in chunk {chunk} "
                      f"(env step {int(new_ts.env_steps)}); the last good checkpoint "
                      f"(chunk {last_saved}) is kept in {ckpt.directory}",
                      file=sys.stderr)
                return EXIT_DIVERGED
            ts = new_ts
            counts = dict.fromkeys(OUTCOMES, 0)
            chunk_eps = 0
            env_steps_now = int(ts.env_steps)
            n = tc.num_envs
            for it in range(tc.chunk_iters):
                for i in np.flatnonzero(out["finished"][it]):
                    ret = float(out["episode_return"][it, i])
                    ma = ret if ma is None else (1 - tc.ma_alpha) * ma + tc.ma_alpha * ret
                    if out["arrived"][it, i]:
                        kind = "success"
                    elif out["collided"][it, i]:
                        kind = "collision"
                    elif out["out_of_range"][it, i]:
                        kind = "out_of_range"
                    else:
                        kind = "timeout"
                    counts[kind] += 1
                    episodes += 1
                    chunk_eps += 1
                    ep_writer.writerow([episodes, chunk,
                                        steps_before + (it + 1) * n, f"{ret:.4f}",
                                        f"{ma:.4f}", int(out["episode_steps"][it, i]),
                                        kind])
            updates = int(np.sum(out["learning"])) * tc.updates_per_iter
            rates = {k: (v / chunk_eps if chunk_eps else None) for k, v in counts.items()}
            stats = {
                "chunk": chunk, "episodes": episodes, "env_steps": env_steps_now,
                "wall_s": time.perf_counter() - wall0,
                "env_steps_per_s": (env_steps_now - steps_before) / dt,
                "updates_per_s": updates / dt,
                "ma_reward": ma if ma is not None else float("nan"),
                "chunk_episodes": chunk_eps,
                **{f"rate/{k}": v for k, v in rates.items()},
                "avoiding": float(np.mean(out["avoiding"])),
                "nonfinite_actions": int(np.sum(out["nonfinite_action"])),
                "broadphase_overflows": int(np.sum(out["broadphase_overflow"])),
                **{k: float(np.mean(v)) for k, v in out["reward_terms"].items()},
            }
            if (tc.select_every and chunk % tc.select_every == 0
                    and bool(np.any(out["learning"]))):
                # with several processes, host_actor is a collective
                actors = {w: host_actor(w) for w in candidates}
                if primary:
                    val = validate(chunk, episodes, actors)
                    stats["val/sr"] = val["online"]["sr"]
                    stats["val/weighted_ass"] = val["online"]["weighted_ass"]
                    if "target" in val:
                        stats["val/target_sr"] = val["target"]["sr"]
                        stats["val/target_weighted_ass"] = val["target"]["weighted_ass"]
                    stats["val/best_chunk"] = best[1]
            if losses:
                learn = np.asarray(out["learning"])
                for k, v in losses.items():
                    if k != "nonfinite" and learn.any():
                        stats[f"loss/{k}"] = float(np.mean(np.asarray(v)[learn]))
            clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                     for k, v in stats.items()}
            metrics_file.write(json.dumps(clean) + "\n")
            metrics_file.flush()
            ep_file.flush()
            bar.update(min(episodes, tc.total_episodes) - bar.n)
            if primary:
                bar.write(_summary(stats, rates))
                if "val/sr" in stats:
                    target = ("" if "val/target_sr" not in stats else
                              f", target actor {stats['val/target_sr']:.2f}")
                    bar.write(f"validation ({tc.eval_trials} trials): SR "
                              f"{stats['val/sr']:.2f}{target}; best so far: chunk "
                              f"{best[1]}, SR {best[0][0]:.2f}")
            if chunk % tc.checkpoint_every == 0:
                save(chunk, {"chunk": chunk, "episodes": episodes, "ma_reward": ma,
                             "wall_s": stats["wall_s"]})
                last_saved = chunk
        if last_saved != chunk:
            save(chunk, {"chunk": chunk, "episodes": episodes, "ma_reward": ma,
                         "wall_s": time.perf_counter() - wall0})
        bar.close()
        wall = time.perf_counter() - wall0
        # The evaluation runs in process 0 on one device, from a host copy (gathered by
        # every process: with several it is a collective).
        final_actors = {w: host_actor(w) for w in candidates}
        actor_params = final_actors["online"]
        if params_digest is not None:
            digest = distributed.local_digest(
                (ts.agent.actor_params, ts.agent.critic_params))
            path = (params_digest if jax.process_count() == 1 else
                    params_digest.with_name(f"{params_digest.name}."
                                            f"{jax.process_index()}"))
            _write_atomic(path, digest + "\n")
            print(f"parameters (process {jax.process_index()}): sha256 {digest}")
        if not primary:
            return code
        print(f"trained {episodes} episodes, {int(ts.env_steps)} env steps in "
              f"{wall:.0f} s")
        last, _ = evaluate_policy(trainer.env, trainer.act, actor_params,
                                  tc.eval_trials, tc.eval_seed, run=run_eval)
        selected = None
        if tc.select_every:
            if best is None or best[1] != chunk:
                validate(chunk, episodes, final_actors)  # the last policy competes too
            params, selected = load_policy(run_dir, jax.eval_shape(lambda: actor_params))
        if selected is None or (selected["chunk"] == chunk
                                and selected.get("actor", "online") == "online"):
            metrics = dict(last)
        else:
            metrics, _ = evaluate_policy(trainer.env, trainer.act, params,
                                         tc.eval_trials, tc.eval_seed, run=run_eval)
        metrics["policy"] = ("last" if selected is None else
                             {"chunk": selected["chunk"],
                              "actor": selected.get("actor", "online"),
                              "episodes": selected["episodes"],
                              "env_steps": selected["env_steps"],
                              "validation_sr": selected["sr"],
                              "validation_weighted_ass": selected["weighted_ass"]})
        metrics["last_policy"] = {k: last[k] for k in (
            "sr", "weighted_ass", "mean_steps", "collision_rate", "out_of_range_rate",
            "timeout_rate")}
        metrics.update({"episodes": episodes, "env_steps": int(ts.env_steps),
                        "train_wall_s": wall, "algo": cfg.agent.algo,
                        "scene": cfg.scene, "obs": cfg.env.obs,
                        "avoidance": cfg.avoidance})
        _write_atomic(run_dir / "eval.json", json.dumps(metrics, indent=2))
        ass = metrics["weighted_ass"]
        which = ("the last policy" if selected is None else
                 f"the {selected.get('actor', 'online')} actor of chunk "
                 f"{selected['chunk']} (best validation SR "
                 f"{selected['sr']:.2f}; the last policy's SR here: {last['sr']:.2f})")
        print(f"evaluation of {which}:")
        print(f"evaluation ({metrics['trials']} trials): SR {metrics['sr']:.2f}, "
              f"weighted ASS {'-' if ass is None else f'{ass:.1f}'}, mean steps "
              f"{metrics['mean_steps']:.1f}, collision {metrics['collision_rate']:.2f}, "
              f"out of range {metrics['out_of_range_rate']:.2f}, time-out "
              f"{metrics['timeout_rate']:.2f}")
    finally:
        bar.close()
        ep_file.close()
        metrics_file.close()
        if ckpt is not None:
            ckpt.close()
    return code


def bundle_encoder(cfg, run_dir: Path):
    """Copies the run's depth encoder into ``run_dir/encoder`` and points the config at it.

    The encoder is found (or pre-trained) as training would, so ``config.yaml`` names the
    exact encoder the run used, and ``--resume`` and ``uavjax.evaluate`` load that copy
    even if the cache changes or is deleted.
    """
    import dataclasses
    import shutil

    from uavjax.encoder import resolve_encoder

    src = resolve_encoder(cfg.env, cfg.encoder)
    dst = (run_dir / "encoder").resolve()
    if src.resolve() != dst:
        tmp = dst.with_name("encoder.partial")
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(src, tmp)
        os.replace(tmp, dst)
    return dataclasses.replace(cfg, encoder=dataclasses.replace(cfg.encoder, path=str(dst)))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_intermixed_args(argv)
    from uavjax import distributed, sharding
    from uavjax.training import run_config, run_config_from_dict

    if args.distributed:  # before anything touches a device
        try:
            distributed.initialize(args.coordinator, args.num_processes, args.process_id)
        except (ValueError, TypeError, RuntimeError) as e:
            return _fail(f"--distributed: {str(e).splitlines()[0]}")
    elif args.coordinator or args.num_processes is not None or (
            args.process_id is not None):
        return _fail("--coordinator, --num-processes and --process-id need --distributed")
    primary = distributed.is_primary() if args.distributed else True
    code = 0
    try:
        if args.num_envs is not None and args.num_envs < 1:
            raise ConfigError(f"--num-envs: must be >= 1, got {args.num_envs}")
        if args.total_episodes is not None and args.total_episodes < 1:
            raise ConfigError(f"--total-episodes: must be >= 1, got {args.total_episodes}")
        if (args.avoidance not in ("none", "expert")
                and not args.avoidance.startswith("classifier:")):
            raise ConfigError(f"--avoidance: {args.avoidance!r} is not one of none, "
                              "expert, classifier:PATH")
        if args.resume:
            if args.run_dir is None:
                raise ConfigError("--resume needs --run-dir")
            saved = args.run_dir / "config.yaml"
            if not saved.is_file():
                raise ConfigError(f"--resume: no config.yaml in {args.run_dir}")
            data = yaml.safe_load(saved.read_text())
            if args.total_episodes is not None:
                data["train"]["total_episodes"] = args.total_episodes
            cfg = run_config_from_dict(data)
            run_dir = args.run_dir
        else:
            overrides = list(args.overrides)
            if args.encoder is not None:
                if not (args.encoder / "encoder.json").is_file():
                    raise ConfigError(f"--encoder: {args.encoder} is not a saved encoder "
                                      "(no encoder.json; see python -m "
                                      "uavjax.pretrain_encoder --out DIR)")
                overrides.append(f"encoder.path={args.encoder.resolve()}")
            cfg = run_config(scene=args.scene, algo=args.algo, obs=args.obs,
                             avoidance=args.avoidance, config=args.config,
                             overrides=overrides, num_envs=args.num_envs,
                             seed=args.seed, total_episodes=args.total_episodes)
            if args.encoder is not None and cfg.env.obs != "depth":
                raise ConfigError("--encoder: only for --obs depth")
            run_dir = args.run_dir or Path("runs") / (
                f"{Path(args.scene).stem}-{cfg.agent.algo}-{cfg.env.obs}-"
                f"s{cfg.train.seed}")
            if primary and run_dir.exists() and any(run_dir.iterdir()):
                raise ConfigError(f"--run-dir: {run_dir} already holds a run; pass "
                                  "--resume to continue it or choose another --run-dir")
        devices = sharding.resolve_devices(cfg.train.devices)
        sharding.check_divisible(cfg.train.num_envs, cfg.agent.batch_size,
                                 cfg.train.buffer_capacity, len(devices))
        if primary:
            run_dir.mkdir(parents=True, exist_ok=True)
    except ConfigError as e:
        code = _fail(str(e))
    if args.distributed and jax.process_count() > 1:  # all stop if any failed
        from jax.experimental import multihost_utils

        codes = multihost_utils.process_allgather(np.int32(code))
        if int(np.max(codes)) and not code:
            code = _fail("another process failed to start", int(np.max(codes)))
    if code:
        return code
    try:
        return train(cfg, run_dir, resume=args.resume, progress=not args.no_progress,
                     params_digest=args.params_digest)
    except KeyboardInterrupt:
        print(f"\ninterrupted; resume with: python -m uavjax.train --resume --run-dir "
              f"{run_dir}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
