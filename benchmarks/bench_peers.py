"""uavjax side by side with what a user would pick instead: a PyBullet env, and
stable-baselines3 TD3 on CPU PyTorch (issue 8). One run, one table, JSON beside it.

**Env steps/s** (urban scene, point mass, uniform random actions in [−1, 1]³, episodes
auto-reset), for the ``sensors`` and ``depth`` modes (depth: the raw 48 × 48 raster,
2304 rays a step; no encoder on either side):

* *PyBullet*: :class:`uavjax.pybullet_ref.PyBulletUAVEnv`, one UAV in a plain Python
  loop — ``rayTestBatch`` for the sensors, Bullet's broad phase and
  ``getClosestPoints`` for collision, NumPy for the point mass (one thread: Bullet's
  default, and what one process per env gets);
* *uavjax*: ``batch_env(make_env(...), N).step`` for N = 1, 64, 4096 (``--envs``),
  K steps per call in one jitted ``lax.scan`` (``bench_env.make_env_run``), after
  compilation and warm-up, each call ended by ``block_until_ready``;
* *uavjax via gymnasium*: :class:`uavjax.gym.UAVEnv` (1 env) and
  :class:`uavjax.gym.UAVVectorEnv` (N envs) stepped from a Python loop with NumPy
  actions — what stable-baselines3 and other CPU libraries see.

**Training** (urban, sensors, TD3, the defaults of ``configs/td3.yaml`` and
``configs/train.yaml``: 64 envs, 8 updates per iteration, batch 256, actor 4 × 256,
twin critics 256-256-256-128, lr 1e-3 actor / 1e-4 critic, γ 0.98, τ 0.02, policy delay
2, target noise 0.2 clipped 0.5, exploration U(−0.25, 0.25), 5000 warm-up steps of
uniform random actions, replay 200 000), both sides read from ``run_config``:

* *stable-baselines3*: ``TD3`` (two learning rates, uniform exploration noise) on the
  gymnasium vector adapter with 64 envs (``uavjax.gym.sb3_vec_env``),
  ``train_freq=1`` vector step, ``gradient_steps=8``: N transitions then U updates, as
  uavjax;
* *uavjax.train*: the trainer of ``python -m uavjax.train --num-envs 64``
  (``uavjax.training.make_trainer``, jitted chunks of ``chunk_iters`` iterations).

Both are evaluated every ``--eval-every`` env steps on the same ``--eval-trials``
fixed-seed trials with the deterministic policy (the library's batch of envs without
auto-reset, stepped from Python so that the torch policy can act); evaluation time is
not training time. Reported: env steps/s and updates/s of training, and the env steps
and wall time until SR ≥ ``--target-sr`` (0.5) — or "not reached in X min" when
``--max-minutes`` runs out first. uavjax's wall time includes its compilation (reported
too); the adapter's compilation is done before stable-baselines3 starts.

    python benchmarks/bench_peers.py --quick            # a few minutes, development
    python benchmarks/bench_peers.py --max-minutes 20   # the README table (CPU)
    python benchmarks/bench_peers.py --only uavjax      # GPU: no pybullet/torch/gymnasium
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402
from bench_env import make_env_run  # noqa: E402

from uavjax.env import make_env  # noqa: E402
from uavjax.evaluation import summarize  # noqa: E402
from uavjax.wrappers import batch_env  # noqa: E402

SCENE = "urban"
#: The issue's aims: uavjax at 4096 envs vs the PyBullet env (CPU), and training
#: throughput vs stable-baselines3.
AIM_ENV_RATIO = 100.0
AIM_TRAIN_RATIO = 20.0


def _have(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def _load() -> float:
    return os.getloadavg()[0]


def peer_versions() -> dict[str, str]:
    out = {}
    for dist in ("pybullet", "gymnasium", "stable-baselines3", "torch"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "absent"
    return out


# --------------------------------------------------------------------------- env steps
#
# Each contender is prepared (built, compiled, warmed up to steady state) as a
# ``Contender``: ``call(carry) -> carry`` runs ``steps`` env steps. All contenders of one
# mode are then timed in turns (``common.time_interleaved``), so a change in the load of
# this shared machine hits all of them alike and their ratios stay fair.


class Contender(dict):
    """A row of the table being prepared: ``call``, ``carry`` and the row's fields."""


