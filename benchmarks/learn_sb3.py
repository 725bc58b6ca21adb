"""stable-baselines3's TD3 on the gymnasium vector adapter, as a ``bench_learn.py``
contender (issue 28): the same task, hyper-parameters, validations and evaluation as
``python -m uavjax.train`` with the same config, in a run directory bench_learn reads.

The run's config is built as ``uavjax.train`` builds it (``configs/train.yaml`` +
``configs/td3.yaml`` + the scene preset, then ``--config`` and ``KEY=VALUE`` overrides),
and SB3's ``TD3`` gets its numbers: ``train.num_envs`` envs of the adapter
(``uavjax.gym.sb3_vec_env``), ``train.updates_per_iter`` gradient steps per env step
of all envs, ``train.warmup_steps`` uniform random transitions, the replay capacity,
batch, γ, τ, policy delay, target noise and its clip, twin critics, the actor's and the
critics' widths (ReLU), ``agent.n_step`` (SB3's ``n_steps``), the actor's and the
critic's learning rates (a subclass gives SB3 its second rate) and uniform exploration
noise U(−c, c). Not carried over (the script stops with a message if the config asks):
critic layer norm, gradient clipping, DDPG.

Every ``train.select_every × train.chunk_iters`` iterations from ``train.select_from``
env steps on, and at the end, the online actor (and with ``train.select_target`` the
target actor) flies the validation trials (``train.select_trials`` trials, default
``train.eval_trials``, in sets of ``eval_trials`` from ``train.select_seed`` on) through
``uavjax.evaluation.make_rollout`` — the actor's weights copied into a JAX MLP, so the
trials are those a ``uavjax.train`` run of the same config flies —; the best by (SR, −weighted ASS) flies the evaluation trials
(``train.eval_seed``) at the end. ``metrics.jsonl`` gets a line per
``train.chunk_iters`` iterations (``val/sr``, ``val/target_sr`` on validations) and
``eval.json`` the evaluation, as a ``uavjax.train`` run dir has them. Training stops at
``train.max_env_steps`` (required: SB3 counts env steps, not episodes).

Usage (bench_learn runs it for the contender ``sb3_td3``)::

    python benchmarks/learn_sb3.py --config configs/fast_cpu.yaml --seed 0 \\
        --run-dir /tmp/sb3-s0 [--scene urban] [--obs sensors] [KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.bench_peers import sb3_td3  # noqa: E402
from uavjax import compile_cache  # noqa: E402
from uavjax.config import ConfigError  # noqa: E402
from uavjax.evaluation import (  # noqa: E402
    evaluate_policy,
    make_rollout,
    rollout,
    summarize,
)
from uavjax.training import run_config, run_env  # noqa: E402


def mlp_act(params, obs):
    """The SB3 TD3 actor (``Linear → ReLU … Linear → tanh``) in JAX; ``params`` a tuple
    of ``(W [out, in], b [out])`` as torch stores them."""
    x = obs
    for i, (w, b) in enumerate(params):
        x = x @ w.T + b
        x = jnp.tanh(x) if i == len(params) - 1 else jax.nn.relu(x)
    return x


def actor_params(actor) -> tuple:
    """The Linear layers of an SB3 TD3 actor (``actor.mu``) as JAX arrays."""
    import torch  # noqa: PLC0415

    layers = [m for m in actor.mu if isinstance(m, torch.nn.Linear)]
    return tuple((jnp.asarray(m.weight.detach().numpy()),
                  jnp.asarray(m.bias.detach().numpy())) for m in layers)


def check_supported(cfg) -> None:
    ac, tc = cfg.agent, cfg.train
    if ac.algo != "td3":
        raise ConfigError(f"agent.algo: learn_sb3 trains TD3, got {ac.algo!r}")
    if ac.critic_layer_norm:
        raise ConfigError("agent.critic_layer_norm: SB3's TD3 critics have no layer norm")
    if ac.max_grad_norm is not None:
        raise ConfigError("agent.max_grad_norm: SB3's TD3 does not clip gradients")
    if not tc.max_env_steps:
        raise ConfigError("train.max_env_steps: learn_sb3 needs an env-step budget (> 0)")
    if cfg.env.num_uavs != 1:
        raise ConfigError("env.num_uavs: the gymnasium adapter flies one UAV per env")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--config", type=Path, default=None, help="a run config (YAML)")
    p.add_argument("--scene", default="urban")
    p.add_argument("--obs", default="sensors", choices=("sensors", "depth"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--run-dir", type=Path, required=True)
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch intra-op threads (0: torch's default; it spin-waits on "
                   "a shared 2-core machine)")
    p.add_argument("--no-compile-cache", action="store_true",
                   help="no persistent compile cache (on by default, as uavjax.train)")
    p.add_argument("overrides", nargs="*", metavar="KEY=VALUE")
    args = p.parse_args(argv)
    if not args.no_compile_cache:
        compile_cache.enable()
    try:
        cfg = run_config(scene=args.scene, obs=args.obs, config=args.config,
                         overrides=args.overrides, seed=args.seed)
        check_supported(cfg)
    except ConfigError as e:
        raise SystemExit(f"learn_sb3: {e}") from None

    import torch  # noqa: PLC0415
    from stable_baselines3.common.callbacks import BaseCallback  # noqa: PLC0415

    import uavjax.gym as ugym  # noqa: PLC0415

    ac, tc = cfg.agent, cfg.train
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    run_dir = args.run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    env = run_env(cfg)
    venv = ugym.UAVVectorEnv(tc.num_envs, env=env)
    venv.reset(seed=args.seed)
    env_sb3 = ugym.sb3_vec_env(venv)
    env_sb3.seed(args.seed)

    model = sb3_td3(ac, tc, env_sb3, args.seed, n_steps=ac.n_step)
    run = make_rollout(env, mlp_act, tc.eval_trials)
    sets = (tc.select_trials or tc.eval_trials) // tc.eval_trials  # as uavjax.train

    def fly(params):
        rolls = [rollout(env, mlp_act, params, tc.eval_trials, tc.select_seed + i,
                         run=run) for i in range(sets)]
        return summarize(*(np.concatenate([r[k] for r in rolls])
                           for k in ("outcome", "steps", "distance")))
    chunk_steps = tc.chunk_iters * tc.num_envs
    metrics = open(run_dir / "metrics.jsonl", "w")

    class Log(BaseCallback):
        """A metrics line per chunk of env steps; validations as uavjax.train's."""

        def __init__(self):
            super().__init__()
            self.chunk, self.best, self.best_params = 0, None, None
            self.episodes = 0
            self.updates0, self.t_chunk = 0, time.perf_counter()

        def validate(self, stats: dict[str, Any]) -> None:
            actors = [("online", self.model.actor)]
            if tc.select_target:
                actors.append(("target", self.model.actor_target))
            for which, net in actors:
                params = actor_params(net)
                m = fly(params)
                ass = m["weighted_ass"]
                key = ((m["sr"], -ass if ass is not None else -math.inf), self.chunk,
                       1 if which == "online" else 0)
                if self.best is None or key > self.best:
                    self.best, self.best_params = key, params
                    self.best_meta = {"chunk": self.chunk, "actor": which,
                                      "env_steps": self.num_timesteps,
                                      "validation_sr": m["sr"]}
                stats["val/sr" if which == "online" else "val/target_sr"] = m["sr"]

        def _on_step(self) -> bool:
            self.episodes += int(np.sum(self.locals["dones"]))
            if self.num_timesteps < (self.chunk + 1) * chunk_steps:
                return True
            self.chunk += 1
            now = time.perf_counter()
            updates = self.model._n_updates  # TD3 counts critic updates
            stats = {"chunk": self.chunk, "episodes": self.episodes,
                     "env_steps": self.num_timesteps, "wall_s": now - t0,
                     "updates_per_s": (updates - self.updates0) / (now - self.t_chunk)}
            self.updates0 = updates
            if (tc.select_every and self.chunk % tc.select_every == 0
                    and self.num_timesteps > tc.warmup_steps
                    and self.num_timesteps >= tc.select_from):
                self.validate(stats)
            metrics.write(json.dumps(stats) + "\n")
            metrics.flush()
            self.t_chunk = time.perf_counter()
            return True

    log = Log()
    model.learn(total_timesteps=tc.max_env_steps, callback=log)
    stats = {"chunk": log.chunk + 1, "episodes": log.episodes,
             "env_steps": model.num_timesteps, "wall_s": time.perf_counter() - t0}
    log.chunk += 1
    log.validate(stats)  # the last policy competes
    metrics.write(json.dumps(stats) + "\n")
    metrics.close()
    m, _ = evaluate_policy(env, mlp_act, log.best_params, tc.eval_trials, tc.eval_seed,
                           run=run)
    out = {**m, "selected": log.best_meta, "env_steps": model.num_timesteps,
           "wall_s": time.perf_counter() - t0, "trainer": "stable-baselines3 TD3",
           "torch_threads": torch.get_num_threads()}
    (run_dir / "eval.json").write_text(json.dumps(out, indent=2))
    print(f"evaluation ({m['trials']} trials): SR {m['sr']:.2f} of the "
          f"{log.best_meta['actor']} actor of chunk {log.best_meta['chunk']}")
    return 0


if __name__ == "__main__":
    sys.stdout.reconfigure(line_buffering=True)
    raise SystemExit(main())