def prepare_uavjax(mode: str, n: int, k: int, warmup_steps: int) -> Contender:
    """uavjax ``batch_env`` at ``n`` envs: K steps per jitted ``lax.scan`` call."""
    env = make_env(SCENE, obs=mode)
    benv = batch_env(env, n)
    state = jax.jit(benv.reset)(jax.random.key(0))
    run, compile_s = common.compile_timed(make_env_run(benv, n, k),
                                          (state, jax.random.key(1)))

    def call(carry):
        state, key, _, _ = run(carry)
        return state, key

    carry = (state, jax.random.key(1))
    for _ in range(max(1, math.ceil(warmup_steps / k))):
        carry = jax.block_until_ready(call(carry))
    return Contender(call=call, carry=carry, side="uavjax", mode=mode, num_envs=n,
                     steps_per_call=k, env_steps=n * k, compile_s=compile_s)


def prepare_gym(mode: str, n: int, steps: int) -> Contender:
    """uavjax through the gymnasium adapters, stepped from a Python loop."""
    import uavjax.gym as ugym  # noqa: PLC0415

    rng = np.random.default_rng(0)
    if n == 1:
        env = ugym.UAVEnv(SCENE, mode)
        env.reset(seed=0)

        def call(carry):
            for a in rng.uniform(-1, 1, (steps, 3)).astype(np.float32):
                _, _, term, trunc, _ = env.step(a)
                if term or trunc:
                    env.reset()
            return carry
    else:
        env = ugym.UAVVectorEnv(n, SCENE, mode)
        env.reset(seed=0)

        def call(carry):
            for a in rng.uniform(-1, 1, (steps, n, 3)).astype(np.float32):
                env.step(a)
            return carry

    t0 = time.perf_counter()
    call(None)  # compiles, and reaches steady state
    return Contender(call=call, carry=None, side="uavjax-gymnasium", mode=mode,
                     num_envs=n, steps_per_call=steps, env_steps=n * steps,
                     first_call_s=time.perf_counter() - t0)


def prepare_pybullet(mode: str, steps: int, threads: int) -> Contender:
    """The PyBullet reference env, one UAV, random actions, reset on episode end."""
    from uavjax.pybullet_ref import PyBulletUAVEnv  # noqa: PLC0415

    t0 = time.perf_counter()
    env = PyBulletUAVEnv(SCENE, obs=mode, num_threads=threads)
    load_s = time.perf_counter() - t0
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    row = Contender(side="pybullet", mode=mode, num_envs=1, steps_per_call=steps,
                    env_steps=steps, ray_threads=threads, scene_load_s=load_s,
                    episodes=0, bodies=env.num_bodies)

    def call(carry):
        for a in rng.uniform(-1, 1, (steps, 3)):
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                row["episodes"] += 1
                env.reset()
        return carry

    call(None)  # warm-up
    row.update(call=call, carry=None)
    return row


def time_contenders(contenders: list[Contender], repeats: int) -> list[dict[str, Any]]:
    """Times all ``contenders`` in turns; returns their table rows."""
    load0 = _load()
    timings, _ = common.time_interleaved([c["call"] for c in contenders],
                                         [c["carry"] for c in contenders], warmup=0,
                                         repeats=repeats)
    rows = []
    for c, t in zip(contenders, timings, strict=True):
        row = {k: v for k, v in c.items() if k not in ("call", "carry")}
        row.update(env_steps_per_s=c["env_steps"] / t.wall,
                   env_steps_per_s_best=c["env_steps"] / t.best, times=t,
                   load_1min=[load0, _load()])
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- training


def evaluate(env, predict, trials: int, seed: int) -> dict[str, Any]:
    """SR etc. of ``predict(obs [T, obs]) -> actions [T, 3]`` on ``trials`` fixed-seed
    trials: the protocol of ``uavjax.evaluation.rollout`` (first episode of each of
    ``trials`` envs without auto-reset), stepped from Python."""
    benv = batch_env(env, trials, auto_reset=False)
    fns = _EVAL_FNS.setdefault((id(env), trials), (
        env, jax.jit(benv.reset), jax.jit(lambda s, a: _eval_step(benv, s, a))))
    _, reset, step = fns
    state = reset(jax.random.key(seed))
    distance = np.asarray(state.info["init_distance"])
    obs = np.asarray(state.obs)
    alive = np.ones(trials, bool)
    outcome = np.full(trials, 3)
    n = np.zeros(trials, np.int64)
    for _ in range(env.config.max_steps):
        state, (obs_j, code_j, ends_j) = step(state, jnp.asarray(predict(obs),
                                                                 jnp.float32))
        obs, code, ends = jax.device_get((obs_j, code_j, ends_j))
        n += alive
        new = alive & ends
        outcome[new] = code[new]
        alive &= ~ends
        if not alive.any():
            break
    return summarize(outcome, n, distance)


_EVAL_FNS: dict[Any, Any] = {}


def _eval_step(benv, state, action):
    nxt = benv.step(state, action)
    m = nxt.metrics
    code = jnp.select([m["arrived"] > 0, m["collided"] > 0, m["out_of_range"] > 0,
                       nxt.truncated], [0, 1, 2, 3], -1)
    return nxt, (nxt.obs, code, nxt.done | nxt.truncated)


def train_uavjax(args, log) -> dict[str, Any]:
    """``python -m uavjax.train --num-envs 64``'s trainer, evaluated periodically."""
    from uavjax.training import make_trainer, run_config  # noqa: PLC0415

    cfg = run_config(scene=SCENE, algo="td3", obs="sensors", num_envs=args.train_envs,
                     seed=args.seed)
    tc = cfg.train
    t0 = time.perf_counter()
    trainer = make_trainer(cfg)
    ts = jax.block_until_ready(jax.jit(trainer.init)(jax.random.key(tc.seed)))
    build_s = time.perf_counter() - t0
    act = jax.jit(jax.vmap(trainer.act, (None, 0)))
    evals, reached = [], None
    train_s, compile_s, next_eval = 0.0, None, args.eval_every
    updates = 0
    deadline = args.max_minutes * 60.0
    while train_s < deadline:
        c0 = time.perf_counter()
        ts, out = trainer.chunk(ts)
        learning = np.asarray(jax.device_get(out["learning"]))
        dt = time.perf_counter() - c0
        if compile_s is None:
            compile_s = dt  # the first chunk: compile + run
        train_s += dt
        updates += int(learning.sum()) * tc.updates_per_iter
        steps = int(ts.env_steps)
        if steps >= next_eval:
            next_eval += args.eval_every
            params = ts.agent.actor_params
            res = evaluate(trainer.env, lambda o, p=params: np.asarray(act(p, o)),
                           args.eval_trials, args.eval_seed)
            evals.append({"env_steps": steps, "train_s": train_s, **res})
            log(f"  uavjax  {steps:8d} steps {train_s:7.0f} s  SR {res['sr']:.2f}  "
                f"collision {res['collision_rate']:.2f}  load {_load():.1f}")
            if res["sr"] >= args.target_sr:
                reached = evals[-1]
                break
    steps = int(ts.env_steps)
    first_chunk_steps = tc.chunk_iters * tc.num_envs
    return {"side": "uavjax", "num_envs": tc.num_envs,
            "updates_per_iter": tc.updates_per_iter, "env_steps": steps,
            "train_s": train_s, "build_s": build_s, "first_chunk_s": compile_s,
            # Throughput without the first chunk (compilation).
            "env_steps_per_s": (steps - first_chunk_steps) / (train_s - compile_s)
            if steps > first_chunk_steps else None,
            "updates_per_s": updates / max(train_s, 1e-9), "evals": evals,
            "reached": reached, "max_minutes": args.max_minutes,
            "load_1min": _load()}


def sb3_td3(ac, tc, env, seed: int, **kwargs):
    """stable-baselines3's TD3 with uavjax's hyper-parameters (``ac`` the agent config,
    ``tc`` the train config) on the SB3 vector env ``env``; ``kwargs`` go to ``TD3``.

    Two things SB3 lacks are added: uavjax's exploration noise U(−c, c) (SB3 has
    Gaussian and OU only), drawn from NumPy's global generator (seeded by SB3), as
    SB3's own noises are — SB3 deep-copies the noise once per env, and copies of a
    private generator would draw the same noise for every env; and separate actor and
    critic learning rates (SB3 has one)."""
    import torch  # noqa: PLC0415
    from stable_baselines3 import TD3  # noqa: PLC0415
    from stable_baselines3.common.noise import ActionNoise  # noqa: PLC0415

    class UniformNoise(ActionNoise):
        def __call__(self):
            return np.random.uniform(-ac.explore_noise, ac.explore_noise,  # noqa: NPY002
                                     env.action_space.shape).astype(np.float32)

    class TwoRateTD3(TD3):
        def _update_learning_rate(self, optimizers):
            for opt, lr in zip(optimizers, (ac.actor_lr, ac.critic_lr), strict=True):
                for group in opt.param_groups:
                    group["lr"] = lr
            self.logger.record("train/learning_rate", ac.actor_lr)

    return TwoRateTD3(
        "MlpPolicy", env, learning_rate=ac.actor_lr, buffer_size=tc.buffer_capacity,
        learning_starts=tc.warmup_steps, batch_size=ac.batch_size, tau=ac.tau,
        gamma=ac.gamma, train_freq=(1, "step"), gradient_steps=tc.updates_per_iter,
        action_noise=UniformNoise(), policy_delay=ac.policy_delay,
        target_policy_noise=ac.target_noise, target_noise_clip=ac.target_noise_clip,
        policy_kwargs={"net_arch": {"pi": list(ac.actor_hidden),
                                    "qf": list(ac.critic_hidden)},
                       "n_critics": ac.num_critics, "activation_fn": torch.nn.ReLU},
        seed=seed, device="cpu", verbose=0, **kwargs)


def train_sb3(args, log) -> dict[str, Any]:
    """stable-baselines3 TD3 with uavjax's hyper-parameters on the vector adapter."""
    import torch  # noqa: PLC0415
    from stable_baselines3.common.callbacks import BaseCallback  # noqa: PLC0415

    import uavjax.gym as ugym  # noqa: PLC0415
    from uavjax.training import run_config  # noqa: PLC0415

    cfg = run_config(scene=SCENE, algo="td3", obs="sensors", num_envs=args.train_envs,
                     seed=args.seed)
    ac, tc = cfg.agent, cfg.train
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)

    venv = ugym.UAVVectorEnv(tc.num_envs, SCENE, "sensors")
    venv.reset(seed=args.seed)
    venv.step(np.zeros((tc.num_envs, 3), np.float32))  # compile before SB3 starts
    env = ugym.sb3_vec_env(venv)
    env.seed(args.seed)
    model = sb3_td3(ac, tc, env, args.seed)
    eval_env = venv.uav_env

    class Clock(BaseCallback):
        """Training wall time without evaluations; stops at the target SR or time."""

        def __init__(self):
            super().__init__()
            self.train_s, self.evals, self.reached = 0.0, [], None
            self.next_eval = args.eval_every
            self.t0 = None

        def _on_training_start(self):
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            now = time.perf_counter()
            self.train_s += now - self.t0
            self.t0 = now
            if self.train_s >= args.max_minutes * 60.0:
                return False
            if self.num_timesteps < self.next_eval:
                return True
            self.next_eval += args.eval_every

            def predict(obs):
                return self.model.predict(obs, deterministic=True)[0]

            res = evaluate(eval_env, predict, args.eval_trials, args.eval_seed)
            self.evals.append({"env_steps": self.num_timesteps,
                               "train_s": self.train_s, **res})
            log(f"  sb3     {self.num_timesteps:8d} steps {self.train_s:7.0f} s  "
                f"SR {res['sr']:.2f}  collision {res['collision_rate']:.2f}  load "
                f"{_load():.1f}")
            self.t0 = time.perf_counter()
            if res["sr"] >= args.target_sr:
                self.reached = self.evals[-1]
                return False
            return True

    clock = Clock()
    model.learn(total_timesteps=10**9, callback=clock)
    steps = model.num_timesteps
    updates = model._n_updates
    return {"side": "sb3", "num_envs": tc.num_envs,
            "updates_per_iter": tc.updates_per_iter, "env_steps": steps,
            "train_s": clock.train_s,
            "env_steps_per_s": steps / max(clock.train_s, 1e-9),
            "updates_per_s": updates / max(clock.train_s, 1e-9), "evals": clock.evals,
            "reached": clock.reached, "max_minutes": args.max_minutes,
            "torch_threads": torch.get_num_threads(), "load_1min": _load()}


# --------------------------------------------------------------------------- report


def _fmt_time(r: dict[str, Any] | None) -> str:
    if r is None:
        return "-"
    hit = r.get("reached")
    if hit is None:
        return f"not reached in {r['train_s'] / 60:.0f} min"
    return f"{hit['train_s']:.0f} s ({hit['env_steps'] / 1000:.0f} k steps)"


def table(rows: list[dict[str, Any]], train: dict[str, Any],
          peers: dict[str, Any]) -> str:
    """The Markdown table printed at the end (and pasted into benchmarks/README.md)."""
    out = ["| what | mode | envs | env steps/s | × PyBullet |", "|---|---|---:|---:|---:|"]
    ref = {r["mode"]: r for r in rows if r["side"] == "pybullet"}
    ref.update({m: r for m, r in peers.get("pybullet", {}).items() if m not in ref})
    names = {"pybullet": "PyBullet env (rayTestBatch, Python loop)",
             "uavjax": "uavjax `batch_env` (jitted `lax.scan`)",
             "uavjax-gymnasium": "uavjax via gymnasium adapter (Python loop)"}
    for mode in ("sensors", "depth"):
        for side in ("pybullet", "uavjax", "uavjax-gymnasium"):
            for r in sorted((r for r in rows if r["mode"] == mode and r["side"] == side),
                            key=lambda r: r["num_envs"]):
                ratio = (r["env_steps_per_s"] / ref[mode]["env_steps_per_s"]
                         if mode in ref else None)
                out.append(f"| {names[side]} | {mode} | {r['num_envs']} | "
                           f"{common.fmt_rate(r['env_steps_per_s'])} | "
                           f"{'-' if ratio is None else f'{ratio:.1f}'} |")
    sb3 = train.get("sb3") or peers.get("sb3")
    ours = train.get("uavjax")
    if sb3 or ours:
        out += ["", "| trainer (urban, sensors, TD3, 64 envs, U = 8) | env steps/s | "
                "updates/s | to SR ≥ 0.5 (train wall, env steps) | best SR | × SB3 "
                "env steps/s |", "|---|---:|---:|---|---:|---:|"]
        for name, r in (("stable-baselines3 TD3 (CPU PyTorch) on the adapter", sb3),
                        ("`uavjax.train`", ours)):
            if r is None:
                continue
            ratio = (r["env_steps_per_s"] / sb3["env_steps_per_s"]
                     if sb3 and r["env_steps_per_s"] else None)
            best = max((e["sr"] for e in r["evals"]), default=None)
            rate = r["env_steps_per_s"]
            out.append(f"| {name} | {'-' if rate is None else common.fmt_rate(rate)} | "
                       f"{r['updates_per_s']:.0f} | {_fmt_time(r)} | "
                       f"{'-' if best is None else f'{best:.2f}'} | "
                       f"{'-' if ratio is None else f'{ratio:.1f}'} |")
    return "\n".join(out)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true",
                   help="1 and 64 envs, short calls, 2-minute training (development)")
    p.add_argument("--only", choices=("all", "uavjax", "peers"), default="all",
                   help="uavjax: no PyBullet / gymnasium / stable-baselines3 (a GPU "
                   "machine); peers: only PyBullet and stable-baselines3")
    p.add_argument("--parts", type=common.str_list, default=["env", "train"],
                   help="env, train (default both)")
    p.add_argument("--envs", type=common.int_list, default=None,
                   help="uavjax env counts (default 1,64,4096; --quick 1,64)")
    p.add_argument("--gym-envs", type=common.int_list, default=None,
                   help="gymnasium adapter env counts (default 1,64,4096; --quick 1,64)")
    p.add_argument("--modes", type=common.str_list, default=["sensors", "depth"])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--ray-threads", type=int, default=1,
                   help="PyBullet rayTestBatch numThreads (1 = single-threaded)")
    p.add_argument("--max-minutes", type=float, default=None,
                   help="training wall-time cap per trainer (default 20; --quick 2)")
    p.add_argument("--eval-every", type=int, default=None,
                   help="env steps between evaluations (default 12800; --quick 3200)")
    p.add_argument("--eval-trials", type=int, default=None,
                   help="trials per evaluation (default 50; --quick 10)")
    p.add_argument("--eval-seed", type=int, default=12345)
    p.add_argument("--target-sr", type=float, default=0.5)
    p.add_argument("--train-envs", type=int, default=64)
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch intra-op threads for stable-baselines3 (0: torch's "
                   "default, one per core). 1 by default: on this shared 2-core "
                   "machine 2 threads made an update 10x slower (spin-waiting)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--peers-json", type=Path, default=None,
                   help="take PyBullet / SB3 numbers from this earlier JSON (e.g. the "
                   "CPU run's) for the ratios, when --only uavjax")
    p.add_argument("--no-merge", action="store_true",
                   help="do not keep the parts not run from an existing JSON")
    p.add_argument("--json", type=Path, default=None,
                   help="output (default benchmarks/results/peers_<device>.json)")
    args = p.parse_args(argv)
    q = args.quick
    args.envs = args.envs or ([1, 64] if q else [1, 64, 4096])
    args.gym_envs = args.gym_envs or ([1, 64] if q else [1, 64, 4096])
    args.max_minutes = args.max_minutes or (2.0 if q else 20.0)
    args.eval_every = args.eval_every or (3200 if q else 12800)
    args.eval_trials = args.eval_trials or (10 if q else 50)
    for part in args.parts:
        if part not in ("env", "train"):
            p.error(f"--parts: unknown part {part!r} (env, train)")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    info = common.print_environment("bench_peers: uavjax vs PyBullet and "
                                    "stable-baselines3")
    versions = peer_versions()
    print("# " + ", ".join(f"{k} {v}" for k, v in versions.items()))
    peers_ok = args.only != "uavjax"
    ours_ok = args.only != "peers"
    if peers_ok:
        missing = [m for m in ("pybullet", "gymnasium", "stable_baselines3", "torch")
                   if not _have(m)]
        if missing:
            print(f"error: missing {', '.join(missing)}: pip install -e '.[peers]' or "
                  "pass --only uavjax", file=sys.stderr)
            return 2
    path = args.json or common.default_json_path("peers")
    rows: list[dict[str, Any]] = []
    train: dict[str, Any] = {}
    # The environment (device, versions, commit, load) each part was measured in.
    measured_in = {part: info for part in args.parts}
    if path.exists() and not args.no_merge:  # keep the parts not run this time
        old = json.loads(path.read_text())
        if "env" not in args.parts:
            rows = old.get("env", [])
        if "train" not in args.parts:
            train = old.get("train", {})
        for part, env in old.get("measured_in", {}).items():
            measured_in.setdefault(part, env)
    peers: dict[str, Any] = {}
    if args.peers_json:
        old = json.loads(args.peers_json.read_text())
        peers["pybullet"] = {r["mode"]: r for r in old.get("env", [])
                             if r["side"] == "pybullet"}
        peers["sb3"] = old.get("train", {}).get("sb3")

    def save():
        common.write_json(path, {"benchmark": "peers", "environment": info,
                                 "measured_in": measured_in,
                                 "peer_versions": versions,
                                 "args": {k: str(v) if isinstance(v, Path) else v
                                          for k, v in vars(args).items()},
                                 "env": rows, "train": train,
                                 "table": table(rows, train, peers)})

    def log(msg):
        print(msg, flush=True)

    if "env" in args.parts:
        print("# env steps/s: urban, point mass, random actions, auto-reset; median of "
              f"{args.repeats} calls after warm-up, all contenders of a mode in turns")
        for mode in args.modes:
            sensors = mode == "sensors"
            per_call = 8192 if sensors else 1024
            todo: list[Contender] = []
            if peers_ok:
                steps = 1000 if sensors else 40
                todo.append(prepare_pybullet(mode, steps // (4 if args.quick else 1),
                                             args.ray_threads))
            if ours_ok:
                for n in args.envs:
                    k = max(2, min(2048, per_call // n))
                    todo.append(prepare_uavjax(mode, n, k, warmup_steps=32))
                    log(f"  prepared uavjax {mode} N={n} (compile "
                        f"{todo[-1]['compile_s']:.0f} s)")
            if peers_ok:  # the adapter needs gymnasium
                for n in args.gym_envs:
                    todo.append(prepare_gym(mode, n, max(2, min(400, per_call // n))))
            for r in time_contenders(todo, args.repeats):
                rows.append(r)
                log(f"  {r['side']:16} {mode:7} N={r['num_envs']:5d} "
                    f"{r['env_steps_per_s']:10.1f} steps/s ({r['env_steps']} a call; "
                    f"load {r['load_1min'][0]:.1f}-{r['load_1min'][1]:.1f})")
            del todo
            save()
    if "train" in args.parts:
        print(f"# training to SR >= {args.target_sr} on {args.eval_trials} trials, "
              f"evaluated every {args.eval_every} env steps, at most "
              f"{args.max_minutes:g} min each")
        if peers_ok:
            train["sb3"] = train_sb3(args, log)
            save()
        if ours_ok:
            train["uavjax"] = train_uavjax(args, log)
            save()
    print()
    print(table(rows, train, peers))
    save()
    print(f"\n# wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
